"""Tests of drake_gait.force_qp: the friction pyramid B, the grasp map G and the QP (12)."""

import numpy as np
import pytest
from scipy.optimize import nnls

from drake_gait.force_qp import (
    ContactForceQp,
    ForceQpSolution,
    friction_pyramid,
    grasp_map,
)
from drake_gait.scenario import ForceQpConfig

MASS = 0.5
WEIGHT = MASS * 9.81
RADIUS = 0.03
HEIGHT = 0.10
PAPER_ALPHA = (0.01, 0.01, 1000.0)
# α1, α2 -> 0 leaves only ‖Δ‖²: G f* must then reproduce any feasible F_des.
NEAR_EXACT_ALPHA = (1e-6, 1e-6, 1000.0)
ALL_ACTIVE = np.ones(4, dtype=bool)


def make_qp(alpha=PAPER_ALPHA, n_edges=4, **kwargs) -> ContactForceQp:
    """The QP of a ``controller.force_qp`` with these weights and pyramid edges."""
    return ContactForceQp(ForceQpConfig(alpha=list(alpha), pyramid_edges=n_edges), **kwargs)


def cylinder_grasp(angles=(0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi), heights=None):
    """Contacts on a vertical cylinder (axis z, base at z = 0), inward normals.

    Returns p_WC, n_W and p_WO, the latter on the axis at mid-height.
    """
    angles = np.asarray(angles, dtype=float)
    heights = np.full(len(angles), HEIGHT / 2) if heights is None else np.asarray(heights)
    radial = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
    p_WC = RADIUS * radial + heights[:, None] * np.array([0.0, 0.0, 1.0])
    return p_WC, -radial, np.array([0.0, 0.0, HEIGHT / 2])


def cone_angle(f, n):
    """Angle between f and the unit normal n."""
    n = n / np.linalg.norm(n)
    normal = f @ n
    tangential = np.linalg.norm(f - normal * n)
    return np.arctan2(tangential, normal)


def random_unit_vectors(rng, count):
    v = rng.normal(size=(count, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def block_B(n_W, mu, n_edges=4):
    N = len(n_W)
    mu = np.broadcast_to(mu, (N,))
    B = np.zeros((3 * N, N * n_edges))
    for i in range(N):
        B[3 * i : 3 * i + 3, n_edges * i : n_edges * (i + 1)] = friction_pyramid(
            n_W[i], mu[i], n_edges
        )
    return B


def reference_solution(F_des, p_WC, n_W, p_WO, mu, active, f_prev, alpha, n_edges=4):
    """The QP (12) as a nonnegative least squares in λ: α-weighted stacked rows."""
    a1, a2, a3 = alpha
    G = grasp_map(p_WC, p_WO) * np.repeat(active, 3)[None, :]
    B = block_B(n_W, mu, n_edges)
    keep = np.repeat(active, n_edges)
    A = np.vstack([np.sqrt(a1) * B, np.sqrt(a2) * B, np.sqrt(a3) * G @ B])[:, keep]
    y = np.concatenate(
        [np.zeros(B.shape[0]), np.sqrt(a2) * f_prev.reshape(-1), np.sqrt(a3) * F_des]
    )
    lam_active, residual_norm = nnls(A, y, maxiter=100 * A.shape[1])
    lam = np.zeros(B.shape[1])
    lam[keep] = lam_active
    return residual_norm**2, (B @ lam).reshape(-1, 3)


def qp_cost(solution: ForceQpSolution, f_prev, alpha):
    a1, a2, a3 = alpha
    return (
        a1 * np.sum(solution.f**2)
        + a2 * np.sum((solution.f - f_prev) ** 2)
        + a3 * np.sum(solution.delta**2)
    )


def assert_inside_pyramids(solution, n_W, mu, active, n_edges=4):
    assert np.all(solution.lam >= 0)
    for i in range(len(n_W)):
        if not active[i]:
            continue
        B_i = friction_pyramid(n_W[i], mu, n_edges)
        lam_i, residual = nnls(B_i, solution.f[i])
        assert residual <= 1e-9 * max(1.0, np.linalg.norm(solution.f[i]))
        assert cone_angle(solution.f[i], n_W[i]) <= np.arctan(mu) + 1e-9


# --- friction pyramid --------------------------------------------------------------------------


@pytest.mark.parametrize("n_edges", [3, 4, 6, 8])
@pytest.mark.parametrize("mu", [0.0, 0.3, 1.0, 2.5])
def test_pyramid_edges_are_unit_and_inside_the_cone(mu, n_edges):
    rng = np.random.default_rng(0)
    normals = np.vstack(
        [
            random_unit_vectors(rng, 20),
            np.eye(3),
            -np.eye(3),
            [[0.0, 0.436, 0.9], [0.0, -0.4358, -0.9001]],  # either side of the basis switch
        ]
    )
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    for n in normals:
        B_i = friction_pyramid(3.0 * n, mu, n_edges)  # length of n_W must not matter
        assert B_i.shape == (3, n_edges)
        np.testing.assert_allclose(np.linalg.norm(B_i, axis=0), 1.0, atol=1e-12)
        for edge in B_i.T:
            assert edge @ n > 0
            # Inscribed: each edge lies on the cone surface, not outside it.
            np.testing.assert_allclose(cone_angle(edge, n), np.arctan(mu), atol=1e-9)
        # Edges spread evenly around n: their tangential parts sum to zero.
        np.testing.assert_allclose(B_i.sum(axis=1), n_edges * n / np.sqrt(1 + mu**2), atol=1e-12)


@pytest.mark.parametrize("mu", [0.2, 1.0])
def test_positive_combinations_stay_inside_the_cone(mu):
    rng = np.random.default_rng(1)
    for n in random_unit_vectors(rng, 30):
        B_i = friction_pyramid(n, mu, 4)
        for lam in rng.exponential(size=(50, 4)) * (rng.random((50, 4)) < 0.7):
            f = B_i @ lam
            if np.linalg.norm(f) > 0:
                assert cone_angle(f, n) <= np.arctan(mu) + 1e-12


@pytest.mark.parametrize("n_edges", [4, 6])
def test_pyramid_is_conservative(n_edges):
    mu = 0.8
    n = np.array([-1.0, 0.0, 0.0])
    B_i = friction_pyramid(n, mu, n_edges)
    # The pyramid's half-angle (the largest cone about n it contains) is reached at
    # the middle of a face: atan(mu cos(π/n_edges)) < atan(mu).
    face_middle = B_i[:, 0] + B_i[:, 1]
    half_angle = cone_angle(face_middle, n)
    np.testing.assert_allclose(half_angle, np.arctan(mu * np.cos(np.pi / n_edges)), atol=1e-12)
    assert half_angle < np.arctan(mu)
    # A force on the true cone between two edges is therefore NOT in the pyramid.
    t_mid = face_middle - (face_middle @ n) * n
    on_cone = n + mu * t_mid / np.linalg.norm(t_mid)
    _, residual = nnls(B_i, on_cone)
    assert residual > 1e-3


def test_side_contact_pyramid_has_vertical_edges():
    # Horizontal normals get edges straight up and down, so a finger's vertical
    # (weight-carrying) force uses the full friction coefficient.
    B_i = friction_pyramid(np.array([0.0, -1.0, 0.0]), 1.0, 4)
    up = np.array([0.0, -1.0, 1.0]) / np.sqrt(2)
    assert np.max(B_i.T @ up) == pytest.approx(1.0)


def test_pyramid_rejects_bad_input():
    with pytest.raises(ValueError):
        friction_pyramid(np.zeros(3), 1.0, 4)
    with pytest.raises(ValueError):
        friction_pyramid(np.array([np.nan, 0, 1]), 1.0, 4)
    with pytest.raises(ValueError):
        friction_pyramid(np.array([0, 0, 1.0]), -0.1, 4)
    with pytest.raises(ValueError):
        friction_pyramid(np.array([0, 0, 1.0]), 1.0, n_edges=2)


# --- grasp map ---------------------------------------------------------------------------------


def test_grasp_map_hand_worked():
    p_WO = np.array([0.1, 0.2, 0.3])
    p_WC = p_WO + np.array([[0.03, 0.0, 0.0], [0.0, 0.02, 0.0]])
    f = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # up at +x, along +x at +y
    G = grasp_map(p_WC, p_WO)
    assert G.shape == (6, 6)
    # Up at +3 cm in x tips the object about -y: (0.03 x̂) × ẑ = -0.03 ŷ.
    # Along +x at +2 cm in y turns it about -z: (0.02 ŷ) × x̂ = -0.02 ẑ.
    np.testing.assert_allclose(G @ f.reshape(-1), [1, 0, 1, 0, -0.03, -0.02], atol=1e-15)


def test_grasp_map_matches_cross_products():
    rng = np.random.default_rng(2)
    p_WO = rng.normal(size=3)
    p_WC = rng.normal(size=(5, 3))
    f = rng.normal(size=(5, 3))
    expected = np.concatenate([f.sum(axis=0), np.cross(p_WC - p_WO, f).sum(axis=0)])
    np.testing.assert_allclose(grasp_map(p_WC, p_WO) @ f.reshape(-1), expected, atol=1e-12)


# --- the QP (12) -------------------------------------------------------------------------------


def test_reproduces_feasible_wrench():
    p_WC, n_W, p_WO = cylinder_grasp()
    F_des = np.array([0.0, 0.0, WEIGHT, 0.0, 0.0, 0.02])
    qp = make_qp(NEAR_EXACT_ALPHA)
    for _ in range(3):  # and again with f_prev set
        solution = qp.solve(F_des, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_min=0.0)
        assert solution.success
        assert_inside_pyramids(solution, n_W, 1.0, ALL_ACTIVE)
        G = grasp_map(p_WC, p_WO)
        np.testing.assert_allclose(solution.delta, F_des - G @ solution.f.reshape(-1))
        assert np.linalg.norm(solution.delta) <= 1e-6 * np.linalg.norm(F_des)
    assert qp.failures == 0


def test_paper_weights_trade_a_little_wrench_for_force():
    # With α1/α3 = 1e-5 the residual is small but not zero: the paper's choice.
    p_WC, n_W, p_WO = cylinder_grasp()
    F_des = np.array([0.0, 0.0, WEIGHT, 0.0, 0.0, 0.02])
    solution = make_qp(PAPER_ALPHA).solve(F_des, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_min=0.0)
    assert solution.success
    assert_inside_pyramids(solution, n_W, 1.0, ALL_ACTIVE)
    assert np.linalg.norm(solution.delta[:3]) <= 1e-4 * WEIGHT
    assert abs(solution.delta[5]) <= 0.1 * 0.02
    # Each finger carries a quarter of the weight.
    np.testing.assert_allclose(solution.f[:, 2], WEIGHT / 4, rtol=1e-4)


@pytest.mark.parametrize("alpha", [PAPER_ALPHA, NEAR_EXACT_ALPHA])
def test_inactive_finger_carries_nothing_and_others_balance(alpha):
    p_WC, n_W, p_WO = cylinder_grasp()
    F_des = np.array([2.0, 0.0, WEIGHT, 0.0, 0.0, 0.0])
    active = np.array([True, True, True, False])
    # The breaking finger's tactile reading is undefined: it must not matter.
    p_WC[3] = np.nan
    n_W[3] = np.nan
    qp = make_qp(alpha)
    solution = qp.solve(F_des, p_WC, n_W, p_WO, 1.0, active, f_min=0.0)
    assert solution.success
    assert np.all(solution.f[3] == 0.0)
    assert np.all(solution.lam[12:] == 0.0)
    assert_inside_pyramids(solution, n_W, 1.0, active)
    G = grasp_map(p_WC[:3], p_WO)
    wrench = G @ solution.f[:3].reshape(-1)
    if alpha == NEAR_EXACT_ALPHA:
        np.testing.assert_allclose(wrench, F_des, atol=1e-6 * np.linalg.norm(F_des))
    else:
        np.testing.assert_allclose(wrench[:3], F_des[:3], atol=1e-4 * np.linalg.norm(F_des))
        np.testing.assert_allclose(wrench[3:], 0.0, atol=5e-3)  # N·m, the α trade-off
    # The finger opposite the side force pushes hardest.
    assert solution.f[2] @ n_W[2] > solution.f[0] @ n_W[0]


def test_frictionless_weight_is_absorbed_by_delta():
    # Horizontal frictionless contacts cannot lift anything: infeasible, not a failure.
    p_WC, n_W, p_WO = cylinder_grasp()
    F_des = np.array([0.0, 0.0, WEIGHT, 0.0, 0.0, 0.0])
    qp = make_qp()
    solution = qp.solve(F_des, p_WC, n_W, p_WO, 0.0, ALL_ACTIVE, f_min=0.0)
    assert solution.success and qp.failures == 0
    np.testing.assert_allclose(solution.f[:, 2], 0.0, atol=1e-9)
    np.testing.assert_allclose(solution.delta, F_des, atol=1e-6)


def test_pulling_with_pushing_contacts_is_absorbed_by_delta():
    # All four fingertips on the -x face push +x; F_des pulls the object towards -x.
    p_WC = np.array([[-RADIUS, y, z] for y in (-0.01, 0.01) for z in (0.04, 0.06)])
    n_W = np.tile([1.0, 0.0, 0.0], (4, 1))
    p_WO = np.array([0.0, 0.0, HEIGHT / 2])
    F_des = np.array([-3.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    qp = make_qp()
    solution = qp.solve(F_des, p_WC, n_W, p_WO, 0.5, ALL_ACTIVE, f_min=0.0)
    assert solution.success and qp.failures == 0
    assert_inside_pyramids(solution, n_W, 0.5, ALL_ACTIVE)
    np.testing.assert_allclose(solution.f, 0.0, atol=1e-6)
    np.testing.assert_allclose(solution.delta, F_des, atol=1e-6)


def test_huge_torque_stays_finite_and_in_cones():
    p_WC, n_W, p_WO = cylinder_grasp()
    F_des = np.array([0.0, 0.0, WEIGHT, 0.0, 0.0, 50.0])
    qp = make_qp()
    solution = qp.solve(F_des, p_WC, n_W, p_WO, 0.5, ALL_ACTIVE, f_min=0.0)
    assert solution.success
    assert np.all(np.isfinite(solution.f))
    assert_inside_pyramids(solution, n_W, 0.5, ALL_ACTIVE)
    cost, _ = reference_solution(
        F_des, p_WC, n_W, p_WO, 0.5, ALL_ACTIVE, np.zeros((4, 3)), PAPER_ALPHA
    )
    assert qp_cost(solution, np.zeros((4, 3)), PAPER_ALPHA) == pytest.approx(cost, rel=1e-4)


@pytest.mark.parametrize("active", [ALL_ACTIVE, np.array([True, False, True, True])])
def test_minimum_normal_force_is_respected(active):
    p_WC, n_W, p_WO = cylinder_grasp()
    F_des = np.array([0.0, 0.0, WEIGHT, 0.0, 0.0, 0.0])
    free = make_qp().solve(F_des, p_WC, n_W, p_WO, 1.0, active, f_min=0.0)
    normal = np.einsum("ij,ij->i", free.f, n_W)
    f_min = 3.0
    assert np.min(normal[active]) < f_min  # otherwise the test would prove nothing
    qp = make_qp()
    squeezed = qp.solve(F_des, p_WC, n_W, p_WO, 1.0, active, f_min=f_min)
    assert squeezed.success
    normal = np.einsum("ij,ij->i", squeezed.f, n_W)
    assert np.all(normal[active] >= f_min - 1e-6)
    assert np.all(squeezed.f[~active] == 0.0)
    assert_inside_pyramids(squeezed, n_W, 1.0, active)
    # Squeezing is internal force: the object still sees (almost) the same wrench.
    assert np.linalg.norm(squeezed.delta[:3]) < 1e-3


def test_maximum_normal_force_unloads_one_finger_and_the_others_take_over():
    """f_max caps one finger's normal force (a finger being unloaded before it breaks
    contact); the other three still apply F_des, and an infinite bound changes nothing."""
    p_WC, n_W, p_WO = cylinder_grasp()
    F_des = np.array([2.0, 0.0, WEIGHT, 0.0, 0.0, 0.0])
    free = make_qp(NEAR_EXACT_ALPHA).solve(F_des, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_min=0.0)
    normal = np.einsum("ij,ij->i", free.f, n_W)
    cap = 0.3 * normal[0]
    assert normal[0] > 1.0  # the bound binds
    qp = make_qp(NEAR_EXACT_ALPHA)
    capped = qp.solve(F_des, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_min=0.0,
                      f_max=[cap, np.inf, np.inf, np.inf])
    assert capped.success
    normal = np.einsum("ij,ij->i", capped.f, n_W)
    assert normal[0] <= cap + 1e-6
    assert_inside_pyramids(capped, n_W, 1.0, ALL_ACTIVE)
    G = grasp_map(p_WC, p_WO)
    np.testing.assert_allclose(G @ capped.f.reshape(-1), F_des, atol=1e-6 * np.linalg.norm(F_des))
    # A zero bound is the breaking finger's zero force, with its columns still in G.
    zero = qp.solve(F_des, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_max=[0.0, np.inf, np.inf, np.inf],
                    f_min=0.5)
    assert zero.success and np.linalg.norm(zero.f[0]) < 1e-6
    unbounded = make_qp(NEAR_EXACT_ALPHA).solve(
        F_des, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_max=np.full(4, np.inf), f_min=0.0)
    np.testing.assert_allclose(unbounded.f, free.f, atol=1e-9)


def test_matches_independent_nnls_on_random_instances():
    rng = np.random.default_rng(3)
    qp = make_qp(PAPER_ALPHA)
    for k in range(60):
        angles = np.array([0.0, 0.5, 1.0, 1.5]) * np.pi + rng.uniform(-0.4, 0.4, 4)
        heights = HEIGHT / 2 + rng.uniform(-0.03, 0.03, 4)
        p_WC, n_W, p_WO = cylinder_grasp(angles, heights)
        p_WO = p_WO + rng.uniform(-0.005, 0.005, 3)  # tracked origin off the axis
        mu = rng.uniform(0.5, 1.2)
        active = np.ones(4, dtype=bool)
        if k % 3 == 0:
            active[rng.integers(4)] = False
        F_des = np.concatenate([[0.0, 0.0, WEIGHT] + rng.normal(0, 1.0, 3), rng.normal(0, 0.02, 3)])
        f_prev = qp.f_prev
        solution = qp.solve(F_des, p_WC, n_W, p_WO, mu, active, f_min=0.0)
        assert solution.success
        cost, f_ref = reference_solution(F_des, p_WC, n_W, p_WO, mu, active, f_prev, PAPER_ALPHA)
        assert qp_cost(solution, f_prev, PAPER_ALPHA) == pytest.approx(cost, rel=1e-4)
        # α1 + α2 > 0 makes the cost strictly convex in f, so f* itself is unique.
        np.testing.assert_allclose(solution.f, f_ref, atol=1e-3)
        np.testing.assert_allclose(qp.f_prev, solution.f)
    assert qp.failures == 0


def test_previous_force_term_and_reset():
    p_WC, n_W, p_WO = cylinder_grasp()
    F_1 = np.array([0.0, 0.0, WEIGHT, 0.0, 0.0, 0.0])
    F_2 = np.array([1.0, 0.0, WEIGHT, 0.0, 0.0, 0.0])
    alpha = (0.01, 100.0, 1000.0)  # a heavy α2 makes the f_prev pull visible
    qp = make_qp(alpha)
    first = qp.solve(F_1, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_min=0.0)
    second = qp.solve(F_2, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_min=0.0)
    _, with_prev = reference_solution(F_2, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, first.f, alpha)
    np.testing.assert_allclose(second.f, with_prev, atol=1e-4)
    qp.reset()
    np.testing.assert_allclose(qp.f_prev, 0.0)
    fresh = qp.solve(F_2, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_min=0.0)
    _, no_prev = reference_solution(F_2, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, np.zeros((4, 3)), alpha)
    np.testing.assert_allclose(fresh.f, no_prev, atol=1e-4)
    assert np.abs(fresh.f - second.f).max() > 1e-2


@pytest.mark.parametrize(
    "corrupt",
    [
        lambda a: a["F_des"].__setitem__(2, np.nan),
        lambda a: a["F_des"].__setitem__(5, np.inf),
        lambda a: a["p_WC"].__setitem__((1, 0), np.nan),
        lambda a: a["n_W"].__setitem__(0, 0.0),
        lambda a: a["p_WO"].__setitem__(0, np.nan),
        lambda a: a.__setitem__("mu", np.nan),
        lambda a: a.__setitem__("f_min", np.nan),
        lambda a: a.__setitem__("f_max", [np.inf, np.nan, np.inf, np.inf]),
        lambda a: a.__setitem__("F_des", np.zeros(5)),
    ],
)
def test_bad_input_fails_softly_and_keeps_previous_force(corrupt):
    p_WC, n_W, p_WO = cylinder_grasp()
    F_des = np.array([0.0, 0.0, WEIGHT, 0.0, 0.0, 0.0])
    qp = make_qp()
    good = qp.solve(F_des, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_min=0.0)
    assert good.success
    args = dict(F_des=F_des.copy(), p_WC=p_WC.copy(), n_W=n_W.copy(), p_WO=p_WO.copy(), mu=1.0)
    args["f_min"] = 0.0
    corrupt(args)
    bad = qp.solve(active=ALL_ACTIVE, **args)
    assert not bad.success
    assert qp.failures == 1
    np.testing.assert_array_equal(bad.f, good.f)
    np.testing.assert_array_equal(qp.f_prev, good.f)
    # And the next good tick recovers.
    again = qp.solve(F_des, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_min=0.0)
    assert again.success and qp.failures == 1


def test_explicit_f_prev_is_used_and_leaves_the_memory_alone():
    p_WC, n_W, p_WO = cylinder_grasp()
    F_2 = np.array([1.0, 0.0, WEIGHT, 0.0, 0.0, 0.0])
    alpha = (0.01, 100.0, 1000.0)  # a heavy α2 makes the f_prev pull visible
    f_prev = np.tile([0.0, 0.0, WEIGHT / 4], (4, 1)) - 0.5 * n_W
    qp = make_qp(alpha)
    solution = qp.solve(F_2, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_prev=f_prev.reshape(-1), f_min=0.0)
    assert solution.success
    _, expected = reference_solution(F_2, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_prev, alpha)
    np.testing.assert_allclose(solution.f, expected, atol=1e-4)
    _, without = reference_solution(F_2, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, np.zeros((4, 3)), alpha)
    assert np.abs(solution.f - without).max() > 1e-2  # f_prev mattered
    # The caller owns the memory: the object's own f_prev is untouched...
    np.testing.assert_array_equal(qp.f_prev, 0.0)
    # ...so the same call twice gives the same answer (a pure function of its arguments).
    again = qp.solve(F_2, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_prev=f_prev, f_min=0.0)
    np.testing.assert_allclose(again.f, solution.f, atol=1e-9)


def test_explicit_f_prev_is_returned_on_failure():
    p_WC, n_W, p_WO = cylinder_grasp()
    F_des = np.array([0.0, 0.0, np.nan, 0.0, 0.0, 0.0])
    f_prev = np.arange(12.0).reshape(4, 3)
    qp = make_qp()
    bad = qp.solve(F_des, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_prev=f_prev, f_min=0.0)
    assert not bad.success and qp.failures == 1
    np.testing.assert_array_equal(bad.f, f_prev)
    assert np.all(np.isnan(bad.lam))
    with pytest.raises(ValueError):
        qp.solve(F_des, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_prev=np.zeros(5), f_min=0.0)


# --- the solver: agreement with independent references, failures ------------------------------


def squeezed_reference(F_des, p_WC, n_W, p_WO, mu, active, f_prev, alpha, f_min, f_max,
                       n_edges=4):
    """The QP (12) with its squeeze rows lb <= n_i·f_i <= ub, by enumeration: for every set S of
    fingers whose row is taken as an equality (at lb or at ub), an NNLS with that row as a
    heavily weighted residual; the cheapest candidate that meets every row is the optimum
    (the optimum's own active set is among those tried). Accurate to ~1e-7 N (the weight)."""
    a1, a2, a3 = alpha
    N = len(active)
    mus = np.broadcast_to(mu, (N,))
    G = grasp_map(np.where(active[:, None], p_WC, p_WO), p_WO) * np.repeat(active, 3)[None, :]
    B = block_B(np.where(active[:, None], n_W, [0.0, 0.0, 1.0]), np.where(active, mus, 0.0),
                n_edges)
    keep = np.repeat(active, n_edges)
    normal_rows = np.zeros((N, B.shape[1]))  # n_i · B_i λ_i = Σ_k λ_ik / sqrt(1 + mu_i²)
    for i in range(N):
        normal_rows[i, n_edges * i:n_edges * (i + 1)] = 1.0 / np.sqrt(1.0 + mus[i] ** 2)
    ub = np.where(active, np.maximum(f_max, 0.0), np.inf)
    lb = np.where(active, np.minimum(f_min, ub), -np.inf)
    base_A = np.vstack([np.sqrt(a1) * B, np.sqrt(a2) * B, np.sqrt(a3) * G @ B])
    base_y = np.concatenate([np.zeros(3 * N), np.sqrt(a2) * f_prev.reshape(-1),
                             np.sqrt(a3) * F_des])
    weight = 1e5
    best = (np.inf, None)
    fingers = np.flatnonzero(active)
    for choice in np.ndindex(*(3,) * len(fingers)):  # 0: free, 1: at lb, 2: at ub
        rows, targets = [], []
        for i, c in zip(fingers, choice):
            bound = (None, lb[i], ub[i])[c]
            if c and not np.isfinite(bound):
                break
            if c:
                rows.append(weight * normal_rows[i])
                targets.append(weight * bound)
        else:
            A = np.vstack([base_A, *rows])[:, keep]
            y = np.concatenate([base_y, targets])
            lam = np.zeros(B.shape[1])
            lam[keep] = nnls(A, y, maxiter=100 * A.shape[1])[0]
            normal = normal_rows @ lam
            if np.any(normal[active] < lb[active] - 1e-6) or np.any(normal > ub + 1e-6):
                continue
            f = (B @ lam).reshape(N, 3)
            delta = F_des - G @ f.reshape(-1)
            cost = a1 * np.sum(f**2) + a2 * np.sum((f - f_prev) ** 2) + a3 * delta @ delta
            if cost < best[0]:
                best = (cost, f)
    return best


def random_grasp(rng, tilt=0.15):
    """Four contacts around the cylinder, normals tilted by up to ~tilt rad, origin off-axis."""
    angles = np.array([0.0, 0.5, 1.0, 1.5]) * np.pi + rng.uniform(-0.4, 0.4, 4)
    p_WC, n_W, p_WO = cylinder_grasp(angles, HEIGHT / 2 + rng.uniform(-0.03, 0.03, 4))
    n_W = n_W + rng.uniform(-tilt, tilt, (4, 3))
    n_W /= np.linalg.norm(n_W, axis=1, keepdims=True)
    return p_WC, n_W, p_WO + rng.uniform(-0.005, 0.005, 3)


@pytest.mark.parametrize("n_edges", [3, 4, 6, 8])
def test_matches_nnls_tightly_and_f_is_B_lambda(n_edges):
    """Without squeeze rows the NNLS reference is exact (an active-set method too): f* agrees
    to 1e-8 N, for any pyramid, any μ (0 included) and a breaking finger; and the λ returned
    reproduces f exactly through B."""
    rng = np.random.default_rng(10 + n_edges)
    qp = make_qp(PAPER_ALPHA, n_edges)
    for k in range(25):
        p_WC, n_W, p_WO = random_grasp(rng)
        mu = [0.0, 0.3, 0.5, 1.0, 2.5][k % 5]
        active = np.ones(4, dtype=bool)
        if k % 4 == 0:
            active[rng.integers(4)] = False
        F_des = np.concatenate([[0.0, 0.0, WEIGHT] + rng.normal(0, 0.5, 3),
                                rng.normal(0, 0.02, 3)])
        f_prev = rng.normal(0, 1.0, (4, 3))
        solution = qp.solve(F_des, p_WC, n_W, p_WO, mu, active, f_prev=f_prev, f_min=0.0)
        assert solution.success
        _, f_ref = reference_solution(F_des, p_WC, n_W, p_WO, mu, active, f_prev, PAPER_ALPHA,
                                      n_edges)
        np.testing.assert_allclose(solution.f, f_ref, atol=1e-8)
        assert_inside_pyramids(solution, n_W, mu, active, n_edges)
        B = block_B(np.where(active[:, None], n_W, [0.0, 0.0, 1.0]), mu, n_edges)
        np.testing.assert_allclose(B @ solution.lam, solution.f.reshape(-1), atol=1e-12)
        assert np.all(solution.lam[~np.repeat(active, n_edges)] == 0.0)
    assert qp.failures == 0


def test_matches_enumerated_reference_with_squeeze_and_caps():
    """With the squeeze margin f_min and caps f_max (the controller's every tick), f* agrees
    with the enumeration reference to its accuracy, and the rows hold to 1e-9 N."""
    rng = np.random.default_rng(20)
    qp = make_qp(PAPER_ALPHA)
    for k in range(30):
        p_WC, n_W, p_WO = random_grasp(rng)
        mu = rng.uniform(0.3, 1.0)
        active = np.ones(4, dtype=bool)
        if k % 3 == 0:
            active[rng.integers(4)] = False
        f_max = np.full(4, np.inf)
        if k % 2 == 0:
            f_max[rng.integers(4)] = rng.uniform(0.0, 2.0)  # a finger being released
        f_min = 1.0
        F_des = np.concatenate([[0.0, 0.0, WEIGHT] + rng.normal(0, 0.5, 3),
                                rng.normal(0, 0.02, 3)])
        f_prev = qp.f_prev
        solution = qp.solve(F_des, p_WC, n_W, p_WO, mu, active, f_min=f_min, f_max=f_max)
        assert solution.success
        _, f_ref = squeezed_reference(F_des, p_WC, n_W, p_WO, mu, active, f_prev, PAPER_ALPHA,
                                      f_min, f_max)
        np.testing.assert_allclose(solution.f, f_ref, atol=1e-6)
        normal = np.einsum("ij,ij->i", solution.f, n_W)[active]
        cap = np.maximum(f_max, 0.0)[active]
        assert np.all(normal >= np.minimum(f_min, cap) - 1e-9)
        assert np.all(normal <= cap + 1e-9)
        assert_inside_pyramids(solution, n_W, mu, active)
    assert qp.failures == 0


def test_reused_workspace_matches_fresh_solves():
    """One object solving a sequence whose active set, caps and geometry change tick to tick
    gives what a fresh object gives for each (nothing stale is left in the workspace)."""
    rng = np.random.default_rng(30)
    qp = make_qp()
    for k in range(30):
        p_WC, n_W, p_WO = random_grasp(rng)
        active = np.ones(4, dtype=bool)
        if k % 5 < 4:
            active[k % 5] = False  # each finger breaking in turn, then none
        f_max = None if k % 3 else np.where(rng.random(4) < 0.3, rng.uniform(0, 2, 4), np.inf)
        f_min = [0.0, 1.0][k % 2]
        F_des = np.concatenate([[0.0, 0.0, WEIGHT] + rng.normal(0, 0.5, 3),
                                rng.normal(0, 0.02, 3)])
        f_prev = rng.normal(0, 1.0, (4, 3))
        args = (F_des, p_WC, n_W, p_WO, 0.5, active)
        kwargs = dict(f_min=f_min, f_prev=f_prev, f_max=f_max)
        reused, fresh = qp.solve(*args, **kwargs), make_qp().solve(*args, **kwargs)
        assert reused.success and fresh.success
        np.testing.assert_allclose(reused.f, fresh.f, atol=1e-12)


def test_per_finger_friction_matches_nnls():
    """μ given per finger, one of them frictionless, gives each finger its own pyramid."""
    rng = np.random.default_rng(50)
    qp = make_qp(PAPER_ALPHA)
    for k in range(8):
        p_WC, n_W, p_WO = random_grasp(rng)
        mu = np.roll([0.0, 0.5, 1.0, 2.5], k)
        F_des = np.concatenate([[0.0, 0.0, WEIGHT] + rng.normal(0, 0.5, 3),
                                rng.normal(0, 0.02, 3)])
        f_prev = rng.normal(0, 1.0, (4, 3))
        solution = qp.solve(F_des, p_WC, n_W, p_WO, mu, ALL_ACTIVE, f_prev=f_prev, f_min=0.0)
        assert solution.success
        _, f_ref = reference_solution(F_des, p_WC, n_W, p_WO, mu, ALL_ACTIVE, f_prev, PAPER_ALPHA)
        np.testing.assert_allclose(solution.f, f_ref, atol=1e-8)
        np.testing.assert_allclose(block_B(n_W, mu) @ solution.lam, solution.f.reshape(-1),
                                   atol=1e-12)
    assert qp.failures == 0


def test_other_input_types_and_layouts_give_the_same_solution():
    """Lists, tuples, int and bool-like values, flat or (6, 1) layouts, a NumPy-scalar or
    per-finger μ and a flat f_prev are converted rather than read directly: the same f, λ
    and Δ, bit for bit, as the float arrays give."""
    rng = np.random.default_rng(40)
    p_WC, n_W, p_WO = random_grasp(rng)
    p_WC[2] = n_W[2] = np.nan  # the breaking finger's undefined reading
    F_des = np.array([0.3, -0.2, WEIGHT, 0.01, 0.0, -0.02])
    active = np.array([True, True, False, True])
    f_prev = rng.normal(0, 1.0, (4, 3))
    f_max = np.array([np.inf, 2.0, np.inf, np.inf])
    args = dict(F_des=F_des, p_WC=p_WC, n_W=n_W, p_WO=p_WO, mu=0.5, active=active, f_min=1.0,
                f_prev=f_prev, f_max=f_max)
    qp = make_qp()
    reference = qp.solve(**args)
    assert reference.success
    variants = [
        dict(F_des=F_des.tolist(), p_WC=p_WC.tolist(), n_W=n_W.tolist(), p_WO=tuple(p_WO)),
        dict(F_des=F_des.reshape(6, 1), p_WC=p_WC.reshape(-1), n_W=n_W.reshape(-1)),
        dict(mu=np.float64(0.5), active=[1, 1, 0, 1], f_min=1, f_max=[np.inf, 2, np.inf, np.inf]),
        dict(mu=np.full(4, 0.5), f_prev=f_prev.reshape(-1)),
        dict(mu=[0.5], f_prev=f_prev.tolist(), p_WC=np.asfortranarray(p_WC)),
    ]
    for variant in variants:
        solution = qp.solve(**{**args, **variant})
        assert solution.success
        np.testing.assert_array_equal(solution.f, reference.f)
        np.testing.assert_array_equal(solution.lam, reference.lam)
        np.testing.assert_array_equal(solution.delta, reference.delta)
    assert qp.failures == 0


def test_returned_arrays_are_the_callers():
    """Writing into a returned solution (or into :attr:`f_prev`) changes neither the
    remembered previous solution nor the next solve, on success or on failure."""
    p_WC, n_W, p_WO = cylinder_grasp()
    F_1 = np.array([0.0, 0.0, WEIGHT, 0.0, 0.0, 0.0])
    F_2 = np.array([1.0, 0.0, WEIGHT, 0.0, 0.0, 0.0])
    qp, twin = make_qp(), make_qp()
    first = qp.solve(F_1, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_min=0.0)
    twin.solve(F_1, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_min=0.0)
    remembered = qp.f_prev
    first.f[:] = 7.0
    first.lam[:] = 7.0
    qp.f_prev[:] = 7.0
    np.testing.assert_array_equal(qp.f_prev, remembered)
    bad = qp.solve(np.full(6, np.nan), p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_min=0.0)
    assert not bad.success
    np.testing.assert_array_equal(bad.f, remembered)
    bad.f[:] = 9.0
    bad.lam[:] = 9.0
    second, expected = (q.solve(F_2, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_min=0.0)
                        for q in (qp, twin))
    np.testing.assert_array_equal(second.f, expected.f)
    np.testing.assert_array_equal(second.lam, expected.lam)


def test_solver_failure_is_reported_and_recovers():
    """A solve the solver gives up on (here its iteration limit) returns success=False and the
    previous forces rather than a partial answer, and does not poison the next solve."""
    p_WC, n_W, p_WO = cylinder_grasp()
    F_des = np.array([0.0, 0.0, WEIGHT, 0.0, 0.0, -0.05])
    qp = make_qp(solver_options={"iter_limit": 1})
    bad = qp.solve(F_des, p_WC, n_W, p_WO, 0.5, ALL_ACTIVE, f_min=1.0)
    assert not bad.success and qp.failures == 1
    np.testing.assert_array_equal(bad.f, 0.0)
    good = make_qp().solve(F_des, p_WC, n_W, p_WO, 0.5, ALL_ACTIVE, f_min=1.0)
    assert good.success
    qp._daqp.settings = {"iter_limit": 10000}
    again = qp.solve(F_des, p_WC, n_W, p_WO, 0.5, ALL_ACTIVE, f_min=1.0)
    assert again.success and qp.failures == 1
    np.testing.assert_allclose(again.f, good.f, atol=1e-12)


@pytest.mark.parametrize("flag, x", [(-1, np.zeros(12)), (1, np.full(12, np.nan))])
def test_infeasible_or_nan_solver_answer_is_a_failure(flag, x):
    """An exit flag of infeasibility, or NaN reported as optimal (which DAQP does for NaN data),
    is a failure that returns the previous forces."""

    class Stub:
        def update(self, **kwargs):
            return 0

        def solve(self):
            return x, 0.0, flag, {}

    p_WC, n_W, p_WO = cylinder_grasp()
    F_des = np.array([0.0, 0.0, WEIGHT, 0.0, 0.0, 0.0])
    qp = make_qp()
    good = qp.solve(F_des, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_min=0.0)
    qp._daqp, real = Stub(), qp._daqp
    bad = qp.solve(F_des, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_min=0.0)
    assert not bad.success and qp.failures == 1
    np.testing.assert_array_equal(bad.f, good.f)
    np.testing.assert_array_equal(bad.lam, good.lam)
    qp._daqp = real
    assert qp.solve(F_des, p_WC, n_W, p_WO, 1.0, ALL_ACTIVE, f_min=0.0).success


def test_finite_but_overflowing_input_fails_softly():
    p_WC, n_W, p_WO = cylinder_grasp()
    qp = make_qp()
    with np.errstate(over="ignore", invalid="ignore"):
        bad = qp.solve(np.array([0.0, 0.0, 1e300, 0.0, 0.0, 0.0]), p_WC, n_W, p_WO, 1.0,
                       ALL_ACTIVE, f_min=0.0)
    assert not bad.success and qp.failures == 1
    np.testing.assert_array_equal(bad.f, 0.0)
