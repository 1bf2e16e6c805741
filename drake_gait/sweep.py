"""`drake-gait sweep`: Monte-Carlo robustness campaigns over a scenario, run on dask.distributed.

A sweep spec (YAML) names a base scenario and how to vary it: the object's true mass against
what the controller believes (the paper's Fig. 9 misjudged mass), friction, size and shape, a
push, sensor noise, the scenario seed. Every trial is a list of ``key.path=value`` overrides,
sampled deterministically from the spec's master seed, and runs as its own
``drake-gait run --set ...`` process on a dask worker: a process per trial is what lets a trial
that hangs be timed out and one that crashes be recorded, without taking the sweep down.

The client appends one row per trial to ``DIR/results.csv`` as the trials finish, so an
interrupted sweep loses only the trials that were running, and the same command resumes it.
``DIR/report.md`` and ``DIR/heatmap.png`` summarise the rows: the success rate overall, per
parameter bin and over two parameters, and the worst trials with their run directories.

Spec::

    base: ../scenarios/cylinder.yaml   # relative to the spec file
    trials: 100
    seed: 7                            # master seed
    timeout: 300                       # wall seconds per trial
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
    target: 0.95                       # success rate the sweep must reach (exit 1 below)
    bins: 5                            # bins per numeric parameter in the report
    heatmap: [mass_error, push.force]
"""

import contextlib
import csv
import dataclasses as dc
import hashlib
import io
import itertools
import json
import logging
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import zlib
from pathlib import Path

import numpy as np
import yaml

from drake_gait import SWEEPS_DIR
from drake_gait.run import (
    EXIT_BAD_INPUT,
    EXIT_DROPPED,
    EXIT_OK,
    EXIT_SIGNAL,
    Stop,
    atomic_write,
)
from drake_gait.scenario import (
    Scenario,
    ScenarioError,
    builtin,
    load_scenario,
    parse_yaml,
    read_utf8,
)

EXIT_BELOW_TARGET = 1
KINDS = ("constant", "uniform", "integers", "choice", "grid")
"""The distributions a parameter may take: ``{kind: argument}``; a bare value is a constant."""
PUSH_FIELDS = ("force", "start", "duration", "direction")
DERIVED = ("mass_error", "size_scale", *(f"push.{f}" for f in PUSH_FIELDS))
"""Parameters that are not a scenario field themselves but set one or more of them."""
SPEC_KEYS = ("base", "trials", "seed", "timeout", "overrides", "parameters", "success_rotation",
             "success_position_error", "target", "bins", "heatmap")
DEFAULT_HEATMAP = ("mass_error", "push.force")
METRIC_COLUMNS = ("rotation_rad", "dropped", "drop_time_s", "gait_count", "max_position_error_m",
                  "max_orientation_error_rad", "realtime_factor")
TERMINATE_GRACE = 15.0
"""Seconds a timed-out run gets, after SIGTERM, to write its outputs before it is killed."""
WORST = 5
"""Trials listed in each of the report's worst-trial tables."""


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
    overrides: dict
    """Fixed overrides, key.path → value (a mapping value sets each of its keys)."""
    parameters: dict
    """Parameter name → Distribution, in the spec's order."""
    success_rotation: float = 2 * math.pi
    success_position_error: float = 0.010
    """m: a success holds the object within this of its desired position after the lift."""
    target: float = 0.95
    bins: int = 5
    heatmap: tuple[str, str] | None = None
    text: str = ""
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
    index: int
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
    if "push.force" in parameters and "push.direction" not in parameters:
        # A push in a random horizontal direction unless the spec says otherwise.
        parameters["push.direction"] = Distribution("uniform", (0.0, 2 * math.pi))
    success_rotation = _number(tree.get("success_rotation", 2 * math.pi), "success_rotation",
                               fail)
    success_position_error = _number(tree.get("success_position_error", 0.010),
                                     "success_position_error", fail)
    if not success_position_error > 0:
        fail("success_position_error", f"must be > 0 (m), got {success_position_error:g}")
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
                     overrides=dict(overrides), parameters=parameters,
                     success_rotation=success_rotation,
                     success_position_error=success_position_error, target=target, bins=bins,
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
    for name in DERIVED:
        d = parameters.get(name)
        if d is None:
            continue
        for value in d.args:
            if isinstance(value, bool) or not isinstance(value, (int, float, str)):
                fail(f"parameters.{name}", f"expected numbers, got {_show(value)}")
            _number(value, f"parameters.{name}", fail)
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
        elif d.kind == "choice":
            value = d.args[int(rng.integers(len(d.args)))]
        elif d.kind == "integers":
            value = int(rng.integers(d.args[0], d.args[1], endpoint=True))
        else:
            value = _round(rng.uniform(d.args[0], d.args[1]), 6)
        values[name] = value
    return values


def trial_overrides(spec: SweepSpec, base: Scenario, values: dict) -> list[str]:
    """The ``key.path=value`` overrides that realise ``values`` on ``base`` (the base scenario
    with the spec's fixed overrides): the fixed overrides first, then one or more per parameter.

    mass_error e: object.mass = belief · (1 + e) and controller.object_mass = belief, the mass
    the base scenario's controller believes (the paper's Fig. 9). size_scale s: object.size
    times s (after any object.size or object parameter). push.*: a window of push.force N in
    the horizontal direction push.direction (rad from +x), from push.start for push.duration
    s, after the base scenario's own disturbance windows.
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
    if "size_scale" in values:
        size = fields.get("object.size", base.object.size)
        fields["object.size"] = [_round(float(values["size_scale"]) * float(x), 9)
                                 for x in size]
    if "push.force" in values:
        force, direction = float(values["push.force"]), float(values["push.direction"])
        start = float(values["push.start"])
        end = _round(start + float(values["push.duration"]), 9)
        windows = [dc.asdict(w) for w in base.disturbance]
        windows.append({"start": start, "end": end,
                        "force": [_round(force * math.cos(direction), 9),
                                  _round(force * math.sin(direction), 9), 0.0]})
        derive("disturbance", windows, "push.force")
    return [f"{key}={_flow(value)}" for key, value in fields.items()]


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
        trials.append(Trial(trial_id, index, values, trial_overrides(spec, base, values)))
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


# ---------------------------------------------------------------------------------------------
# One trial (on a worker).


_RUNNING: dict[int, subprocess.Popen] = {}
"""On a worker: the trial processes it runs now, by pid (for :func:`stop_trials`)."""


def stop_trials() -> int:
    """Sends SIGTERM to every trial process of this worker and returns how many. The client
    runs it on every worker (``Client.run``) when the sweep is interrupted: a trial then writes
    its outputs so far and exits at once, instead of running on after the sweep has stopped."""
    procs = list(_RUNNING.values())
    for proc in procs:
        with contextlib.suppress(OSError):
            proc.terminate()
    return len(procs)


def run_trial(base: str, overrides: list[str], run_dir: str, timeout: float) -> dict:
    """Runs one trial as a ``drake-gait run`` process into ``run_dir`` (its output, stdout and
    stderr, into ``run_dir/run.log``) and returns what happened: exit code (None when it timed
    out), wall time, metrics.json (None when there is none) and the log's last lines.

    A run past ``timeout`` wall seconds gets SIGTERM, on which it writes its outputs so far,
    and is killed if it has not stopped TERMINATE_GRACE seconds later.
    """
    out = Path(run_dir)
    out.mkdir(parents=True, exist_ok=True)
    metrics_path = out / "metrics.json"
    metrics_path.unlink(missing_ok=True)  # never mistake an earlier attempt's for this one's
    cmd = [sys.executable, "-m", "drake_gait.cli", "run", base, "--out", str(out),
           "--no-recording", "--force"]
    for item in overrides:
        cmd += ["--set", item]
    start = time.perf_counter()
    code, timed_out = None, False
    with open(out / "run.log", "wb") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)
        _RUNNING[proc.pid] = proc
        try:
            code = proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            timed_out = True
            proc.terminate()
            try:
                proc.wait(timeout=TERMINATE_GRACE)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        finally:
            _RUNNING.pop(proc.pid, None)
            if proc.poll() is None:  # this worker is being stopped: take the run with it
                proc.kill()
                proc.wait()
    wall = time.perf_counter() - start
    metrics = None
    with contextlib.suppress(OSError, ValueError):
        metrics = json.loads(metrics_path.read_text())
    tail = (out / "run.log").read_bytes()[-4000:].decode("utf-8", "replace").splitlines()
    return {"exit_code": code, "timed_out": timed_out, "wall_time_s": wall, "metrics": metrics,
            "log_tail": tail[-20:]}


def classify(outcome: dict, timeout: float, success_rotation: float,
             success_position_error: float) -> tuple[str, bool, str]:
    """(status, success, reason) of a trial from what :func:`run_trial` returned (or
    ``{"error": ...}`` when the task itself failed on its worker).

    ok: the run finished (held or dropped) and wrote its metrics. failed: it timed out, was
    stopped by a signal, crashed, failed inside the simulation, exited with a code a run does
    not give, or wrote no metrics.json. A failed trial is never a success; a trial that ran is a
    success when it was not dropped, turned the object at least ``success_rotation`` and kept
    it within ``success_position_error`` of its desired position after the lift.
    """
    if "error" in outcome:
        return "failed", False, f"worker error: {outcome['error']}"
    code, m = outcome["exit_code"], outcome["metrics"]
    if outcome["timed_out"]:
        return "failed", False, f"timed out after {timeout:g} s"
    if code is not None and code < 0:
        return "failed", False, f"killed by {_signal_name(-code)}"
    if code in EXIT_SIGNAL.values():
        name = {v: k.name for k, v in EXIT_SIGNAL.items()}[code]
        return "failed", False, f"interrupted ({name})"
    if code == EXIT_BAD_INPUT:
        return "failed", False, f"bad input: {_last_message(outcome['log_tail'])}"
    if code not in (EXIT_OK, EXIT_DROPPED):
        return "failed", False, f"exit code {code}: {_last_message(outcome['log_tail'])}"
    if m is None:
        return "failed", False, f"no metrics.json (exit code {code})"
    if m.get("stopped") == "error":
        return "failed", False, f"simulation failed: {m.get('error', 'see error.log')}"
    for key in ("rotation_rad", "max_position_error_m"):
        if m.get(key) is None:
            return "failed", False, f"metrics.json has no {key}"
    if m["dropped"]:
        at = m.get("drop_time_s")
        when = f" at {at:.2f} s" if at is not None else ""
        why = f" ({m['drop_reason']})" if m.get("drop_reason") else ""
        return "ok", False, f"dropped{when}{why}"
    if m["rotation_rad"] < success_rotation:
        return "ok", False, (f"rotation {m['rotation_rad']:.2f} rad < "
                             f"{success_rotation:.2f} rad")
    if m["max_position_error_m"] > success_position_error:
        return "ok", False, (f"position error {1e3 * m['max_position_error_m']:.1f} mm > "
                             f"{1e3 * success_position_error:.1f} mm")
    return "ok", True, ""


def _signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def _last_message(lines: list[str]) -> str:
    """The run's own one-line complaint (``drake-gait: ...``), else the log's last line (a
    traceback ends with the exception)."""
    lines = [line.strip() for line in lines if line.strip()]
    for line in reversed(lines):
        if line.startswith("drake-gait:"):
            return line.removeprefix("drake-gait:").strip()
    return lines[-1][:300] if lines else "no output"


# ---------------------------------------------------------------------------------------------
# results.csv and the sweep directory.


# results.csv's columns: these, the spec's parameters, METRIC_COLUMNS, then these.
LEADING_COLUMNS = ("trial", "status", "reason", "success")
TRAILING_COLUMNS = ("exit_code", "wall_time_s", "run_dir")


def columns(spec: SweepSpec) -> list[str]:
    return [*LEADING_COLUMNS, *spec.parameters, *METRIC_COLUMNS, *TRAILING_COLUMNS]


def make_row(spec: SweepSpec, trial: Trial, outcome: dict) -> dict:
    """The results.csv row of one trial (strings, as csv writes them)."""
    status, success, reason = classify(outcome, spec.timeout, spec.success_rotation,
                                       spec.success_position_error)
    m = outcome.get("metrics") or {}
    row = {"trial": trial.id, "status": status, "reason": reason, "success": success}
    for name, value in trial.values.items():
        row[name] = _flow(value) if isinstance(value, (list, dict)) else value
    for key in METRIC_COLUMNS:
        row[key] = m.get(key)
    row["exit_code"] = outcome.get("exit_code")
    row["wall_time_s"] = None if outcome.get("wall_time_s") is None else round(
        outcome["wall_time_s"], 2)
    row["run_dir"] = f"trials/{trial.id}"
    return {k: "" if v is None else str(v) for k, v in row.items()}


def read_results(path: Path, header: list[str], ids: set[str]) -> tuple[list[dict], bool]:
    """The complete rows of results.csv, and whether the file holds anything else (a row cut
    short by a killed client, or one of no trial of this spec). Raises SweepError when its
    columns are not the spec's."""
    if not path.exists():
        return [], False
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames is None:
            return [], True
        if list(reader.fieldnames) != header:
            raise SweepError(f"{path}: its columns are not this spec's; pass --force to start "
                             "the sweep afresh")
        return _recorded(reader, ids)


def _recorded(reader: csv.DictReader, ids: set[str] | None) -> tuple[list[dict], bool]:
    """The rows of a results.csv that are complete, recorded as ok or failed, the first of
    their trial and of a trial in ``ids`` (any, when None); and whether any other was there."""
    rows, seen, extra = [], set(), False
    for row in reader:
        complete = None not in row and None not in row.values()
        if complete and (ids is None or row["trial"] in ids) and row["trial"] not in seen \
                and row["status"] in ("ok", "failed"):
            rows.append(row)
            seen.add(row["trial"])
        else:
            extra = True
    return rows, extra


def write_results(path: Path, header: list[str], rows: list[dict]) -> None:
    """Writes results.csv afresh (atomically) with ``rows``."""
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=header, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write(path, lambda f: f.write(text.getvalue().encode()))


def append_result(path: Path, header: list[str], row: dict) -> None:
    """Appends one row and syncs it: a sweep killed after this keeps the trial."""
    with open(path, "a", newline="", encoding="utf-8") as f:
        csv.DictWriter(f, fieldnames=header, lineterminator="\n").writerow(row)
        f.flush()
        os.fsync(f.fileno())


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def prepare_dir(out: Path, spec: SweepSpec, trials: list[Trial], force: bool) -> list[dict]:
    """Makes ``out`` ready for the sweep and returns the rows already done there.

    A directory of this same sweep (same spec and base scenario, by their SHA-256 in
    sweep.json) is resumed; one of another sweep is refused unless ``force``, which discards
    its results, report and trial directories. A directory that holds anything else is only
    written into with ``force``.
    """
    meta_path, results = out / "sweep.json", out / "results.csv"
    base_bytes = spec.base.read_bytes()
    meta = {"spec": str(spec.path), "spec_sha256": _sha256(spec.text.encode()),
            "base": str(spec.base), "base_sha256": _sha256(base_bytes),
            "trials": spec.trials, "spec_text": spec.text,
            "trial_overrides": {t.id: t.overrides for t in trials}}
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out}: exists and is not a directory")
    if meta_path.exists():
        try:
            old = json.loads(meta_path.read_text())
        except (OSError, ValueError) as e:
            raise SweepError(f"{meta_path}: cannot read ({e}); pass --force to start "
                             "afresh") from None
        changed = [what for what, key in (("spec", "spec_sha256"),
                                          ("base scenario", "base_sha256"))
                   if old.get(key) != meta[key]]
        if changed and not force:
            raise SweepError(
                f"--out {out}: holds a sweep of a different {' and '.join(changed)} "
                f"({old.get('spec')}); pass --force to discard it, or choose another --out")
        if changed:
            for name in ("results.csv", "sweep.json", "report.md", "heatmap.png"):
                (out / name).unlink(missing_ok=True)
            shutil.rmtree(out / "trials", ignore_errors=True)
    elif out.is_dir() and any(out.iterdir()) and not force:
        raise SweepError(f"--out {out}: is not empty and holds no sweep; pass --force to "
                         "write into it")
    elif force and results.exists():
        results.unlink()
    try:
        (out / "trials").mkdir(parents=True, exist_ok=True)
        atomic_write(meta_path, lambda f: f.write((json.dumps(meta, indent=1) + "\n").encode()))
    except OSError as e:
        raise SweepError(f"--out {out}: cannot write there ({e.strerror or e})") from None
    header = columns(spec)
    rows, extra = read_results(results, header, {t.id for t in trials})
    if extra or not results.exists():
        write_results(results, header, rows)  # a cut-off last line would garble the next row
    return rows


# ---------------------------------------------------------------------------------------------
# Running the sweep.


class _Progress:
    """Trials done/total, successes, failures and an ETA on stderr: one line updated in place
    on a terminal, a line per trial in a log."""

    def __init__(self, stream, total: int, done: int, successes: int, failures: int):
        self.stream, self.total = stream, total
        self.done, self.successes, self.failures = done, successes, failures
        self._start_done, self._start = done, time.perf_counter()

    def update(self, row: dict | None = None) -> None:
        if row is not None:
            self.done += 1
            self.successes += row["success"] == "True"
            self.failures += row["status"] == "failed"
        if not self.stream:
            return
        elapsed = time.perf_counter() - self._start
        ran = self.done - self._start_done
        eta = "—" if not ran else _duration(elapsed / ran * (self.total - self.done))
        line = (f"  sweep: {self.done}/{self.total} trials, {self.successes} successes, "
                f"{self.failures} failed, {_duration(elapsed)} elapsed, ETA {eta}")
        if row is not None and row["status"] == "failed":
            line += f"  (trial {row['trial']}: {row['reason']})"
        tty = self.stream.isatty()
        self.stream.write(f"\r{line}\033[K" if tty else line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.stream and self.stream.isatty():
            self.stream.write("\n")


@contextlib.contextmanager
def _handling(signum: int, handler):
    """``handler`` for ``signum`` while the block runs, the previous one restored after.
    Handlers can only be installed from the main thread; from any other the block runs with
    the process's own."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signum, handler)
    try:
        yield
    finally:
        signal.signal(signum, previous)


def _interrupt(signum, frame):
    """SIGTERM (``kill``'s, a batch system's stop) interrupts the sweep as Ctrl-C does, so
    that it stops its trials and keeps its rows either way: Python's default would end it at
    once and leave its trials running."""
    raise Stop(signum)


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def run_sweep(spec: SweepSpec, trials: list[Trial], out: Path, done: list[dict],
              scheduler: str | None = None, workers: int = 2,
              progress=sys.stderr) -> list[dict]:
    """Runs the trials not in ``done`` on dask (a LocalCluster of ``workers`` one-thread
    processes, or the scheduler at ``scheduler``) and appends each one's row to results.csv as
    it finishes; returns every row. A KeyboardInterrupt cancels what has not finished and
    propagates, with the rows so far in results.csv."""
    from dask.distributed import Client, LocalCluster, as_completed

    header, path = columns(spec), out / "results.csv"
    finished = {row["trial"] for row in done}
    todo = [t for t in trials if t.id not in finished]
    rows = list(done)
    bar = _Progress(progress, len(trials), len(done),
                    sum(r["success"] == "True" for r in done),
                    sum(r["status"] == "failed" for r in done))
    if not todo:
        if progress:
            progress.write(f"  sweep: all {len(trials)} trials are already in {path}\n")
        return rows
    base, root = str(spec.base.resolve()), out.resolve() / "trials"
    with contextlib.ExitStack() as stack:
        if scheduler:
            client = stack.enter_context(Client(scheduler))
        else:
            # One thread per worker process: each trial is a CPU-bound process of its own. The
            # workers ignore Ctrl-C (the terminal sends it to the whole process group), so
            # that on an interrupt they stay up to stop their trials and close quietly.
            # Processes started meanwhile inherit that (a trial's run installs its own
            # handler, so Ctrl-C still reaches it).
            with _handling(signal.SIGINT, signal.SIG_IGN):
                cluster = stack.enter_context(LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True,
                    # Its dashboard on a free port: two sweeps at once must not collide.
                    dashboard_address=":0", silence_logs=logging.ERROR))
            client = stack.enter_context(Client(cluster))
        if progress:
            where = scheduler or f"a local cluster of {workers} workers"
            progress.write(f"  sweep: {len(todo)} trials to run on {where} "
                           f"({len(done)} already in {path})\n")
        bar.update()
        futures = {}
        for trial in todo:
            future = client.submit(run_trial, base, trial.overrides, str(root / trial.id),
                                   spec.timeout, pure=False)
            futures[future] = trial
        try:
            for future in as_completed(futures):
                trial = futures.pop(future)
                try:
                    outcome = future.result()
                except Exception as e:  # the task failed on its worker (or the worker died)
                    outcome = {"error": " ".join(f"{type(e).__name__}: {e}".split())[:300]}
                row = make_row(spec, trial, outcome)
                append_result(path, header, row)
                rows.append(row)
                bar.update(row)
        except KeyboardInterrupt:
            client.cancel(list(futures))
            with contextlib.suppress(Exception):
                client.run(stop_trials)
            raise
        finally:
            bar.close()
    return rows


# ---------------------------------------------------------------------------------------------
# The report.


@dc.dataclass(frozen=True)
class Bin:
    label: str
    lo: float | None = None
    hi: float | None = None
    value: str | None = None

    def contains(self, text: str) -> bool:
        if self.value is not None:
            return text == self.value
        try:
            x = float(text)
        except ValueError:
            return False
        return self.lo <= x < self.hi or (x == self.hi and self.last)

    @property
    def last(self) -> bool:
        return self.label.endswith("]")


def parameter_bins(d: Distribution, n: int) -> list[Bin]:
    """The report's bins of one parameter: ``n`` equal-width ones over a uniform or integers
    range (fewer for a narrow integer range), one per distinct value otherwise."""
    if not d.numeric():
        values = list(dict.fromkeys(str(v) if not isinstance(v, (list, dict)) else _flow(v)
                                    for v in d.args))
        return [Bin(v, value=v) for v in values]
    lo, hi = d.args
    if d.kind == "integers":
        n = min(n, hi - lo + 1)
        if n == hi - lo + 1:
            return [Bin(str(v), value=str(v)) for v in range(lo, hi + 1)]
    if hi == lo:
        return [Bin(f"{lo:.3g}", value=str(lo))]
    edges = np.linspace(lo, hi, n + 1)
    return [Bin(f"[{a:.3g}, {b:.3g}{']' if i == n - 1 else ')'}", float(a), float(b))
            for i, (a, b) in enumerate(zip(edges[:-1], edges[1:]))]


def summarise(spec: SweepSpec, rows: list[dict]) -> dict:
    """The report's numbers: overall and per-bin success rates, the heatmap table, the worst
    trials and the failed ones."""
    n = len(rows)
    successes = sum(r["success"] == "True" for r in rows)
    failed = [r for r in rows if r["status"] == "failed"]
    rate = successes / n if n else 0.0
    per_parameter = {}
    for name, d in spec.parameters.items():
        if not d.varied() or name == "seed":
            continue
        table = []
        for b in parameter_bins(d, spec.bins):
            inside = [r for r in rows if b.contains(r[name])]
            table.append((b.label, len(inside), sum(r["success"] == "True" for r in inside)))
        per_parameter[name] = table
    heat = None
    if spec.heatmap:
        x, y = spec.heatmap
        bx = parameter_bins(spec.parameters[x], spec.bins)
        by = parameter_bins(spec.parameters[y], spec.bins)
        counts = np.zeros((len(by), len(bx), 2), dtype=int)
        for r in rows:
            i = next((i for i, b in enumerate(by) if b.contains(r[y])), None)
            j = next((j for j, b in enumerate(bx) if b.contains(r[x])), None)
            if i is not None and j is not None:
                counts[i, j] += (1, r["success"] == "True")
        heat = {"x": x, "y": y, "x_labels": [b.label for b in bx],
                "y_labels": [b.label for b in by], "counts": counts}
    ran = [r for r in rows if r["status"] == "ok"]
    lowest = sorted(ran, key=lambda r: float(r["rotation_rad"]))[:WORST]
    drops = sorted((r for r in ran if r["dropped"] == "True" and r["drop_time_s"]),
                   key=lambda r: float(r["drop_time_s"]))[:WORST]
    return {"trials": spec.trials, "recorded": n, "successes": successes, "rate": rate,
            "failed": failed, "complete": n == spec.trials,
            "met": n == spec.trials and rate >= spec.target,
            "per_parameter": per_parameter, "heatmap": heat, "lowest_rotation": lowest,
            "earliest_drops": drops}


def draw_heatmap(heat: dict, path: Path) -> None:
    """Success rate over the two heatmap parameters' bins, each cell labelled successes/trials
    (grey where no trial fell)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    counts = heat["counts"]
    with np.errstate(invalid="ignore"):
        rate = np.where(counts[..., 0] > 0, counts[..., 1] / np.maximum(counts[..., 0], 1),
                        np.nan)
    fig = Figure(figsize=(1.6 + 1.3 * len(heat["x_labels"]), 1.4 + 0.8 * len(heat["y_labels"])))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_facecolor("0.85")
    image = ax.imshow(np.ma.masked_invalid(rate), origin="lower", cmap="RdYlGn", vmin=0,
                      vmax=1, aspect="auto")
    for i in range(rate.shape[0]):
        for j in range(rate.shape[1]):
            if counts[i, j, 0]:
                ax.text(j, i, f"{counts[i, j, 1]}/{counts[i, j, 0]}", ha="center",
                        va="center", fontsize=9)
    ax.set_xticks(range(len(heat["x_labels"])), heat["x_labels"], rotation=30, ha="right",
                  fontsize=8)
    ax.set_yticks(range(len(heat["y_labels"])), heat["y_labels"], fontsize=8)
    ax.set_xlabel(heat["x"])
    ax.set_ylabel(heat["y"])
    ax.set_title(f"success rate ({int(counts[..., 0].sum())} trials)")
    fig.colorbar(image, ax=ax, label="success rate")
    fig.tight_layout()
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=120))


def format_report(spec: SweepSpec, s: dict, out: Path) -> str:
    """report.md: the verdict, success per parameter bin, the heatmap, the worst trials."""
    verdict = ("met" if s["met"] else "NOT met" if s["complete"] else
               f"not judged: only {s['recorded']} of {s['trials']} trials recorded")
    lines = [f"# Sweep: {spec.path.name}", "",
             f"Base scenario `{spec.base}`; {spec.trials} trials (master seed {spec.seed}); "
             f"success = not dropped, rotation >= {spec.success_rotation:.3f} rad and max "
             f"position error after the lift <= {1e3 * spec.success_position_error:.1f} mm.", "",
             f"**Success rate {100 * s['rate']:.1f} %** ({s['successes']} of {s['recorded']} "
             f"recorded trials; {len(s['failed'])} failed to run). Target "
             f"{100 * spec.target:.0f} %: {verdict}.", ""]
    if s["per_parameter"]:
        lines += ["## Success rate per parameter", ""]
        for name, table in s["per_parameter"].items():
            lines += [f"### {name}", "", "| bin | trials | successes | rate |", "|---|---|---|---|"]
            for label, n, k in table:
                lines.append(f"| {label} | {n} | {k} | {_percent(k, n)} |")
            lines.append("")
    if s["heatmap"] is not None:
        lines += ["## Heatmap", "", f"![success rate over {s['heatmap']['x']} and "
                                    f"{s['heatmap']['y']}](heatmap.png)", ""]
    params = [n for n, d in spec.parameters.items() if d.varied()]

    def trial_table(title, rows):
        if not rows:
            return []
        table = [f"## {title}", "",
                 "| trial | rotation (rad) | dropped at (s) | gaits | " +
                 " | ".join(params) + " | run dir |",
                 "|---" * (5 + len(params)) + "|"]
        for r in rows:
            table.append(f"| {r['trial']} | {_fixed(r['rotation_rad'])} | "
                         f"{_fixed(r['drop_time_s'], '.1f') or 'held'} | {r['gait_count']} | "
                         + " | ".join(_fixed(r[p]) for p in params)
                         + f" | [{r['run_dir']}]({r['run_dir']}) |")
        return [*table, ""]

    lines += trial_table("Lowest rotation", s["lowest_rotation"])
    lines += trial_table("Earliest drops", s["earliest_drops"])
    if s["failed"]:
        lines += ["## Trials that failed to run", "", "| trial | reason | run dir |",
                  "|---|---|---|"]
        for r in s["failed"]:
            lines.append(f"| {r['trial']} | {r['reason']} | [{r['run_dir']}]({r['run_dir']}) |")
        lines.append("")
    lines.append(f"Rows: `{out / 'results.csv'}`.")
    return "\n".join(lines) + "\n"


def _percent(k: int, n: int) -> str:
    return f"{100 * k / n:.0f} %" if n else "—"


def _fixed(text: str, fmt: str = ".3g") -> str:
    """A number of results.csv, short; whole numbers (seeds, counts) and words as they are."""
    if text.lstrip("-").isdigit():
        return text
    try:
        return format(float(text), fmt)
    except ValueError:
        return text


def write_report(spec: SweepSpec, rows: list[dict], out: Path, stream=sys.stdout) -> dict:
    """Writes report.md (and heatmap.png) from ``rows`` and prints a short summary."""
    s = summarise(spec, rows)
    heatmap = out / "heatmap.png"
    if s["heatmap"] is not None:
        draw_heatmap(s["heatmap"], heatmap)
    else:
        heatmap.unlink(missing_ok=True)
    text = format_report(spec, s, out)
    atomic_write(out / "report.md", lambda f: f.write(text.encode()))
    if stream:
        verdict = "met" if s["met"] else ("NOT met" if s["complete"] else "not judged")
        stream.write(f"success rate {100 * s['rate']:.1f} % ({s['successes']} of "
                     f"{s['recorded']} trials of {s['trials']}; {len(s['failed'])} failed to "
                     f"run); target {100 * spec.target:.0f} %: {verdict}\n")
        for r in s["lowest_rotation"][:3]:
            drop = f", dropped at {_fixed(r['drop_time_s'], '.1f')} s" if r["drop_time_s"] else ""
            stream.write(f"  worst: trial {r['trial']} rotation {_fixed(r['rotation_rad'])} rad"
                         f"{drop}  {out / r['run_dir']}\n")
        for r in s["failed"][:3]:
            stream.write(f"  failed: trial {r['trial']}: {r['reason']}  {out / r['run_dir']}\n")
        written = ["results.csv", "report.md"] + (["heatmap.png"] if s["heatmap"] else [])
        stream.write(f"sweep outputs in {out}/: {' '.join(written)} trials/\n")
    return s


# ---------------------------------------------------------------------------------------------
# The command.


def _bad(message: str) -> int:
    sys.stderr.write(f"drake-gait: {message}\n")
    return EXIT_BAD_INPUT


def report_only(out: Path) -> int:
    """Redraws the report of the sweep in ``out`` from its sweep.json and results.csv."""
    if not (out / "sweep.json").is_file():
        return _bad(f"--report-only {out}: not a sweep directory (no sweep.json)")
    try:
        meta = json.loads((out / "sweep.json").read_text())
        spec = parse_spec(meta["spec_text"], Path(meta["spec"]))
    except (OSError, ValueError, KeyError, TypeError) as e:
        return _bad(f"--report-only {out}: cannot read its sweep.json ({e})")
    ids = set(meta.get("trial_overrides") or trial_ids(spec))
    try:
        rows, _ = read_results(out / "results.csv", columns(spec), ids)
    except SweepError as e:
        return _bad(str(e))
    s = write_report(spec, rows, out, sys.stdout)
    return EXIT_OK if s["met"] else EXIT_BELOW_TARGET


def sign_test(gained: int, lost: int) -> float:
    """The exact two-sided sign (McNemar) test's p-value for paired trials of which ``gained``
    succeed only under B and ``lost`` only under A: the chance of a split at least this uneven
    if each such trial were a fair coin."""
    n, k = gained + lost, min(gained, lost)
    return min(1.0, 2.0 * sum(math.comb(n, i) for i in range(k + 1)) / 2.0 ** n) if n else 1.0


def _recorded_rows(path: Path) -> tuple[list[str], list[dict]]:
    """The sampled parameters' columns and the complete rows of a results.csv (``path`` is the
    file or its sweep directory)."""
    path = path / "results.csv" if path.is_dir() else path
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            header = reader.fieldnames or []
            if not {*LEADING_COLUMNS, "dropped"} <= set(header):
                raise SweepError(f"--compare {path}: not a sweep's results.csv")
            rows, _ = _recorded(reader, None)
    except (OSError, UnicodeDecodeError) as e:
        raise SweepError(f"--compare {path}: cannot read it ({e})") from e
    fixed = {*LEADING_COLUMNS, *METRIC_COLUMNS, *TRAILING_COLUMNS}
    return [c for c in header if c not in fixed], rows


OUTCOMES = ("success", "dropped", "held, not a success", "failed to run")


def _outcome(row: dict) -> str:
    """One of OUTCOMES for a results.csv row."""
    if row["status"] != "ok":
        return "failed to run"
    if row["success"] == "True":
        return "success"
    return "dropped" if row["dropped"] == "True" else "held, not a success"


def compare_sweeps(a: Path, b: Path) -> dict:
    """B's outcomes against A's on the trials both have recorded. The two sweeps may differ in
    their overrides (the controller under test) but must have sampled the same trials: a
    parameter both record that differs on a shared trial is a SweepError."""
    (params_a, rows_a), (params_b, rows_b) = _recorded_rows(a), _recorded_rows(b)
    by_id = {r["trial"]: r for r in rows_a}
    shared = [n for n in params_a if n in params_b]
    pairs = sorted(((by_id[r["trial"]], r) for r in rows_b if r["trial"] in by_id),
                   key=lambda p: p[0]["trial"])
    for ra, rb in pairs:
        differ = [n for n in shared if ra[n] != rb[n]]
        if differ:
            raise SweepError(f"--compare: trial {ra['trial']} is not the same trial in {a} and "
                             f"{b} ({differ[0]}: {ra[differ[0]]} against {rb[differ[0]]})")

    counts = {side: {k: sum(_outcome(p[i]) == k for p in pairs) for k in OUTCOMES}
              for i, side in enumerate("ab")}
    gained = [rb for ra, rb in pairs if _outcome(rb) == "success" != _outcome(ra)]
    lost = [rb for ra, rb in pairs if _outcome(ra) == "success" != _outcome(rb)]
    return {"a": a, "b": b, "trials": len(pairs), "counts": counts, "gained": gained,
            "lost": lost, "p": sign_test(len(gained), len(lost))}


def format_p(p: float) -> str:
    """A p-value to two decimals, or to two significant digits below 0.01 (where two decimals
    would print a clear result as 0.00)."""
    return f"{p:.2f}" if p >= 0.01 else f"{p:.1e}"


def format_comparison(c: dict) -> str:
    """The paired comparison as a short markdown table and the trials that changed."""
    lines = [f"Paired comparison over the {c['trials']} trials both sweeps recorded", "",
             f"| outcome | A: {c['a']} | B: {c['b']} |", "|---|---|---|"]
    lines += [f"| {k} | {c['counts']['a'][k]} | {c['counts']['b'][k]} |" for k in OUTCOMES]
    lines.append("")
    for word, rows in (("gained", c["gained"]), ("lost", c["lost"])):
        lines.append(f"B {word} {len(rows)}" + (": " if rows else "") + ", ".join(
            r["trial"] + ("" if word == "gained" else f" ({r['reason']})") for r in rows))
    lines.append(f"sign test on the {len(c['gained']) + len(c['lost'])} trials that changed: "
                 f"p = {format_p(c['p'])} (two-sided; the chance of a split this uneven were "
                 "either outcome a coin toss)")
    return "\n".join(lines) + "\n"


def compare(a: Path, b: Path) -> int:
    """``--compare A B``: prints B's outcomes against A's on the same trials."""
    try:
        sys.stdout.write(format_comparison(compare_sweeps(a, b)))
    except SweepError as e:
        return _bad(str(e))
    return EXIT_OK


def main(args) -> int:
    """``drake-gait sweep``: 0 the sweep finished and met its target, 1 below it, 2 bad input,
    130 (Ctrl-C) or 143 (SIGTERM) interrupted (the rows so far kept in results.csv; the same
    command resumes)."""
    if args.report_only is not None or args.compare is not None:
        if args.spec is not None or (args.report_only is not None and args.compare is not None):
            return _bad("--report-only DIR and --compare A B take no SPEC, nor each other")
        return (report_only(args.report_only) if args.report_only is not None
                else compare(*args.compare))
    if args.spec is None or args.out is None:
        return _bad("sweep: needs SPEC and --out DIR (or --report-only DIR, or --compare A B)")
    if args.workers < 1:
        return _bad(f"--workers: must be >= 1, got {args.workers}")
    try:
        spec = load_spec(args.spec)
        trials = make_trials(spec)
        done = prepare_dir(args.out, spec, trials, args.force)
    except SweepError as e:
        return _bad(str(e))
    try:
        with _handling(signal.SIGTERM, _interrupt):
            rows = run_sweep(spec, trials, args.out, done, args.scheduler, args.workers,
                             sys.stderr)
    except KeyboardInterrupt as e:
        signum = e.signum if isinstance(e, Stop) else signal.SIGINT
        n = len(read_results(args.out / "results.csv", columns(spec),
                             {t.id for t in trials})[0])
        sys.stderr.write(f"\ndrake-gait: {signal.Signals(signum).name}; {n} of {spec.trials} "
                         f"trials are in {args.out / 'results.csv'}; run the same command to "
                         "resume\n")
        return EXIT_SIGNAL[signum]
    except OSError as e:  # e.g. no scheduler at --scheduler
        return _bad(f"--scheduler {args.scheduler}: {e}" if args.scheduler else str(e))
    s = write_report(spec, rows, args.out, sys.stdout)
    return EXIT_OK if s["met"] else EXIT_BELOW_TARGET
