"""GraspQualityAnalyzer with FixValue on every input, stepped through its periodic update."""

import numpy as np
import pytest
from pydrake.math import RotationMatrix

from drake_gait import quality
from drake_gait.bench import BENCH_POSTURE
from drake_gait.hand import finger_slice
from drake_gait.scenario import ControllerConfig, QualityConfig
from drake_gait.systems.quality_analyzer import (
    FIRM_CONTACT_FORCE,
    GAIT,
    HOLD,
    RELEASE,
    GraspQualityAnalyzer,
)

# Above any Q this hand reaches (Q_o is a few 1e-3 m^2, Q_h <= 0): every tick "wants" a gait.
LOW_QUALITY = dict(threshold=1.0)
DELTA = QualityConfig().rate_stop
PERIOD = ControllerConfig().period


def _make(hand, p_TC, gaits=True, **config):
    """The analyzer and its context, every input fixed to a firm four-finger hold; ``config``
    changes the scenario's ``controller.quality``."""
    cfg = QualityConfig(**config)
    dut = GraspQualityAnalyzer(hand, cfg, PERIOD, gaits)
    context = dut.CreateDefaultContext()
    _set(
        dut,
        context,
        q=BENCH_POSTURE,
        in_contact=np.ones(4),
        normal_force=np.full(4, 1.5),
        p_TC=p_TC,
        quality_rate=np.nan,
    )
    return dut, context, cfg


def _set(dut, context, **inputs):
    for name, value in inputs.items():
        if name == "q":
            name, value = "hand_state", np.concatenate([value, np.zeros(12)])
        dut.GetInputPort(name).FixValue(context, np.atleast_1d(np.asarray(value, dtype=float)))


def _tick(dut, context, period):
    """The periodic update at the context's time, then time moves on by one period."""
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    context.SetTime(context.get_time() + period)


def _memory(context):
    """Every group of the discrete state, copied."""
    xd = context.get_discrete_state()
    return [xd.get_vector(i).CopyToVector() for i in range(xd.num_groups())]


def _out(dut, context, name):
    value = dut.GetOutputPort(name).Eval(context).copy()
    return value[0] if len(value) == 1 else value


def _run_until_mode(dut, context, cfg, mode, max_ticks=1000):
    """Ticks until the mode output is ``mode``; returns the time of the tick that switched."""
    for _ in range(max_ticks):
        t = context.get_time()
        _tick(dut, context, PERIOD)
        if _out(dut, context, "mode") == mode:
            return t
    raise AssertionError(f"mode {mode} never reached")


def test_outputs_come_from_state_only(hand, p_TC):
    dut, context, _ = _make(hand, p_TC)
    for i in range(dut.num_input_ports()):
        for j in range(dut.num_output_ports()):
            assert not dut.HasDirectFeedthrough(i, j)
    assert np.isnan(_out(dut, context, "quality")).all()  # no tick yet
    assert _out(dut, context, "breaking_finger") == -1 and _out(dut, context, "mode") == HOLD


def test_quality_matches_the_quality_module(hand, p_TC):
    dut, context, cfg = _make(hand, p_TC)
    _tick(dut, context, PERIOD)

    q = BENCH_POSTURE
    hand.update(q)
    p_WC = np.array([hand.X_WT(k) @ p_TC[3 * k : 3 * k + 3] for k in range(4)])
    k = quality.choose_breaking_finger(
        q.reshape(4, 3), hand.q_min.reshape(4, 3), hand.q_max.reshape(4, 3), p_WC, cfg.w1, cfg.w2,
        max_normal_gap=0.0)
    Q_h = quality.hand_manipulability(q, hand.q_min, hand.q_max)
    Q_o = quality.object_grasp_quality(np.delete(p_WC, k, axis=0), p_WC[k])
    expected = [Q_h, Q_o, quality.overall_quality(Q_o, Q_h, cfg.w1, cfg.w2)]
    np.testing.assert_allclose(_out(dut, context, "quality"), expected, rtol=1e-12)
    # The four contacts make a square about the cylinder's axis: its doubled area is 4 r^2.
    r = np.linalg.norm(p_WC[:, :2], axis=1)
    assert Q_o == pytest.approx(4 * r.mean() ** 2, rel=1e-9)
    # The paper's default threshold (0) is below this grasp's Q: no gait.
    assert _out(dut, context, "mode") == HOLD


def test_contact_points_of_a_finger_out_of_contact_is_its_sphere_centre(hand, p_TC):
    hand.update(BENCH_POSTURE)
    p_W, n_W = hand.contact_points(p_TC, np.array([1.0, 0.0, 1.0, 1.0]))
    p_WC = np.array([hand.X_WT(k) @ p_TC[3 * k : 3 * k + 3] for k in range(4)])
    np.testing.assert_allclose(p_W[[0, 2, 3]], p_WC[[0, 2, 3]], atol=1e-15)
    np.testing.assert_array_equal(p_W[1], hand.fingertip_positions()[1])
    np.testing.assert_allclose(n_W, (p_WC - hand.fingertip_positions()) / 0.01, atol=1e-12)
    p_W[0] = n_W[0] = 0.0  # copies the caller may change
    np.testing.assert_allclose(hand.contact_points(p_TC, np.ones(4))[0][0], p_WC[0], atol=1e-15)


def test_a_gaiting_finger_in_the_air_counts_at_its_sphere_centre(hand, p_TC):
    dut, context, cfg = _make(hand, p_TC, **LOW_QUALITY)
    _run_until_mode(dut, context, cfg, GAIT)
    k = int(_out(dut, context, "breaking_finger"))
    in_contact = np.ones(4)
    in_contact[k] = 0.0
    _set(dut, context, in_contact=in_contact, quality_rate=1.0)
    _tick(dut, context, PERIOD)
    hand.update(BENCH_POSTURE)
    p_WC = np.array([hand.X_WT(i) @ p_TC[3 * i : 3 * i + 3] for i in range(4)])
    Q_o = quality.object_grasp_quality(np.delete(p_WC, k, axis=0), hand.fingertip_positions()[k])
    assert _out(dut, context, "quality")[1] == pytest.approx(Q_o, rel=1e-12)
    assert _out(dut, context, "mode") == GAIT and _out(dut, context, "breaking_finger") == k


def test_starts_a_gait_when_quality_is_low_but_not_before_min_hold_time(hand, p_TC):
    dut, context, cfg = _make(hand, p_TC, **LOW_QUALITY, release_time=0.0)
    t_start = _run_until_mode(dut, context, cfg, GAIT)
    assert t_start == pytest.approx(cfg.min_hold_time)
    hand.update(BENCH_POSTURE)
    p_WC = np.array([hand.X_WT(k) @ p_TC[3 * k : 3 * k + 3] for k in range(4)])
    chosen = quality.choose_breaking_finger(
        BENCH_POSTURE.reshape(4, 3), hand.q_min.reshape(4, 3), hand.q_max.reshape(4, 3), p_WC,
        cfg.w1, cfg.w2, max_normal_gap=0.0)
    assert _out(dut, context, "breaking_finger") == chosen


@pytest.mark.parametrize("margin, starts", [(1e-6, True), (-1e-6, False), (None, False)],
                         ids=["Q_h_below", "Q_h_above", "paper_rule"])
def test_a_hand_short_of_range_starts_a_gait_whatever_Q(hand, p_TC, margin, starts):
    # Q stays above δ_Q (-1: Q_o > 0 and this posture's Q_h is -0.046), so only Q_h can start
    # the gait: when it is below −hand_threshold.
    Q_h = quality.hand_manipulability(BENCH_POSTURE, hand.q_min, hand.q_max)
    hand_threshold = 0.0 if margin is None else -(Q_h + margin)  # 0: the paper's rule
    dut, context, cfg = _make(hand, p_TC, threshold=-1.0, hand_threshold=hand_threshold)
    for _ in range(round(2 * cfg.min_hold_time / PERIOD)):
        _tick(dut, context, PERIOD)
    assert _out(dut, context, "quality")[0] == pytest.approx(Q_h, rel=1e-12)
    assert (_out(dut, context, "mode") != HOLD) == starts


@pytest.mark.parametrize(
    "case",
    [
        dict(gaits=False),
        dict(in_contact=[1, 1, 0, 1], normal_force=[1.5, 1.5, 0.0, 1.5]),
        dict(normal_force=[1.5, 1.5, 0.1, 1.5]),  # touching, but not firmly
    ],
    ids=["gaits_disabled", "finger_out_of_contact", "finger_not_firm"],
)
def test_no_start_without_gaits_or_a_firm_four_finger_grasp(hand, p_TC, case):
    case = dict(case)
    gaits = case.pop("gaits", True)
    dut, context, cfg = _make(hand, p_TC, gaits=gaits, **LOW_QUALITY)
    _set(dut, context, **case)
    for _ in range(round(2 * cfg.min_hold_time / PERIOD)):
        _tick(dut, context, PERIOD)
        assert _out(dut, context, "mode") == HOLD
        assert _out(dut, context, "breaking_finger") == -1
    assert np.isfinite(_out(dut, context, "quality")).all()  # quality is still analysed


def _posture_choosing_another(hand, p_TC, finger):
    """A posture near BENCH_POSTURE where choose_breaking_finger does not pick ``finger``."""
    for other in range(4):
        for end in (hand.q_max, hand.q_min):
            q = BENCH_POSTURE.copy()
            s = finger_slice(other)
            q[s] = end[s] + np.sign(hand.q_mid[s] - end[s]) * 0.01
            hand.update(q)
            p_WC = np.array([hand.X_WT(k) @ p_TC[3 * k : 3 * k + 3] for k in range(4)])
            fresh = quality.choose_breaking_finger(
                q.reshape(4, 3), hand.q_min.reshape(4, 3), hand.q_max.reshape(4, 3), p_WC,
                QualityConfig().w1, QualityConfig().w2, max_normal_gap=0.0)
            if fresh != finger:
                return q, p_WC
    raise AssertionError(f"no nearby posture makes a finger other than {finger} preferable")


def test_the_gaiting_finger_continues(hand, p_TC):
    dut, context, cfg = _make(hand, p_TC, **LOW_QUALITY)
    _run_until_mode(dut, context, cfg, GAIT)
    gaiting = int(_out(dut, context, "breaking_finger"))
    # Push another finger next to a joint limit, so that a fresh choice would pick another.
    q, p_WC = _posture_choosing_another(hand, p_TC, gaiting)
    _set(dut, context, q=q, quality_rate=1.0)
    for _ in range(20):
        _tick(dut, context, PERIOD)
        assert _out(dut, context, "breaking_finger") == gaiting
    # ... and Q_o is that of the gaiting finger as the free one.
    Q_o = quality.object_grasp_quality(np.delete(p_WC, gaiting, axis=0), p_WC[gaiting])
    assert _out(dut, context, "quality")[1] == pytest.approx(Q_o, rel=1e-12)


@pytest.mark.parametrize("rest", [0, 1, 3])
def test_the_rest_rule_keeps_recent_fingers_from_gaiting_again(hand, p_TC, rest):
    """The posture stays the same, so the paper's rule (rest 0) picks the same finger every
    gait; with ``gait_rest`` = n the last n gaits' fingers are skipped."""
    dut, context, cfg = _make(hand, p_TC, gait_rest=rest, **LOW_QUALITY)
    fingers = []
    for _ in range(6):
        _run_until_mode(dut, context, cfg, GAIT)
        fingers.append(int(_out(dut, context, "breaking_finger")))
        _set(dut, context, quality_rate=0.0)
        _run_until_mode(dut, context, cfg, HOLD)
    if rest == 0:
        assert len(set(fingers)) == 1
    else:
        for i in range(rest, len(fingers)):
            assert fingers[i] not in fingers[i - rest : i]
    if rest == 3:
        assert sorted(fingers[:4]) == [0, 1, 2, 3]  # a round robin


def test_max_normal_gap_passes_over_a_finger_whose_partners_cannot_squeeze(hand, p_TC):
    # Finger 0's tactile reading turned 30° about z: its normal now leans towards finger 1, and
    # without finger 3 the other three normals leave a 210° gap (the symmetric grasp: 180°).
    hand.update(BENCH_POSTURE)
    R_WT = hand.X_WT(0).rotation()
    p_TC = p_TC.copy()
    p_TC[:3] = R_WT.inverse() @ (RotationMatrix.MakeZRotation(np.radians(30)) @ (R_WT @ p_TC[:3]))
    p_W, n_W = hand.contact_points(p_TC, np.ones(4))
    assert quality.normal_gap(p_W[:3], n_W[:3]) == pytest.approx(np.radians(210), abs=1e-6)
    chosen = {}
    for gap in (0.0, 3.4):
        dut, context, cfg = _make(hand, p_TC, max_normal_gap=gap, **LOW_QUALITY)
        _run_until_mode(dut, context, cfg, GAIT)
        chosen[gap] = int(_out(dut, context, "breaking_finger"))
    assert chosen[0.0] == 3  # §3's rule
    q = BENCH_POSTURE.reshape(4, 3)
    expected = quality.choose_breaking_finger(
        q, hand.q_min.reshape(4, 3), hand.q_max.reshape(4, 3), p_W, cfg.w1, cfg.w2,
        max_normal_gap=3.4, n_W=n_W)
    assert chosen[3.4] == expected != 3


@pytest.mark.parametrize("rate", [0.0, DELTA / 2, np.nan], ids=["zero", "below_delta", "nan"])
def test_stops_when_rate_is_small_and_finger_back_after_min_gait_time(hand, p_TC, rate):
    dut, context, cfg = _make(hand, p_TC, **LOW_QUALITY)
    t_start = _run_until_mode(dut, context, cfg, GAIT)
    _set(dut, context, quality_rate=rate)
    t_stop = _run_until_mode(dut, context, cfg, HOLD)
    assert t_stop - t_start == pytest.approx(cfg.min_gait_time)
    assert _out(dut, context, "breaking_finger") == -1


def test_a_firm_contact_below_the_gait_force_ends_the_gait(hand, p_TC):
    """(9)'s force term is proportional, so the fingertip settles below f_des: a firm contact
    (as for a gait's start) brings the finger back, half of f_des is not needed."""
    dut, context, cfg = _make(hand, p_TC, **LOW_QUALITY)
    t_start = _run_until_mode(dut, context, cfg, GAIT)
    k = int(_out(dut, context, "breaking_finger"))
    f_n = np.full(4, 1.5)
    f_n[k] = 0.25
    assert FIRM_CONTACT_FORCE < f_n[k] < ControllerConfig().gait_law.normal_force / 2
    _set(dut, context, quality_rate=0.0, normal_force=f_n)
    t_stop = _run_until_mode(dut, context, cfg, HOLD)
    assert t_stop - t_start == pytest.approx(cfg.min_gait_time)


@pytest.mark.parametrize(
    "case",
    [
        dict(quality_rate=10 * DELTA),
        dict(quality_rate=0.0, normal_force=[1.5, 1.5, 1.5, 1.5], in_contact=[0, 0, 0, 0]),
        dict(quality_rate=0.0, normal_force=np.full(4, 0.15)),  # < FIRM_CONTACT_FORCE
    ],
    ids=["still_improving", "finger_in_the_air", "finger_touching_lightly"],
)
def test_no_stop_while_improving_or_before_the_finger_is_back(hand, p_TC, case):
    dut, context, cfg = _make(hand, p_TC, **LOW_QUALITY)
    _run_until_mode(dut, context, cfg, GAIT)
    _set(dut, context, **case)
    for _ in range(round(3 * cfg.min_gait_time / PERIOD)):
        _tick(dut, context, PERIOD)
        assert _out(dut, context, "mode") == GAIT


def test_no_chatter_when_rate_hovers_around_delta(hand, p_TC):
    """Q̇ flipping across δ every tick never ends a gait early: Q̇ < δ must last a whole
    stop_window, so the gait runs to max_gait_time, and the holds last min_hold_time."""
    dut, context, cfg = _make(hand, p_TC, **LOW_QUALITY)
    modes, times = [], []
    for i in range(round(3 * cfg.max_gait_time / PERIOD)):
        # Q stays below δ_Q throughout; Q̇ flips across δ every tick.
        _set(dut, context, quality_rate=DELTA * (0.5 if i % 2 else 2.0))
        times.append(context.get_time())
        _tick(dut, context, PERIOD)
        modes.append(_out(dut, context, "mode"))
    modes = np.array(modes)
    switches = np.flatnonzero(np.diff(modes)) + 1
    assert len(switches) >= 3  # it does gait, repeatedly
    segment_starts = np.r_[0, switches]
    for begin, end in zip(segment_starts[:-1], segment_starts[1:]):
        dwell = times[end] - times[begin]
        min_dwell = {GAIT: cfg.max_gait_time, HOLD: cfg.min_hold_time,
                     RELEASE: cfg.release_time}[modes[begin]]
        assert dwell >= min_dwell - 1e-9, (modes[begin], times[begin], dwell)


def test_release_hands_the_load_over_before_the_gait(hand, p_TC):
    """With release_time > 0 the chosen finger first holds on for release_time with I_b = −1
    while its share of the load falls linearly from 1 to 0; then its gait starts."""
    dut, context, cfg = _make(hand, p_TC, **LOW_QUALITY)
    assert cfg.release_time > 0.0
    t_release = _run_until_mode(dut, context, cfg, RELEASE)
    assert t_release == pytest.approx(cfg.min_hold_time)
    k, share = _out(dut, context, "release")
    assert share == 1.0 and _out(dut, context, "breaking_finger") == -1
    shares = [share]
    while _out(dut, context, "mode") == RELEASE:
        t = context.get_time()
        _tick(dut, context, PERIOD)
        assert _out(dut, context, "breaking_finger") in (-1, k)
        if _out(dut, context, "mode") == RELEASE:
            shares.append(_out(dut, context, "release")[1])
            assert shares[-1] == pytest.approx(1.0 - (t - t_release) / cfg.release_time)
    assert t - t_release == pytest.approx(cfg.release_time)
    assert np.all(np.diff(shares) < 0.0) and shares[-1] < 2 * PERIOD / cfg.release_time
    assert _out(dut, context, "mode") == GAIT and _out(dut, context, "breaking_finger") == k
    np.testing.assert_array_equal(_out(dut, context, "release"), [-1.0, 0.0])


def test_a_sustained_small_rate_ends_the_gait_after_stop_window(hand, p_TC):
    dut, context, cfg = _make(hand, p_TC, **LOW_QUALITY, min_gait_time=0.02, stop_window=0.1)
    _set(dut, context, quality_rate=10 * DELTA)
    t_start = _run_until_mode(dut, context, cfg, GAIT)
    for _ in range(round(0.3 / PERIOD)):  # still gaining: no stop
        _tick(dut, context, PERIOD)
    assert _out(dut, context, "mode") == GAIT
    t_small = context.get_time()
    _set(dut, context, quality_rate=0.1 * DELTA)
    t_stop = _run_until_mode(dut, context, cfg, HOLD)
    assert t_stop - t_small == pytest.approx(cfg.stop_window, abs=1.5 * PERIOD)
    assert t_small - t_start < cfg.max_gait_time


def test_a_rate_fallen_to_a_small_fraction_of_the_gaits_peak_ends_it(hand, p_TC):
    """Q̇ far above δ but below rate_stop_fraction of the gait's own peak for a whole
    stop_window ends the gait; above that fraction it does not; each gait has its own peak."""
    dut, context, cfg = _make(hand, p_TC, **LOW_QUALITY, min_gait_time=0.02, stop_window=0.1)
    peak = 1000 * DELTA
    fraction = cfg.rate_stop_fraction
    assert fraction > 0.0 and fraction * peak > 10 * DELTA

    def gait(rates):
        """Ticks into a gait (or on in the running one) with ``rates``, a list of (Q̇,
        seconds); returns the time the gait ended, None if it still runs."""
        _run_until_mode(dut, context, cfg, GAIT)
        for rate, seconds in rates:
            _set(dut, context, quality_rate=rate)
            for _ in range(round(seconds / PERIOD)):
                _tick(dut, context, PERIOD)
                if _out(dut, context, "mode") != GAIT:
                    return context.get_time()
        return None

    # Above the fraction of the peak: the gait goes on.
    assert gait([(peak, 0.1), (1.5 * fraction * peak, 0.5)]) is None
    # Below it for stop_window: the gait ends, stop_window after the fall.
    t_fall = context.get_time()
    t_end = gait([(0.5 * fraction * peak, 1.0)])
    assert t_end - t_fall == pytest.approx(cfg.stop_window, abs=2.5 * PERIOD)
    # The next gait's peak is its own: the same small Q̇ is its peak and does not end it.
    _set(dut, context, quality_rate=0.5 * fraction * peak)
    assert gait([(0.5 * fraction * peak, 0.5)]) is None


@pytest.mark.parametrize(
    "bad",
    [
        dict(p_TC=np.full(12, np.nan)),
        dict(q=np.full(12, np.inf)),
        dict(normal_force=[1.5, np.nan, 1.5, 1.5]),
        dict(quality_rate=np.inf),
    ],
    ids=["p_TC_nan", "q_inf", "force_nan", "rate_inf"],
)
def test_non_finite_input_keeps_state_and_counts_a_fault(hand, p_TC, bad):
    dut, context, cfg = _make(hand, p_TC, **LOW_QUALITY)
    _run_until_mode(dut, context, cfg, GAIT)
    before = _memory(context)
    outputs = {name: _out(dut, context, name) for name in ("breaking_finger", "mode", "quality")}
    _set(dut, context, **bad)
    for _ in range(round(2 * cfg.min_gait_time / PERIOD)):
        _tick(dut, context, PERIOD)
    for name, value in outputs.items():
        np.testing.assert_array_equal(_out(dut, context, name), value)
    # Only the fault counter moved: every other group of the state is as it was.
    after = _memory(context)
    changed = [i for i, (b, a) in enumerate(zip(before, after)) if not np.array_equal(b, a)]
    assert len(changed) == 1 and after[changed[0]][0] == _out(dut, context, "faults")
    assert _out(dut, context, "faults") == round(2 * cfg.min_gait_time / PERIOD)
