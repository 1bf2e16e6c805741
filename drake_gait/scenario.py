"""The scenario schema (DESIGN §3): what the simulator builds and what the controller believes.

A scenario is a tree of dataclasses loaded with Drake's ``yaml_load_typed``. Every field has a
default (the paper's §6.3 cylinder task), so a file holds only what differs; ``--set a.b=value``
overrides are layered on top through ``defaults=``, the way Drake's ``hardware_sim`` does.

The ``object`` section is the simulator's truth; the ``controller`` section is all the controller
may know (DESIGN §1). Nothing on the controller side reads ``object``.
"""

import dataclasses as dc
import math
from pathlib import Path

from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig

SHAPES = {"cylinder": 2, "capsule": 2, "ellipsoid": 3, "sphere": 1, "box": 3}
"""Each supported shape and the length of its ``size`` list."""

HALF_WIDTH_RANGE = (0.025, 0.045)
"""The objects the hand is built for (DESIGN §3): radius or half-width in metres..."""
HEIGHT_RANGE = (0.08, 0.14)
"""...and height in metres (a sphere's height is its diameter and is not checked)."""
MASS_RANGE = (0.2, 0.8)


class ScenarioError(ValueError):
    """A scenario that cannot be run. The message starts with the offending field's path."""


@dc.dataclass
class ObjectConfig:
    """The manipulated object, as the simulator knows it."""

    shape: str = "cylinder"
    size: list[float] = dc.field(default_factory=lambda: [0.03, 0.10])
    """cylinder/capsule [radius, length]; ellipsoid [a, b, c]; sphere [r]; box [x, y, z] (m).
    A capsule's length excludes its two hemispherical caps, as in ``pydrake.geometry.Capsule``."""
    mass: float = 0.5
    friction: float = 1.0
    """The Coulomb coefficient of the fingertip–object pair."""

    def half_extents(self) -> tuple[float, float, float]:
        """Half-widths along the object's x, y and z axes (m)."""
        s = self.size
        if self.shape == "cylinder":
            return s[0], s[0], s[1] / 2
        if self.shape == "capsule":
            return s[0], s[0], s[1] / 2 + s[0]
        if self.shape == "sphere":
            return s[0], s[0], s[0]
        if self.shape == "ellipsoid":
            return s[0], s[1], s[2]
        return s[0] / 2, s[1] / 2, s[2] / 2


@dc.dataclass
class TaskConfig:
    """The desired object motion of the paper's §6.3: lift along +z, then turn about +z."""

    lift: float = 0.011
    lift_duration: float = 1.0
    yaw_rate: float = 0.2
    duration: float = 66.0


@dc.dataclass
class ControllerConfig:
    """What the controller believes and how it is tuned: the paper's §6.2 values where it gives
    them. The same values serve every object (the controller never sees the object's shape)."""

    gaits: bool = True
    """False runs the manipulation controller alone (the paper's Fig. 5a)."""
    object_mass: float | None = None
    """The mass the controller believes (kg); None means the object's true mass."""
    period: float = 0.002
    """Control period T_s of the analyzer, the gait planner and the manipulation controller (s);
    the joint torque loop runs at the plant's step."""

    # Grasp quality (§3) and the gait LP (8).
    w1: float = 0.99
    w2: float = 0.01
    quality_threshold: float = 0.0
    """δ_Q: a gait starts when Q drops below it (and all four fingertips hold)."""
    quality_rate_stop: float = 1e-5
    """δ: a gait ends when the LP's optimal Q̇ stays below it for ``stop_window``."""
    stop_window: float = 0.1
    """How long (s) Q̇ < δ must hold before a gait ends (hysteresis)."""
    qdot_max: float = 1.0
    """(8b): |q̇| ≤ qdot_max (rad/s)."""
    sigma: float = 0.002
    """(8d): |q̇ − q̇_prev|∞ ≤ σ per control period (rad/s)."""
    min_gait_time: float = 0.1
    """Hysteresis: a gait lasts at least this long (s) before it may end..."""
    min_hold_time: float = 0.2
    """...and the four fingers hold at least this long (s) before the next gait starts."""
    max_gait_time: float = 2.0
    """A gait ends after this long (s) even while the LP still finds Q̇ > δ, once its finger is
    back in contact (an extension: see GraspQualityAnalyzer)."""

    # Velocity-force law (9).
    Kv: list[float] = dc.field(default_factory=lambda: [0.1, 0.1, 0.1])
    Kf: list[float] = dc.field(default_factory=lambda: [1.0, 1.0, 1.0])
    gait_normal_force: float = 0.5
    """f_des of (9): the light normal force (N) the gaiting fingertip keeps on the surface."""

    # Manipulation controller: impedance (11) and the force QP (12).
    K: list[float] = dc.field(default_factory=lambda: [50.0, 50.0, 50.0, 10.0, 10.0, 2.5])
    B: list[float] = dc.field(default_factory=lambda: [5.0, 5.0, 5.0, 0.1, 0.1, 0.025])
    I: list[float] = dc.field(  # noqa: E741 (the paper's I^d)
        default_factory=lambda: [50.0, 50.0, 50.0, 1.0, 1.0, 0.25])
    integral_limit: list[float] = dc.field(
        default_factory=lambda: [3.0, 3.0, 3.0, 0.05, 0.05, 0.05])
    """Anti-windup: |I^d ∫e| is clamped per component (N, N·m)."""
    error_limit: list[float] = dc.field(
        default_factory=lambda: [0.01, 0.01, 0.01, 0.1, 0.1, 0.1])
    """The pose error (m, rad) is saturated here before (11): a stalled command asks for a
    bounded wrench."""
    alpha: list[float] = dc.field(default_factory=lambda: [0.01, 0.01, 1000.0])
    """α1, α2, α3 of (12a)."""
    friction: float = 0.5
    """μ of the controller's friction pyramids: a conservative guess, not the object's."""
    pyramid_edges: int = 4
    min_normal_force: float = 1.0
    """Squeeze margin: each holding fingertip pushes at least this hard (N); 0 is the paper's
    QP exactly."""

    # Joint torque tracking (§2).
    torque_kp: float = 1.0
    torque_ki: float = 50.0
    torque_kd: float = 0.0
    """PID gains of the torque loop on the torque error (dimensionless, 1/s, s)."""

    # The interim grasp-and-hold controller (kept for the plant-only benchmark).
    hold_squeeze: float = 0.006
    """How deep inside the surface the hold posture's fingertip targets lie (m)."""
    hold_stiffness: float = 5.0
    """Joint stiffness of the hold (N·m/rad); damping is 1/20 of it."""


@dc.dataclass
class ActuatorConfig:
    """The hand's motors as the simulator models them (sim side)."""

    time_constant: float = 0.002
    """First-order lag (s) from commanded to produced joint torque."""
    torque_sensor_noise: float = 0.0
    """Standard deviation (N·m) of the joint torque sensors."""


@dc.dataclass
class SensorConfig:
    """Noise on what the controller sees (standard deviations; zero means exact)."""

    tactile_force_noise: float = 0.0
    tactile_position_noise: float = 0.0
    tracker_position_noise: float = 0.0
    tracker_angle_noise: float = 0.0
    tracker_latency: float = 0.0


@dc.dataclass
class DisturbanceWindow:
    """A constant world-frame force (N) on the object's origin for start <= t < end (s)."""

    start: float = 0.0
    end: float = 0.0
    force: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])


def _default_plant_config() -> MultibodyPlantConfig:
    # SAP handles the joint damping and the stiff contact implicitly; the default ("lagged")
    # is not what we measured. Hydroelastic with fallback: the rigid object on the rigid
    # pedestal has no hydroelastic surface and falls back to point contact.
    return MultibodyPlantConfig(
        time_step=0.001,
        discrete_contact_approximation="sap",
        contact_model="hydroelastic_with_fallback",
    )


@dc.dataclass
class Scenario:
    """One simulation: the object, the task, the controller's beliefs, sensors, disturbances."""

    object: ObjectConfig = dc.field(default_factory=ObjectConfig)
    task: TaskConfig = dc.field(default_factory=TaskConfig)
    controller: ControllerConfig = dc.field(default_factory=ControllerConfig)
    sensors: SensorConfig = dc.field(default_factory=SensorConfig)
    actuator: ActuatorConfig = dc.field(default_factory=ActuatorConfig)
    disturbance: list[DisturbanceWindow] = dc.field(default_factory=list)
    plant: MultibodyPlantConfig = dc.field(default_factory=_default_plant_config)
    seed: int = 0
    """Seeds every noise source, so a run is reproducible."""

    def believed_object_mass(self) -> float:
        m = self.controller.object_mass
        return self.object.mass if m is None else m


def load_scenario(path: str | Path | None = None, overrides: list[str] = ()) -> Scenario:
    """Loads ``path`` (None: the defaults), applies ``key.path=value`` overrides, validates.

    Raises ScenarioError with a one-line message naming the field for every bad input.
    """
    scenario = Scenario()
    if path is not None:
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as e:
            raise ScenarioError(f"{path}: cannot read ({e.strerror})") from None
        scenario = _load_layer(text, scenario, str(path))
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ScenarioError(f"--set {item}: expected key.path=value")
        scenario = _load_layer(_nested_yaml(key.strip(), value.strip()), scenario, f"--set {key}")
    validate(scenario)
    return scenario


def _nested_yaml(key: str, value: str) -> str:
    parts = key.split(".")
    text = value if value else '""'
    for part in reversed(parts):
        text = f"{{{part}: {text}}}"
    return text


def _load_layer(text: str, defaults: Scenario, where: str) -> Scenario:
    try:
        return yaml_load_typed(schema=Scenario, data=text, defaults=defaults)
    except Exception as e:  # yaml_load_typed raises RuntimeError/ValueError/yaml errors
        message = " ".join(str(e).split())
        raise ScenarioError(f"{where}: {message}") from None


def validate(s: Scenario) -> None:
    """Checks every number a run depends on; raises ScenarioError naming the first bad field."""
    _check_finite(s, "")
    o = s.object
    if o.shape not in SHAPES:
        raise ScenarioError(f"object.shape: unknown shape {o.shape!r}; one of {sorted(SHAPES)}")
    if len(o.size) != SHAPES[o.shape]:
        raise ScenarioError(
            f"object.size: a {o.shape} takes {SHAPES[o.shape]} numbers, got {len(o.size)}"
        )
    if min(o.size) <= 0:
        raise ScenarioError("object.size: every entry must be > 0")
    hx, hy, hz = o.half_extents()
    lo, hi = HALF_WIDTH_RANGE
    if not (lo - 1e-9 <= min(hx, hy) and max(hx, hy) <= hi + 1e-9):
        raise ScenarioError(
            f"object.size: half-widths {hx:.4f}, {hy:.4f} m are outside the hand's range "
            f"[{lo}, {hi}] m"
        )
    lo, hi = HEIGHT_RANGE
    if o.shape != "sphere" and not (lo - 1e-9 <= 2 * hz <= hi + 1e-9):
        raise ScenarioError(
            f"object.size: height {2 * hz:.4f} m is outside the hand's range [{lo}, {hi}] m"
        )
    _positive("object.mass", o.mass)
    _positive("object.friction", o.friction)
    _positive("task.duration", s.task.duration)
    _positive("task.lift_duration", s.task.lift_duration)
    if s.controller.object_mass is not None:
        _positive("controller.object_mass", s.controller.object_mass)
    _positive("plant.time_step", s.plant.time_step)
    for name in ("tactile_force_noise", "tactile_position_noise", "tracker_position_noise",
                 "tracker_angle_noise", "tracker_latency"):
        if getattr(s.sensors, name) < 0:
            raise ScenarioError(f"sensors.{name}: must be >= 0")
    for i, w in enumerate(s.disturbance):
        if len(w.force) != 3:
            raise ScenarioError(f"disturbance[{i}].force: expected 3 numbers, got {len(w.force)}")
        if w.end < w.start:
            raise ScenarioError(f"disturbance[{i}]: ends ({w.end}) before it starts ({w.start})")


def _positive(name: str, value: float) -> None:
    if not value > 0:
        raise ScenarioError(f"{name}: must be > 0, got {value}")


def _check_finite(node, path: str) -> None:
    if isinstance(node, bool):
        return
    if isinstance(node, float) and not math.isfinite(node):
        raise ScenarioError(f"{path}: must be a finite number, got {node}")
    if isinstance(node, list):
        for i, item in enumerate(node):
            _check_finite(item, f"{path}[{i}]")
    elif dc.is_dataclass(node):
        for f in dc.fields(node):
            _check_finite(getattr(node, f.name), f"{path}.{f.name}" if path else f.name)
