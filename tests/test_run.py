"""A short `drake-gait run` writes every output of docs/design.md §6; bad input exits 2 in one
line."""

import contextlib
import io
import json
import subprocess
import sys

import numpy as np
import pytest

from drake_gait import SCENARIOS_DIR
from drake_gait.cli import main

CYLINDER = SCENARIOS_DIR / "cylinder.yaml"
METRIC_KEYS = {"dropped", "rotation_rad", "lift_m", "max_position_error_m",
               "max_orientation_error_rad", "gait_count", "sim_time_s", "wall_time_s",
               "realtime_factor", "controller_tick_ms", "solver_failures",
               # beyond docs/design.md §6: why and when the run stopped, each fault with its time
               "drop_time_s", "drop_reason", "stopped", "lp_failures", "qp_failures",
               "analyzer_faults", "faults", "measured_quality_gain"}
LOG_SHAPES = {"object_pose": 7, "object_pose_desired": 7, "q": 12, "v": 12, "tau": 12,
              "normal_force": 4, "quality": 3, "p_TC": 12, "quality_measured": 3}


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(["run", "cylinder", "--out", str(out), "--set", "task.duration=1.5",
                     "--force"])
    return out, code, printed.getvalue()


def test_short_run_writes_every_output(short_run):
    out, code, printed = short_run
    assert code == 0
    # ...and its last line names every file it wrote
    listed = printed.splitlines()[-1].removeprefix(f"outputs in {out}/: ").split()
    assert sorted(listed) == sorted(p.name for p in out.iterdir())
    assert {"recording.html", "log.npz", "grasp.png", "scenario.yaml"} <= set(listed)
    metrics = json.loads((out / "metrics.json").read_text())
    assert METRIC_KEYS <= metrics.keys()
    assert metrics["dropped"] is False and metrics["stopped"] == "completed"
    assert metrics["sim_time_s"] == pytest.approx(1.5)
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]  # no temporary files
    log = np.load(out / "log.npz")
    n = len(log["t"])
    assert n > 100
    for key, width in LOG_SHAPES.items():
        assert log[key].shape == (n, width), key
    assert log["breaking_finger"].shape == (n,) and log["quality_rate"].shape == (n,)
    html = (out / "recording.html").read_text()
    assert "<html" in html.lower() and len(html) > 1_000_000  # meshcat inlined: works offline
    for png in ("pose_error.png", "quality.png", "contact.png", "grasp.png"):
        assert (out / png).stat().st_size > 10_000


def test_metrics_come_from_the_log(short_run):
    """The held object is lifted, and the metrics agree with the logged poses."""
    out, *_ = short_run
    metrics = json.loads((out / "metrics.json").read_text())
    log = np.load(out / "log.npz")
    pose = log["object_pose"]
    assert metrics["lift_m"] == pytest.approx(pose[-1, 2] - pose[0, 2])
    assert metrics["lift_m"] > 0.005  # really lifted off the pedestal
    # Still held: at least three fingertips press on it (a fourth may be gaiting).
    assert np.all(np.sum(log["normal_force"][-10:] > 0.5, axis=1) >= 3)


def test_refuses_to_overwrite_a_run(short_run, capsys):
    out, *_ = short_run
    assert main(["run", str(CYLINDER), "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err


@pytest.mark.parametrize("args, words", [
    (["run", "missing.yaml", "--out", "x"], "cannot read"),
    (["run", str(CYLINDER), "--out", "x", "--set", "object.mass=-2"], "object.mass"),
    (["run", str(CYLINDER)], "--out"),
    (["fly"], "invalid choice"),
    (["run", str(CYLINDER), "--out", "x", "--preset", "bogus"], "--preset"),
    (["run", str(CYLINDER), "--out", "x", "--set", "object={shape: mesh, size: [], "
      "mesh: absent.obj}"], "object.mesh: no such file"),
])
def test_bad_input_exits_2_with_one_line(args, words, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "drake_gait.cli", *args], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and "Traceback" not in proc.stderr


def test_preset_is_laid_under_the_scenario_and_the_overrides(tmp_path):
    """--preset paper: the resolved scenario a run writes has the preset's values, and the
    --set values over them."""
    from drake_gait.scenario import load_scenario, preset_scenario

    out = tmp_path / "run"
    assert main(["run", str(CYLINDER), "--out", str(out), "--preset", "paper", "--no-recording",
                 "--set", "task.duration=0.05", "--set", "controller.gait_lp.sigma=0.003"]) == 0
    s = load_scenario(out / "scenario.yaml")
    paper = preset_scenario("paper").controller
    assert s.preset == "paper" and s.controller.gait_lp.sigma == 0.003
    assert s.controller.impedance == paper.impedance and s.controller.quality == paper.quality


def test_gait_metrics_come_from_the_logged_quality_rate():
    from drake_gait.metrics import compute_metrics

    n = 10
    t = np.linspace(0.0, 0.9, n)
    pose = np.tile([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], (n, 1))
    log = {"t": t, "object_pose": pose, "object_pose_desired": pose.copy(),
           "normal_force": np.ones((n, 4)),
           "breaking_finger": np.array([-1, 2, 2, 2, 2, -1, 0, 0, -1, -1]),
           "quality_rate": np.array([np.nan, 1e-3, 2e-3, -1e-4, 1e-3, np.nan, 1e-3, 0.0,
                                     np.nan, np.nan]),
           "quality_measured": np.zeros((n, 3))}
    m = compute_metrics(log, 0.0, lambda poses: poses[:, 2] + 0.05, 1.0, None, 0)
    assert m["gait_count"] == 2
    assert m["gait_quality_rate_positive"] == pytest.approx(4 / 6)
    assert m["max_yaw_rad"] == pytest.approx(0.0)


def _turning_object(x0):
    """20 samples over 1.9 s of an object at (x0, 0, 0) turning about z at 0.5 rad/s: t, the
    yaw ψ and the poses [x, y, z, qw, qx, qy, qz]."""
    t = np.linspace(0.0, 1.9, 20)
    psi = 0.5 * t
    pose = np.zeros((20, 7))
    pose[:, 0] = x0
    pose[:, 3], pose[:, 6] = np.cos(psi / 2), np.sin(psi / 2)
    return t, psi, pose


def test_relocation_slides_are_fingertip_azimuths_in_the_object_frame():
    """The object turns at 0.5 rad/s about z from (0.1, 0, 0); fingertip 2 stands still in W
    through its first gait (slides back by the turn), then turns with the object through its
    second (slides 0); a gait still running at the end is not counted."""
    from drake_gait.metrics import relocation_slides

    _, psi, pose = _turning_object(0.1)
    b = np.full(20, -1)
    b[2:7], b[9:14], b[17:] = 2, 2, 1

    def around(angle):  # points 4 cm from the object's axis at these world azimuths
        angle = np.broadcast_to(angle, (20,))
        return np.stack([0.1 + 0.04 * np.cos(angle), 0.04 * np.sin(angle), np.zeros(20)], 1)

    tips = np.zeros((20, 4, 3))
    tips[:, 2] = around(psi[2])
    tips[9:14, 2] = around(psi + 1.0)[9:14]
    # q is the sample's index, so that the "forward kinematics" reads the tips above.
    slides = relocation_slides(np.arange(20.0)[:, None], pose, b, lambda q: tips[int(q[0])])
    np.testing.assert_allclose(slides, [-(psi[6] - psi[2]), 0.0], atol=1e-12)


def test_fingertip_placement_is_azimuth_from_home_and_height_about_the_object():
    """Home fingertips on a cross about (5, 5, 0); the object at (0.1, 0, 0.01); finger k's
    tip 4 cm from the object's vertical at its home azimuth plus k·0.1 rad (finger 3 plus a
    turn that runs on past ±π, unwrapped) and 2k mm above the object's origin."""
    from drake_gait.metrics import fingertip_placement

    _, psi, pose = _turning_object(0.1)
    pose[:, 2] = 0.01
    home_azimuth = np.array([0.0, 0.5, 1.0, 1.5]) * np.pi
    home = np.stack([5 + np.cos(home_azimuth), 5 + np.sin(home_azimuth), np.zeros(4)], 1)
    offset = np.tile(0.1 * np.arange(4.0), (20, 1))
    offset[:, 3] += 4.0 * psi  # on to 4.1 rad past finger 3's home at 1.5π: past ±π
    angle = home_azimuth + offset
    tips = np.stack([0.1 + 0.04 * np.cos(angle), 0.04 * np.sin(angle),
                     np.tile(0.01 + 0.002 * np.arange(4.0), (20, 1))], 2)
    azimuth, height = fingertip_placement(np.arange(20.0)[:, None], pose,
                                          lambda q: tips[int(q[0])], home)
    np.testing.assert_allclose(azimuth, offset, atol=1e-12)
    np.testing.assert_allclose(height, np.tile(0.002 * np.arange(4.0), (20, 1)), atol=1e-12)


def test_report_tables_how_far_round_and_up_the_grasp_went_before_a_drop(hand):
    """The hand at mid-range (its home) above an object at the palm's axis, its origin 10 mm
    below the fingertips' height at first, 30 mm from 0.5 s, dropped at 1.0 s and far below
    after: the grasp never went round, and the highest fingertip is 30 mm above the origin."""
    from drake_gait.report import paper_table

    t, _, pose = _turning_object(0.0)
    z_home = hand.fingertip_positions_at(hand.q_mid)[:, 2].max()
    pose[:, 2] = np.where(t < 0.45, z_home - 0.01, z_home - 0.03)
    pose[10:, 2] = z_home - 0.2
    log = {"t": t, "object_pose": pose, "breaking_finger": np.full(20, -1),
           "q": np.tile(hand.q_mid, (20, 1))}
    metrics = {"max_position_error_m": 0.0, "max_orientation_error_rad": 0.0, "dropped": True,
               "drop_time_s": float(t[10]), "rotation_rad": None, "gait_count": 0}
    rows = {name: value for name, _, value in paper_table(metrics, log, hand)}
    assert rows["grasp carried round from the hand's home (mean of the fingertips)"] == \
        "0° at most (0.0 s), 0° at the end"
    assert rows["highest fingertip above the object's origin"].startswith("30 mm (finger ")
    assert rows["highest fingertip above the object's origin"].endswith(", 0.5 s)")


def test_report_tables_the_relocation_slides_against_the_pace(hand):
    """A still hand and an object turning under it at 0.5 rad/s: each of the two gaits slides
    back by what the object turned from its first sample to its last (0.4 s: 0.2 rad), and
    keeping pace asks four times the whole turn (0.95 rad) shared by the two."""
    from drake_gait.bench import BENCH_POSTURE
    from drake_gait.report import paper_table

    t, psi, pose = _turning_object(0.0)
    b = np.full(20, -1)
    b[2:7], b[9:14] = 2, 0
    log = {"t": t, "object_pose": pose, "breaking_finger": b, "q": np.tile(BENCH_POSTURE, (20, 1))}
    metrics = {"max_position_error_m": 0.0, "max_orientation_error_rad": 0.0, "dropped": False,
               "drop_time_s": None, "rotation_rad": psi[-1], "gait_count": 2,
               "gait_quality_rate_positive": 1.0,
               "measured_quality_gain": {"gaits": 2, "rose": 1, "median_delta": -2.5e-5}}
    rows = {name: value for name, _, value in paper_table(metrics, log, hand)}
    assert rows["measured Q over each relocation (end − start)"] == \
        "rose in 1 of 2 (median ΔQ -0.000025)"
    assert rows["mean relocation slide, object frame"] == f"{np.degrees(0.2):.0f}° back"
    assert rows["slide that keeps the grasp in place"] == f"{np.degrees(4 * 0.95 / 2):.0f}° back"


def test_longest_limit_hold_is_the_longest_stretch_a_holding_finger_sits_at_a_limit(hand):
    """Finger 1's J3 within 3° of its upper limit over samples 3-12 (0.9 s) but gaiting over
    6-7, finger 3's J1 at its lower limit over 10-18 (0.8 s): the longest is finger 3's; 4°
    from a limit is not at it; the report tables it (from a log without gaits)."""
    from drake_gait.bench import BENCH_POSTURE
    from drake_gait.metrics import longest_limit_hold
    from drake_gait.report import paper_table

    t = np.arange(20) * 0.1
    q = np.tile(BENCH_POSTURE, (20, 1))
    q[3:13, 5] = hand.q_max[5] - np.radians(2.0)
    q[10:19, 9] = hand.q_min[9] + np.radians(2.9)
    q[0:20, 0] = hand.q_min[0] + np.radians(4.0)
    b = np.full(20, -1)
    b[6:8] = 1
    assert longest_limit_hold(t, q, b, hand.q_min, hand.q_max) == pytest.approx((0.8, 3, 1.0, 1.8))
    b[10:19] = 3  # gaiting there: then finger 1's 0.4 s (samples 8-12) is the longest
    assert longest_limit_hold(t, q, b, hand.q_min, hand.q_max) == pytest.approx((0.4, 1, 0.8, 1.2))
    assert longest_limit_hold(t, np.tile(BENCH_POSTURE, (20, 1)), b, hand.q_min, hand.q_max) \
        is None
    metrics = {"max_position_error_m": 0.0, "max_orientation_error_rad": 0.0, "dropped": False,
               "drop_time_s": None, "rotation_rad": None, "gait_count": 0}
    log = {"t": t, "q": q, "breaking_finger": np.full(20, -1),
           "object_pose": _turning_object(0.0)[2]}
    rows = {name: value for name, _, value in paper_table(metrics, log, hand)}
    # With no gait at all, finger 1's whole stretch.
    assert rows["longest hold within 3° of a joint limit"] == "finger 1, 0.9 s (0.3–1.2 s)"


def test_report_rewrites_the_figures_and_tables_the_paper_against_the_run(short_run):
    out, *_ = short_run
    assert main(["report", str(out)]) == 0
    table = (out / "report.md").read_text()
    assert str(out.parent) not in table  # the report names its run, not where it lies
    metrics = json.loads((out / "metrics.json").read_text())
    assert "| max position error after the lift | 0.005 m (Fig. 7) | " \
           f"{metrics['max_position_error_m']:.4f} m |" in table
    for png in ("pose_error.png", "quality.png", "contact.png", "grasp.png"):
        assert (out / png).stat().st_size > 10_000
    # The run saved its resolved scenario, which loads back to the same task.
    from drake_gait.scenario import load_scenario

    assert load_scenario(out / "scenario.yaml").task.duration == pytest.approx(1.5)


def test_report_of_a_run_whose_scenario_no_longer_loads_still_reports(short_run, tmp_path,
                                                                      capsys):
    """A run written by another version (a key this one does not know, a log from before the
    tactile contacts and the measured quality were logged): the log still gives the figures
    and the table, and the warning names the key."""
    import shutil

    out = tmp_path / "run"
    shutil.copytree(short_run[0], out)
    log = dict(np.load(out / "log.npz"))
    del log["p_TC"], log["quality_measured"]
    np.savez_compressed(out / "log.npz", **log)
    text = (out / "scenario.yaml").read_text()
    (out / "scenario.yaml").write_text(text.replace("controller:\n", "controller:\n  retired: 1\n"))
    assert main(["report", str(out)]) == 0
    assert "controller.retired: unknown key" in capsys.readouterr().err
    assert (out / "report.md").stat().st_size > 0
    assert (out / "quality.png").stat().st_size > 10_000


def test_report_of_a_directory_without_a_run_is_bad_input(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "not a run" in capsys.readouterr().err


def test_a_waypoint_path_is_followed_and_drawn(tmp_path):
    # 2 mm sideways and 0.05 rad of roll by 2 s, back to the start's yaw: the path's figure is
    # drawn, and the object follows it within a millimetre.
    out = tmp_path / "path"
    assert main(["run", "cylinder", "--out", str(out), "--no-recording", "--set",
                 "task.duration=2.0", "--set",
                 "task.waypoints=[{time: 2.0, yaw: 0.1, position: [0.002, 0.0, 0.0], "
                 "roll: 0.05}]"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["max_position_error_m"] < 0.001
    log = np.load(out / "log.npz")
    assert log["object_pose"][-1, 0] - log["object_pose"][0, 0] == pytest.approx(0.002, abs=5e-4)
    assert (out / "motion.png").stat().st_size > 10_000
    assert "goals_reached" not in metrics
    # A rerun that draws no path figure removes the earlier one.
    assert main(["run", "cylinder", "--out", str(out), "--no-recording", "--force", "--set",
                 "task.duration=0.2"]) == 0
    assert not (out / "motion.png").exists()


def test_goals_are_reached_and_counted(tmp_path):
    out = tmp_path / "goals"
    assert main(["run", "cylinder", "--out", str(out), "--no-recording", "--set",
                 "task.duration=3.0", "--set", "task.goals=[0.3, 0.1]", "--set",
                 "task.goal_dwell=0.3"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    # 0.3 rad at 0.6 rad/s at most: 0.94 s of turn, 0.3 s of dwell; then back to 0.1 rad.
    assert metrics["goals_reached"] == 2
    assert 0.8 < metrics["goal_times_s"][0] < 1.6 < metrics["goal_times_s"][1] < 3.0
    assert not (out / "motion.png").exists()  # a turn about z only
