"""Tests of drake_gait.gait_lp: LP (8) against scipy's linprog, failures, warm ticks."""

import numpy as np
import pytest
from scipy.optimize import linprog

from drake_gait.gait_lp import GaitLp, GaitLpSolution

CONSTRAINT_TOL = 1e-9


def paper_bounds(**changes) -> dict:
    """LP (8)'s bounds as §6.2 has them (|q̇| <= 1 rad/s, σ 0.002, no brake), with ``changes``."""
    return {"qdot_min": -1.0, "qdot_max": 1.0, "sigma": 0.002, "sigma_brake": 0.0, **changes}


def _box(qdot_prev, qdot_min, qdot_max, sigma):
    return np.maximum(qdot_min, qdot_prev - sigma), np.minimum(qdot_max, qdot_prev + sigma)


def _reference(g, a, qdot_prev, qdot_min, qdot_max, sigma):
    """linprog's optimum of (8), or None when it finds (8) infeasible."""
    lb, ub = _box(qdot_prev, qdot_min, qdot_max, sigma)
    if np.any(lb > ub):
        return None
    res = linprog(-g, A_eq=a[None, :], b_eq=[0.0], bounds=list(zip(lb, ub)), method="highs")
    assert res.status in (0, 2), res.message
    return -res.fun if res.status == 0 else None


def _assert_constraints_hold(sol, a, qdot_prev, qdot_min, qdot_max, sigma):
    qdot = sol.qdot_des
    assert np.all(qdot >= qdot_min - CONSTRAINT_TOL) and np.all(qdot <= qdot_max + CONSTRAINT_TOL)
    assert abs(a @ qdot) <= CONSTRAINT_TOL * max(1.0, np.linalg.norm(a))
    assert np.max(np.abs(qdot - qdot_prev)) <= sigma + CONSTRAINT_TOL


def _random_instance(rng):
    g = rng.normal(size=3)
    a = rng.normal(size=3)
    a_hat = a / np.linalg.norm(a)
    qdot_prev = rng.uniform(-0.9, 0.9, 3)
    # Mostly near the hyperplane, as after a previous tick; sometimes far off it.
    qdot_prev -= a_hat * (a_hat @ qdot_prev) * rng.choice([1.0, 0.999, 0.99, 0.0])
    qdot_min, qdot_max = -rng.uniform(0.5, 1.0, 3), rng.uniform(0.5, 1.0, 3)
    sigma = rng.choice([0.002, 0.05, 0.3, 3.0])
    return g, a, qdot_prev, qdot_min, qdot_max, sigma


def test_optimum_and_constraints_match_linprog_on_random_instances():
    rng = np.random.default_rng(0)
    lp = GaitLp()
    compared = infeasible = 0
    for _ in range(400):
        g, a, qdot_prev, qdot_min, qdot_max, sigma = _random_instance(rng)
        sol = lp.solve(g, a, qdot_prev, qdot_min, qdot_max, sigma, sigma_brake=0.0)
        best = _reference(g, a, qdot_prev, qdot_min, qdot_max, sigma)
        if best is None:
            assert not sol.success
            infeasible += 1
            continue
        assert sol.success
        assert sol.quality_rate == pytest.approx(best, abs=1e-7)
        assert sol.quality_rate == pytest.approx(g @ sol.qdot_des, abs=1e-15)
        _assert_constraints_hold(sol, a, qdot_prev, qdot_min, qdot_max, sigma)
        compared += 1
    assert compared >= 200
    assert infeasible > 0
    assert lp.failures == infeasible


def test_solution_does_not_depend_on_the_scale_of_g_or_a():
    """Eq. (7) gives |g| ~ 1e-3 and smaller; solver tolerances must not decide the vertex."""
    rng = np.random.default_rng(1)
    lp = GaitLp()
    for _ in range(100):
        g, a, qdot_prev, qdot_min, qdot_max, sigma = _random_instance(rng)
        unit = lp.solve(g, a, qdot_prev, qdot_min, qdot_max, sigma, sigma_brake=0.0)
        small = lp.solve(1e-7 * g, 1e-6 * a, qdot_prev, qdot_min, qdot_max, sigma, sigma_brake=0.0)
        assert small.success == unit.success
        if unit.success:
            assert small.quality_rate == pytest.approx(
                1e-7 * unit.quality_rate, rel=1e-9, abs=1e-18
            )
            _assert_constraints_hold(small, a, qdot_prev, qdot_min, qdot_max, sigma)


def test_g_nearly_normal_to_the_hyperplane_still_optimal():
    lp = GaitLp()
    a = np.array([0.3, -0.5, 0.8])
    tangent = np.cross(a, [1.0, 0.0, 0.0])
    g = 1e3 * a + 1e-6 * tangent  # only the tiny tangent part matters on the hyperplane
    qdot_prev = np.zeros(3)
    sol = lp.solve(g, a, qdot_prev, **paper_bounds(sigma=0.5))
    assert sol.success
    best = _reference(tangent, a, qdot_prev, -1.0, 1.0, 0.5)
    assert tangent @ sol.qdot_des == pytest.approx(best, rel=1e-9)


def test_hyperplane_missing_the_box_fails_and_keeps_previous():
    lp = GaitLp()
    g, a = np.array([1.0, -2.0, 0.5]), np.ones(3)
    qdot_prev = np.array([0.5, 0.5, 0.5])  # a . qdot >= 1.494 on the sigma box
    sol = lp.solve(g, a, qdot_prev, **paper_bounds())
    assert isinstance(sol, GaitLpSolution)
    assert not sol.success
    np.testing.assert_array_equal(sol.qdot_des, qdot_prev)
    assert sol.quality_rate == pytest.approx(g @ qdot_prev, abs=1e-15)
    assert lp.failures == 1
    sol.qdot_des[0] = 7.0  # a copy: the caller's array is not aliased
    assert qdot_prev[0] == 0.5


@pytest.mark.parametrize("gap", [1e-8, -1e-8])
def test_hyperplane_grazing_the_box_is_decided_exactly(gap):
    """A miss smaller than CLP's primal tolerance (1e-7) is still a failure, not a violation."""
    lp = GaitLp()
    a = np.array([0.0, 0.0, 1.0])  # the hyperplane qdot_2 = 0
    qdot_prev = np.array([0.1, 0.2, 0.002 + gap])  # box in qdot_2: [gap, 0.004 + gap]
    sol = lp.solve(np.array([1.0, 1.0, 1.0]), a, qdot_prev, **paper_bounds())
    if gap > 0:
        assert not sol.success
        np.testing.assert_array_equal(sol.qdot_des, qdot_prev)
        assert lp.failures == 1
    else:
        assert sol.success
        _assert_constraints_hold(sol, a, qdot_prev, -1.0, 1.0, 0.002)
        np.testing.assert_allclose(sol.qdot_des, [0.102, 0.202, 0.0], atol=1e-12)


def test_hyperplanes_grazing_box_corners_solve_exactly():
    """Axis-aligned a within 1e-11..1e-5 of a box face: CLP alone lands up to 1e-7 off (8c)."""
    rng = np.random.default_rng(2)
    lp = GaitLp()
    solved = 0
    for _ in range(300):
        a = np.eye(3)[rng.integers(3)] * rng.choice([-1.0, 1.0])
        if rng.random() < 0.5:
            a = a + 1e-3 * rng.normal(size=3)
        sigma = rng.choice([0.002, 0.05])
        gap = rng.choice([-1.0, 1.0]) * 10 ** rng.uniform(-11, -5)
        qdot_prev = rng.uniform(-0.5, 0.5, 3)
        a_hat = a / np.linalg.norm(a)
        lowest = a_hat @ np.where(a_hat > 0, qdot_prev - sigma, qdot_prev + sigma)
        qdot_prev -= a_hat * (lowest - gap)  # now min over the box of a_hat . qdot ~ gap
        lb, ub = _box(qdot_prev, -1.0, 1.0, sigma)
        feasible = (a_hat @ np.where(a_hat > 0, lb, ub)) <= 0.0
        g = rng.normal(size=3)
        sol = lp.solve(g, a, qdot_prev, **paper_bounds(sigma=sigma))
        assert sol.success == feasible
        if feasible:
            _assert_constraints_hold(sol, a, qdot_prev, -1.0, 1.0, sigma)
            best = _reference(g, a, qdot_prev, -1.0, 1.0, sigma)
            if best is not None:
                assert sol.quality_rate == pytest.approx(best, abs=1e-6)
            solved += 1
    assert solved > 100


def test_empty_box_fails_and_keeps_previous():
    lp = GaitLp()
    qdot_prev = np.array([1.5, 0.0, 0.0])  # more than sigma above qdot_max
    sol = lp.solve(np.ones(3), np.array([0.0, 1.0, 0.0]), qdot_prev, **paper_bounds())
    assert not sol.success
    np.testing.assert_array_equal(sol.qdot_des, qdot_prev)
    assert lp.failures == 1


@pytest.mark.parametrize("bad", ["g", "a", "qdot_min", "sigma"])
def test_non_finite_input_fails_and_keeps_previous(bad):
    lp = GaitLp()
    args = dict(
        g=np.array([1.0, 2.0, 3.0]),
        a=np.array([0.0, 0.0, 1.0]),
        qdot_prev=np.array([0.1, -0.2, 0.0]),
        **paper_bounds(),
    )
    args[bad] = np.array([np.nan, 0.0, 0.0]) if bad in ("g", "a") else np.nan
    sol = lp.solve(**args)
    assert not sol.success
    np.testing.assert_array_equal(sol.qdot_des, args["qdot_prev"])
    assert lp.failures == 1
    # The next good tick solves normally.
    assert lp.solve(np.ones(3), [0.0, 0.0, 1.0], args["qdot_prev"], **paper_bounds()).success
    assert lp.failures == 1


def test_non_finite_previous_command_falls_back_to_stop():
    lp = GaitLp()
    sol = lp.solve(np.ones(3), np.ones(3), np.array([np.inf, 0.0, 0.0]), **paper_bounds())
    assert not sol.success
    np.testing.assert_array_equal(sol.qdot_des, np.zeros(3))
    assert sol.quality_rate == 0.0
    assert lp.failures == 1


@pytest.mark.parametrize("a", [np.zeros(3), np.array([1e-15, -3e-16, 2e-15])])
def test_negligible_a_makes_the_equality_vacuous(a):
    lp = GaitLp()
    g = np.array([1.0, -2.0, 0.5])
    qdot_prev = np.array([0.3, 0.4, -0.2])
    sol = lp.solve(g, a, qdot_prev, **paper_bounds(sigma=0.01))
    assert sol.success
    np.testing.assert_allclose(sol.qdot_des, qdot_prev + 0.01 * np.sign(g), atol=1e-12)


def test_infinite_velocity_limits_are_allowed():
    lp = GaitLp()
    g, a, qdot_prev = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]), np.zeros(3)
    sol = lp.solve(g, a, qdot_prev, **paper_bounds(qdot_min=-np.inf, qdot_max=np.inf, sigma=0.1))
    assert sol.success
    assert sol.qdot_des[0] == pytest.approx(0.1, abs=1e-12)


def test_warm_sequence_respects_acceleration_bound_every_tick():
    lp = GaitLp()
    sigma, qdot_prev = 0.002, np.zeros(3)
    prog = lp.prog
    for k in range(50):
        t = 0.01 * k
        g = np.array([np.cos(t), np.sin(2 * t), 0.5]) * 1e-3
        a = np.array([0.02 + 0.01 * np.sin(t), 0.03, -0.01 * np.cos(t)])
        sol = lp.solve(g, a, qdot_prev, **paper_bounds(sigma=sigma))
        assert sol.success, k
        assert np.max(np.abs(sol.qdot_des - qdot_prev)) <= sigma + 1e-12, k
        assert abs(a @ sol.qdot_des) <= 1e-9 * np.linalg.norm(a), k
        qdot_prev = sol.qdot_des
    assert lp.failures == 0
    assert np.linalg.norm(qdot_prev) > 40 * sigma  # it actually accelerated
    # Built once: the same program, still its two costs (q̇ and the clearance slack), one
    # equality, the clearance rows and two boxes, on three velocities and the slack.
    assert lp.prog is prog
    assert len(prog.linear_costs()) == 2
    assert len(prog.linear_equality_constraints()) == 1
    assert len(prog.linear_constraints()) == 1
    assert len(prog.bounding_box_constraints()) == 2
    assert prog.num_vars() == 4


def test_two_rows_match_linprog_on_random_instances():
    """The grasp-plane extension: q̇ orthogonal to two rows, a line through the box."""
    rng = np.random.default_rng(7)
    lp = GaitLp()
    solved = 0
    for _ in range(200):
        g, a1, qdot_prev, qdot_min, qdot_max, sigma = _random_instance(rng)
        a2 = rng.normal(size=3)
        # Make the previous command lie on the line sometimes, so many instances are feasible.
        if rng.random() < 0.7:
            d = np.cross(a1, a2)
            qdot_prev = rng.uniform(-0.5, 0.5) * d / np.linalg.norm(d)
        lb, ub = _box(qdot_prev, qdot_min, qdot_max, sigma)
        res = linprog(-g, A_eq=np.vstack([a1, a2]), b_eq=[0.0, 0.0],
                      bounds=list(zip(lb, ub)), method="highs")
        sol = lp.solve(g, np.vstack([a1, a2]), qdot_prev, qdot_min, qdot_max, sigma,
                       sigma_brake=0.0)
        if res.status != 0:
            assert not sol.success
            continue
        solved += 1
        assert sol.success
        assert sol.quality_rate == pytest.approx(-res.fun, abs=1e-7)
        assert np.all(sol.qdot_des >= lb - 1e-9) and np.all(sol.qdot_des <= ub + 1e-9)
        for a in (a1, a2):
            assert abs(a @ sol.qdot_des) <= 1e-9 * np.linalg.norm(a)
    assert solved > 100


def test_a_second_row_parallel_to_the_first_adds_nothing():
    rng = np.random.default_rng(3)
    g, a, qdot_prev, qdot_min, qdot_max, sigma = _random_instance(rng)
    qdot_prev = np.zeros(3)
    one = GaitLp().solve(g, a, qdot_prev, qdot_min, qdot_max, sigma, sigma_brake=0.0)
    two = GaitLp().solve(g, np.vstack([a, -2.0 * a]), qdot_prev, qdot_min, qdot_max, sigma,
                         sigma_brake=0.0)
    assert one.success and two.success
    assert two.quality_rate == pytest.approx(one.quality_rate, abs=1e-9)


def test_a_raising_solver_is_a_counted_failure(monkeypatch):
    lp = GaitLp()

    class Raising:
        def Solve(self, *args):
            raise RuntimeError("solver fault")

    monkeypatch.setattr(lp, "_solver", Raising())
    prev = np.array([0.001, 0.0, -0.001])
    sol = lp.solve(np.ones(3), np.array([1.0, -1.0, 0.5]), prev, **paper_bounds())
    assert not sol.success and lp.failures == 1
    np.testing.assert_array_equal(sol.qdot_des, prev)


def test_clearance_rows_match_linprog_on_random_instances():
    """Where the rows can hold, LP (8) with them (linprog's optimum); where they cannot, the
    least largest breach max(c - C qdot) (linprog's minimum of it), never a failure."""
    rng = np.random.default_rng(8)
    lp = GaitLp()
    feasible = breached = bound = 0
    for _ in range(80):
        g, a, qdot_prev, qdot_min, qdot_max, sigma = _random_instance(rng)
        lb, ub = _box(qdot_prev, qdot_min, qdot_max, sigma)
        if np.any(lb > ub) or _reference(g, a, qdot_prev, qdot_min, qdot_max, sigma) is None:
            continue
        C = rng.normal(size=(rng.integers(1, 4), 3))
        c = C @ qdot_prev + rng.uniform(-0.01, 0.005, len(C))  # binding near qdot_prev
        sol = lp.solve(g, a, qdot_prev, qdot_min, qdot_max, sigma, sigma_brake=0.0,
                       clearance=(C, c))
        assert sol.success
        _assert_constraints_hold(sol, a, qdot_prev, qdot_min, qdot_max, sigma)
        hard = linprog(-g, A_ub=-C, b_ub=-c, A_eq=a[None, :], b_eq=[0.0],
                       bounds=list(zip(lb, ub)), method="highs")
        if hard.status == 0:
            feasible += 1
            assert np.all(C @ sol.qdot_des >= c - 1e-7)
            assert sol.quality_rate == pytest.approx(-hard.fun, abs=1e-7 * np.linalg.norm(g))
            unconstrained = GaitLp().solve(g, a, qdot_prev, qdot_min, qdot_max, sigma,
                                           sigma_brake=0.0)
            bound += bool(np.any(C @ unconstrained.qdot_des < c - 1e-7))
        else:
            breached += 1
            # min xi s.t. C qdot + xi >= c, (8c), the box, over (qdot, xi).
            least = linprog([0, 0, 0, 1], A_ub=-np.hstack([C, np.ones((len(C), 1))]), b_ub=-c,
                            A_eq=[[*a, 0.0]], b_eq=[0.0],
                            bounds=[*zip(lb, ub), (0, None)], method="highs")
            assert least.status == 0
            assert np.max(c - C @ sol.qdot_des) <= least.fun + 1e-7
    assert feasible > 20 and bound > 5 and breached > 5
    # The rows are forgotten when the next tick has none.
    g, a, qdot_prev, qdot_min, qdot_max, sigma = _random_instance(rng)
    expected = GaitLp().solve(g, a, qdot_prev, qdot_min, qdot_max, sigma, sigma_brake=0.0)
    np.testing.assert_allclose(
        lp.solve(g, a, qdot_prev, qdot_min, qdot_max, sigma, sigma_brake=0.0).qdot_des,
        expected.qdot_des,
        atol=1e-12)


def test_two_rows_with_clearance_rows_match_linprog_on_random_instances():
    """The planner's usual LP: (8c) and the grasp-plane row leave a line, solved on it exactly
    (no solver); with clearance rows, LP (8)'s optimum where they can hold, the least largest
    breach where they cannot (linprog's answers to both)."""
    rng = np.random.default_rng(9)
    lp = GaitLp()
    feasible = breached = 0
    for _ in range(300):
        g, a1, qdot_prev, qdot_min, qdot_max, sigma = _random_instance(rng)
        a2 = rng.normal(size=3)
        d = np.cross(a1, a2)
        d_hat = d / np.linalg.norm(d)
        qdot_prev = rng.uniform(-0.5, 0.5) * d_hat + rng.normal(0.0, 1e-3, 3)
        A = np.vstack([a1, a2])
        lb, ub = _box(qdot_prev, qdot_min, qdot_max, sigma)
        C = rng.normal(size=(rng.integers(1, 4), 3))
        c = C @ qdot_prev + rng.uniform(-0.01, 0.005, len(C))
        sol = lp.solve(g, A, qdot_prev, qdot_min, qdot_max, sigma, sigma_brake=0.0,
                       clearance=(C, c))
        line = linprog(-g, A_eq=A, b_eq=[0.0, 0.0], bounds=list(zip(lb, ub)), method="highs")
        if line.status != 0:
            assert not sol.success
            continue
        assert sol.success
        assert np.all(sol.qdot_des >= lb - 1e-12) and np.all(sol.qdot_des <= ub + 1e-12)
        assert np.abs(A @ sol.qdot_des).max() <= 1e-9 * np.abs(A).max()
        hard = linprog(-g, A_ub=-C, b_ub=-c, A_eq=A, b_eq=[0.0, 0.0],
                       bounds=list(zip(lb, ub)), method="highs")
        if hard.status == 0:
            feasible += 1
            assert np.all(C @ sol.qdot_des >= c - 1e-9)
            assert sol.quality_rate == pytest.approx(-hard.fun, abs=1e-9 * np.linalg.norm(g))
        else:
            breached += 1
            least = linprog([0, 0, 0, 1], A_ub=-np.hstack([C, np.ones((len(C), 1))]), b_ub=-c,
                            A_eq=np.hstack([A, np.zeros((2, 1))]), b_eq=[0.0, 0.0],
                            bounds=[*zip(lb, ub), (0, None)], method="highs")
            assert least.status == 0
            assert np.max(c - C @ sol.qdot_des) <= least.fun + 1e-9
    assert feasible > 50 and breached > 20


def test_non_finite_clearance_rows_fail():
    lp = GaitLp()
    sol = lp.solve(np.ones(3), [1.0, 0.0, 0.0], np.zeros(3), **paper_bounds(),
                   clearance=(np.ones((1, 3)), np.array([np.nan])))
    assert not sol.success and lp.failures == 1


@pytest.mark.parametrize(
    "qdot_prev, expected",
    [
        (0.5, 0.5 - 0.024),  # braking: by sigma_brake
        (0.01, 0.0),  # braking: to rest, not past it
        (0.004, -0.002),  # within sigma of rest: sigma holds, past zero too
        (-0.5, -0.5 - 0.006),  # speeding up: by sigma only
    ],
)
def test_sigma_brake_lets_a_joint_slow_down_faster_than_it_speeds_up(qdot_prev, expected):
    """g pulls joint 0 down, (8c) is vacuous: the optimum is the bottom of joint 0's box.
    Joints 1 and 2 are at rest with g 0 there, so any velocity in their box is optimal."""
    lp = GaitLp()
    prev = np.array([qdot_prev, 0.0, 0.0])
    braked = lp.solve([-1.0, 0.0, 0.0], np.zeros(3), prev, -2.0, 2.0, 0.006, sigma_brake=0.024)
    assert braked.success
    assert braked.qdot_des[0] == pytest.approx(expected, abs=1e-12)
    paper = lp.solve([-1.0, 0.0, 0.0], np.zeros(3), prev, -2.0, 2.0, 0.006, sigma_brake=0.0)
    assert paper.qdot_des[0] == pytest.approx(qdot_prev - 0.006, abs=1e-12)
    # The other way round: g pushes joint 0 up from -qdot_prev.
    mirrored = lp.solve([1.0, 0.0, 0.0], np.zeros(3), -prev, -2.0, 2.0, 0.006, sigma_brake=0.024)
    assert mirrored.qdot_des[0] == pytest.approx(-expected, abs=1e-12)
