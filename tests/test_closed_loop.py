"""Short closed-loop runs of the whole diagram (docs/design.md §1), each judged from its logged
simulation: the manipulation controller's integral term and push recovery (without gaits), and
one finger gait from its start to the finger re-joining the grasp."""

import math

import numpy as np
import pytest

from drake_gait import SCENARIOS_DIR
from drake_gait.hand import HandModel
from drake_gait.metrics import (
    finished_gait_windows,
    orientation_error,
    position_error,
    relocation_slides,
    unwrapped_yaw,
)
from drake_gait.run import run_scenario
from drake_gait.scenario import ControllerConfig, load_scenario

CONFIG = ControllerConfig()


def _run(tmp_path, scenario, overrides):
    scenario = load_scenario(SCENARIOS_DIR / scenario, overrides)
    metrics, code = run_scenario(scenario, tmp_path, record=False, progress=None)
    assert code == 0 and not metrics["dropped"]
    return dict(np.load(tmp_path / "log.npz"))


def _height_error(log, t0):
    """|z − z_des| (m) over the samples from t0 on."""
    late = log["t"] >= t0
    return np.abs(log["object_pose"][late, 2] - log["object_pose_desired"][late, 2])


# 25 % heavier than the controller believes (the paper's Fig. 9), held without gaits for 3 s
# after the 1 s lift.
HEAVY = ["controller.gaits=false", "object.mass=0.625", "controller.object_mass=0.5",
         "task.duration=4.0"]


def test_integral_term_removes_the_height_error_of_a_mass_error_within_3_s(tmp_path):
    """The steady-state height error that the wrong weight feed-forward leaves (0.125 kg·g over
    K^d, 2 mm) is removed by the integral term of (11) within 3 s of the lift; without the
    integral term it stays."""
    with_integral = _run(tmp_path / "I", "cylinder.yaml", HEAVY)
    assert _height_error(with_integral, 3.9).max() < 1e-3
    torque_rows = ", ".join(map(str, CONFIG.impedance.I[3:]))
    without = _run(tmp_path / "no_I", "cylinder.yaml",
                   [*HEAVY, f"controller.impedance.I=[0, 0, 0, {torque_rows}]"])
    assert _height_error(without, 3.9).min() > 0.75 * 0.125 * 9.81 / CONFIG.impedance.K[2]


def test_a_2_n_push_for_5_s_is_resisted_and_undone(tmp_path):
    """A 2 N horizontal push on the held object for 5 s moves it off its desired position,
    the integral term of (11) takes the push over (within 2 mm before the push ends), and once
    that integral has unwound, 2.8 s after the push, the object is back within 2 mm. No gaits
    and no turn: this is the position loop alone."""
    log = _run(tmp_path, "cylinder.yaml", [
        "controller.gaits=false", "task.yaw_rate=0", "task.duration=9.2",
        "disturbance=[{start: 1.2, end: 6.2, force: [2.0, 0.0, 0.0]}]"])
    error = position_error(log["object_pose"], log["object_pose_desired"])
    t = log["t"]
    moved = 0.75 * 2.0 / CONFIG.impedance.K[0]  # most of the push over K^d (2.5 mm)
    assert error[(t >= 1.2) & (t < 6.2)].max() > moved  # the push did move it
    assert error[(t >= 5.7) & (t < 6.2)].max() < 2e-3
    assert error[(t >= 6.2) & (t < 7.0)].max() > moved  # and so did its end
    assert error[t >= 9.0].max() < 2e-3


def test_a_push_of_twice_a_light_objects_weight_barely_tilts_it(tmp_path):
    """A 5 N push on an object 50 % lighter than the controller believes (0.25 kg: twice its
    weight), held without gaits. Until the impedance of (11) answers, the squeeze margin
    (``force_qp.min_normal_force``) alone holds the contacts by friction: with 1.5 N the object
    tilts 0.013 rad, with 1 N the fingers slip and it tilts 0.031 rad (measured)."""
    log = _run(tmp_path, "cylinder.yaml", [
        "controller.gaits=false", "task.yaw_rate=0", "task.duration=3.6", "object.mass=0.25",
        "controller.object_mass=0.5", "disturbance=[{start: 2.5, end: 3.6, force: [0, -5, 0]}]"])
    pushed = log["t"] >= 2.5
    pose, desired = log["object_pose"][pushed], log["object_pose_desired"][pushed]
    assert position_error(pose, desired).max() > 4e-3  # the push did move it
    assert orientation_error(pose, desired).max() < 0.02


def test_a_turn_the_hand_cannot_follow_stalls_and_stays(tmp_path):
    """Without gaits the hand turns the cylinder until its fingers run out of reach, then holds
    it there while the command runs on (at 0.6 rad/s, so that it laps the object within the
    test): no flutter when the lag passes ~2.5 rad, where the log map's tilt error would turn
    sideways, and no turning back when it passes π."""
    log = _run(tmp_path, "cylinder.yaml", [
        "controller.gaits=false", "task.yaw_rate=0.6", "task.duration=11.0"])
    t, yaw = log["t"], unwrapped_yaw(log["object_pose"])
    stalled = t >= 6.5  # settled off its peak at 4 s; the lag is 1.9 rad, π at ~8.4 s
    assert 1.2 < yaw[stalled][0] < 2.4
    assert np.ptp(yaw[stalled]) < 0.1
    assert _height_error(log, 6.5).max() < 5e-3
    assert np.abs(log["v"][stalled]).max() < 0.1  # rad/s: the joints are still


def test_a_relocation_does_not_stall_a_large_objects_turn(tmp_path):
    """The large cylinder (r 4.5 cm, 0.8 kg believed 0.5) through its first gait (~1.9–2.3 s):
    the turn meets a resistance the force QP does not model (the torsional friction of the
    fingertips' contact patches, the gaiting one sliding against it), which the yaw row's
    integral of (11) carries. With §6.2's yaw I^d the proportional term alone could not, and
    the yaw lagged 0.047 rad; with the default, 0.013 (measured)."""
    log = _run(tmp_path, "cylinder_large.yaml", ["task.duration=3.0"])
    assert finished_gait_windows(log["breaking_finger"]), "no relocation finished in 3 s"
    lifted = log["t"] >= 1.0
    error = orientation_error(log["object_pose"][lifted], log["object_pose_desired"][lifted])
    assert error.max() < 0.025


@pytest.fixture(scope="module")
def gait_run(tmp_path_factory):
    """The paper's cylinder with gaits, long enough for the first relocation to finish."""
    return _run(tmp_path_factory.mktemp("gait"), "cylinder.yaml", ["task.duration=3.5"])


def test_a_gait_starts_when_the_grasp_quality_falls(gait_run):
    """The first gait starts once the hand has turned the object far enough that its joints
    leave mid-range and Q falls below δ_Q (§3), not during the lift."""
    log = gait_run
    windows = finished_gait_windows(log["breaking_finger"])
    assert windows, "no relocation finished in 3.5 s"
    start = windows[0][0]
    Q_h, Q = log["quality"][:, 0], log["quality"][:, 2]
    assert log["t"][start] > 1.0
    assert Q[start - 1] < CONFIG.quality.threshold
    lifted = np.searchsorted(log["t"], 1.0)
    assert Q_h[start] < Q_h[lifted]  # the joints moved towards their limits


def test_the_free_finger_slides_back_in_light_contact_while_three_hold(gait_run):
    """Through the gait the free fingertip keeps a light normal force (f_des of (9)), the other
    three keep theirs, the LP's Q̇ is positive, and the fingertip slides back, against the
    turn, relative to the object."""
    log = gait_run
    start, end, k = finished_gait_windows(log["breaking_finger"])[0]
    f = log["normal_force"][start : end + 1]
    others = [i for i in range(4) if i != k]
    assert np.median(f[:, k]) < 2 * CONFIG.gait_law.normal_force
    assert np.mean(f[:, k] > 0.0) > 0.9  # on the surface, not lifted off it
    assert f[:, others].min() > 0.5
    # The paper's Fig. 8, up to the gait's end: a gait ends once Q̇ has stayed below its stop
    # threshold for stop_window, so those last samples are below it by construction (2 of the
    # first gait's 33 with the lead limited to 0.5 rad, both Q̇ < 0 as the finger brakes).
    window = math.ceil(CONFIG.quality.stop_window / (log["t"][1] - log["t"][0]) - 1e-9)
    assert np.mean(log["quality_rate"][start : end + 1 - window] > 0.0) > 0.95
    slide = relocation_slides(log["q"], log["object_pose"], log["breaking_finger"],
                              HandModel().fingertip_positions_at)[0]
    assert slide < -np.radians(10.0)


def test_a_relocation_is_over_within_half_a_second(gait_run):
    """The first relocation takes under 0.5 s (measured 0.37 s; 0.61 s with σ 0.008 and a
    0.05 m/s² clearance braking): the pace that keeps the holders off their joint limits at
    0.3 rad/s (``GaitLpConfig.sigma``)."""
    start, end, _ = finished_gait_windows(gait_run["breaking_finger"])[0]
    assert gait_run["t"][end] - gait_run["t"][start] < 0.5


def test_the_quality_measured_from_the_log_is_what_the_analyzer_saw(gait_run):
    """Q recomputed from the logged q and tactile readings matches the analyzer's own Q, which
    it computed from the same encoders and sensors a tick earlier, on nearly every sample (a
    gaiting fingertip grazing the tactile threshold between the two may flip its contact)."""
    log = gait_run
    measured, logged = log["quality_measured"][:, 2], log["quality"][:, 2]
    seen = np.isfinite(logged)
    assert np.isfinite(measured).all()
    assert np.mean(np.abs(measured - logged)[seen] < 1e-5) > 0.95


def test_the_finger_rejoins_the_grasp_after_its_gait(gait_run):
    """After the gait ends all four hold again: the relocated finger takes load within 0.1 s,
    and the object was never dropped."""
    log = gait_run
    _, end, k = finished_gait_windows(log["breaking_finger"])[0]
    t = log["t"]
    after = (t > t[end]) & (t <= t[end] + 0.1)
    assert (log["breaking_finger"][after] == -1).all()
    assert log["normal_force"][after, k].max() > 1.0
