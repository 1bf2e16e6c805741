"""Reliability: bad input exits 2 in one line; faults in the loop are survived, counted and
timed; a drop, a signal or an exception stops the run early with every output written."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from pydrake.math import RigidTransform

from drake_gait import SCENARIOS_DIR
from drake_gait import cli as cli_module
from drake_gait import run as run_module
from drake_gait.force_qp import ContactForceQp
from drake_gait.gait_lp import GaitLp
from drake_gait.metrics import (
    DROP_HEIGHT,
    DROP_NO_CONTACT_TIME,
    DROP_PEDESTAL_TIME,
    DROP_POSITION_ERROR,
    compute_metrics,
    drop_time,
    json_safe,
)
from drake_gait.run import OUTPUTS, atomic_write, run_scenario
from drake_gait.scenario import load_scenario
from drake_gait.sim.tactile import TactileSensorArray
from drake_gait.systems import desired_motion as desired_module
from drake_gait.systems.twist_estimator import TwistEstimator

CYLINDER = SCENARIOS_DIR / "cylinder.yaml"
FIGURES = ("pose_error.png", "quality.png", "contact.png", "grasp.png")
# Gaits start as soon as the hand has held for min_hold_time, so that a 1 s run exercises the
# gait planner's LP as well as the force QP.
GAIT_EARLY = "controller.quality.threshold=1000"


def cli(args):
    """Runs the command line in-process and returns its exit code."""
    try:
        code = cli_module.main([str(a) for a in args])
    except SystemExit as e:  # argparse's errors
        code = e.code
    return code


def assert_one_line(capsys, code, words):
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for word in words if isinstance(words, tuple) else (words,):
        assert word in lines[0], lines[0]


def assert_outputs(out, recording=True):
    names = {"metrics.json", "log.npz", *FIGURES} | ({"recording.html"} if recording else set())
    for name in names:
        assert (out / name).stat().st_size > 0, name
    assert not [p for p in out.iterdir() if p.name.startswith(".")], "temporary files left"
    metrics = json.loads((out / "metrics.json").read_text())
    log = np.load(out / "log.npz")
    assert len(log["t"]) > 0 and log["object_pose"].shape == (len(log["t"]), 7)
    return metrics, log


# --- bad input: exit 2 and one line naming the field ------------------------------------------

BAD_SETS = [
    # (--set overrides, words the line must hold)
    (["object.bogus=1"], "object.bogus"),  # unknown key
    (["bogus=1"], "bogus"),
    (["object.mass=heavy"], ("object.mass", "number")),  # wrong type
    (["object.size=0.03"], ("object.size", "list")),
    (["controller.gaits=[1]"], "controller.gaits"),
    (["seed=1.5"], "seed"),
    (["object.size=[0.03, 0.1"], ("object.size", "parse")),  # YAML that does not parse
    (["object.mass=0"], "object.mass"),  # mass <= 0
    (["object.mass=-1"], "object.mass"),
    (["object.size=[0.03]"], ("object.size", "2 numbers")),  # size of the wrong length
    (["object.shape=sphere", "object.size=[0.03, 0.1]"], ("object.size", "1 numbers")),
    (["object.size=[0.03, -0.1]"], ("object.size", "> 0")),  # a non-positive entry
    (["object.size=[0, 0.1]"], ("object.size", "> 0")),
    (["object.shape=cone"], ("object.shape", "cone")),  # unknown shape
    (["object.size=[0.06, 0.10]"], ("object.size", "range")),  # outside the hand's range
    (["object.size=[0.02, 0.10]"], ("object.size", "range")),
    (["object.size=[0.03, 0.20]"], ("object.size", "range")),
    (["object.shape=box", "object.size=[0.06, 0.12, 0.10]"], ("object.size", "range")),
    (["object.mass=1.5"], ("object.mass", "range")),
    (["object.friction=0"], "object.friction"),  # friction <= 0
    (["object.friction=-0.5"], "object.friction"),
    (["object.friction=5"], "object.friction"),  # more than the fingertips can give
    (["task.duration=0"], "task.duration"),  # duration <= 0
    (["task.duration=-3"], "task.duration"),
    (["task.duration=.nan"], ("task.duration", "finite")),  # NaN / inf anywhere
    (["object.mass=.inf"], ("object.mass", "finite")),
    (["object.size=[.nan, 0.1]"], "object.size[0]"),
    (["controller.impedance.K=[50, 50, .inf, 10, 10, 2.5]"], "controller.impedance.K[2]"),
    (["sensors.tracker_latency=.nan"], "sensors.tracker_latency"),
    (["plant.time_step=-.inf"], "plant.time_step"),
    (["plant.penetration_allowance=.nan"], "plant.penetration_allowance"),
    (["disturbance=[{start: 1, end: 2, force: [.nan, 0, 0]}]"], "disturbance[0].force[0]"),
    (["disturbance=[{start: 2, end: 1, force: [1, 0, 0]}]"], ("disturbance[0]", "before")),
    (["disturbance=[{start: 1, end: 2, force: [1, 0]}]"], "disturbance[0].force"),
    (["controller.period=0"], "controller.period"),
    (["controller.impedance.K=[1, 2]"], "controller.impedance.K"),
    (["plant.contact_model=bogus"], "plant.contact_model"),
    (["seed=-1"], "seed"),
    (["nokey"], "key.path=value"),
    (["a..b=1"], "key.path=value"),
]


@pytest.mark.parametrize("overrides, words", BAD_SETS, ids=[" ".join(o) for o, _ in BAD_SETS])
def test_bad_scenario_value_exits_2_naming_the_field(overrides, words, tmp_path, capsys):
    args = ["run", CYLINDER, "--out", tmp_path / "out"]
    for item in overrides:
        args += ["--set", item]
    assert_one_line(capsys, cli(args), words)
    assert not (tmp_path / "out").exists()  # nothing is created for a bad input


BAD_FILES = [
    # (file content, words)
    (b"object:\n  colour: red\n", "object.colour"),  # unknown key
    (b"object:\n  mass: heavy\n", "object.mass"),  # wrong type
    (b"task:\n  duration: [1]\n", "task.duration"),
    (b"object: [1, 2\n", ("parse", "line 2")),  # YAML that does not parse
    (b"object:\n mass: 1\n  size: 2\n", ("parse", "line 3")),
    (b"- 1\n- 2\n", ("scenario", "mapping")),
    (b"\xff\xfe o\x00b\x00j\x00", "UTF-8"),  # not text
    (b"object:\n  mass: -0.5\n", "object.mass"),
    (b"disturbance:\n  - {start: 5, end: 4, force: [1, 0, 0]}\n", "disturbance[0]"),
]


@pytest.mark.parametrize("content, words", BAD_FILES, ids=[str(c[:20]) for c, _ in BAD_FILES])
def test_bad_scenario_file_exits_2_in_one_line(content, words, tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_bytes(content)
    assert_one_line(capsys, cli(["run", path, "--out", tmp_path / "out"]), words)


def test_missing_or_unreadable_file_exits_2(tmp_path, capsys):
    assert_one_line(capsys, cli(["run", tmp_path / "absent.yaml", "--out", tmp_path / "o"]),
                    ("absent.yaml", "cannot read"))
    assert_one_line(capsys, cli(["run", tmp_path, "--out", tmp_path / "o"]), "cannot read")
    # A bare word is a built-in scenario's name (or a file), and the line lists the names.
    assert_one_line(capsys, cli(["run", "cylindre", "--out", tmp_path / "o"]),
                    ("cylindre", "built-in scenario",
                     "capsule, circle_tilt, cylinder, cylinder_large"))
    assert not (tmp_path / "o").exists()


BAD_ARGS = [
    (["run", CYLINDER], "--out"),
    (["fly"], "invalid choice"),
    ([], "command"),
    (["run", CYLINDER, "--out", "x", "--bogus"], "--bogus"),
    (["run", CYLINDER, "--out", "x", "--meshcat-port", "abc"], "--meshcat-port"),
    (["run", CYLINDER, "--out", "x", "--meshcat-port", "70000"], "--meshcat-port"),
    (["run", CYLINDER, "--out", "x", "--meshcat-host", ""], "--meshcat-host"),
    (["run", CYLINDER, "--out", "x", "--set"], "--set"),
]


@pytest.mark.parametrize("args, words", BAD_ARGS, ids=[" ".join(map(str, a)) for a, _ in BAD_ARGS])
def test_bad_arguments_exit_2_in_one_line(args, words, capsys):
    assert_one_line(capsys, cli(args), words)


def test_out_that_is_a_file_or_holds_something_is_refused(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("mine")
    assert_one_line(capsys, cli(["run", CYLINDER, "--out", afile]), ("--out", "not a directory"))
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "notes.txt").write_text("mine")
    assert_one_line(capsys, cli(["run", CYLINDER, "--out", busy]), ("--out", "--force"))
    assert (busy / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize("content, words", [
    (b"object: {size: [0.03, 0.1}\n", "parse"),
    (b"\xff\xfe\x00\x00", "UTF-8"),
])
def test_bad_input_in_a_real_process_has_no_traceback(content, words, tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_bytes(content)
    proc = subprocess.run([sys.executable, "-m", "drake_gait.cli", "run", str(path), "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and "Traceback" not in proc.stderr


# --- the command line around a run (run_scenario stubbed) -------------------------------------

@pytest.fixture
def fake_run(monkeypatch):
    """Stubs run_scenario and start_meshcat; records how the command line called them."""
    calls = {}

    class FakeMeshcat:
        def web_url(self):
            return f"http://{calls['host']}:7000"

    def start_meshcat(port=None, host="localhost"):
        calls.update(host=host, port=port)
        return FakeMeshcat()

    def run_scenario(scenario, out, meshcat=None, record=True, **kwargs):
        calls.update(meshcat=meshcat, record=record, out=out)
        metrics = {"dropped": False, "gait_count": 0, "solver_failures": 0,
                   "stopped": "completed"}
        return metrics, 0

    monkeypatch.setattr(run_module, "start_meshcat", start_meshcat)
    monkeypatch.setattr(run_module, "run_scenario", run_scenario)
    return calls


def test_live_meshcat_binds_to_localhost_unless_asked(fake_run, tmp_path, capsys):
    assert cli(["run", CYLINDER, "--out", tmp_path / "a", "--no-recording"]) == 0
    assert fake_run["meshcat"] is None and "host" not in fake_run
    assert cli(["run", CYLINDER, "--out", tmp_path / "b", "--meshcat"]) == 0
    assert fake_run["host"] == "localhost" and fake_run["port"] is None
    assert cli(["run", CYLINDER, "--out", tmp_path / "c", "--meshcat-host", "0.0.0.0",
                "--meshcat-port", "7123"]) == 0
    assert fake_run["host"] == "0.0.0.0" and fake_run["port"] == 7123


def test_start_meshcat_listens_on_localhost():
    meshcat = run_module.start_meshcat()
    assert "localhost" in meshcat.web_url() or "127.0.0.1" in meshcat.web_url()


def test_force_replaces_the_earlier_run_and_keeps_other_files(fake_run, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    for name in OUTPUTS:
        (out / name).write_text("old")
    (out / "notes.txt").write_text("mine")
    assert cli(["run", CYLINDER, "--out", out]) == 2  # never silently overwritten
    assert "--force" in capsys.readouterr().err
    assert (out / "metrics.json").read_text() == "old"
    assert cli(["run", CYLINDER, "--out", out, "--force", "--no-recording"]) == 0
    assert not [name for name in OUTPUTS if (out / name).exists()]  # no stale recording
    assert (out / "notes.txt").read_text() == "mine"


def test_an_object_the_world_cannot_build_is_bad_input(monkeypatch, tmp_path, capsys):
    def unreachable(*args, **kwargs):
        raise ValueError("object.size: the hand cannot reach this object (fingertip error 0.01 m)")

    monkeypatch.setattr(run_module, "run_scenario", unreachable)
    out = tmp_path / "out"
    assert_one_line(capsys, cli(["run", CYLINDER, "--out", out]), ("object.size", "reach"))
    assert not out.exists()


# --- drop detection and metrics, on made-up logs ----------------------------------------------

LIFT = 0.011  # m: the made-up logs' task lifts the object this far...
LIFT_DURATION = 0.5  # ...over this long (s)


def _log(n=100, dt=0.01):
    """A made-up log of an object held at its lifted height by four fingertips."""
    t = np.arange(n) * dt
    pose = np.zeros((n, 7))
    pose[:, 3] = 1.0
    desired = pose.copy()
    desired[:, 2] = LIFT
    pose[:, 2] = LIFT
    force = np.full((n, 4), 2.0)
    return t, pose, desired, force


def _clearance(pose):
    """The made-up logs' object is a point that sat on the pedestal at z = 0."""
    return pose[:, 2]


def _drop(t, pose, desired, force):
    return drop_time(t, pose, desired, force, LIFT_DURATION, _clearance)


def test_drop_by_height_is_relative_to_the_desired_height():
    t, pose, desired, force = _log()
    assert _drop(t, pose, desired, force) == (None, None)
    pose[40:, 2] = LIFT - 0.8 * DROP_HEIGHT  # sagging, not dropped
    assert _drop(t, pose, desired, force) == (None, None)
    pose[60:, 2] = LIFT - 1.5 * DROP_HEIGHT  # fallen well below the lifted height
    assert _drop(t, pose, desired, force) == (pytest.approx(0.6), "fell")
    desired[:, 2] = np.nan  # no desired pose logged: never a drop
    assert _drop(t, pose, desired, force) == (None, None)


def test_drop_by_lost_contact_needs_the_whole_stretch():
    t, pose, desired, force = _log()
    force[20:35] = 0.0  # 0.15 s untouched: not a drop
    assert _drop(t, pose, desired, force) == (None, None)
    force[50:] = 0.0
    when, why = _drop(t, pose, desired, force)
    assert why == "no_contact" and when == pytest.approx(0.5 + DROP_NO_CONTACT_TIME)
    force[50:, 2] = 1.0  # one fingertip still touching
    assert _drop(t, pose, desired, force) == (None, None)


def test_drop_on_the_pedestal_needs_half_a_second_after_the_lift():
    """Back down at its initial height (within 1 mm above, or pressed into the pedestal) while
    the task wants it lifted: 0.4 s is not a drop, 0.6 s is, from 0.5 s on; resting there
    before the lift has ended does not count, nor does a task that does not lift it."""
    t, pose, desired, force = _log(n=200)
    pose[100:141, 2] = 0.0009  # 1.0-1.4 s
    assert _drop(t, pose, desired, force) == (None, None)
    pose[100:161, 2] = -0.0009  # 1.0-1.6 s, pressed 0.9 mm into it
    assert _drop(t, pose, desired, force) == (pytest.approx(1.0 + DROP_PEDESTAL_TIME),
                                              "on_pedestal")
    pose[100:161, 2] = 0.0011  # 1.1 mm above the pedestal: off it
    assert _drop(t, pose, desired, force) == (None, None)

    t, pose, desired, force = _log(n=200)
    pose[:91, 2] = 0.0  # on the pedestal until 0.9 s: 0.4 s of it after the lift
    assert _drop(t, pose, desired, force) == (None, None)
    pose[:, 2] = desired[:, 2] = 0.0  # a task without a lift
    assert _drop(t, pose, desired, force) == (None, None)


def test_drop_by_position_error_after_the_lift():
    """|p_WO − p_WOd| of 24 mm is not a drop, of 26 mm is, at once, but only after the lift."""
    t, pose, desired, force = _log(n=200)
    pose[:30, 0] = 0.04  # before the lift ends
    pose[120:, 0] = 0.024
    assert _drop(t, pose, desired, force) == (None, None)
    pose[150:, 1] = 0.010  # 26 mm off
    assert np.hypot(0.024, 0.010) > DROP_POSITION_ERROR
    assert _drop(t, pose, desired, force) == (pytest.approx(1.5), "position_error")


def test_the_earliest_rule_names_the_drop():
    t, pose, desired, force = _log(n=200)
    pose[100:, 2] = 0.0  # on the pedestal from 1.0 s: fires at 1.5 s
    pose[130:, 0] = 0.03  # 30 mm off from 1.3 s
    assert _drop(t, pose, desired, force) == (pytest.approx(1.3), "position_error")
    pose[130:, 0] = 0.0
    pose[160:, 0] = 0.03  # 30 mm off from 1.6 s
    assert _drop(t, pose, desired, force) == (pytest.approx(1.5), "on_pedestal")


def test_metrics_of_a_run_stopped_at_its_first_sample_are_valid_json():
    t, pose, desired, force = _log(n=1)
    log = {"t": t, "object_pose": pose, "object_pose_desired": desired, "normal_force": force,
           "breaking_finger": np.array([-1]), "quality_rate": np.array([np.nan]),
           "quality_measured": np.full((1, 3), np.nan)}
    m = compute_metrics(log, 1.0, _clearance, 0.5, None, 0)
    assert m["sim_time_s"] == 0.0 and m["dropped"] is False
    empty = {k: v[:0] for k, v in log.items()}
    m = compute_metrics(empty, 1.0, _clearance, 0.0, None, 0)
    assert m["lift_m"] is None and m["realtime_factor"] is None
    assert m["measured_quality_gain"]["gaits"] == 0
    text = json.dumps(json_safe({"a": np.float64("nan"), "b": [np.inf, 1.0], "c": np.int64(3)}),
                      allow_nan=False)
    assert json.loads(text) == {"a": None, "b": [None, 1.0], "c": 3}


def test_atomic_write_never_leaves_a_partial_file(tmp_path):
    path = tmp_path / "metrics.json"
    atomic_write(path, lambda f: f.write(b'{"old": true}'))

    def dies_halfway(f):
        f.write(b'{"new": ')
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(path, dies_halfway)
    assert json.loads(path.read_text()) == {"old": True}
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]


# --- faults inside the loop: survived, counted, timed (short closed loops) --------------------

def _episodes(metrics, what):
    return [e for e in metrics["faults"] if e["what"] == what]


def _check_fault_log(metrics, duration):
    totals = {}
    for e in metrics["faults"]:
        assert {"t", "t_end", "what", "count", "total"} <= e.keys()
        assert 0.0 <= e["t"] <= e["t_end"] <= duration + 1e-9 and e["count"] >= 1
        totals[e["what"]] = totals.get(e["what"], 0) + e["count"]
        assert e["total"] == totals[e["what"]]
    for what in ("lp_failures", "qp_failures", "analyzer_faults"):
        assert totals.get(what, 0) == metrics[what], what
    assert metrics["solver_failures"] == metrics["lp_failures"] + metrics["qp_failures"]


def test_failing_lp_and_qp_fall_back_and_are_counted_with_their_time(monkeypatch, tmp_path):
    """LP (8) fails at every call (as if infeasible), the force QP (12) at every 4th: the run
    goes on to the end holding the object, and metrics.json counts and times each failure."""
    lp_solve, qp_solve = GaitLp.solve, ContactForceQp.solve
    forced = {"lp": 0, "qp": 0, "qp_calls": 0}

    def failing_lp(self, g, a, qdot_prev, *args, **kwargs):
        lp_solve(self, g, a, qdot_prev, *args, **kwargs)  # the real cost, then a failure
        forced["lp"] += 1
        return self._fail(np.asarray(g, dtype=float), np.asarray(qdot_prev, dtype=float))

    def flaky_qp(self, F_des, p_WC, n_W, p_WO, mu, active, f_min, f_prev=None, **kwargs):
        solution = qp_solve(self, F_des, p_WC, n_W, p_WO, mu, active, f_min, f_prev, **kwargs)
        forced["qp_calls"] += 1
        if forced["qp_calls"] % 4:
            return solution
        forced["qp"] += 1
        return self._failure(F_des, None, self._checked_f_prev(f_prev))

    monkeypatch.setattr(GaitLp, "solve", failing_lp)
    monkeypatch.setattr(ContactForceQp, "solve", flaky_qp)
    scenario = load_scenario(CYLINDER, ["task.duration=1.0", GAIT_EARLY])
    metrics, code = run_scenario(scenario, tmp_path, record=False, progress=None)

    assert code == 0 and metrics["stopped"] == "completed"
    assert metrics["sim_time_s"] == pytest.approx(1.0)
    assert forced["lp"] > 0 and 0 < metrics["lp_failures"] <= forced["lp"]
    assert metrics["qp_failures"] == forced["qp"] > 0  # one QP solve per control tick
    # The 4th QP solve is the tick at t = 3 periods.
    assert _episodes(metrics, "qp_failures")[0]["t"] == pytest.approx(3 * 0.002)
    _check_fault_log(metrics, 1.0)
    on_disk, _ = assert_outputs(tmp_path, recording=False)
    assert on_disk["faults"] == metrics["faults"] and on_disk["lp_failures"] > 0


def test_nan_controller_inputs_are_survived_counted_and_timed(monkeypatch, tmp_path):
    """The tactile contact locations are NaN for 0.5 <= t < 0.6 and the estimated object
    position for 0.7 <= t < 0.75: every controller system falls back, and the run holds to the
    end. (A tracker frame that is not finite never gets that far: tests/test_twist_estimator.)"""
    reading, pose = TactileSensorArray._calc_reading, TwistEstimator._calc_pose

    def nan_reading(self, context, value):
        reading(self, context, value)
        if 0.5 <= context.get_time() < 0.6:
            in_contact, f_n, p_TC = value.get_value()
            value.set_value((in_contact, f_n, np.full_like(p_TC, np.nan)))

    def nan_pose(self, context, output):
        pose(self, context, output)
        if 0.7 <= context.get_time() < 0.75:
            output.set_value(RigidTransform(output.get_value().rotation(), [np.nan] * 3))

    monkeypatch.setattr(TactileSensorArray, "_calc_reading", nan_reading)
    monkeypatch.setattr(TwistEstimator, "_calc_pose", nan_pose)
    scenario = load_scenario(CYLINDER, ["task.duration=1.0", GAIT_EARLY])
    metrics, code = run_scenario(scenario, tmp_path, record=False, progress=None)

    assert code == 0 and not metrics["dropped"]
    assert metrics["sim_time_s"] == pytest.approx(1.0)
    (analyzer,) = _episodes(metrics, "analyzer_faults")
    assert analyzer["t"] == pytest.approx(0.5) and analyzer["t_end"] == pytest.approx(0.598)
    assert analyzer["count"] == 50  # every tick of the window, none outside it
    qp = _episodes(metrics, "qp_failures")
    assert [e["t"] for e in qp] == [0.5, 0.7]
    assert [e["count"] for e in qp] == [50, 25]
    _check_fault_log(metrics, 1.0)
    assert_outputs(tmp_path, recording=False)
    log = np.load(tmp_path / "log.npz")
    # A gaiting finger's planner sees the NaN too (its failures count), an idle one does not.
    window = (log["t"] >= 0.5) & (log["t"] < 0.6)
    lp = _episodes(metrics, "lp_failures")
    if np.any(log["breaking_finger"][window] >= 0):
        assert lp and all(0.5 - 1e-9 <= e["t"] and e["t_end"] < 0.6 for e in lp)
    else:
        assert not lp
    assert np.isfinite(log["tau"]).all() and np.isfinite(log["q"]).all()


# --- early stops: drop, exception, signals ----------------------------------------------------

def _dropped_early(capsys, out, code, reason, recording):
    """Checks a run that was dropped by the rule ``reason``: exit 3, every output written, the
    run stopped within a progress chunk of the drop and its log ends there too; returns its
    metrics and log."""
    assert code == 3
    assert "DROPPED" in capsys.readouterr().out
    metrics, log = assert_outputs(out, recording=recording)
    assert metrics["dropped"] is True and metrics["stopped"] == "dropped"
    assert metrics["drop_reason"] == reason
    assert metrics["sim_time_s"] <= metrics["drop_time_s"] + run_module.CHUNK + 1e-9
    assert log["t"][-1] == pytest.approx(metrics["sim_time_s"])
    return metrics, log


def test_a_hard_push_down_is_a_drop_that_exits_3_with_every_output(tmp_path, capsys):
    out = tmp_path / "out"
    code = cli(["run", CYLINDER, "--out", out, "--set", "task.duration=1.5",
                "--set", "disturbance=[{start: 0.3, end: 2.0, force: [30, 0, -30]}]"])
    metrics, log = _dropped_early(capsys, out, code, "fell", recording=True)
    assert 0.3 < metrics["drop_time_s"] < 1.0
    z, z_desired = log["object_pose"][:, 2], log["object_pose_desired"][:, 2]
    assert np.min(z - z_desired) < -DROP_HEIGHT


def test_an_object_pressed_onto_the_pedestal_is_a_drop_that_exits_3(tmp_path, capsys):
    """30 N straight down from 1.5 s, after the 1 s lift, for 2 s: the push drives the cylinder
    11 mm back down onto the pedestal, where the hand still touches it and it stays within
    25 mm of its desired pose (so neither "no_contact" nor "position_error" fires, and the
    pedestal keeps it from falling 20 mm). Only the pedestal rule sees that the hand no longer
    carries it: a drop 0.5 s after it landed, with every output written up to then."""
    out = tmp_path / "out"
    code = cli(["run", CYLINDER, "--out", out, "--no-recording", "--set", "task.duration=4.5",
                "--set", "disturbance=[{start: 1.5, end: 3.5, force: [0, 0, -30]}]",
                # The 1 ms step the height bound below was set at: at the default 2 ms the
                # 30 N press the object 2.2 mm into the rigid pedestal, past it (a known
                # limit, docs/performance.md).
                "--set", "plant.time_step=0.001"])
    metrics, log = _dropped_early(capsys, out, code, "on_pedestal", recording=False)
    assert 1.5 + DROP_PEDESTAL_TIME <= metrics["drop_time_s"] < 1.5 + DROP_PEDESTAL_TIME + 0.2
    landed = log["t"] >= metrics["drop_time_s"] - DROP_PEDESTAL_TIME
    # Back at its initial height z = 0: within 1 mm above it, pressed < 1 mm into the pedestal.
    assert np.abs(log["object_pose"][landed, 2]).max() < 1.5e-3


def test_an_exception_in_the_loop_still_writes_the_outputs(monkeypatch, tmp_path):
    motion = desired_module.desired_object_motion

    def breaks_at_0_3(t, *args):
        if t >= 0.3:
            raise RuntimeError("simulated fault in a system")
        return motion(t, *args)

    monkeypatch.setattr(desired_module, "desired_object_motion", breaks_at_0_3)
    scenario = load_scenario(CYLINDER, ["task.duration=1.0"])
    metrics, code = run_scenario(scenario, tmp_path, record=True, progress=None)
    assert code == 3 and metrics["stopped"] == "error"
    assert "simulated fault" in metrics["error"]
    assert metrics["sim_time_s"] == pytest.approx(0.3, abs=0.011)
    on_disk, _ = assert_outputs(tmp_path, recording=True)
    assert on_disk["stopped"] == "error"
    assert "simulated fault" in (tmp_path / "error.log").read_text()


def test_a_second_signal_stops_a_step_that_hangs(monkeypatch, tmp_path):
    """The first SIGTERM waits for the step to end; a second one stops it there and then (it
    is raised inside a system's callback, through Drake's C++), and the outputs are written."""
    motion = desired_module.desired_object_motion

    def hangs_at_0_3(t, *args):
        if t >= 0.3:
            os.kill(os.getpid(), signal.SIGTERM)  # recorded
            os.kill(os.getpid(), signal.SIGTERM)  # raises here
            time.sleep(60)  # never reached
        return motion(t, *args)

    monkeypatch.setattr(desired_module, "desired_object_motion", hangs_at_0_3)
    scenario = load_scenario(CYLINDER, ["task.duration=1.0"])
    metrics, code = run_scenario(scenario, tmp_path, record=False, progress=None)
    assert code == 143 and metrics["stopped"] == "SIGTERM"
    assert metrics["sim_time_s"] == pytest.approx(0.3, abs=0.011)
    assert_outputs(tmp_path, recording=False)


class _SignalAt:
    """A progress stream (a terminal, so that it hears of every chunk) that sends ``signum``
    to this process once the run has passed ``t``."""

    def __init__(self, signum, t):
        self.signum, self.t, self.sent = signum, t, False

    def isatty(self):
        return True

    def write(self, text):
        if not self.sent and "t = " in text and "/" in text:
            if float(text.split("t =")[1].split("/")[0]) >= self.t:
                self.sent = True
                os.kill(os.getpid(), self.signum)

    def flush(self):
        pass


def test_sigterm_writes_the_outputs_so_far_and_exits_143(tmp_path):
    before = signal.getsignal(signal.SIGTERM)
    scenario = load_scenario(CYLINDER, ["task.duration=20"])
    metrics, code = run_scenario(scenario, tmp_path, record=False,
                                 progress=_SignalAt(signal.SIGTERM, 0.3))
    assert code == 143 and metrics["stopped"] == "SIGTERM"
    assert 0.3 <= metrics["sim_time_s"] < 0.5
    assert_outputs(tmp_path, recording=False)
    assert signal.getsignal(signal.SIGTERM) == before  # the run's handler is gone again


def test_ctrl_c_in_a_real_process_writes_readable_outputs_and_exits_130(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "drake_gait.cli", "run", str(CYLINDER), "--out", str(out),
         "--set", "task.duration=30"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in proc.stderr:  # wait until it simulates
            if "simulating" in line:
                break
        time.sleep(1.5)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "INTERRUPTED" in stdout
    metrics, log = assert_outputs(out, recording=True)
    assert metrics["stopped"] == "SIGINT" and 0 < metrics["sim_time_s"] < 30
    assert log["t"][-1] == pytest.approx(metrics["sim_time_s"])
    assert "</html>" in (out / "recording.html").read_text()[-200:].lower()
