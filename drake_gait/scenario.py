"""The scenario schema (docs/design.md §5): what the simulator builds, what the controller believes.

A scenario is a tree of dataclasses loaded with Drake's ``yaml_load_typed``. Every field has a
default (the paper's §6.3 cylinder task), so a file holds only what differs; ``--set a.b=value``
overrides are layered on top through ``defaults=``, the way Drake's ``hardware_sim`` does.

The ``object`` section is the simulator's truth; the ``controller`` section is all the controller
may know (docs/design.md §2). Nothing on the controller side reads ``object``.
"""

import dataclasses as dc
import math
import os
import re
import types
import typing
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_data, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig

from drake_gait import SCENARIOS_DIR
from drake_gait.hand import FINGERTIP_RADIUS
from drake_gait.sim.shapes import SHAPES, Shape, ShapeError

HALF_WIDTH_RANGE = (0.025, 0.045)
"""The objects the hand is built for (docs/design.md §5): radius or half-width in metres..."""
HEIGHT_RANGE = (0.08, 0.14)
"""...and height in metres, of the shapes whose ``height_checked`` says so (not a sphere's)."""
MASS_RANGE = (0.2, 0.8)


class ScenarioError(ValueError):
    """A scenario that cannot be run. The message starts with the offending field's path."""


@dc.dataclass
class ObjectConfig:
    """The manipulated object, as the simulator knows it."""

    shape: str = "cylinder"
    """A name in :data:`drake_gait.sim.shapes.SHAPES`."""
    size: list[float] = dc.field(default_factory=lambda: [0.03, 0.10])
    """The shape's dimensions (m), in the order of its class's fields in
    :mod:`drake_gait.sim.shapes`: cylinder and capsule [radius, length] (a capsule's without its
    caps), ellipsoid [a, b, c], sphere [radius], box [x, y, z], prism [circumradius, height];
    a mesh takes none ([]): its size is its file's, times ``scale``."""
    edge_radius: float = 0.0
    """A box's: the radius (m) its edges and corners are rounded to; 0 is sharp."""
    sides: int = 0
    """A prism's: how many sides its regular section has (at least 3)."""
    mesh: str = ""
    """A mesh's: the path of its Wavefront OBJ file (a closed surface), relative to the
    scenario file that names it (to the working directory in a ``--set``); the loaded
    scenario holds it made absolute."""
    scale: float = 1.0
    """A mesh's: metres per unit of its file."""
    mass: float = 0.5
    com_offset: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])
    """p_OBcm (m, in the object's frame O): where the centre of mass lies off the object's frame,
    the frame the tracker reports and the geometry is centred on; it must lie inside the
    object. The central inertia stays the uniform solid's. The controller is not told: a COM
    off the tracked frame is a gravity torque about it that the impedance law's integral term
    takes in."""
    friction: float = 1.0
    """The Coulomb coefficient of the fingertip–object pair."""

    def solid(self) -> Shape:
        """The object's shape with its size (:mod:`drake_gait.sim.shapes`): its geometry, inertia,
        extents and support function."""
        kind = SHAPES[self.shape]
        return kind(*self.size, **{name: getattr(self, name) for name in kind.option_names()})


# A field's range is declared beside it (``checked``) and tested by :func:`validate`, which names
# the field by its dotted path. A check takes the field's value and the dataclass that holds it
# (for a bound set by a sibling) and returns what is wrong, or None.


def _half_extents(solid: Shape) -> np.ndarray:
    """The half-widths of a shape's bounding box, which the hand's range is checked on."""
    lo_O, hi_O = solid.bounding_box()
    return (hi_O - lo_O) / 2


def scale_range(o: ObjectConfig) -> tuple[float, float]:
    """The factors (lo, hi) by which the object's size (a mesh's ``scale``) may be multiplied
    and still be within the hand's range (HALF_WIDTH_RANGE; HEIGHT_RANGE when its shape checks
    its height); lo > hi when no factor is. For a sweep to spread its objects over the range."""
    solid = o.solid()
    hx, hy, hz = _half_extents(solid)
    lo, hi = HALF_WIDTH_RANGE[0] / min(hx, hy), HALF_WIDTH_RANGE[1] / max(hx, hy)
    if solid.height_checked:
        lo, hi = max(lo, HEIGHT_RANGE[0] / (2 * hz)), min(hi, HEIGHT_RANGE[1] / (2 * hz))
    return float(lo), float(hi)


def checked(default, *checks):
    """A dataclass field of ``default`` (a list is copied for every instance) that
    :func:`validate` tests with each of ``checks`` in turn."""
    metadata = {"checks": checks}
    if isinstance(default, list):
        return dc.field(default_factory=lambda: list(default), metadata=metadata)
    return dc.field(default=default, metadata=metadata)


def positive(value, owner=None) -> str | None:
    """> 0 (every entry of a list)."""
    if isinstance(value, list):
        return None if all(x > 0 for x in value) else f"every entry must be > 0, got {value}"
    return None if value > 0 else f"must be > 0, got {value}"


def non_negative(value, owner=None) -> str | None:
    """>= 0 (every entry of a list)."""
    if isinstance(value, list):
        return None if all(x >= 0 for x in value) else f"every entry must be >= 0, got {value}"
    return None if value >= 0 else f"must be >= 0, got {value}"


def numbers(n: int):
    """A list of exactly ``n`` numbers."""
    def check(value, owner=None):
        return None if len(value) == n else f"expected {n} numbers, got {len(value)}"
    return check


def at_least(low):
    def check(value, owner=None):
        return None if value >= low else f"must be >= {low}, got {value}"
    return check


def within(low, high, *, open_low: bool = False, open_high: bool = False):
    """In the interval from ``low`` to ``high``, each end included unless it is open."""
    interval = f"{'(' if open_low else '['}{low}, {high}{')' if open_high else ']'}"

    def check(value, owner=None):
        above = value > low if open_low else value >= low
        below = value < high if open_high else value <= high
        return None if above and below else f"must be in {interval}, got {value}"
    return check


@dc.dataclass
class Waypoint:
    """A pose the desired motion passes through at ``time`` (s from the start), relative to the
    object's start: its yaw about world z (rad), its position offset (m, world frame; the lift
    comes on top) and its tilt, roll and pitch (rad)."""

    time: float = 0.0
    yaw: float = 0.0
    position: list[float] = checked([0.0, 0.0, 0.0], numbers(3))
    roll: float = 0.0
    pitch: float = 0.0


@dc.dataclass
class TaskConfig:
    """The desired object motion: lift along +z, then the paper's §6.3 constant turn about +z,
    or a path through ``waypoints``, or a sequence of yaw ``goals``
    (:mod:`drake_gait.systems.desired_motion`)."""

    lift: float = checked(0.011, non_negative)
    lift_duration: float = checked(1.0, positive)
    yaw_rate: float = 0.2
    """The paper's constant turn (rad/s), used when neither waypoints nor goals are given."""
    duration: float = checked(66.0, positive)
    waypoints: list[Waypoint] = dc.field(default_factory=list)
    """A smooth path through these (times increasing, after 0), from rest to rest."""
    goals: list[float] = dc.field(default_factory=list)
    """Yaw goals (rad, relative to the start), reached in turn."""
    goal_tolerance: float = checked(0.05, positive)
    """A goal is held when the yaw is within this (rad) of it..."""
    goal_dwell: float = checked(1.0, non_negative)
    """...for this long (s); then the turn to the next begins."""
    max_yaw_rate: float = checked(0.6, positive)
    """rad/s: a waypoint path faster than this is refused; a goal's turn peaks at it."""


@dc.dataclass
class QualityConfig:
    """Grasp quality (§3) and when a gait starts and ends: the GraspQualityAnalyzer's, and eq.
    (7)'s in the FingerGaitPlanner."""

    w1: float = checked(0.98, non_negative)
    w2: float = checked(0.02, non_negative)
    """w1, w2 of eq. (3). §6.2 has 0.99, 0.01; with this hand only the w2·Q_h term drives a
    gaiting finger back (Q_o's optimum moves with the object), and 0.02 let the gaits keep pace
    longer (30 s held instead of a stall at ~14 s, measured); 0.03 destabilised the grasp."""
    threshold: float = 0.00215
    """δ_Q: a gait starts when Q drops below it (and all four fingertips hold). With w2 = 0.02
    the first gait starts at about 1.9 s on the paper's cylinder (the paper's "around 2
    seconds")."""
    hand_threshold: float = checked(0.08, non_negative)
    """Extension of §3's gait start: a gait also starts when the hand's manipulability Q_h (1)
    drops below −hand_threshold, whatever Q; 0 is the paper's rule (Q < δ_Q alone). Q_o is an
    area, larger for a larger object, and so is the Q at which δ_Q is crossed: the sphere of
    radius 4.5 cm (Q_o 0.0072 against the paper's cylinder's 0.0028) held with all four
    fingers until 4.9 s, its fingers stretched nearly straight (J3 ~0.1 rad) by then, and
    lagged 0.92 rad behind its command. Q_h is the hand's alone: −0.08 is below every Q_h the
    paper's cylinder and ellipsoid hold at with Q above δ_Q (−0.042 and −0.069, their first
    gaits at 2.3 and 2.9 s), so their runs do not change (bit for bit), and it starts the large
    objects' first gait at 1.7–1.9 s: the sphere then held within 0.089 rad — measured."""
    rate_stop: float = 1e-5
    """δ: a gait ends when the LP's optimal Q̇ stays below it for ``stop_window``."""
    rate_stop_fraction: float = checked(0.05, within(0, 1, open_high=True))
    """Extension of δ: a gait also ends when its Q̇ stays below this fraction of the gait's own
    peak Q̇ so far for ``stop_window``; 0 is the paper's absolute δ alone. Under the headline
    campaign's tracker noise the LP keeps finding a sliver of gain after the relocation is
    done, and the finger crawled on at ~0.08 rad/s with Q̇ at 1–2 % of its peak (still above δ)
    until ``max_gait_time``: over the first 41 trials (732 gaits, without this) a gait took
    1.59 s on average, and its Q̇ had fallen below 5 % of its peak after 1.11 s. The slower
    cycle let the grasp be carried round until fingers stretched straight (some finger's J3
    below 5° for 12 % of the time), and a straight finger's release shoves the object: it
    moved more than 5 mm within 0.3 s of 88 % of the gaits that began with J3 below 5°,
    against 2–5 % otherwise. With 0.05 the trial dropped at 34.7 s that way (0040)
    holds (24 gaits of 1.07 s against 18 of 1.59 s; J3 never below 5°) — measured."""
    stop_window: float = checked(0.02, non_negative)
    """How long (s) Q̇ below its stop threshold (δ, or ``rate_stop_fraction`` of the
    gait's peak) must hold before a gait ends: hysteresis against the LP's dips of a
    tick or two. Under δ each of its samples is a gait sample with Q̇ ≤ 0, which the paper's Fig. 8
    (Q̇ > 0 through a relocation) counts against. At 0.1 s, 82–94 % of the eval's gait
    samples had Q̇ > 0, nearly all the others inside the window, and dips of 0.02 s or more
    mid-gait came one to three times in a 66 s run. At 0.02 s the headline campaign's median
    trial had 98 % (97 of its 100 trials at least 95 %) and it succeeded in 98 trials
    against 96 (2 gained, none lost) — measured."""
    min_gait_time: float = checked(0.1, non_negative)
    """Hysteresis: a gait lasts at least this long (s) before it may end..."""
    min_hold_time: float = checked(0.1, non_negative)
    """...and the four fingers hold at least this long (s) before the next gait starts. Above
    ~0.3 rad/s the gaits run back to back, and each hold (with ``release_time``) is a share of
    the cycle that paces the turn: at 0.4 rad/s (``fast``, with ``turn_lead_limit``) the
    cylinder turned its 13.2 rad within 1.5 mm / 0.008 rad with 0.1 s and 0.05 s, and fell
    2.8 rad behind with 0.2 s and 0.1 s (measured)."""
    max_gait_time: float = checked(2.5, non_negative)
    """A gait ends after this long (s) even while the LP still finds Q̇ > δ, once its finger is
    back in contact (an extension: see GraspQualityAnalyzer). Most gaits end sooner, on Q̇ < δ."""
    release_time: float = checked(0.05, non_negative)
    """Extension of §3's gait start (s): for this long before the breaking finger lifts off, the
    other three take its load over, its normal force capped at a share falling linearly to 0
    (GraspQualityAnalyzer, RELEASE); 0 is the paper's abrupt break. With 0.1 s, 95 % of the
    gaits started with at most 2 N on their finger (4 % without), and the object slipped back
    by more than 0.1 rad in the first 0.15 s of 1.6 % of the gaits, against 2.2 % (the headline
    campaign, with ``turn_lead_time``). 0.05 s, with ``min_hold_time`` 0.1 s, lets the gaits
    keep pace at 0.4 rad/s (see there)."""
    max_normal_gap: float = checked(3.4, non_negative)
    """Extension of §3's choice of I_b (rad): only a finger whose three remaining contacts have
    a :func:`drake_gait.quality.normal_gap` of at most this many radians may break contact; 0
    is the paper's rule. 3.4 rad (195°) admits the symmetric grasp less one finger (180°) and
    its wobble, not three contacts on one side of the object, whose force QP then failed or
    asked for ~100 N."""
    turn_lead_time: float = checked(3.5, non_negative)
    """Extension of eq. (7)'s Q_o gradient (s): the gaiting finger heads for the best place
    among its three partners as they were this long ago, had they turned with the commanded
    angular velocity (:func:`drake_gait.quality.turned_back` about the four contacts'
    centroid); 0 is the paper's gradient. Q_o's optimum is the middle of the partners, who move
    on with the object, so under the paper's gradient every relocation ends where the grasp has
    already turned to: the grasp creeps round with the object until the joints run out
    (CHANGELOG.md). A finger that lands behind the middle is carried forward past it during its
    hold. With 3.5 s (0.7 rad at 0.2 rad/s) a holding finger sat at a joint limit 3.4 % of the time
    instead of 11 %, and 20 % of the held trials ended more than 0.1 rad off the command
    instead of 34 % (the first 66 headline trials; 0.4 and 1.0 rad held the paper's cylinder
    less long than 0.7 — measured)."""
    turn_lead_limit: float = checked(0.5, positive)
    """The most (rad) ``turn_lead_time`` turns the partners back: the lead is
    min(|ω| · turn_lead_time, turn_lead_limit), ω the commanded angular velocity (a large value
    is no limit). The carry a lead must make up for is the turn between two relocations of one
    finger: it grows with the rate only while the gaits have rests between them; once they run
    back to back (above ~0.3 rad/s) it stops growing, and a lead that still grows sends every
    relocation up to the rear neighbour's ``gait_lp.finger_clearance``. At 0.4 rad/s (``fast``,
    33 s) with a lead of 1.4 rad (3.5 s) or 0.7 rad the relocations ended at the clearance, the
    hand stretched towards its limits gait by gait and the cylinder lagged by up to 1.8 / 0.8
    rad; with 0.4 or 0.5 rad each relocation ended short of its neighbour (14 mm median),
    every gait began mid-range (J3 ~48°) and it turned its 13.2 rad within 1.5 mm / 0.008 rad
    (0.6 rad: up to 0.42 rad behind). At 0.2 rad/s the lead is then 0.5 rad instead of 0.7: the
    paper's cylinder turned its 13.2 rad within 1.4 mm / 0.006 rad either way — measured,
    CHANGELOG.md."""
    gait_rest: int = checked(0, within(0, 3))
    """Extension of §3's choice of I_b: a finger that relocated in one of the last
    ``gait_rest`` gaits is not chosen again (0 is the paper's rule; at most 3). Off by default:
    with 2, four noisy 35 s cylinder runs held 18 s on average against 29 s without (measured);
    it stays for campaigns over the choice rule."""


def _zero_or_at_least_sigma(value, lp) -> str | None:
    if value == 0.0 or value >= lp.sigma:
        return None
    return f"must be 0 or >= sigma ({lp.sigma}), got {value}"


@dc.dataclass
class GaitLpConfig:
    """The gait LP (8) of §4.2, which the FingerGaitPlanner solves every gaiting tick."""

    qdot_max: float = checked(2.5, positive)
    """(8b): |q̇| ≤ qdot_max (rad/s). §6.2 has 1; see ``sigma`` for why the gaits are faster."""
    sigma: float = checked(0.012, positive)
    """(8d): |q̇ − q̇_prev|∞ ≤ σ per control period (rad/s): 6 rad/s² at this period. §6.2 has
    0.002 (1 rad/s²). Fast relocations hold the object steadier and keep the hand off its joint
    limits. With σ 0.003 and |q̇| ≤ 1 a gait of the paper's cylinder took 1.8 s, and its
    position error grew from ~2 mm to ~10 mm over the run, the fingers straightened by then (a
    finger at full reach holds its contact by friction, a tether the force QP knows nothing of,
    and when it lifts off the object jumps ~15 mm). With σ 0.008 (and ``clearance_braking``
    0.05) a gait took ~0.85 s there, and above ~0.22 rad/s the relocations fell behind the
    turn: the holders ran into their joint limits, a jammed finger unfolds before its fingertip
    moves (its joints at 1.5–2 rad/s, the fingertip at ~1 cm/s for the first 0.4 s), so each
    gait took longer and the hand fell further behind (``reversal``'s 0.3 rad/s leg lagged
    0.57 rad; ``circle_tilt`` 0.97 rad). With σ 0.012 and ``clearance_braking`` 0.2 a gait
    takes ~0.6 s, the fingertip peaking at 9–12 cm/s, the hand stays clear of its limits (Q_h
    ≈ −0.04 at each gait's start) and both track within 0.009 rad and 1.3 mm; the headline
    campaign's first 12 trials succeeded as before (CHANGELOG.md has the rows). Each relocation
    still ends at ``finger_clearance`` from the neighbour that gaits next, so at 0.4 rad/s the
    relocations' reach, not their pace, falls short."""
    sigma_brake: float = checked(0.024, _zero_or_at_least_sigma)
    """Extension of (8d) (rad/s per period): a joint may slow towards rest by up to this much
    per tick (``GaitLp.solve``); 0 is the paper's symmetric bound. A fast relocation that has
    passed its best contact needs ticks to stop, each with Q̇ < 0: with σ 0.006 and |q̇| ≤ 2
    but no brake, 86.5 % of the paper's cylinder's gait samples had Q̇ > 0 (its Fig. 8
    target is 95 %); with 0.024, 94.3 %, and with the firm-contact end of a gait
    (``GraspQualityAnalyzer``) as well, 98.6 % (measured; 99.9 % at σ 0.008 and |q̇| ≤ 2.5, 99 %
    at σ 0.012 with ``clearance_braking`` 0.2)."""
    finger_clearance: float = checked(0.01, non_negative)
    """Extension of (8) (m): the gaiting fingertip keeps at least this gap to the other
    fingertips' spheres (FingerGaitPlanner explains the rows); 0 is the paper's LP. Fingertips
    touching each other preceded 4 of 5 drops in eight noisy 36 s cylinder runs; with 0.01 and
    ``quality.max_normal_gap`` 3.4, 8 of the same 8 runs made a full turn undropped (0.005: 6,
    0.015: 6; neither extension: 2 — measured)."""
    clearance_braking: float = checked(0.2, positive)
    """The clearance rows' braking deceleration b (m/s²): a fingertip may close on another only
    as fast as it could still stop at this deceleration before the clearance
    (``FingerGaitPlanner._clearance``). It sets the tail of a relocation that runs up to its
    neighbour: at 0.05 (set when (8d) allowed 1.5 rad/s²) the last ~0.6 s of each such gait
    crept up to the neighbour; with ``sigma`` 0.012, 0.2 takes the gait to ~0.6 s (see
    ``sigma``). At 0.6 (with σ 0.008) the speed curve's cylinder, under the headline campaign's
    tracker noise, was dropped in 7 of its 12 trials at 0.3–0.8 rad/s (none at 0.05), and the
    paper's cylinder kept Q̇ > 0 on only 93 % of its gait samples — measured."""
    keep_grasp_plane: bool = True
    """Extension of (8): the gaiting fingertip also moves parallel to the grasp plane, square to
    the tracked object's z axis (FingerGaitPlanner explains why); false is the paper's LP
    exactly."""


@dc.dataclass
class GaitLawConfig:
    """The velocity-force law (9) that drives the gaiting finger (FingerGaitPlanner)."""

    Kv: list[float] = checked([0.3, 0.3, 0.3], numbers(3), non_negative)
    """K_v of (9) (N·m·s/rad). §6.2 has 0.1; this hand's fingertip slides against μ·f_des of
    friction, and 0.1 left it too slow to relocate before the other fingers ran out of range."""
    Kf: list[float] = checked([2.0, 2.0, 2.0], numbers(3), non_negative)
    """K_f of (9). §6.2 has 1: with K_v = 0.3 the gaiting fingertip then kept too little force
    to hand back; 5 pulled it off the surface at the start of each gait (both measured while
    (9)'s force error was still clamped at ±f_des; not re-measured since)."""
    normal_force: float = checked(0.6, non_negative)
    """f_des of (9): the light normal force (N) the gaiting fingertip keeps on the surface (and
    the force with which a holding finger that lost its contact closes again:
    ManipulationController)."""
    grasp_plane_stiffness: float = checked(100.0, non_negative)
    """Extension of (9) (N/m): a spring pulls the gaiting fingertip back onto the grasp plane,
    square to the tracked object's z axis at the height, in the object's frame, of the three
    holding contacts at the first gait (FingerGaitPlanner); 0 is the paper's law. LP (8) plans
    no motion off that plane (``gait_lp.keep_grasp_plane``), but (9)'s soft K_v does not hold
    the finger to the plan against the turning object's friction: on the paper's cylinder a
    fingertip planned to rise at 0.4 mm/s rose at 7 mm/s, and the contacts climbed 50 mm in 32
    gaits, to the cylinder's top edge, where it was dropped at 58.5 s. With 100 they stayed
    within 10 mm of their start and the cylinder was held all 66 s (13.2 rad); 300 drew them
    12 mm down instead (measured, with the plane through the three holding contacts: it rose
    2–4 mm with each gait, and the grasp still climbed 20 mm in 66 s; anchored in the object's
    frame it settles 2.4–3.6 mm above where it began on the cylinder at 50–66 s, 4.0–5.7 mm on
    the ellipsoid)."""


@dc.dataclass
class ImpedanceConfig:
    """The impedance law (11) of the ManipulationController, in the paper's order (force rows
    first)."""

    K: list[float] = checked([600.0, 600.0, 600.0, 10.0, 10.0, 5.0], numbers(6), non_negative)
    """K^d of (11). §6.2's is 50 diag(1, 1, 1, 0.2, 0.2, 0.05); roll and pitch are the paper's.
    A push or a relocating fingertip moves the object by about its force over K^d: at 50 the
    gaits and pushes moved it 2–5 cm and most drops began from such an off-centre grasp (200
    took the headline campaign from 81 to 96 of 100). At 200 a 2 N push still moved the paper's
    object 11.6 mm, a 5 N push 22–23 mm, and each early relocation 3–6 mm (the cylinder: 7.0 mm
    at most); at 600, 2.9–4.0 mm, 8.4–8.5 mm and 2.3 mm at most (``drake-gait eval``, measured).
    Yaw is twice the paper's: at 2.5 N·m/rad the ellipsoid's yaw lagged 0.020 rad in its first
    relocations, at 5 0.011 (measured; the target is 0.02)."""
    B: list[float] = checked([30.0, 30.0, 30.0, 0.1, 0.1, 0.05], numbers(6), non_negative)
    """B^d of (11). §6.2's is 5 diag(1, 1, 1, 0.02, 0.02, 0.005); roll and pitch are the
    paper's, yaw is doubled with K^d's, and the force rows give a damping ratio B / (2 sqrt(K
    M^d)) of 0.87 for the paper's 0.5 kg object (§6.2's is 0.5): a push is taken in without
    overshoot."""
    I: list[float] = checked(  # noqa: E741 (the paper's I^d)
        [600.0, 600.0, 600.0, 1.0, 1.0, 2.5], numbers(6), non_negative)
    """I^d of (11). §6.2 has 50 on the force rows; with 50 (and §6.2's K^d) this hand's lift still
    lagged 1.3 mm 3 s after it ended (cylinder, no gaits, measured). I^d / K^d = 1/s takes in a
    mass error or a push's steady part within about a second (tests/test_closed_loop.py).
    Yaw's is ten times §6.2's 0.25 (I^d / K^d = 0.5/s): a turn meets a steady resistance the
    point-contact force QP does not model, the torsional friction of the soft fingertips'
    contact patches and the gaiting fingertip sliding against the turn with (9)'s f_des. On
    the large cylinder, holding with four fingers, each patch carried ~0.013 N·m about its
    normal, the contact forces' z torque was ~0.000 N·m where f* asked 0.047, and in its first
    gait the gaiting fingertip's friction took −0.03 N·m more; with 0.25 the proportional term,
    saturated at ``error_limit``, could not cover both and the yaw lagged 0.047 rad (2.3 s).
    With 2.5 the integral carries the resistance: 0.013 rad over the first 8 s (the paper's
    cylinder 0.006 against 0.008, the sphere 0.008 against 0.011, the wide ellipsoid 0.008
    against 0.011; 1.0: 0.017, 0.007, 0.010, 0.009; 5.0 little more: 0.012 on the large
    cylinder; measured)."""
    integral_limit: list[float] = checked(
        [5.0, 5.0, 5.0, 0.05, 0.05, 0.05], numbers(6), non_negative)
    """Anti-windup: |I^d ∫e| is clamped per component (N, N·m). Larger limits let the integral
    wind up to wrenches the grasp cannot deliver (e.g. while a finger is being relocated),
    which then overshoots."""
    error_limit: list[float] = checked(
        [0.05, 0.05, 0.05, 0.03, 0.03, 0.015], numbers(6), non_negative)
    """The pose error (m, rad) is saturated here before (11): a stalled command asks for a
    bounded wrench (a yaw error beyond its limit is taken in on SO(3), unwrapped:
    ``impedance.saturate_error``). Yaw's is half the others', so that K^d's doubled yaw row asks
    a stalled turn for no more torque than before: with 0.03, the stalled hand's straight
    fingers squeezed the cylinder with 6 N and pushed it up 5.4 mm; with 0.015, 3 N and 0.6 mm
    (0.6 rad/s, no gaits: tests/test_closed_loop.py; measured)."""


@dc.dataclass
class ForceQpConfig:
    """The force QP (12) and the holding fingers' torque τ = J_hᵀ f* + N(q) of §5
    (ManipulationController)."""

    alpha: list[float] = checked([0.01, 0.01, 1000.0], numbers(3), non_negative)
    """α1, α2, α3 of (12a)."""
    friction: float = checked(0.5, positive)
    """μ of the controller's friction pyramids: a conservative guess, not the object's."""
    pyramid_edges: int = checked(4, at_least(3))
    contact_damping: float = checked(0.0, non_negative)
    """Extension of §5 (N·s/m): each holding fingertip also feels a viscous force towards the
    velocity of the object's point it touches (from the tracked twist); 0 is the paper's
    τ = J_hᵀ f* + N(q) exactly. Off by default: with fast gaits (σ 0.006) 50 raised the mean
    hold of four noisy 35 s cylinder runs from 13 to 24 s, but with the default gaits it did not
    add a full turn (measured)."""
    min_normal_force: float = checked(1.5, non_negative)
    """Squeeze margin: each holding fingertip pushes at least this hard (N); 0 is the paper's
    QP exactly. A push starts before the impedance of (11) sees it: until the forces it asks
    for arrive (~0.07 s), only the squeeze already there holds the contacts by friction. On an
    object 50 % lighter than believed, which the QP holds near the margin, a 5 N push (twice
    its weight) made the fingers slip, tilting it 0.031 rad with 1 N, 0.013 rad with 1.5 N and
    0.005 rad with 2 N (no gaits, tests/test_closed_loop.py); ``robust_light50``, the same push
    while turning, at four push times: 0.041–0.047 rad with 1 N, 0.017–0.037 with 1.5 N. The
    margin bound during the large cylinder's first gait on the holder opposite the gap, and with
    §6.2's yaw I^d the turn stalled there longer the higher it was: a lag of 0.035 rad with 1 N,
    0.047 with 1.5 N, 0.058 with 2 N. With today's yaw I^d (``ImpedanceConfig.I``) the stall is
    gone and the margin costs it nothing: 0.013 rad over the first 8 s with 1.5 N, 0.0135 with
    2 N (measured; 2 N is not measured on the other rows)."""


@dc.dataclass
class TorqueLoopConfig:
    """Joint torque tracking (§2): the TorquePid at its own ``period``."""

    kp: float = checked(1.0, non_negative)
    ki: float = checked(50.0, non_negative)
    kd: float = checked(0.0, non_negative)
    """PID gains of the torque loop on the torque error (dimensionless, 1/s, s)."""
    period: float = checked(0.001, positive)
    """The torque loop's step (s): 1 kHz, twice the controller's rate (§2's "higher
    frequency"), whatever the plant's step. The simulated motors (``actuator``) step with it;
    the plant takes their torque at its own step."""


@dc.dataclass
class ControllerConfig:
    """What the controller believes and how it is tuned, one section per part of the paper's
    controller: the paper's §6.2 values where it gives them (the ``paper`` preset, PRESETS, has
    all of them and every extension off). The same values serve every object (the controller
    never sees the object's shape). The measurements quoted in the sections were taken on the
    earlier hand (knuckles 7 cm off the palm's axis, 8.5 cm up, pitched 10°; CHANGELOG.md)
    unless they say otherwise, and all at the 1 ms plant step of before 2026-12-22."""

    gaits: bool = True
    """False runs the manipulation controller alone (the paper's Fig. 5a)."""
    object_mass: float = checked(0.5, positive)
    """The mass the controller believes (kg): a fixed nominal, the paper's 0.5 kg unless a
    scenario says otherwise, and never ``object.mass`` (docs/design.md §2): an object of another
    mass is a mass error the impedance law's integral term takes in."""
    period: float = checked(0.002, positive)
    """Control period T_s of the analyzer, the gait planner and the manipulation controller (s);
    the joint torque loop runs faster, at ``torque_loop.period``."""
    pose_filter_gain: float = checked(0.5, within(0, 1, open_low=True))
    """α of the TwistEstimator (:mod:`drake_gait.estimation`), in (0, 1]: the share of each
    camera frame's residual, against the estimate of its capture time, that corrects the pose
    (1 trusts every frame fully; smaller smooths the camera's noise)."""
    quality: QualityConfig = dc.field(default_factory=QualityConfig)
    gait_lp: GaitLpConfig = dc.field(default_factory=GaitLpConfig)
    gait_law: GaitLawConfig = dc.field(default_factory=GaitLawConfig)
    impedance: ImpedanceConfig = dc.field(default_factory=ImpedanceConfig)
    force_qp: ForceQpConfig = dc.field(default_factory=ForceQpConfig)
    torque_loop: TorqueLoopConfig = dc.field(default_factory=TorqueLoopConfig)


@dc.dataclass
class ActuatorConfig:
    """The hand's motors as the simulator models them (sim side)."""

    time_constant: float = checked(0.002, non_negative)
    """First-order lag (s) from commanded to produced joint torque."""
    torque_sensor_noise: float = checked(0.0, non_negative)
    """Standard deviation (N·m) of the joint torque sensors."""


@dc.dataclass
class HandConfig:
    """The simulated hand's contact geometry (sim side; the controller's own model of the hand
    takes only the SDF's kinematics)."""

    fingertip_resolution: float = checked(0.005, positive)
    """The mesh resolution hint (m) of the compliant fingertip spheres' hydroelastic
    representation (radius 10 mm; the SDF's own hint is this default). At 10 mm each fingertip
    is a coarse polyhedron: where on it a light touch presses sits on one facet, and the
    tactile normal inferred from it was 18° off the true surface normal (median, 0.05–0.5 N,
    the paper's cylinder), 3–4° under a holding load; at 5 mm, 4° and 1.2°; at 3 mm, 3° and
    1.1°. With 5 mm instead of 10, every ``drake-gait eval`` row held its targets and most
    tracked closer: the sphere within 0.010 rad (0.089), the wide ellipsoid 0.010 (0.381),
    the large cylinder 13.20 rad within 0.037 rad (11.56 rad, 1.65 rad behind), the hexagonal
    prism 0.011 (0.098). The cost is plant time: the plant alone ran 1.65× slower at 5 mm, 3.5× at
    3 mm (docs/performance.md)."""


def _on_a_quarter_of_the_fingertip(value, sensors=None) -> str | None:
    quarter = math.pi / 2 * FINGERTIP_RADIUS
    if value <= quarter:
        return None
    return (f"must be at most a quarter of the fingertip's circumference ({quarter:.4f} m), "
            f"got {value}")


@dc.dataclass
class SensorConfig:
    """What the sensors give the controller: rates, noise (standard deviations unless they say
    otherwise; zero means exact), bias and latency."""

    tactile_force_noise: float = checked(0.0, non_negative)
    """Standard deviation (N) of each normal force reading."""
    tactile_position_noise: float = checked(0.0, non_negative)
    """Standard deviation (m) of the tactile location reading, drawn afresh every reading: 3-D
    Gaussian noise on the contact point, which is then projected back onto the fingertip
    sphere (radius 10 mm), so 0.001 moves the reading by about 1 mm along the fingertip's
    surface in each tangent direction (1.4 mm RMS)."""
    tactile_position_bias: float = checked(0.0, non_negative, _on_a_quarter_of_the_fingertip)
    """A constant error (m) of each tactile location reading: the reading is displaced by this
    arc length along the fingertip's surface (0.001 is 1 mm on the 10 mm fingertip), in a
    tangent direction drawn once per sensor from ``seed`` (TactileSensorArray). At most a
    quarter of the fingertip's circumference: beyond, the inferred normal would turn by more
    than 90°."""
    tracker_rate: float = checked(60.0, positive)
    """Frames per second of the pose tracker (a camera's rate): pose only, time-stamped."""
    tracker_position_noise: float = checked(0.0, non_negative)
    tracker_angle_noise: float = checked(0.0, non_negative)
    tracker_latency: float = checked(0.0, non_negative)
    """Seconds from a frame's capture to its report."""


def _not_before_start(value, window) -> str | None:
    if value >= window.start:
        return None
    return f"ends ({value}) before it starts ({window.start})"


@dc.dataclass
class DisturbanceWindow:
    """A constant world-frame force (N) on the object's origin for start <= t < end (s)."""

    start: float = 0.0
    end: float = checked(0.0, _not_before_start)
    force: list[float] = checked([0.0, 0.0, 0.0], numbers(3))


def _default_plant_config() -> MultibodyPlantConfig:
    # SAP handles the joint damping and the stiff contact implicitly; the default ("lagged")
    # is not what we measured. Hydroelastic with fallback: the rigid object on the rigid
    # pedestal has no hydroelastic surface and falls back to point contact. The step is the
    # paper's MuJoCo step, 2 ms: the plant costs about half what it does at 1 ms, and every
    # ``drake-gait eval`` row held its targets with it (docs/performance.md).
    return MultibodyPlantConfig(
        time_step=0.002,
        discrete_contact_approximation="sap",
        contact_model="hydroelastic_with_fallback",
    )


def _known_preset(value, scenario=None) -> str | None:
    if value == "" or value in PRESETS:
        return None
    return f"unknown preset {value!r}; one of {sorted(PRESETS)}"


@dc.dataclass
class Scenario:
    """One simulation: the object, the task, the controller's beliefs, sensors, disturbances."""

    object: ObjectConfig = dc.field(default_factory=ObjectConfig)
    task: TaskConfig = dc.field(default_factory=TaskConfig)
    controller: ControllerConfig = dc.field(default_factory=ControllerConfig)
    sensors: SensorConfig = dc.field(default_factory=SensorConfig)
    actuator: ActuatorConfig = dc.field(default_factory=ActuatorConfig)
    hand: HandConfig = dc.field(default_factory=HandConfig)
    disturbance: list[DisturbanceWindow] = dc.field(default_factory=list)
    plant: MultibodyPlantConfig = dc.field(default_factory=_default_plant_config)
    seed: int = checked(0, non_negative)
    """Seeds every noise source, so a run is reproducible."""
    preset: str = checked("", _known_preset)
    """The preset (PRESETS) that :func:`load_scenario` layered under the file's own values, ""
    for none: named by a file's top-level ``preset:`` key, or on the command line by
    ``--preset`` (``--set preset=...``), which wins over the file's. Recorded here; a Scenario
    constructed in code does not apply it (:func:`preset_scenario` does)."""


PRESETS = {
    "paper": """
# The paper's controller as §6.2 tunes it, and every extension of it off (each extension's
# docstring names its off value). §6.2 gives no value for the rest, which keep the defaults:
# δ_Q (quality.threshold), the dwell times (quality.min_gait_time, min_hold_time,
# max_gait_time, stop_window), f_des (gait_law.normal_force), the QP's μ and pyramid, the
# impedance's anti-windup and error limits, the torque loop and the 500 Hz period.
controller:
  quality:
    w1: 0.99
    w2: 0.01
    rate_stop: 1.0e-5              # δ
    rate_stop_fraction: 0.0
    hand_threshold: 0.0
    release_time: 0.0
    max_normal_gap: 0.0
    turn_lead_time: 0.0
    gait_rest: 0
  gait_lp:
    qdot_max: 1.0
    sigma: 0.002
    sigma_brake: 0.0
    finger_clearance: 0.0
    keep_grasp_plane: false
  gait_law:
    Kv: [0.1, 0.1, 0.1]
    Kf: [1.0, 1.0, 1.0]
    grasp_plane_stiffness: 0.0
  impedance:
    K: [50.0, 50.0, 50.0, 10.0, 10.0, 2.5]   # 50 diag(1, 1, 1, 0.2, 0.2, 0.05)
    B: [5.0, 5.0, 5.0, 0.1, 0.1, 0.025]      # 5 diag(1, 1, 1, 0.02, 0.02, 0.005)
    I: [50.0, 50.0, 50.0, 1.0, 1.0, 0.25]    # 50 diag(1, 1, 1, 0.02, 0.02, 0.005)
  force_qp:
    alpha: [0.01, 0.01, 1000.0]
    contact_damping: 0.0
    min_normal_force: 0.0
""",
}
"""Named layers of scenario values (YAML, as a scenario file writes them) that a scenario can
start from (``Scenario.preset``): its own values and ``--set`` still override them."""


def read_utf8(path: Path, error: type[ValueError] = ScenarioError) -> str:
    """The text of ``path``, or ``error`` with a one-line message when it cannot be read or is
    not UTF-8 (scenarios and sweep specs alike)."""
    try:
        return path.read_bytes().decode("utf-8")
    except OSError as e:
        raise error(f"{path}: cannot read ({e.strerror or e})") from None
    except UnicodeDecodeError as e:
        raise error(f"{path}: not a UTF-8 text file ({e.reason} at byte {e.start})") from None


def builtin_names(directory: Path) -> list[str]:
    """The names of the built-in files in ``directory`` (``cylinder`` for cylinder.yaml)."""
    return sorted(p.stem for p in directory.glob("*.yaml"))


def builtin(name_or_path: str | Path, directory: Path, what: str,
            error: type[ValueError] = ScenarioError) -> Path:
    """The file that ``name_or_path`` names: the built-in ``directory/NAME.yaml`` for a NAME of
    one there (``cylinder``), else the path itself. A bare word (no directory, no suffix) that
    is neither a built-in name nor a file raises ``error``, its one line listing the built-in
    names (scenarios and sweep specs alike)."""
    text = str(name_or_path)
    names = builtin_names(directory)
    if text in names:
        return directory / f"{text}.yaml"
    path = Path(text)
    if text == path.name and not path.suffix and not path.exists():
        raise error(f"{text}: no such {what} file, nor a built-in {what} "
                    f"(one of {', '.join(names)})")
    return path


def load_scenario(path: str | Path | None = None, overrides: list[str] = ()) -> Scenario:
    """Loads ``path`` (a file, or a built-in scenario's name; None: the defaults), applies
    ``key.path=value`` overrides, validates.

    Each layer is laid over the ones before: the defaults, the preset (``Scenario.preset``:
    the last override's ``preset=NAME``, which ``--preset`` gives, else the file's ``preset:``
    key), the file, then the overrides in order. Raises ScenarioError with a one-line message
    naming the field for every bad input: a file that cannot be read or is not UTF-8, YAML
    that does not parse, an unknown key, a value of the wrong type, an unknown preset, and
    every check of :func:`validate`.
    """
    layers = []  # (tree, text, where, directory): the file's and each override's, in order
    if path is not None:
        path = builtin(path, SCENARIOS_DIR, "scenario")
        text = read_utf8(path)
        tree = parse_yaml(text, f"{path}", f"{path}")
        if tree is not None:  # (an empty document: nothing differs)
            _check_tree(tree, Scenario, "", str(path))
        layers.append((tree, text, str(path), path.resolve().parent))
    for item in overrides:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not all(_KEY.fullmatch(part) for part in key.split(".")):
            raise ScenarioError(
                f"--set {item}: expected key.path=value, e.g. object.mass=0.6")
        where = f"--set {item}"
        tree = parse_yaml(value.strip(), key, where)
        for part in reversed(key.split(".")):
            tree = {part: tree}
        _check_tree(tree, Scenario, "", where)
        layers.append((tree, yaml.safe_dump(tree), where, Path.cwd()))
    preset, preset_where = "", ""
    for tree, _, where, _ in layers:
        if isinstance(tree, dict) and "preset" in tree:
            preset, preset_where = tree["preset"], where
    scenario = preset_scenario(preset, preset_where)
    for tree, text, where, directory in layers:
        scenario = _load_layer(tree, text, scenario, where)
        section = tree.get("object") if isinstance(tree, dict) else None
        if isinstance(section, dict) and section.get("mesh"):
            # Anchored where it was written, so that the scenario.yaml a run writes (and any
            # directory it is run from) names the same file.
            scenario.object.mesh = os.path.normpath(directory / scenario.object.mesh)
    validate(scenario)
    return scenario


def preset_scenario(name: str, where: str = "") -> Scenario:
    """The defaults with the preset ``name`` (PRESETS; "" for none) laid over them; ``where``
    the name came from, for the error an unknown name raises."""
    problem = _known_preset(name)
    if problem is not None:
        raise ScenarioError(f"preset: {problem}" + (f" (in {where})" if where else ""))
    if not name:
        return Scenario()
    text, where = PRESETS[name], f"preset {name}"
    tree = parse_yaml(text, where, where)
    _check_tree(tree, Scenario, "", where)
    return dc.replace(_load_layer(tree, text, Scenario(), where), preset=name)


_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def parse_yaml(text: str, what: str, where: str):
    """The raw YAML tree of ``text`` (Drake's loader); a parse error names line and column."""
    try:
        return yaml_load_data(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        problem = getattr(e, "problem", None) or str(e)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        message = " ".join(f"{problem}{at}".split())
        suffix = "" if where == what else f" (in {where})"
        raise ScenarioError(f"{what}: YAML does not parse: {message}{suffix}") from None


def _load_layer(tree, text: str, defaults: Scenario, where: str) -> Scenario:
    """``defaults`` with the layer ``text`` (whose raw ``tree`` _check_tree has checked) laid
    over them."""
    if tree is None:  # an empty document: nothing differs from the defaults
        return defaults
    try:
        return yaml_load_typed(schema=Scenario, data=text, defaults=defaults)
    except Exception as e:  # _check_tree should have caught it; never a traceback
        message = " ".join(str(e).split())
        raise ScenarioError(f"{where}: {message}") from None


def _field_types(schema) -> dict | None:
    """Field name → type of a dataclass or of a Drake config struct (``__fields__``)."""
    if dc.is_dataclass(schema):
        return typing.get_type_hints(schema)
    fields = getattr(schema, "__fields__", None)
    if fields is None:
        return None
    return {f.name: f.type for f in fields}


def _show(value) -> str:
    if value is None:
        return "nothing (null)"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _converts(node, number_type) -> bool:
    """Whether ``yaml_load_typed`` turns the YAML scalar ``node`` into a ``number_type``: an int,
    a float (a whole one for an int) or a string Python parses as one; never a bool."""
    if isinstance(node, bool):
        return False
    if isinstance(node, str):
        try:
            number_type(node)
        except ValueError:
            return False
        return True
    if number_type is float:
        return isinstance(node, (int, float))
    return isinstance(node, int) or (isinstance(node, float) and node.is_integer())


def _check_tree(node, schema, path: str, where: str) -> None:
    """Checks the raw YAML ``node`` against ``schema`` the way ``yaml_load_typed`` converts it,
    so that every mismatch is reported with the dotted path of its field."""

    def fail(problem):
        raise ScenarioError(f"{path or 'the scenario'}: {problem} (in {where})")

    origin, args = typing.get_origin(schema), typing.get_args(schema)
    if origin in (typing.Union, types.UnionType):
        if node is None and type(None) in args:
            return
        schema = next(a for a in args if a is not type(None))
        origin, args = typing.get_origin(schema), typing.get_args(schema)
    if origin is list:
        if not isinstance(node, list):
            fail(f"expected a list, got {_show(node)}")
        for i, item in enumerate(node):
            _check_tree(item, args[0], f"{path}[{i}]", where)
        return
    if schema in (float, int):
        if not _converts(node, schema):
            kind = "a number" if schema is float else "a whole number"
            fail(f"expected {kind}, got {_show(node)}")
        return
    if schema is bool:
        if not (isinstance(node, bool) or node in ("true", "false")):
            fail(f"expected true or false, got {_show(node)}")
        return
    if schema is str:
        if not isinstance(node, str):
            fail(f"expected a name (a string), got {_show(node)}")
        return
    fields = _field_types(schema)
    if fields is None:  # not a type this schema uses: leave it to yaml_load_typed
        return
    if not isinstance(node, dict):
        fail(f"expected a mapping with keys {', '.join(fields)}; got {_show(node)}")
    for key, value in node.items():
        sub = f"{path}.{key}" if path else str(key)
        if key == "_tag":
            fail(f"unexpected YAML tag {value}")
        if key not in fields:
            # A key of one of this section's sections (a name from before they were nested).
            inner = [f"{path}.{name}.{key}" if path else f"{name}.{key}"
                     for name, kind in fields.items() if dc.is_dataclass(kind)
                     and key in _field_types(kind)]
            hint = f"; did you mean {' or '.join(inner)}?" if inner else ""
            raise ScenarioError(
                f"{sub}: unknown key; {path or 'a scenario'} takes {', '.join(fields)}{hint} "
                f"(in {where})")
        _check_tree(value, fields[key], sub, where)


CONTACT_MODELS = ("point", "hydroelastic", "hydroelastic_with_fallback")
DISCRETE_CONTACT_APPROXIMATIONS = ("", "tamsi", "sap", "similar", "lagged")
CONTACT_SURFACE_REPRESENTATIONS = ("triangle", "polygon")


def validate(s: Scenario) -> None:
    """Checks every number a run depends on; raises ScenarioError naming the first bad field.

    Every field checks what it declares (:func:`checked`); the object's fit to the hand (its
    size against its shape) and Drake's plant settings are checked here."""
    _check_finite(s, "")
    o = s.object
    if o.shape not in SHAPES:
        raise ScenarioError(f"object.shape: unknown shape {o.shape!r}; one of {sorted(SHAPES)}")
    kind = SHAPES[o.shape]
    names = kind.size_names()
    if len(o.size) != len(names):
        raise ScenarioError(
            f"object.size: a {o.shape} takes {len(names)} numbers [{', '.join(names)}], "
            f"got {len(o.size)}"
        )
    if o.size and min(o.size) <= 0:
        raise ScenarioError(f"object.size: every entry must be > 0, got {o.size}")
    defaults = ObjectConfig()
    for name in sorted({name for k in SHAPES.values() for name in k.option_names()}):
        if name not in kind.option_names() and getattr(o, name) != getattr(defaults, name):
            takes = [shape for shape, k in SHAPES.items() if name in k.option_names()]
            raise ScenarioError(f"object.{name}: only a {' or '.join(takes)} takes it, "
                                f"not a {o.shape}")
    solid = o.solid()
    try:
        solid.check()
    except ShapeError as e:
        raise ScenarioError(f"object.{e}") from None
    hx, hy, hz = _half_extents(solid)
    field = f"object.{solid.size_field}"
    what = "half-widths" if solid.size_field == "size" else "bounding box's half-widths"
    lo, hi = HALF_WIDTH_RANGE
    if not (lo - 1e-9 <= min(hx, hy) and max(hx, hy) <= hi + 1e-9):
        raise ScenarioError(
            f"{field}: {what} {hx:.4f}, {hy:.4f} m are outside the hand's range "
            f"[{lo}, {hi}] m"
        )
    lo, hi = HEIGHT_RANGE
    if solid.height_checked and not (lo - 1e-9 <= 2 * hz <= hi + 1e-9):
        raise ScenarioError(
            f"{field}: height {2 * hz:.4f} m is outside the hand's range [{lo}, {hi}] m"
        )
    _positive("object.mass", o.mass)
    lo, hi = MASS_RANGE
    if not lo - 1e-9 <= o.mass <= hi + 1e-9:
        raise ScenarioError(
            f"object.mass: {o.mass} kg is outside the hand's range [{lo}, {hi}] kg")
    if len(o.com_offset) != 3:
        raise ScenarioError(
            f"object.com_offset: expected 3 numbers, got {len(o.com_offset)}")
    if not solid.contains(o.com_offset):
        raise ScenarioError(
            f"object.com_offset: {o.com_offset} m is outside the {o.shape}; the centre of mass "
            "must lie inside the object")
    _positive("object.friction", o.friction)
    from drake_gait.sim.world import FINGERTIP_FRICTION  # world imports this module

    if o.friction >= 2 * FINGERTIP_FRICTION:
        raise ScenarioError(
            f"object.friction: must be < {2 * FINGERTIP_FRICTION} (the fingertips' "
            f"{FINGERTIP_FRICTION} combined with any object), got {o.friction}")

    _check_fields(s, "")
    _check_motion(s.task)
    p = s.plant
    _positive("plant.time_step", p.time_step)  # the sensors and controllers need a discrete plant
    c = s.controller
    if c.torque_loop.period > c.period:
        raise ScenarioError(
            f"controller.torque_loop.period: must be at most controller.period ({c.period} s; "
            f"§2's torque loop is at least as fast as the controller), got {c.torque_loop.period}")
    _positive("plant.penetration_allowance", p.penetration_allowance)
    _positive("plant.stiction_tolerance", p.stiction_tolerance)
    _non_negative("plant.sap_near_rigid_threshold", p.sap_near_rigid_threshold)
    for name, allowed in (("contact_model", CONTACT_MODELS),
                          ("discrete_contact_approximation", DISCRETE_CONTACT_APPROXIMATIONS),
                          ("contact_surface_representation", CONTACT_SURFACE_REPRESENTATIONS)):
        if getattr(p, name) not in allowed:
            raise ScenarioError(
                f"plant.{name}: unknown value {getattr(p, name)!r}; one of {list(allowed)}")


def _check_motion(task: TaskConfig) -> None:
    """A waypoint path goes forward in time, tilts at most MAX_TILT and turns no faster than
    ``max_yaw_rate`` (sampled at 100 Hz along Drake's spline, as the controller follows it)."""
    from drake_gait.systems.desired_motion import MAX_TILT, waypoint_path  # it imports this

    if task.waypoints and task.goals:
        raise ScenarioError("task.goals: give waypoints or goals, not both")
    previous = 0.0
    for i, w in enumerate(task.waypoints):
        if not w.time > previous:
            raise ScenarioError(f"task.waypoints[{i}].time: {w.time} s is not after the "
                                f"previous waypoint's ({previous} s; the path starts at 0)")
        previous = w.time
    if not task.waypoints:
        return
    path, path_dot, _ = waypoint_path(task)
    t = np.arange(0.0, path.end_time(), 0.01)
    s, s_dot = path.vector_values(t), path_dot.vector_values(t)
    times = [0.0] + [w.time for w in task.waypoints]

    def ending(k: int) -> int:
        """The waypoint that ends the segment holding sample k."""
        return max(min(int(np.searchsorted(times, t[k], side="right")), len(times) - 1) - 1, 0)

    for row, name in ((3, "roll"), (4, "pitch")):
        k = int(np.argmax(np.abs(s[row])))
        if abs(s[row, k]) > MAX_TILT:
            raise ScenarioError(
                f"task.waypoints[{ending(k)}].{name}: the path tilts {abs(s[row, k]):.3f} rad "
                f"near t = {t[k]:.2f} s, more than {MAX_TILT} rad")
    k = int(np.argmax(np.abs(s_dot[5])))
    if abs(s_dot[5, k]) > task.max_yaw_rate:
        raise ScenarioError(
            f"task.waypoints[{ending(k)}].yaw: the path turns at {abs(s_dot[5, k]):.3f} rad/s "
            f"near t = {t[k]:.2f} s, faster than task.max_yaw_rate ({task.max_yaw_rate})")


def _check_fields(node, path: str) -> None:
    """Runs the checks every field of the dataclass ``node``, and of each dataclass below it,
    declares (:func:`checked`); raises ScenarioError naming the first bad field by its path."""
    for f in dc.fields(node):
        value = getattr(node, f.name)
        sub = f"{path}.{f.name}" if path else f.name
        for check in f.metadata.get("checks", ()):
            problem = check(value, node)
            if problem is not None:
                raise ScenarioError(f"{sub}: {problem}")
        if dc.is_dataclass(value):
            _check_fields(value, sub)
        elif isinstance(value, list):
            for i, item in enumerate(value):
                if dc.is_dataclass(item):
                    _check_fields(item, f"{sub}[{i}]")


def _positive(name: str, value: float) -> None:
    if (problem := positive(value)) is not None:
        raise ScenarioError(f"{name}: {problem}")


def _non_negative(name: str, value: float) -> None:
    if (problem := non_negative(value)) is not None:
        raise ScenarioError(f"{name}: {problem}")


def _check_finite(node, path: str) -> None:
    if isinstance(node, bool):
        return
    if isinstance(node, float) and not math.isfinite(node):
        raise ScenarioError(f"{path}: must be a finite number, got {node}")
    if isinstance(node, list):
        for i, item in enumerate(node):
            _check_finite(item, f"{path}[{i}]")
        return
    fields = _field_types(type(node)) if not isinstance(node, (int, float, str)) else None
    for name in fields or ():
        _check_finite(getattr(node, name), f"{path}.{name}" if path else name)
