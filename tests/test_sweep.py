"""`drake-gait sweep`: the spec and its errors, deterministic sampling, and small sweeps of 2 s
runs on a LocalCluster of 2 workers (results, resume, a failed trial) and on a scheduler and
workers started with dask's command line, and the comparison of two sweeps. The sections follow
drake_gait/sweep/'s modules; one file, since the results, the cluster and the comparison are
tested on the rows of the same small sweep (the ``smoke`` fixture)."""

import contextlib
import csv
import hashlib
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

import drake_gait
from drake_gait import SCENARIOS_DIR, SWEEPS_DIR
from drake_gait.cli import main
from drake_gait.scenario import load_scenario, scale_range
from drake_gait.sweep import SweepError, load_spec, make_trials
from drake_gait.sweep.compare import format_p, sign_test
from drake_gait.sweep.results import columns, format_report, summarise, throughput, write_results
from drake_gait.sweep.running import classify, prepare_dir, run_trial
from drake_gait.sweep.spec import GEOMETRY, GOAL_SETTLE, sample_values, trial_overrides

SMOKE = SWEEPS_DIR / "smoke.yaml"
HEADLINE = SWEEPS_DIR / "headline.yaml"
GENERALITY = SWEEPS_DIR / "generality.yaml"
CYLINDER = SCENARIOS_DIR / "cylinder.yaml"
HEAD = f"base: {CYLINDER}\ntrials: 4\nseed: 1\ntimeout: 60\n"


def _spec(tmp_path, body: str, head: str = HEAD, name: str = "spec.yaml"):
    path = tmp_path / name
    path.write_text(head + body)
    return path


def _rows(out) -> list[dict]:
    with open(out / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


# --- the spec (sweep/spec.py) ---------------------------------------------------------------


@pytest.mark.parametrize("body, message", [
    ("parameters: {mass_error: {uniform: [0.5, -0.5]}}",
     "parameters.mass_error: uniform takes [lo, hi] with lo <= hi"),
    ("parameters: {mass_error: {uniforn: [-0.5, 0.5]}}", "parameters.mass_error: expected a"),
    ("parameters: {mass_error: {uniform: [-0.9, 0.9]}}",
     "parameters.mass_error: at -0.9: object.mass: 0.05 kg is outside"),
    ("parameters: {mass_error: {uniform: [a, 1]}}",
     "parameters.mass_error: expected a finite number, got 'a'"),
    ("parameters: {object.frction: {uniform: [0.6, 1.2]}}",
     "parameters.object.frction: at 0.6: object.frction: unknown key"),
    ("parameters: {object.size: {choice: [[0.03, 0.1], [0.04]]}}",
     "parameters.object.size: at [0.04]: object.size: a cylinder takes 2 numbers"),
    ("parameters: {push.force: {uniform: [0, 5]}}", "a push needs push.force, push.start"),
    ("parameters: {push.forse: 3}", "parameters.push.forse: unknown push field"),
    ("parameters: {mass_error: 0.1, object.mass: {uniform: [0.4, 0.6]}}",
     "parameters.object.mass: sets object.mass, which mass_error sets too"),
    ("parameters: {object.friction: {grid: [0.6, 0.9, 1.2]}}",
     "trials: must be a multiple of the grid's 3 points"),
    ("parameters: {object.friction: {choice: []}}", "choice takes a non-empty list"),
    ("overrides: {task.durat: 3}", "overrides: task.durat: unknown key"),
    ("heatmap: [mass_error, seed]", "heatmap: 'mass_error' is not a varied parameter"),
    ("target: 1.5", "target: a success rate in [0, 1]"),
    ("success_position_error: 0", "success_position_error: must be > 0 (m), got 0"),
    ("success_position_error: 5 mm", "success_position_error: expected a finite number"),
    ("bins: 2.5", "bins: expected a whole number"),
    ("sampling: sobol", "sampling: expected one of random, latin, got 'sobol'"),
    ("success_orientation_error: 0", "success_orientation_error: must be > 0 (rad), got 0"),
    ("parameters: {motion: {choice: [spin, spiral]}}",
     "parameters.motion: expected one of spin, reversal, goals, got 'spiral'"),
    ("parameters: {motion.rate: 0.3}", "parameters.motion.rate: is the rate of a motion"),
    ("parameters: {motion: spin, motion.rate: {uniform: [0, 0.3]}}",
     "parameters.motion.rate: must be > 0"),
    ("parameters: {motion: reversal, motion.rate: 0.7}",
     "faster than task.max_yaw_rate (0.6)"),
    ("parameters: {motion: goals, task.goals: [1.0]}",
     "parameters.task.goals: sets task.goals, which motion sets too"),
    ("parameters: {size_fraction: {uniform: [0, 1.5]}}",
     "parameters.size_fraction: must be in [0, 1]"),
    ("parameters: {size_fraction: 0.5, size_scale: 1.0}",
     "parameters.size_fraction: give size_scale or size_fraction, not both"),
    ("parameters: {object_from: {choice: [sphere, cube]}}",
     "parameters.object_from: at cube: cube: no such scenario file"),
    ("parameters: {object_from: {choice: [sphere, 3]}}",
     "parameters.object_from: expected a scenario's name or file, got 3"),
    ("parameters: {com_offset: {uniform: [-0.001, 0.005]}}",
     "parameters.com_offset: must be >= 0"),
    ("colour: red", "colour: unknown key; a sweep spec takes base, trials"),
])
def test_bad_spec_names_its_field(tmp_path, body, message):
    path = _spec(tmp_path, body)
    with pytest.raises(SweepError) as e:
        make_trials(load_spec(path))
    assert message in str(e.value)
    assert str(e.value).startswith(str(path)) and "\n" not in str(e.value)


@pytest.mark.parametrize("head, message", [
    ("trials: 3\nseed: 1\ntimeout: 60\n", "base: missing"),
    (f"base: {CYLINDER}\ntrials: 0\nseed: 1\ntimeout: 60\n", "trials: must be >= 1, got 0"),
    (f"base: {CYLINDER}\ntrials: 3\nseed: 1\ntimeout: -1\n", "timeout: must be > 0"),
    ("base: nope.yaml\ntrials: 3\nseed: 1\ntimeout: 60\n", "base: no scenario file"),
    ("base: [1\n", "YAML does not parse"),
])
def test_bad_spec_head_names_its_field(tmp_path, head, message):
    with pytest.raises(SweepError, match=message.replace("[", r"\[")):
        load_spec(_spec(tmp_path, "", head))


def test_bad_spec_exits_2_in_one_line_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "out"
    spec = _spec(tmp_path, "parameters: {mass_error: {uniform: [0.5, -0.5]}}")
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("drake-gait: ") and err.count("\n") == 1 and "mass_error" in err
    assert not out.exists()
    assert main(["sweep", str(spec)]) == 2  # no --out
    assert main(["sweep", str(SMOKE), "--out", str(out), "--workers", "0"]) == 2
    capsys.readouterr()
    assert main(["sweep", str(_spec(tmp_path, "sampling: sobol\n", name="s.yaml")), "--out",
                 str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "s.yaml: sampling: expected one of random, latin" in err
    assert main(["sweep", "--report-only", str(tmp_path)]) == 2
    assert "no sweep.json" in capsys.readouterr().err


def test_a_built_in_spec_is_named_by_its_name(tmp_path, capsys):
    spec = load_spec("headline")
    assert spec.path == HEADLINE and spec.text == HEADLINE.read_text()
    out = tmp_path / "out"
    assert main(["sweep", "headlines", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == ("drake-gait: headlines: no such sweep spec file, nor a built-in sweep spec "
                   "(one of cylinder_noise, generality, headline, smoke, speed_curve)\n")
    assert not out.exists()


def test_headline_spec_is_the_campaign():
    spec = load_spec(HEADLINE)
    assert spec.base.resolve() == CYLINDER.resolve()
    assert (spec.trials, spec.target, spec.success_rotation) == (100, 0.95,
                                                                  pytest.approx(2 * math.pi))
    assert spec.success_position_error == 0.010  # the default
    p = spec.parameters
    assert (p["mass_error"].kind, p["mass_error"].args) == ("uniform", (-0.5, 0.5))
    assert p["object.friction"].args == (0.6, 1.2) and p["push.force"].args == (0.0, 5.0)
    assert p["push.direction"].args == (0.0, 2 * math.pi)  # a random horizontal direction
    assert p["seed"].kind == "integers" and spec.heatmap == ("mass_error", "push.force")
    trials = make_trials(spec)  # every trial is a valid scenario
    s = load_scenario(spec.base, trials[0].overrides)
    assert s.sensors.tracker_position_noise == 0.001 and s.sensors.tracker_angle_noise == 0.01
    # One full turn is due before the end, and every push is over by then, after the lift.
    assert 2 * math.pi / s.task.yaw_rate + s.task.lift_duration < s.task.duration <= 40
    for trial in trials:
        w = load_scenario(spec.base, trial.overrides).disturbance[-1]
        assert s.task.lift_duration <= w.start and w.end <= s.task.duration
        assert w.end - w.start == pytest.approx(5.0)


def test_cylinder_noise_spec_is_the_acceptance_cylinder_under_noise():
    """The acceptance run's cylinder task (its duration, two full turns), only the tracker's
    noise and its seed added."""
    spec = load_spec(SWEEPS_DIR / "cylinder_noise.yaml")
    assert spec.base.resolve() == CYLINDER.resolve()
    assert list(spec.parameters) == ["seed"] and spec.success_rotation == pytest.approx(4 * math.pi)
    base = load_scenario(CYLINDER)
    seeds = set()
    for trial in make_trials(spec):
        s = load_scenario(spec.base, trial.overrides)
        assert s.task == base.task and s.object == base.object and s.controller == base.controller
        assert s.sensors.tracker_position_noise == 0.001 and s.sensors.tracker_angle_noise == 0.01
        seeds.add(s.seed)
    assert len(seeds) == spec.trials


# --- sampling (sweep/spec.py) ---------------------------------------------------------------


def test_sampling_is_deterministic_reproducible_and_in_range(tmp_path):
    spec = load_spec(HEADLINE)
    trials = make_trials(spec)
    assert [t.overrides for t in make_trials(load_spec(HEADLINE))] == \
        [t.overrides for t in trials]
    # A trial's values do not depend on the number of trials...
    text = HEADLINE.read_text().replace("trials: 100", "trials: 7").replace(
        "../scenarios/cylinder.yaml", str(CYLINDER))
    short = make_trials(load_spec(_spec(tmp_path, "", text)))
    assert [t.overrides for t in short] == [t.overrides for t in trials[:7]]
    # ...but do on the master seed.
    other = make_trials(load_spec(_spec(tmp_path, "", text.replace("seed: 20260801",
                                                                   "seed: 5"), "other.yaml")))
    assert all(a.values["mass_error"] != b.values["mass_error"] for a, b in zip(other, short))
    for name, d in spec.parameters.items():
        values = [t.values[name] for t in trials]
        if d.kind in ("uniform", "integers"):
            lo, hi = d.args
            assert all(lo <= v <= hi for v in values), name
            assert max(values) - min(values) > 0.8 * (hi - lo), name  # they do spread
    assert len({t.values["seed"] for t in trials}) == len(trials)
    assert all(isinstance(t.values["seed"], int) for t in trials)


def test_the_built_in_specs_sample_the_trials_they_always_have():
    """Random sampling (the default) is what it was before ``sampling`` existed, bit for bit:
    the campaigns measured so far are the same trials when rerun or resumed."""
    smoke = [t.values for t in make_trials(load_spec(SMOKE))]
    assert [(v["mass_error"], v["object.friction"], v["push.force"], v["push.start"],
             v["seed"], v["push.direction"]) for v in smoke] == [
        (-0.107535, 1.03726, 1.7475, 1.0917, 969031, 0.0533869),
        (-0.0919967, 0.960177, 0.850637, 1.48454, 151482, 3.5506),
        (-0.0822337, 1.07214, 1.4168, 1.14242, 228030, 3.16835)]
    headline = [t.values for t in make_trials(load_spec(HEADLINE))]
    assert headline[0] == {"mass_error": -0.237081, "object.friction": 0.715054,
                           "push.force": 4.64629, "push.start": 7.69468, "push.duration": 5.0,
                           "seed": 270037, "push.direction": 2.92307}
    digest = hashlib.sha256(json.dumps(headline).encode()).hexdigest()
    assert digest.startswith("63eb40f6f0ec3a01")  # all 100 trials' values


def test_latin_sampling_puts_one_trial_in_each_of_n_equal_bins(tmp_path):
    n = 20
    body = ("sampling: latin\nparameters:\n  mass_error: {uniform: [-0.5, 0.5]}\n"
            "  object.friction: {uniform: [0.6, 1.2]}\n  seed: {integers: [0, 999999]}\n"
            "  task.yaw_rate: {choice: [0.1, 0.2, 0.3]}\n"
            "  sensors.tactile_force_noise: {integers: [0, 4]}\n")
    head = HEAD.replace("trials: 4", f"trials: {n}")
    spec = load_spec(_spec(tmp_path, body, head))
    trials = make_trials(spec)
    assert [t.overrides for t in make_trials(load_spec(spec.path))] == \
        [t.overrides for t in trials]  # seeded: the same spec, the same trials
    for name in ("mass_error", "object.friction", "seed"):
        lo, hi = spec.parameters[name].args
        width = (hi - lo + (name == "seed")) / n  # integers: n bins over lo..hi inclusive
        bins = sorted(int((t.values[name] - lo) // width) for t in trials)
        assert bins == list(range(n)), name
    rates = [t.values["task.yaw_rate"] for t in trials]
    assert [rates.count(r) for r in (0.1, 0.2, 0.3)] == [7, 7, 6]
    noise = [t.values["sensors.tactile_force_noise"] for t in trials]
    assert [noise.count(k) for k in range(5)] == [4] * 5
    # Each trial's values are its own draw within its stratum: another seed moves them all.
    other = make_trials(load_spec(_spec(tmp_path, body, head.replace("seed: 1", "seed: 2"),
                                        "other.yaml")))
    assert all(a.values["mass_error"] != b.values["mass_error"] for a, b in zip(trials, other))
    # Independent draws (the default) leave some of the same bins empty.
    spec = load_spec(_spec(tmp_path, body.replace("sampling: latin\n", ""), head, "random.yaml"))
    bins = {int((t.values["mass_error"] + 0.5) // (1 / n)) for t in make_trials(spec)}
    assert len(bins) < n


def test_mass_error_sets_the_true_mass_against_the_belief(tmp_path):
    # The belief is the base's controller.object_mass, never its true mass: the large
    # cylinder is 0.8 kg and its controller believes the nominal 0.5.
    for base, overrides, belief in (
            (CYLINDER, "", 0.5),
            (CYLINDER.with_name("robust_heavy.yaml"), "", 0.5),
            (CYLINDER.with_name("cylinder_large.yaml"), "", 0.5),
            (CYLINDER, "overrides: {controller.object_mass: 0.6}\n", 0.6)):
        head = HEAD.replace(str(CYLINDER), str(base)) + overrides
        spec = load_spec(_spec(tmp_path, "parameters: {mass_error: {uniform: [-0.2, 0.2]}}",
                               head))
        for trial in make_trials(spec):
            e = trial.values["mass_error"]
            s = load_scenario(spec.base, trial.overrides)  # what `drake-gait run --set` loads
            assert s.object.mass == pytest.approx(belief * (1 + e))
            assert s.controller.object_mass == pytest.approx(belief)
            assert all(item.count("=") >= 1 and " " not in item.split("=")[0]
                       for item in trial.overrides)


def test_push_is_a_horizontal_window_after_the_base_scenario_s_own(tmp_path):
    base = CYLINDER.with_name("robust_heavy.yaml")  # has a 2 N push of its own
    spec = load_spec(_spec(tmp_path, "parameters:\n  push.force: {uniform: [1, 5]}\n"
                                     "  push.start: {uniform: [2, 10]}\n  push.duration: 5\n",
                           HEAD.replace(str(CYLINDER), str(base))))
    for trial in make_trials(spec):
        own, push = load_scenario(spec.base, trial.overrides).disturbance
        assert (own.start, own.force) == (30.0, [2.0, 0.0, 0.0])
        assert push.start == trial.values["push.start"] and push.end == pytest.approx(
            push.start + 5)
        assert math.hypot(*push.force[:2]) == pytest.approx(trial.values["push.force"])
        assert push.force[2] == 0.0
        assert math.atan2(push.force[1], push.force[0]) % (2 * math.pi) == pytest.approx(
            trial.values["push.direction"], abs=1e-6)


def test_grid_cycles_through_the_product_and_choice_sets_mappings(tmp_path):
    spec = load_spec(_spec(tmp_path, "parameters:\n"
                                     "  object.friction: {grid: [0.6, 1.2]}\n"
                                     "  sensors.tactile_force_noise: {grid: [0.0, 0.1]}\n"
                                     "  object: {choice: [{shape: sphere, size: [0.04]},"
                                     " {shape: box, size: [0.06, 0.06, 0.1]}]}\n"
                                     "  size_scale: {uniform: [0.9, 1.1]}\n",
                           HEAD.replace("trials: 4", "trials: 8")))
    trials = make_trials(spec)
    points = [(t.values["object.friction"], t.values["sensors.tactile_force_noise"])
              for t in trials]
    assert points[:4] == [(0.6, 0.0), (0.6, 0.1), (1.2, 0.0), (1.2, 0.1)] == points[4:]
    for trial in trials:
        s = load_scenario(spec.base, trial.overrides)
        chosen = trial.values["object"]
        assert s.object.shape == chosen["shape"]
        assert s.object.size == pytest.approx(
            [trial.values["size_scale"] * x for x in chosen["size"]])


def test_object_from_takes_a_scenario_s_geometry_and_keeps_the_physics(tmp_path):
    spec = load_spec(_spec(tmp_path, "parameters:\n"
                                     "  object_from: {grid: [sphere, box_rounded, bottle]}\n"
                                     "  object.friction: 0.7\n",
                           HEAD.replace("trials: 4", "trials: 3")))
    for trial in make_trials(spec):
        s = load_scenario(spec.base, trial.overrides)
        source = load_scenario(trial.values["object_from"]).object
        assert [getattr(s.object, f) for f in GEOMETRY] == [getattr(source, f) for f in GEOMETRY]
        assert (s.object.mass, s.object.friction) == (0.5, 0.7)  # the base's, the spec's
    assert Path(s.object.mesh).is_file()  # the bottle's, wherever the run starts


def test_size_fraction_spans_each_shape_over_the_hand_s_range(tmp_path):
    # At 0 every shape is as small as the hand takes it, at 1 as large: the factor that remains
    # is 1 at that end of its own scale_range.
    spec = load_spec(_spec(tmp_path, "parameters:\n"
                                     "  object_from: {grid: [cylinder, sphere, egg]}\n"
                                     "  size_fraction: {grid: [0.0, 1.0]}\n",
                           HEAD.replace("trials: 4", "trials: 6")))
    for trial in make_trials(spec):
        lo, hi = scale_range(load_scenario(spec.base, trial.overrides).object)
        end = lo if trial.values["size_fraction"] == 0.0 else hi
        assert end == pytest.approx(1.0, abs=1e-6)


def test_com_offset_is_horizontal_and_as_long_as_drawn(tmp_path):
    spec = load_spec(_spec(tmp_path, "parameters: {com_offset: {uniform: [0.001, 0.004]}}"))
    assert spec.parameters["com_offset.direction"].args == (0.0, 2 * math.pi)
    for trial in make_trials(spec):
        x, y, z = load_scenario(spec.base, trial.overrides).object.com_offset
        assert math.hypot(x, y) == pytest.approx(trial.values["com_offset"], rel=1e-6)
        assert z == 0.0
        assert math.atan2(y, x) % (2 * math.pi) == pytest.approx(
            trial.values["com_offset.direction"], abs=1e-5)


def test_each_motion_is_the_task_of_its_kind_at_its_rate(tmp_path):
    from drake_gait.systems.desired_motion import approach_time, waypoint_path
    spec = load_spec(_spec(tmp_path, "overrides: {task.duration: 36.0}\nparameters:\n"
                                     "  motion: {grid: [spin, reversal, goals]}\n"
                                     "  motion.rate: {uniform: [0.1, 0.4]}\n",
                           HEAD.replace("trials: 4", "trials: 9")))
    trials = make_trials(spec)
    goal_lists = []
    for trial in trials:
        task = load_scenario(spec.base, trial.overrides).task
        rate, kind = trial.values["motion.rate"], trial.values["motion"]
        assert bool(task.waypoints) == (kind == "reversal")
        assert bool(task.goals) == (kind == "goals")
        if kind == "spin":
            assert task.yaw_rate == rate
        elif kind == "reversal":
            path, path_dot, _ = waypoint_path(task)
            t = np.linspace(0.0, 36.0, 3601)
            yaw = path.vector_values(t)[5]
            yaw_rate = path_dot.vector_values(t)[5]
            # forward at the rate, at rest, back, forward again (the legs of REVERSAL), each
            # within 5 % away from the blends, and the path's peak rate within 6 % of it
            for (a, b), leg in zip(((2.3, 13.1), (15.7, 18.5), (21.1, 27.5), (30.1, 35.5)),
                                   (rate, 0.0, -rate, rate)):
                inside = (t > a) & (t < b)
                assert yaw_rate[inside] == pytest.approx(leg, abs=0.05 * rate)
            assert np.abs(yaw_rate).max() <= 1.06 * rate
            assert yaw.max() == pytest.approx((0.4 * 36.0 - 1.0) * rate, rel=0.01)  # 1 s: the ramp
        else:
            assert task.max_yaw_rate == rate
            turns = np.diff([0.0, *task.goals])
            assert all(0.5 <= abs(x) <= 1.5 + 1e-6 for x in turns)
            spent = sum(approach_time(x, rate) + task.goal_dwell + GOAL_SETTLE for x in turns)
            assert spent <= 36.0
            # the next drawn turn did not fit, so the longest would not have either
            assert spent + approach_time(1.5, rate) + task.goal_dwell + GOAL_SETTLE > 36.0
            goal_lists.append(task.goals)
    assert len({tuple(g) for g in goal_lists}) == len(goal_lists)  # each trial its own draws
    assert [t.overrides for t in make_trials(spec)] == [t.overrides for t in trials]


def test_the_generality_spec_draws_every_shape_and_motion_into_loadable_trials():
    spec = load_spec(GENERALITY)
    assert spec.trials == 100 and spec.sampling == "latin"
    assert spec.success_orientation_error == 0.05 and spec.success_rotation == 0.0
    p = spec.parameters
    assert set(p["object_from"].args) >= {"cylinder", "sphere", "box_rounded", "box_sharp",
                                          "prism_hex", "bottle", "egg"}
    assert set(p["motion"].args) == {"spin", "reversal", "goals"}
    assert p["motion.rate"].args == (0.1, 0.4) and p["mass_error"].args == (-0.6, 0.6)
    assert p["object.friction"].args == (0.6, 1.2) and p["com_offset"].args == (0.0, 0.005)
    assert p["sensors.tracker_latency"].args == (0.0, 0.03) and p["push.force"].args == (0, 5)
    base = load_scenario(spec.base, [f"{k}={v}" for k, v in spec.overrides.items()])
    values = [sample_values(spec, i) for i in range(spec.trials)]
    # Latin sampling: every shape and every motion gets its share of the 100 trials.
    for name in ("object_from", "motion"):
        counts = Counter(v[name] for v in values)
        assert max(counts.values()) - min(counts.values()) <= 1
    for i in (0, 1, 2, 3, 4, 5):  # a few trials of each kind load as scenarios (all: 13 s)
        s = load_scenario(spec.base, trial_overrides(spec, base, values[i], i))
        assert 0.2 <= s.object.mass <= 0.8 and s.controller.object_mass == 0.5


# --- one trial's outcome (sweep/running.py) -------------------------------------------------


def _outcome(code=0, metrics=None, timed_out=False, tail=()):
    return {"exit_code": code, "timed_out": timed_out, "wall_time_s": 1.0, "metrics": metrics,
            "log_tail": list(tail)}


HELD = {"dropped": False, "rotation_rad": 7.0, "max_position_error_m": 0.004,
        "stopped": "completed"}


@pytest.mark.parametrize("outcome, expected", [
    (_outcome(0, HELD), ("ok", True, "")),
    (_outcome(0, {**HELD, "rotation_rad": 5.0}), ("ok", False, "rotation 5.00 rad < 6.28 rad")),
    (_outcome(0, {**HELD, "max_position_error_m": 0.0105}),
     ("ok", False, "position error 10.5 mm > 10.0 mm")),
    (_outcome(0, {**HELD, "max_position_error_m": 0.0095}), ("ok", True, "")),
    (_outcome(0, {**HELD, "max_position_error_m": None}),
     ("failed", False, "metrics.json has no max_position_error_m")),
    (_outcome(3, {**HELD, "dropped": True, "drop_time_s": 12.345, "drop_reason": "fell"}),
     ("ok", False, "dropped at 12.35 s (fell)")),
    (_outcome(3, {**HELD, "stopped": "error", "error": "RuntimeError at t = 3 s: boom"}),
     ("failed", False, "simulation failed: RuntimeError at t = 3 s: boom")),
    (_outcome(None, None, timed_out=True), ("failed", False, "timed out after 30 s")),
    (_outcome(143, {**HELD, "stopped": "SIGTERM"}), ("failed", False, "interrupted (SIGTERM)")),
    (_outcome(-9), ("failed", False, "killed by SIGKILL")),
    (_outcome(1, None, tail=["Traceback ...", "ImportError: no module x"]),
     ("failed", False, "exit code 1: ImportError: no module x")),
    (_outcome(2, None, tail=["drake-gait: object.mass: 5 kg is outside", ""]),
     ("failed", False, "bad input: object.mass: 5 kg is outside")),
    (_outcome(0, None), ("failed", False, "no metrics.json (exit code 0)")),
    ({"error": "KilledWorker: ..."}, ("failed", False, "worker error: KilledWorker: ...")),
])
def test_classify_says_why_a_trial_failed(outcome, expected):
    assert classify(outcome, 30.0, 2 * math.pi, 0.010) == expected


TRACKED = {**HELD, "max_orientation_error_rad": 0.04}


@pytest.mark.parametrize("metrics, expected", [
    (TRACKED, ("ok", True, "")),
    ({**TRACKED, "max_orientation_error_rad": 0.06},
     ("ok", False, "orientation error 0.060 rad > 0.050 rad")),
    ({**TRACKED, "max_orientation_error_rad": None},
     ("failed", False, "metrics.json has no max_orientation_error_rad")),
    # with goals, reaching every one is the motion's target, whatever the path error
    ({**TRACKED, "max_orientation_error_rad": 0.9, "goals_total": 3, "goals_reached": 3},
     ("ok", True, "")),
    ({**TRACKED, "goals_total": 3, "goals_reached": 2}, ("ok", False, "goals reached: 2 of 3")),
    ({**TRACKED, "rotation_rad": 0.3, "max_position_error_m": 0.02},
     ("ok", False, "position error 20.0 mm > 10.0 mm")),
    # success_rotation 0 does not judge the rotation: goals may end short of the start
    ({**TRACKED, "rotation_rad": -0.4, "goals_total": 2, "goals_reached": 2}, ("ok", True, "")),
])
def test_classify_judges_the_motion_s_tracking_when_asked(metrics, expected):
    assert classify(_outcome(0, metrics), 30.0, 0.0, 0.010, 0.05) == expected
    if expected[1] or "orientation" in expected[2] or "goals" in expected[2]:
        assert classify(_outcome(0, metrics), 30.0, 0.0, 0.010) == ("ok", True, "")


def test_a_run_that_rejects_its_input_is_a_failed_trial(tmp_path):
    outcome = run_trial(str(CYLINDER), ["object.mass=5"], str(tmp_path / "t"), 60.0)
    assert outcome["exit_code"] == 2 and outcome["metrics"] is None
    status, success, reason = classify(outcome, 60.0, 2 * math.pi, 0.010)
    assert (status, success) == ("failed", False)
    assert reason.startswith("bad input: ") and "object.mass" in reason
    assert "object.mass" in (tmp_path / "t" / "run.log").read_text()


# --- sweeps on a LocalCluster (sweep/running.py, sweep/results.py) --------------------------


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """drake_gait/sweeps/smoke.yaml, run once on a LocalCluster of 2 workers (3 trials of 2 s)."""
    out = tmp_path_factory.mktemp("smoke") / "sweep"
    code = main(["sweep", str(SMOKE), "--out", str(out), "--workers", "2"])
    return out, code


def test_smoke_sweep_writes_a_row_a_run_and_a_report_per_trial(smoke, capsys):
    out, code = smoke
    spec = load_spec(SMOKE)
    rows = _rows(out)
    assert sorted(r["trial"] for r in rows) == ["0000", "0001", "0002"]
    assert list(rows[0]) == columns(spec)
    trials = {t.id: t for t in make_trials(spec)}
    for row in rows:
        assert row["status"] == "ok", row["reason"]
        m = json.loads((out / row["run_dir"] / "metrics.json").read_text())
        assert float(row["rotation_rad"]) == pytest.approx(m["rotation_rad"])
        assert row["dropped"] == str(m["dropped"]) and int(row["gait_count"]) == m["gait_count"]
        assert (row["success"] == "True") == (not m["dropped"] and m["rotation_rad"] >= 0.3
                                              and m["max_position_error_m"] <= 0.010)
        assert float(row["mass_error"]) == trials[row["trial"]].values["mass_error"]
        assert m["sim_time_s"] == pytest.approx(2.0)
        assert (out / row["run_dir"] / "run.log").stat().st_size > 0
        assert not (out / row["run_dir"] / "recording.html").exists()  # --no-recording
    rate = sum(r["success"] == "True" for r in rows) / 3
    assert code == (0 if rate >= spec.target else 1)
    report = (out / "report.md").read_text()
    assert f"Success rate {100 * rate:.1f} %" in report
    assert str(spec.base.parent) not in report and str(out) not in report  # relative paths only
    assert "max position error after the lift <= 10.0 mm" in report
    assert "### mass_error" in report and "### push.force" in report and "trials/0000" in report
    assert (out / "heatmap.png").stat().st_size > 5_000
    meta = json.loads((out / "sweep.json").read_text())
    assert meta["trials"] == 3
    [session] = meta["sessions"]
    assert (session["trials"], session["workers"]) == (3, 2) and session["elapsed_s"] > 0
    assert re.search(r"\*\*[0-9.]+ trials per hour\*\* over the campaign's elapsed time: 3 "
                     r"trials in [0-9.]+ h, first trial submitted to last finished, on 2 workers",
                     report)
    assert re.search(r"[0-9.]+ trials per hour per worker from the trials' own wall times",
                     report)
    # --report-only redraws the same report from results.csv.
    (out / "report.md").unlink()
    assert main(["sweep", "--report-only", str(out)]) == code
    assert (out / "report.md").read_text() == report
    assert "success rate" in capsys.readouterr().out


def test_rerun_resumes_only_the_unfinished_trials(smoke, tmp_path):
    out = tmp_path / "sweep"
    shutil.copytree(smoke[0], out)
    rows = _rows(out)
    kept = [r for r in rows if r["trial"] != "0001"]
    with open(out / "results.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(kept)
        f.write("0001,ok,,Tr")  # the row a killed client was writing
    stamps = {r["trial"]: (out / r["run_dir"] / "metrics.json").stat().st_mtime_ns for r in kept}
    (out / "trials" / "0001" / "metrics.json").unlink()
    main(["sweep", str(SMOKE), "--out", str(out), "--workers", "2"])
    again = _rows(out)
    assert sorted(r["trial"] for r in again) == ["0000", "0001", "0002"]
    assert [r for r in again if r["trial"] != "0001"] == kept
    for trial, stamp in stamps.items():  # not rerun
        assert (out / "trials" / trial / "metrics.json").stat().st_mtime_ns == stamp
    assert (out / "trials" / "0001" / "metrics.json").exists()
    sessions = json.loads((out / "sweep.json").read_text())["sessions"]
    assert [s["trials"] for s in sessions] == [3, 1]  # the resumed session is added
    assert "4 trials in " in (out / "report.md").read_text()


def test_a_sweep_of_another_spec_is_refused_unless_forced(smoke, tmp_path, capsys):
    out = tmp_path / "sweep"
    shutil.copytree(smoke[0], out)
    changed = _spec(tmp_path, "", SMOKE.read_text().replace("seed: 1", "seed: 2").replace(
        "../scenarios/cylinder.yaml", str(CYLINDER)))
    assert main(["sweep", str(changed), "--out", str(out)]) == 2
    assert "holds a sweep of a different spec" in capsys.readouterr().err
    assert len(_rows(out)) == 3
    spec = load_spec(changed)
    assert prepare_dir(out, spec, make_trials(spec), force=True) == []
    assert _rows(out) == [] and list((out / "trials").iterdir()) == []
    assert not (out / "report.md").exists()


def test_a_trial_that_times_out_is_recorded_as_failed(tmp_path):
    out = tmp_path / "sweep"
    spec = _spec(tmp_path, "overrides: {task.duration: 2.0}\n",
                 HEAD.replace("trials: 4", "trials: 2").replace("timeout: 60", "timeout: 0.5"))
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "2"]) == 1  # below target
    rows = _rows(out)
    assert len(rows) == 2
    for row in rows:
        assert (row["status"], row["success"]) == ("failed", "False")
        assert row["reason"] == "timed out after 0.5 s"
    report = (out / "report.md").read_text()
    assert "Success rate 0.0 %" in report and "timed out after 0.5 s" in report


def test_sigterm_stops_the_sweep_and_its_trials_and_keeps_it_resumable(tmp_path):
    """kill (SIGTERM) of the sweep stops it as Ctrl-C does: exit 143, no trial left running,
    no row for the trials it stopped (they are run again on resume)."""
    psutil = pytest.importorskip("psutil")
    out = tmp_path / "sweep"
    spec = _spec(tmp_path, "overrides: {task.duration: 30.0}\n",
                 HEAD.replace("trials: 4", "trials: 2"))
    sweep = subprocess.Popen(
        [sys.executable, "-m", "drake_gait.cli", "sweep", str(spec), "--out", str(out),
         "--workers", "1"], stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120.0
        while not (out / "trials" / "0000" / "run.log").exists():  # a trial is running
            assert time.monotonic() < deadline and sweep.poll() is None
            time.sleep(0.2)
        time.sleep(2.0)
        sweep.send_signal(signal.SIGTERM)
        _, err = sweep.communicate(timeout=60.0)
    finally:
        if sweep.poll() is None:
            sweep.kill()
    assert sweep.returncode == 143, err
    assert "SIGTERM; 0 of 2 trials are in" in err
    assert _rows(out) == []
    time.sleep(1.0)
    left = [p for p in psutil.process_iter(["cmdline"])
            if str(out) in " ".join(p.info["cmdline"] or [])]
    assert left == []


def test_throughput_over_the_elapsed_time_and_over_the_trials_wall_times(tmp_path):
    rows = [{"wall_time_s": w} for w in ("10.0", "20.0", "30.0", "")]  # "": a worker error
    sessions = [{"trials": 2, "elapsed_s": 100.0, "workers": 2},
                {"trials": 1, "elapsed_s": 50.0, "workers": 1}]
    t = throughput(rows, sessions)
    assert t["per_hour"] == pytest.approx(3600 * 3 / 150)  # 72 trials an hour
    assert t["per_worker_hour"] == pytest.approx(3600 * 3 / 60) and t["mean_wall_s"] == 20.0
    spec = load_spec(SMOKE)
    report = format_report(spec, {**summarise(spec, []), "throughput": t})
    assert ("**72.0 trials per hour** over the campaign's elapsed time: 3 trials in 0.04 h in "
            "2 sessions, first trial submitted to last finished, on 1–2 workers") in report
    assert "180.0 trials per hour per worker from the trials' own wall times" in report
    assert "20.0 s a trial on average" in report
    none = format_report(spec, summarise(spec, []))
    assert "elapsed time: not recorded" in none and "per worker" not in none


def test_the_report_counts_why_trials_were_not_a_success_and_says_the_rule(tmp_path):
    spec = load_spec(_spec(tmp_path, "parameters: {motion: {choice: [spin, goals]}}\n"
                                     "success_rotation: 0\nsuccess_orientation_error: 0.05\n"))
    reasons = ["dropped at 12.35 s (fell)", "dropped at 3.10 s (slipped)",
               "goals reached: 1 of 3", "orientation error 0.120 rad > 0.050 rad", ""]
    rows = [{"trial": f"{i:04d}", "status": "ok", "reason": why, "success": str(not why),
             "motion": "spin", "rotation_rad": "1.0", "dropped": str(why[:4] == "drop"),
             "drop_time_s": "", "gait_count": "3", "wall_time_s": "", "run_dir": "trials/x"}
            for i, why in enumerate(reasons)]
    s = summarise(spec, rows)
    assert s["why_not"] == [("dropped", 2), ("goals reached", 1), ("orientation error", 1)]
    report = format_report(spec, s)
    assert "| dropped | 2 |" in report and "| goals reached | 1 |" in report
    assert ("success = not dropped, max position error after the lift <= 10.0 mm and max "
            "orientation error after the lift <= 0.050 rad (with yaw goals: every goal reached "
            "instead)") in report


# --- a sweep on a dask cluster started by hand (--scheduler) --------------------------------


WALL_TIME_COLUMNS = ("realtime_factor", "wall_time_s")
"""results.csv's columns that measure the machine, not the trial."""


@contextlib.contextmanager
def _dask_cluster(tmp_path, workers: int):
    """A ``dask scheduler`` on a free port of 127.0.0.1 and ``workers`` ``dask worker``
    processes of one thread each, started with dask's own command line as a user would, and
    stopped (their process groups killed if need be) however the block ends. Yields the
    scheduler's address. The workers import this drake_gait (PYTHONPATH), whichever way the
    tests found it."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(os.path.dirname(os.path.dirname(drake_gait.__file__))),
         *filter(None, [os.environ.get("PYTHONPATH")])])}
    dask = [sys.executable, "-m", "dask"]
    file = tmp_path / "scheduler.json"
    procs = []

    def start(args, name):
        with open(tmp_path / f"{name}.log", "wb") as log:
            procs.append(subprocess.Popen(dask + args, stdout=log, stderr=subprocess.STDOUT,
                                          stdin=subprocess.DEVNULL, cwd=tmp_path, env=env,
                                          start_new_session=True))

    try:
        # --port 0: the scheduler takes a free port and writes it into its --scheduler-file.
        start(["scheduler", "--host", "127.0.0.1", "--port", "0", "--dashboard-address",
               "127.0.0.1:0", "--scheduler-file", str(file)], "scheduler")
        deadline = time.monotonic() + 60.0
        while not file.exists():
            assert procs[0].poll() is None and time.monotonic() < deadline, \
                (tmp_path / "scheduler.log").read_text()
            time.sleep(0.2)
        address = json.loads(file.read_text())["address"]
        for i in range(workers):
            start(["worker", address, "--nthreads", "1", "--name", f"worker-{i}",
                   "--dashboard-address", "127.0.0.1:0", "--death-timeout", "60",
                   "--local-directory", str(tmp_path / f"worker-{i}")], f"worker-{i}")
        from dask.distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(workers, timeout=120)
        yield address
    finally:
        for proc in reversed(procs):  # the workers first, then the scheduler
            proc.terminate()
        for proc in reversed(procs):
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                pass
            with contextlib.suppress(ProcessLookupError):  # a worker's nanny and its child
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def test_a_sweep_on_a_scheduler_and_workers_started_by_hand_equals_the_local_one(smoke,
                                                                                 tmp_path):
    """The smoke sweep on a ``dask scheduler`` and two ``dask worker`` processes gives the same
    results.csv, row by row, as on the LocalCluster of the ``smoke`` fixture: a trial's outcome
    depends on its overrides alone, not on which process or cluster ran it."""
    out = tmp_path / "sweep"
    with _dask_cluster(tmp_path, workers=2) as address:
        assert address.startswith("tcp://127.0.0.1:")
        sweep = subprocess.run(
            [sys.executable, "-m", "drake_gait.cli", "sweep", str(SMOKE), "--out", str(out),
             "--scheduler", address], capture_output=True, text=True, timeout=300)
    assert sweep.returncode == smoke[1], sweep.stderr
    assert f"3 trials to run on {address}" in sweep.stderr
    assert "on 2 workers (dask worker threads" in (out / "report.md").read_text()

    def rows(path):
        return sorted(({k: v for k, v in r.items() if k not in WALL_TIME_COLUMNS}
                       for r in _rows(path)), key=lambda r: r["trial"])

    distributed = rows(out)
    assert len(distributed) == 3 and distributed == rows(smoke[0])
    assert all((out / r["run_dir"] / "metrics.json").exists() for r in distributed)


# --- comparing two sweeps (sweep/compare.py) ------------------------------------------------


def test_sign_test_against_hand_worked_binomials():
    assert sign_test(6, 2) == pytest.approx(2 * (1 + 8 + 28) / 2**8)
    assert sign_test(0, 5) == pytest.approx(2 / 2**5)
    assert sign_test(3, 3) == 1.0 and sign_test(0, 0) == 1.0
    # The headline campaign's 17 gained against 2 lost: 2 (1 + 19 + 171) / 2^19.
    assert format_p(sign_test(17, 2)) == "7.3e-04" and format_p(0.5) == "0.50"


def test_compare_pairs_the_same_trials_and_names_what_changed(smoke, tmp_path, capsys):
    held = {"status": "ok", "reason": "", "success": "True", "dropped": "False"}
    a = sorted(({**r, **held} for r in _rows(smoke[0])), key=lambda r: r["trial"])
    b = [dict(r) for r in a[:2]]  # B has recorded two of A's three trials
    b[0].update(success="False", dropped="True", reason="dropped at 1.00 s (height)")
    b[1].update(success="False", reason="rotation 0.20 rad < 0.30 rad")
    path_a, path_b = tmp_path / "a.csv", tmp_path / "b.csv"
    write_results(path_a, list(a[0]), a)
    write_results(path_b, list(b[0]), b)
    assert main(["sweep", "--compare", str(path_a), str(path_b)]) == 0
    out = capsys.readouterr().out
    assert "over the 2 trials" in out
    assert "| success | 2 | 0 |" in out and "| dropped | 0 | 1 |" in out
    assert "| held, not a success | 0 | 1 |" in out
    assert "B gained 0\nB lost 2: 0000 (dropped at 1.00 s (height)), 0001 (rotation" in out
    assert "p = 0.50" in out
    # The same trial ids with other sampled values are other trials: refused.
    b[1]["mass_error"] = str(float(b[1]["mass_error"]) + 0.1)
    write_results(path_b, list(b[0]), b)
    assert main(["sweep", "--compare", str(path_a), str(path_b)]) == 2
    assert "trial 0001 is not the same trial" in capsys.readouterr().err
    (tmp_path / "other.csv").write_text("x,y\n1,2\n")
    assert main(["sweep", "--compare", str(path_a), str(tmp_path / "other.csv")]) == 2
    assert "not a sweep's results.csv" in capsys.readouterr().err
