"""The sweep spec: reading and checking it, and drawing every trial's overrides from it.

Spec::

    base: ../scenarios/cylinder.yaml   # relative to the spec file
    trials: 100
    seed: 7                            # master seed
    timeout: 300                       # wall seconds per trial
    sampling: random                   # or latin: stratified (see sample_values)
    overrides: {task.duration: 36.0}   # the same for every trial
    parameters:                        # name: distribution
      mass_error: {uniform: [-0.5, 0.5]}
      object.friction: {choice: [0.6, 1.0]}
      push.force: {uniform: [0.0, 5.0]}
      push.start: {uniform: [1.0, 31.0]}
      push.duration: 5.0
      seed: {integers: [0, 999999]}
    success_rotation: 6.283185307179586  # rad (default one full turn)
    success_position_error: 0.010      # m, the most max_position_error_m may be (default 10 mm)
    success_orientation_error: 0.05    # rad (default: not judged); a goals trial: every goal
    target: 0.95                       # success rate the sweep must reach (exit 1 below)
    bins: 5                            # bins per numeric parameter in the report
    heatmap: [mass_error, push.force]
"""

import contextlib
import dataclasses as dc
import functools
import itertools
import math
import os
import zlib
from pathlib import Path

import numpy as np
import yaml

from drake_gait import SCENARIOS_DIR, SWEEPS_DIR
from drake_gait.scenario import (
    Scenario,
    ScenarioError,
    builtin,
    load_scenario,
    parse_yaml,
    read_utf8,
    scale_range,
)

KINDS = ("constant", "uniform", "integers", "choice", "grid")
"""The distributions a parameter may take: ``{kind: argument}``; a bare value is a constant."""
SAMPLINGS = ("random", "latin")
"""How the trials draw their uniform, integers and choice parameters (see sample_values)."""
PUSH_FIELDS = ("force", "start", "duration", "direction")
MOTIONS = ("spin", "reversal", "goals")
"""The kinds of motion the ``motion`` parameter draws (see :func:`motion_task`)."""
GEOMETRY = ("shape", "size", "edge_radius", "sides", "mesh", "scale")
"""The object fields ``object_from`` takes from its scenario: the geometry, not the physics."""
NUMERIC_DERIVED = ("mass_error", "size_scale", "size_fraction", "com_offset",
                   "com_offset.direction", "motion.rate", *(f"push.{f}" for f in PUSH_FIELDS))
DERIVED = (*NUMERIC_DERIVED, "object_from", "motion")
"""Parameters that are not a scenario field themselves but set one or more of them."""
SPEC_KEYS = ("base", "trials", "seed", "timeout", "sampling", "overrides", "parameters",
             "success_rotation", "success_position_error", "success_orientation_error",
             "target", "bins", "heatmap")
DEFAULT_HEATMAP = ("mass_error", "push.force")


class SweepError(ValueError):
    """A sweep that cannot be run. One line, naming the spec file and the offending field."""


@dc.dataclass(frozen=True)
class Distribution:
    """One parameter's distribution: ``kind`` (one of KINDS) over ``args``: (value,) for a
    constant, (lo, hi) for uniform and integers (both inclusive), the values for choice and
    grid."""

    kind: str
    args: tuple

    def numeric(self) -> bool:
        """Whether the report bins it by value range (rather than by distinct value)."""
        return self.kind in ("uniform", "integers")

    def varied(self) -> bool:
        """Whether trials can differ in it (the report bins only these)."""
        if self.kind == "constant":
            return False
        if self.numeric():
            return self.args[0] != self.args[1]
        return len({_flow(v) for v in self.args}) > 1


@dc.dataclass(frozen=True)
class SweepSpec:
    """A parsed, checked sweep spec (see the module docstring)."""

    path: Path
    base: Path
    trials: int
    seed: int
    timeout: float
    sampling: str
    """One of SAMPLINGS."""
    overrides: dict
    """Fixed overrides, key.path → value (a mapping value sets each of its keys)."""
    parameters: dict
    """Parameter name → Distribution, in the spec's order."""
    success_rotation: float
    success_position_error: float
    """m: a success holds the object within this of its desired position after the lift."""
    success_orientation_error: float | None
    """rad, or None (not judged): a success keeps its orientation within this of the desired
    after the lift; a trial with yaw goals must reach every one instead (its own tolerance)."""
    target: float
    bins: int
    heatmap: tuple[str, str] | None
    text: str
    """The spec file's text: sweep.json keeps it, so that a report can be redrawn without it."""

    def grid(self) -> list[str]:
        return [name for name, d in self.parameters.items() if d.kind == "grid"]

    def grid_size(self) -> int:
        return math.prod(len(self.parameters[name].args) for name in self.grid())


@dc.dataclass(frozen=True)
class Trial:
    """One run of the sweep: its sampled parameter values and the overrides that realise them
    (``drake-gait run BASE --set ...`` with ``overrides`` redoes it)."""

    id: str
    values: dict
    overrides: list[str]


# ---------------------------------------------------------------------------------------------
# The spec.


def load_spec(path: str | Path) -> SweepSpec:
    """Reads and checks the sweep spec at ``path`` (or the built-in spec of that name). Raises
    SweepError with a one-line message naming the file and the field for every bad input, like
    :func:`load_scenario`."""
    path = builtin(path, SWEEPS_DIR, "sweep spec", SweepError)
    spec = parse_spec(read_utf8(path, SweepError), path)
    if not spec.base.is_file():
        raise SweepError(f"{path}: base: no scenario file {spec.base}")
    return spec


def parse_spec(text: str, path: Path) -> SweepSpec:
    """The spec in ``text`` (read from ``path``, which relative ``base`` paths start from).
    Checks every field's form; whether the trials make valid scenarios is
    :func:`check_trials`'s job, since that needs the base scenario."""
    where = str(path)
    try:
        tree = parse_yaml(text, where, where)
    except ScenarioError as e:
        raise SweepError(str(e)) from None

    def fail(field, problem):
        raise SweepError(f"{where}: {field}: {problem}")

    if not isinstance(tree, dict):
        raise SweepError(f"{where}: expected a mapping with keys {', '.join(SPEC_KEYS)}")
    for key in tree:
        if key not in SPEC_KEYS:
            fail(key, f"unknown key; a sweep spec takes {', '.join(SPEC_KEYS)}")
    for key in ("base", "trials", "seed", "timeout"):
        if key not in tree:
            fail(key, "missing (a sweep spec needs base, trials, seed and timeout)")
    if not isinstance(tree["base"], str) or not tree["base"].strip():
        fail("base", f"expected the path of a scenario file, got {_show(tree['base'])}")
    base = Path(tree["base"])
    if not base.is_absolute():
        base = Path(os.path.normpath(path.parent / base))
    trials = _integer(tree["trials"], "trials", fail, minimum=1)
    seed = _integer(tree["seed"], "seed", fail, minimum=0)
    timeout = _number(tree["timeout"], "timeout", fail)
    if not timeout > 0:
        fail("timeout", f"must be > 0 (wall seconds per trial), got {timeout:g}")
    sampling = tree.get("sampling", "random")
    if sampling not in SAMPLINGS:
        fail("sampling", f"expected one of {', '.join(SAMPLINGS)}, got {_show(sampling)}")
    overrides = tree.get("overrides") or {}
    if not isinstance(overrides, dict):
        fail("overrides", f"expected a mapping of key.path: value, got {_show(overrides)}")
    for key in overrides:
        _check_key(key, f"overrides.{key}", fail)
    raw = tree.get("parameters") or {}
    if not isinstance(raw, dict):
        fail("parameters", f"expected a mapping of name: distribution, got {_show(raw)}")
    parameters = {}
    for name, node in raw.items():
        field = f"parameters.{name}"
        _check_key(name, field, fail)
        if name.startswith("push.") and name not in DERIVED:
            fail(field, f"unknown push field; a push takes {', '.join(PUSH_FIELDS)}")
        parameters[name] = _distribution(node, field, fail)
    _check_derived(parameters, fail)
    for value in parameters.get("object_from", Distribution("constant", ())).args:
        if not isinstance(value, str) or not value.strip():
            fail("parameters.object_from", f"expected a scenario's name or file, got "
                                           f"{_show(value)}")
        try:
            _geometry(str(_scenario_path(path, value)))
        except ScenarioError as e:
            fail("parameters.object_from", f"at {value}: {e}")
    for name, direction in (("push.force", "push.direction"),
                            ("com_offset", "com_offset.direction")):
        # A push, and the centre of mass, off in a random horizontal direction unless the
        # spec says otherwise.
        if name in parameters and direction not in parameters:
            parameters[direction] = Distribution("uniform", (0.0, 2 * math.pi))
    success_rotation = _number(tree.get("success_rotation", 2 * math.pi), "success_rotation",
                               fail)
    success_position_error = _positive(tree.get("success_position_error", 0.010),
                                       "success_position_error", "m", fail)
    success_orientation_error = tree.get("success_orientation_error")
    if success_orientation_error is not None:
        success_orientation_error = _positive(success_orientation_error,
                                              "success_orientation_error", "rad", fail)
    target = _number(tree.get("target", 0.95), "target", fail)
    if not 0 <= target <= 1:
        fail("target", f"a success rate in [0, 1], got {target:g}")
    bins = _integer(tree.get("bins", 5), "bins", fail, minimum=1)
    heatmap = tree.get("heatmap")
    if heatmap is None:
        heatmap = _default_heatmap(parameters)
    else:
        if not (isinstance(heatmap, list) and len(heatmap) == 2
                and all(isinstance(n, str) for n in heatmap)):
            fail("heatmap", f"expected two parameter names [x, y], got {_show(heatmap)}")
        for name in heatmap:
            if name not in parameters or not parameters[name].varied():
                varied = [n for n, d in parameters.items() if d.varied()]
                fail("heatmap", f"{name!r} is not a varied parameter; one of {varied}")
        if heatmap[0] == heatmap[1]:
            fail("heatmap", f"needs two different parameters, got {heatmap[0]!r} twice")
        heatmap = tuple(heatmap)
    spec = SweepSpec(path=path, base=base, trials=trials, seed=seed, timeout=timeout,
                     sampling=sampling, overrides=dict(overrides), parameters=parameters,
                     success_rotation=success_rotation,
                     success_position_error=success_position_error,
                     success_orientation_error=success_orientation_error, target=target, bins=bins,
                     heatmap=heatmap, text=text)
    if spec.grid() and trials % spec.grid_size():
        fail("trials", f"must be a multiple of the grid's {spec.grid_size()} points "
                       f"({' x '.join(spec.grid())}), got {trials}")
    return spec


def _distribution(node, field, fail) -> Distribution:
    """A bare value (number, string, list) is a constant; a mapping is a distribution
    ``{kind: argument}`` (a mapping constant is written ``{constant: {...}}``), so that a
    misspelt kind is an error rather than a constant."""
    if not isinstance(node, dict):
        return Distribution("constant", (node,))
    if len(node) != 1 or next(iter(node)) not in KINDS:
        fail(field, f"expected a value or one of {{{': ..., '.join(KINDS)}: ...}}, got "
                    f"{_show(node)}")
    kind, arg = next(iter(node.items()))
    if kind == "constant":
        return Distribution("constant", (arg,))
    if kind in ("uniform", "integers"):
        if not (isinstance(arg, list) and len(arg) == 2):
            fail(field, f"{kind} takes [lo, hi], got {_show(arg)}")
        if kind == "uniform":
            lo, hi = (_number(v, field, fail) for v in arg)
        else:
            lo, hi = (_integer(v, field, fail) for v in arg)
        if lo > hi:
            fail(field, f"{kind} takes [lo, hi] with lo <= hi, got [{lo:g}, {hi:g}]")
        return Distribution(kind, (lo, hi))
    if not (isinstance(arg, list) and arg):
        fail(field, f"{kind} takes a non-empty list of values, got {_show(arg)}")
    return Distribution(kind, tuple(arg))


def _check_derived(parameters: dict, fail) -> None:
    """The derived parameters must be numbers, each in its domain, and a push needs its
    force, start and duration. (A field set both by a derived parameter and by another
    parameter is caught per trial, by :func:`trial_overrides`.)"""
    for name in NUMERIC_DERIVED:
        d = parameters.get(name)
        if d is None:
            continue
        for value in d.args:
            if isinstance(value, bool) or not isinstance(value, (int, float, str)):
                fail(f"parameters.{name}", f"expected numbers, got {_show(value)}")
            _number(value, f"parameters.{name}", fail)
    for value in parameters.get("motion", Distribution("constant", ())).args:
        if value not in MOTIONS:
            fail("parameters.motion", f"expected one of {', '.join(MOTIONS)}, got "
                                      f"{_show(value)}")
    if "com_offset" in parameters:
        if min(float(v) for v in parameters["com_offset"].args) < 0:
            fail("parameters.com_offset", "must be >= 0 (m, the offset's length)")
    if "motion.rate" in parameters:
        if "motion" not in parameters:
            fail("parameters.motion.rate", "is the rate of a motion: give motion too")
        if min(float(v) for v in parameters["motion.rate"].args) <= 0:
            fail("parameters.motion.rate", "must be > 0 (rad/s)")
    if "mass_error" in parameters:
        low = min(float(v) for v in parameters["mass_error"].args)
        if low <= -1:
            fail("parameters.mass_error", f"must be > -1 (object.mass = belief * (1 + e)), "
                                          f"got {low:g}")
    push = [n for n in parameters if n.startswith("push.")]
    if push:
        missing = [f"push.{f}" for f in ("force", "start", "duration")
                   if f"push.{f}" not in parameters]
        if missing:
            fail("parameters", f"a push needs push.force, push.start and push.duration "
                               f"(missing {', '.join(missing)})")
        d = parameters["push.duration"]
        if min(float(v) for v in d.args) < 0:
            fail("parameters.push.duration", "must be >= 0 (s)")
    if "size_scale" in parameters:
        if min(float(v) for v in parameters["size_scale"].args) <= 0:
            fail("parameters.size_scale", "must be > 0 (object.size is multiplied by it)")
    if "size_fraction" in parameters:
        if "size_scale" in parameters:
            fail("parameters.size_fraction", "give size_scale or size_fraction, not both")
        if not all(0 <= float(v) <= 1 for v in parameters["size_fraction"].args):
            fail("parameters.size_fraction", "must be in [0, 1] (of the hand's range)")


def _default_heatmap(parameters: dict) -> tuple[str, str] | None:
    """mass_error × push.force when both vary (the paper's Fig. 9 pair), otherwise the first two
    varied parameters, otherwise none."""
    varied = [n for n, d in parameters.items() if d.varied() and n != "seed"]
    if all(n in varied for n in DEFAULT_HEATMAP):
        return DEFAULT_HEATMAP
    return tuple(varied[:2]) if len(varied) >= 2 else None


def _check_key(key, field, fail) -> None:
    parts = key.split(".") if isinstance(key, str) else [None]
    if not all(isinstance(p, str) and p.isidentifier() for p in parts):
        fail(field, f"expected a scenario field path like object.friction, got {_show(key)}")


def _number(value, field, fail) -> float:
    """A YAML number (or a string Python reads as one: PyYAML reads ``1e-3`` as a string)."""
    if not isinstance(value, bool):
        with contextlib.suppress(TypeError, ValueError):
            number = float(value)
            if math.isfinite(number):
                return number
    return fail(field, f"expected a finite number, got {_show(value)}")


def _positive(value, field, unit, fail) -> float:
    number = _number(value, field, fail)
    if not number > 0:
        fail(field, f"must be > 0 ({unit}), got {number:g}")
    return number


def _integer(value, field, fail, minimum: int | None = None) -> int:
    number = _number(value, field, fail)
    if not number.is_integer():
        fail(field, f"expected a whole number, got {_show(value)}")
    if minimum is not None and number < minimum:
        fail(field, f"must be >= {minimum}, got {int(number)}")
    return int(number)


def _show(value) -> str:
    if value is None:
        return "nothing (null)"
    text = _flow(value) if isinstance(value, (dict, list)) else repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


# ---------------------------------------------------------------------------------------------
# Sampling.


def trial_ids(spec: SweepSpec) -> list[str]:
    width = max(4, len(str(spec.trials - 1)))
    return [f"{i:0{width}d}" for i in range(spec.trials)]


def sample_values(spec: SweepSpec, index: int) -> dict:
    """Trial ``index``'s parameter values.

    Each (trial, parameter) pair draws from its own stream, seeded by the master seed, the
    trial's index and the parameter's name: a trial's values do not depend on how many trials
    there are or in which order they run, and adding or changing one parameter leaves every
    other parameter's samples as they were. Grid parameters take the points of their product in
    turn (trial i the point i mod its size), so any prefix of the trials covers the grid
    evenly. Numbers are rounded to 6 significant digits, so that the value in results.csv is
    exactly the one that ran.

    ``sampling: latin`` stratifies the uniform, integers and choice parameters (a Latin
    hypercube): each parameter's range is cut into as many equal strata as there are trials,
    and a permutation of them, drawn from the parameter's own stream (:func:`_strata`), gives
    each trial its stratum, where its own stream places it. So N trials put exactly one value
    in each of N equal bins of every uniform parameter, and each choice is taken by N/k trials
    (give or take one), where independent draws leave bins empty and others crowded; the
    price is that a trial's values then depend on the number of trials.
    """
    values = {}
    grid = spec.grid()
    point = ()
    if grid:
        points = list(itertools.product(*(spec.parameters[n].args for n in grid)))
        point = points[index % len(points)]
    for name, d in spec.parameters.items():
        rng = np.random.default_rng([spec.seed, index, zlib.crc32(name.encode())])
        if d.kind == "constant":
            value = d.args[0]
        elif d.kind == "grid":
            value = point[grid.index(name)]
        elif spec.sampling == "latin":
            value = _stratified(d, int(_strata(spec.seed, name, spec.trials)[index]),
                                spec.trials, rng)
        elif d.kind == "choice":
            value = d.args[int(rng.integers(len(d.args)))]
        elif d.kind == "integers":
            value = int(rng.integers(d.args[0], d.args[1], endpoint=True))
        else:
            value = _round(rng.uniform(d.args[0], d.args[1]), 6)
        values[name] = value
    return values


LATIN_WORD = zlib.crc32(b"latin")


@functools.lru_cache(maxsize=64)
def _strata(seed: int, name: str, n: int) -> np.ndarray:
    """Latin sampling: the stratum (0..n-1) of each of n trials in the parameter ``name``, a
    permutation drawn once per parameter (cached: every trial of a sweep asks for it). Its
    stream's seed has one more word than the trials' own, and that last word is not 0 (a seed
    padded with zeros is the same seed), so it is none of them."""
    rng = np.random.default_rng([seed, zlib.crc32(name.encode()), n, LATIN_WORD])
    return rng.permutation(n)


def _stratified(d: Distribution, stratum: int, n: int, rng: np.random.Generator):
    """Latin sampling: the value of ``d`` at a uniform place within ``stratum`` of its range's
    n equal strata (a choice's k values each take n/k consecutive strata)."""
    if d.kind == "choice":
        return d.args[stratum * len(d.args) // n]
    u = (stratum + rng.random()) / n
    lo, hi = d.args
    if d.kind == "integers":
        return lo + min(int(u * (hi - lo + 1)), hi - lo)
    return _round(lo + u * (hi - lo), 6)


def trial_overrides(spec: SweepSpec, base: Scenario, values: dict, index: int = 0) -> list[str]:
    """The ``key.path=value`` overrides that realise ``values`` on ``base`` (the base scenario
    with the spec's fixed overrides) for trial ``index``: the fixed overrides first, then one or
    more per parameter.

    - mass_error e: object.mass = belief · (1 + e) and controller.object_mass = belief, the
      mass the base scenario's controller believes (the paper's Fig. 9).
    - object_from NAME: the object's geometry (GEOMETRY) is that of the scenario NAME (a
      built-in's name or a file); its mass, friction and centre of mass stay.
    - size_scale s: object.size times s (after any object.size, object or object_from
      parameter), or a mesh's scale times s. size_fraction f instead: the s that puts the
      object at f of the way through the scales the hand's range takes (``scale_range``), so
      that one range suits every shape.
    - com_offset d: the centre of mass d m off the object's centre, in the horizontal direction
      com_offset.direction (rad from +x).
    - push.*: a window of push.force N in the horizontal direction push.direction, from
      push.start for push.duration s, after the base scenario's own disturbance windows.
    - motion KIND at motion.rate (rad/s; the base's task.yaw_rate without it): the task's
      motion, :func:`motion_task`'s (goals drawn from the trial's own stream).
    """
    fields: dict[str, object] = dict(_flatten_all(spec.overrides))
    owner = {}  # field -> the parameter that set it
    for name, value in values.items():
        if name not in DERIVED:
            for key, item in _flatten(name, value):
                fields[key], owner[key] = item, name

    def derive(key, value, by):
        if key in owner:
            raise SweepError(f"{spec.path}: parameters.{owner[key]}: sets {key}, which {by} "
                             "sets too")
        fields[key] = value

    if "mass_error" in values:
        belief = base.controller.object_mass
        derive("object.mass", _round(belief * (1 + float(values["mass_error"])), 9),
               "mass_error")
        derive("controller.object_mass", _round(belief, 9), "mass_error")
    if "object_from" in values:
        for name, value in _geometry(str(_scenario_path(spec.path, values["object_from"]))):
            derive(f"object.{name}", value, "object_from")
    if "size_fraction" in values:
        geometry = {name: fields.get(f"object.{name}", getattr(base.object, name))
                    for name in GEOMETRY}
        lo, hi = scale_range(dc.replace(base.object, **geometry))
        values = {**values, "size_scale": lo + float(values["size_fraction"]) * (hi - lo)}
    if "size_scale" in values:
        scale = float(values["size_scale"])
        if fields.get("object.shape", base.object.shape) == "mesh":
            fields["object.scale"] = _round(scale * fields.get("object.scale",
                                                               base.object.scale), 9)
        else:
            size = fields.get("object.size", base.object.size)
            fields["object.size"] = [_round(scale * float(x), 9) for x in size]
    if "com_offset" in values:
        derive("object.com_offset",
               _horizontal(float(values["com_offset"]), float(values["com_offset.direction"])),
               "com_offset")
    if "push.force" in values:
        force, direction = float(values["push.force"]), float(values["push.direction"])
        start = float(values["push.start"])
        end = _round(start + float(values["push.duration"]), 9)
        windows = [dc.asdict(w) for w in base.disturbance]
        windows.append({"start": start, "end": end, "force": _horizontal(force, direction)})
        derive("disturbance", windows, "push.force")
    if "motion" in values:
        rate = float(values.get("motion.rate", base.task.yaw_rate))
        duration = float(fields.get("task.duration", base.task.duration))
        dwell = float(fields.get("task.goal_dwell", base.task.goal_dwell))
        rng = np.random.default_rng([spec.seed, index, zlib.crc32(b"motion.goals")])
        for key, value in motion_task(values["motion"], rate, duration, dwell, rng).items():
            derive(f"task.{key}", value, "motion")
    return [f"{key}={_flow(value)}" for key, value in fields.items()]


def _horizontal(length: float, direction: float) -> list[float]:
    """The horizontal vector of ``length`` at ``direction`` rad from +x (a push, a c.o.m.)."""
    return [_round(length * math.cos(direction), 9), _round(length * math.sin(direction), 9),
            0.0]


def _scenario_path(spec_path: Path, name: str) -> Path:
    """The scenario ``name`` of an object_from: a built-in's name, or a file relative to the
    spec file (as ``base`` is)."""
    path = builtin(name, SCENARIOS_DIR, "scenario")
    return path if path.is_absolute() else Path(os.path.normpath(spec_path.parent / path))


@functools.lru_cache(maxsize=32)
def _geometry(path: str) -> tuple:
    """(field, value) of the object's GEOMETRY in the scenario file at ``path`` (a mesh's own
    path made absolute by load_scenario), read once: every trial asks."""
    source = load_scenario(path)
    return tuple((field, getattr(source.object, field)) for field in GEOMETRY)


REVERSAL = ((1.0, 0.4), (0.0, 0.15), (-1.0, 0.25), (1.0, 0.2))
"""A reversal's legs: (direction, fraction of the run): forward, a rest, back, forward again."""
REVERSAL_BLEND = 2.0
"""s over which a reversal's rate passes from one leg's to the next (a half cosine): a path
with corners would make the spline through its waypoints overshoot the rate by ~40 %."""
WAYPOINT_SPACING = 1.0
"""s between a reversal's waypoints: close enough for the spline to follow the blends."""
GOAL_TURN = (0.5, 1.5)
"""rad: the range of each goal's turn from the one before, either way."""
GOAL_SETTLE = 2.0
"""s a goal is allowed beyond its turn and its dwell when goals are fitted into a run."""


def motion_task(kind: str, rate: float, duration: float, dwell: float,
                rng: np.random.Generator) -> dict:
    """The task fields (``task.`` left off) of a motion of ``kind`` (one of MOTIONS) at
    ``rate`` rad/s in a run of ``duration`` s, each kind clearing the others' fields:

    - spin: the paper's constant turn at ``rate``;
    - reversal: waypoints along the legs of REVERSAL at ``rate`` (forward for 40 % of the run,
      at rest for 15 %, back for 25 %, forward again; :func:`_reversal`);
    - goals: yaw goals, each a turn of GOAL_TURN rad either way from the one before (drawn from
      ``rng``), approached at ``rate`` at most, as many as fit in the run with ``dwell`` (the
      task's goal_dwell) and GOAL_SETTLE s each (at least one: a shorter first turn when none
      would).
    """
    if kind == "spin":
        return {"yaw_rate": rate, "waypoints": [], "goals": []}
    if kind == "reversal":
        return {"waypoints": _reversal(rate, duration), "goals": []}
    from drake_gait.systems.desired_motion import approach_time  # pydrake, for goals only
    left, yaw, goals = duration, 0.0, []
    while True:
        turn = float(rng.uniform(*GOAL_TURN)) * (1.0 if rng.random() < 0.5 else -1.0)
        if not goals:  # the first goal always fits: its turn no longer than the run allows
            longest = (left - dwell - GOAL_SETTLE) / approach_time(1.0, rate)
            turn = math.copysign(min(abs(turn), max(longest, 0.1)), turn)
        spent = approach_time(turn, rate) + dwell + GOAL_SETTLE
        if goals and spent > left:
            break
        left, yaw = left - spent, yaw + turn
        goals.append(_round(yaw, 6))
    return {"goals": goals, "max_yaw_rate": rate, "waypoints": []}


def _reversal(rate: float, duration: float) -> list[dict]:
    """The waypoints of a reversal (REVERSAL) at ``rate`` over ``duration`` s, every
    WAYPOINT_SPACING s along the yaw of a rate that blends from leg to leg over REVERSAL_BLEND s,
    from rest at t = 0 (as the path starts) to a last waypoint past the run's end."""
    ends = np.cumsum([fraction * duration for _, fraction in REVERSAL])
    rates = [0.0] + [direction * rate for direction, _ in REVERSAL]
    t = np.arange(0.0, duration + 2 * REVERSAL_BLEND + 0.005, 0.01)
    omega = np.zeros_like(t)
    for start, before, after in zip([0.0, *ends[:-1]], rates[:-1], rates[1:]):
        s = np.clip((t - start) / REVERSAL_BLEND + (start > 0) * 0.5, 0.0, 1.0)
        omega += (after - before) * (1 - np.cos(np.pi * s)) / 2
    yaw = np.concatenate([[0.0], np.cumsum((omega[1:] + omega[:-1]) / 2 * np.diff(t))])
    times = np.arange(WAYPOINT_SPACING, t[-1] + 1e-9, WAYPOINT_SPACING)
    return [{"time": _round(x, 6), "yaw": _round(np.interp(x, t, yaw), 6)} for x in times]


def _flatten(key: str, value) -> list[tuple[str, object]]:
    """A mapping value sets each of its keys (``object: {shape: sphere, size: [0.04]}``), so a
    choice can pick a shape and its size together."""
    if not isinstance(value, dict):
        return [(key, value)]
    return [pair for sub, item in value.items() for pair in _flatten(f"{key}.{sub}", item)]


def _flatten_all(mapping: dict) -> list[tuple[str, object]]:
    return [pair for key, value in mapping.items() for pair in _flatten(key, value)]


def make_trials(spec: SweepSpec) -> list[Trial]:
    """Every trial of the sweep, with its overrides. Raises SweepError when the fixed overrides,
    a parameter's range or any trial make a scenario that does not load (see
    :func:`check_trials`)."""
    try:
        base = load_scenario(spec.base, [f"{k}={_flow(v)}"
                                         for k, v in _flatten_all(spec.overrides)])
    except ScenarioError as e:
        raise SweepError(f"{spec.path}: overrides: {e}") from None
    trials = []
    for index, trial_id in enumerate(trial_ids(spec)):
        values = sample_values(spec, index)
        trials.append(Trial(trial_id, values, trial_overrides(spec, base, values, index)))
    check_trials(spec, base, trials)
    return trials


def check_trials(spec: SweepSpec, base: Scenario, trials: list[Trial]) -> None:
    """Loads the scenario at each end of every parameter's range (each value of a choice or
    grid), the others as in the first trial, and then every trial's (a few ms each): a spec
    whose ranges reach outside what a scenario accepts (e.g. a mass beyond the hand's range)
    fails before anything runs, whether or not this many trials happen to sample there."""
    for name, d in spec.parameters.items():
        if d.kind == "constant":
            continue
        for value in d.args:
            values = {**trials[0].values, name: value}
            try:
                load_scenario(spec.base, trial_overrides(spec, base, values))
            except ScenarioError as e:
                raise SweepError(f"{spec.path}: parameters.{name}: at {_flow(value)}: "
                                 f"{e}") from None
    for trial in trials:
        try:
            load_scenario(spec.base, trial.overrides)
        except ScenarioError as e:
            raise SweepError(f"{spec.path}: trial {trial.id}: {e}") from None


def _round(x: float, digits: int) -> float:
    return float(f"{float(x):.{digits}g}")


def _flow(value) -> str:
    """``value`` as one line of YAML, the form ``--set`` and results.csv take."""
    if isinstance(value, np.generic):
        value = value.item()
    text = yaml.safe_dump(value, default_flow_style=True, width=10**6, sort_keys=False).strip()
    return text.removesuffix("...").strip()
