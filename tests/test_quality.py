"""Tests of drake_gait.quality: eq. (1)-(3), (6)-(7), c_Ib and the breaking-finger rule."""

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from drake_gait.quality import (
    choose_breaking_finger,
    default_q_thres,
    finger_manipulability,
    hand_manipulability,
    joint_limit_weights,
    normal_gap,
    object_grasp_quality,
    object_grasp_quality_gradient,
    overall_quality,
    quality_rate_gradient,
    remaining_grasp_quality,
    turned_back,
)

# Unit right triangle in z = 0, counter-clockwise about +z; with (0, 1, 0) a unit square.
P_UNIT = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
PAPER = (0.99, 0.01, 0.0)
"""w1, w2 and max_normal_gap of §3's choice as the paper has it (§6.2's weights, no gap rule)."""


def _rotation(seed):
    """A fixed proper rotation, so planes are not axis-aligned."""
    Q, R = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    Q = Q @ np.diag(np.sign(np.diag(R)))
    return Q if np.linalg.det(Q) > 0 else -Q


def _central_difference(f, x, h=1e-6):
    return np.array([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(3)])


# --- Q_h, eq. (1), and the §3 finger manipulability -------------------------------------------


def test_hand_manipulability_zero_at_mid_range():
    q_min, q_max = np.full((4, 3), -1.0), np.full((4, 3), 2.0)
    assert hand_manipulability(np.full((4, 3), 0.5), q_min, q_max) == 0.0


def test_hand_manipulability_hand_worked():
    # Range 2, mid 1. Two joints 0.5 off mid-range (normalised 0.25 each), one at a limit (0.5).
    q = np.ones((4, 3))
    q[0, 1], q[2, 2], q[3, 0] = 1.5, 0.5, 2.0
    expected = -0.5 * (0.25**2 + 0.25**2 + 0.5**2)
    assert hand_manipulability(q, 0.0, 2.0) == pytest.approx(expected, abs=1e-15)


def test_finger_manipulability_has_no_half():
    q_f = np.array([1.5, 1.0, 0.0])  # normalised offsets 0.25, 0, -0.5 on range [0, 2]
    assert finger_manipulability(q_f, np.zeros(3), np.full(3, 2.0)) == pytest.approx(
        -(0.25**2 + 0.5**2), abs=1e-15
    )
    assert finger_manipulability(q_f, 0.0, 2.0) == pytest.approx(
        2.0 * hand_manipulability(q_f, 0.0, 2.0), abs=1e-15
    )


def test_manipulability_rejects_empty_range():
    with pytest.raises(ValueError):
        hand_manipulability(np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 1.0]))


# --- Q_o, eq. (2), and the remaining grasp quality -------------------------------------------


@pytest.mark.parametrize(
    "p_free, expected",
    [
        ([0.0, 1.0, 0.0], 2.0),  # completes the unit square
        ([0.0, 1.0, 0.3], 2.0),  # off the plane: only its projection counts
        ([0.0, 1.0, -5.0], 2.0),
        ([0.7, 0.2, 0.5], 1.0),  # projects inside: the triangle's doubled area
        ([0.5, -1.0, 0.0], 2.0),  # beyond edge (0,0)-(1,0): triangle + base 1 x height 1
        ([2.0, 0.5, 0.1], 2.0),  # beyond edge (1,0)-(1,1)
        ([2.0, -1.0, 0.0], 3.0),  # vertex region of (1,0): both adjacent edges visible
        ([1.0, 0.0, 0.0], 1.0),  # on a vertex
    ],
)
def test_object_grasp_quality_hand_worked(p_free, expected):
    assert object_grasp_quality(P_UNIT, p_free) == pytest.approx(expected, abs=1e-14)


def test_object_grasp_quality_is_hull_area_in_any_plane():
    rng = np.random.default_rng(0)
    for trial in range(200):
        R, p_WO = _rotation(trial), rng.normal(size=3)
        p_static_2d = rng.uniform(-0.05, 0.05, size=(3, 2))
        p_free_2d = rng.uniform(-0.1, 0.1, size=2)
        lift = np.c_[np.vstack([p_static_2d, p_free_2d]), np.zeros(4)]
        p_W = lift @ R.T + p_WO
        p_W[3] += R[:, 2] * rng.normal()  # off the plane, along its normal
        expected = 2.0 * ConvexHull(np.vstack([p_static_2d, p_free_2d])).volume
        assert object_grasp_quality(p_W[:3], p_W[3]) == pytest.approx(expected, rel=1e-9)


def test_object_grasp_quality_order_of_static_contacts_does_not_matter():
    p_free = np.array([2.0, -1.0, 0.4])
    for order in ([0, 1, 2], [0, 2, 1], [2, 1, 0]):
        assert object_grasp_quality(P_UNIT[order], p_free) == pytest.approx(3.0, abs=1e-14)


def test_remaining_grasp_quality_scaled_like_q_o():
    assert remaining_grasp_quality(P_UNIT) == pytest.approx(1.0, abs=1e-15)
    p_inside = P_UNIT.mean(axis=0)
    assert remaining_grasp_quality(P_UNIT) == pytest.approx(
        object_grasp_quality(P_UNIT, p_inside), abs=1e-15
    )


def test_collinear_static_contacts_finite():
    p_static = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    p_free = np.array([1.0, 2.0, 0.0])
    # Hull of segment [0, 3] on the x axis and a point 2 away from it: doubled area 3 * 2.
    assert object_grasp_quality(p_static, p_free) == pytest.approx(6.0, abs=1e-12)
    np.testing.assert_array_equal(object_grasp_quality_gradient(p_static, p_free), np.zeros(3))
    coincident = np.zeros((3, 3))
    assert object_grasp_quality(coincident, p_free) == 0.0
    assert np.all(np.isfinite(object_grasp_quality_gradient(coincident, p_free)))
    assert remaining_grasp_quality(p_static) == 0.0


# --- dQ_o/dp_free, eq. (6) generalised --------------------------------------------------------


def _test_points(p_static, d=0.3):
    """Points in every region of the triangle's plane, keyed by region name."""
    c = p_static.mean(axis=0)
    n = np.cross(p_static[1] - p_static[0], p_static[2] - p_static[0])
    n /= np.linalg.norm(n)
    outward = []
    points = {"inside": c + 0.1 * (p_static[0] - c)}
    for i in range(3):
        a, b = p_static[i], p_static[(i + 1) % 3]
        n_out = np.cross(b - a, n)
        n_out /= np.linalg.norm(n_out)
        outward.append(n_out)
        points[f"beyond edge {i}"] = 0.5 * (a + b) + d * n_out
    for i in range(3):
        # Vertex i sits between edge i-1 and edge i; the sum of their outward normals points
        # into its vertex region.
        points[f"vertex {i}"] = p_static[i] + d * (outward[i - 1] + outward[i])
    return points, n, outward


@pytest.mark.parametrize("offplane", [0.0, 0.7])
def test_q_o_gradient_matches_finite_differences_in_every_region(offplane):
    R = _rotation(3)
    p_static = np.array([[0.0, 0.0, 0.0], [1.3, 0.1, 0.0], [0.4, 0.9, 0.0]]) @ R.T + [1, 2, 3]
    points, n, _ = _test_points(p_static)
    for region, p in points.items():
        p = p + offplane * n
        fd = _central_difference(lambda x: object_grasp_quality(p_static, x), p)
        grad = object_grasp_quality_gradient(p_static, p)
        np.testing.assert_allclose(grad, fd, atol=1e-8, err_msg=region)
        assert abs(grad @ n) < 1e-12, region  # in-plane: the projection drops normal motion
        if region == "inside":
            np.testing.assert_array_equal(grad, np.zeros(3))
        else:
            assert np.linalg.norm(grad) > 0.5, region


def test_q_o_gradient_hand_worked_edge_and_vertex():
    # Beyond edge (0,0)-(1,0): |e| = 1 times outward normal -y.
    np.testing.assert_allclose(
        object_grasp_quality_gradient(P_UNIT, [0.5, -1.0, 0.2]), [0.0, -1.0, 0.0], atol=1e-15
    )
    # Beyond the hypotenuse (1,1)-(0,0): |e| = sqrt 2 times (-1, 1)/sqrt 2.
    np.testing.assert_allclose(
        object_grasp_quality_gradient(P_UNIT, [0.0, 1.0, 0.0]), [-1.0, 1.0, 0.0], atol=1e-15
    )
    # Vertex region of (1,0): edges (0,0)-(1,0) and (1,0)-(1,1) both visible.
    np.testing.assert_allclose(
        object_grasp_quality_gradient(P_UNIT, [2.0, -1.0, 0.0]), [1.0, -1.0, 0.0], atol=1e-15
    )


# --- eq. (3) -----------------------------------------------------------------------------------


def test_overall_quality_hand_worked():
    assert overall_quality(2.0, -0.5, 0.99, 0.01) == pytest.approx(0.99 * 2.0 - 0.01 * 0.5,
                                                                  abs=1e-15)
    assert overall_quality(2.0, -0.5, w1=0.3, w2=0.7) == pytest.approx(0.25, abs=1e-15)


# --- the turn lead of the Q_o gradient (an extension) -----------------------------------------


def test_turned_back_hand_worked_about_z():
    """0.2 rad/s about +z for 2.5 s: back by 0.5 rad about the vertical through the centre."""
    centre = np.array([1.0, 2.0, 3.0])
    points = centre + np.array([[0.1, 0.0, 0.5], [0.0, -0.2, 0.0], [0.0, 0.0, 0.7]])
    got = turned_back(points, centre, [0.0, 0.0, 0.2], 2.5)
    c, s = np.cos(0.5), np.sin(0.5)
    expected = centre + np.array([[0.1 * c, -0.1 * s, 0.5], [-0.2 * s, -0.2 * c, 0.0],
                                  [0.0, 0.0, 0.7]])  # a point on the axis stays
    np.testing.assert_allclose(got, expected, atol=1e-15)


def test_turned_back_undoes_the_turn_about_any_axis():
    """Rigid, about the axis through the centre, and for a short lead the points move by
    -ω × (p - c) · lead: the velocity of points turning with ω, backwards."""
    rng = np.random.default_rng(4)
    points, centre, omega = rng.normal(size=(3, 3)), rng.normal(size=3), rng.normal(size=3)
    got = turned_back(points, centre, omega, 1.3)
    d = lambda p: np.linalg.norm(p[:, None] - p[None], axis=2)  # noqa: E731
    np.testing.assert_allclose(d(got), d(points), atol=1e-12)
    np.testing.assert_allclose((got - centre) @ omega, (points - centre) @ omega, atol=1e-12)
    h = 1e-6
    step = (turned_back(points, centre, omega, h) - points) / h
    np.testing.assert_allclose(step, -np.cross(omega, points - centre), atol=1e-5)
    # Forwards again by the same angle gives the points back.
    np.testing.assert_allclose(turned_back(got, centre, -omega, 1.3), points, atol=1e-12)


def test_turned_back_stops_at_its_angle_limit():
    """0.4 rad/s for 3.5 s would be 1.4 rad back; the limit 0.5 rad turns them back 0.5 rad
    (as 0.2 rad/s for 2.5 s would), and a lead under the limit is untouched by it."""
    centre = np.array([0.0, 0.0, 1.0])
    points = centre + np.array([[0.1, 0.0, 0.0], [0.0, 0.3, 0.2]])
    np.testing.assert_allclose(turned_back(points, centre, [0.0, 0.0, 0.4], 3.5, 0.5),
                               turned_back(points, centre, [0.0, 0.0, 0.2], 2.5), atol=1e-15)
    np.testing.assert_array_equal(turned_back(points, centre, [0.0, 0.0, 0.1], 3.5, 0.5),
                                  turned_back(points, centre, [0.0, 0.0, 0.1], 3.5))


def test_turned_back_without_turn_or_lead_is_the_identity():
    points = np.arange(9.0).reshape(3, 3)
    np.testing.assert_array_equal(turned_back(points, np.zeros(3), np.zeros(3), 3.5), points)
    np.testing.assert_array_equal(turned_back(points, np.zeros(3), [0, 0, 0.2], 0.0), points)


# --- c_Ib of §4.2 ------------------------------------------------------------------------------

Q_MIN, Q_MAX = np.zeros(3), np.full(3, 4.0)  # mid 2, q_thres 1: band [1, 3]


def test_default_q_thres_is_a_quarter_of_the_range():
    np.testing.assert_allclose(default_q_thres(Q_MIN, Q_MAX), [1.0, 1.0, 1.0])
    np.testing.assert_allclose(default_q_thres([-1.0, 0.0], [1.0, 0.4]), [0.5, 0.1])


def test_joint_limit_weights_three_branches():
    q = np.array([0.5, 2.9, 3.75])
    expected = [np.log((2 - 0 - 1) / 0.5) + 1, 1.0, np.log((4 - 2 - 1) / 0.25) + 1]
    c = joint_limit_weights(q, Q_MIN, Q_MAX, default_q_thres(Q_MIN, Q_MAX))
    np.testing.assert_allclose(c, expected, rtol=1e-14)


def test_joint_limit_weights_continuous_at_band_edges():
    thres = default_q_thres(Q_MIN, Q_MAX)
    for edge in (1.0, 3.0):
        np.testing.assert_array_equal(joint_limit_weights(np.full(3, edge), Q_MIN, Q_MAX, thres), 1)
        for side in (-1e-9, 1e-9):
            c = joint_limit_weights(np.full(3, edge + side), Q_MIN, Q_MAX, thres)
            np.testing.assert_allclose(c, 1.0, atol=1e-8)


def test_joint_limit_weights_finite_and_large_at_and_beyond_limits():
    thres = default_q_thres(Q_MIN, Q_MAX)
    near = joint_limit_weights(np.array([1e-3, 2.0, 4.0 - 1e-3]), Q_MIN, Q_MAX, thres)
    at = joint_limit_weights(np.array([0.0, 2.0, 4.0]), Q_MIN, Q_MAX, thres)
    beyond = joint_limit_weights(np.array([-1.0, 2.0, 5.0]), Q_MIN, Q_MAX, thres)
    for c in (at, beyond):
        assert np.all(np.isfinite(c))
        assert c[0] > 10.0 and c[2] > 10.0
        assert c[0] >= near[0] and c[2] >= near[2]


def test_joint_limit_weights_broadcast_limits_and_thresholds_against_q():
    q = np.array([[0.5, 2.0, 3.75], [2.9, 1.0, 0.0]])
    c = joint_limit_weights(q, 0.0, 4.0, 1.0)
    assert c.shape == (2, 3)
    np.testing.assert_array_equal(c[0], joint_limit_weights(q[0], Q_MIN, Q_MAX, np.ones(3)))
    np.testing.assert_array_equal(c[1], joint_limit_weights(q[1], Q_MIN, Q_MAX, np.ones(3)))


def test_joint_limit_weights_rejects_band_reaching_limits():
    with pytest.raises(ValueError):
        joint_limit_weights(np.full(3, 2.0), Q_MIN, Q_MAX, np.full(3, 2.0))


# --- Qdot of eq. (7) ---------------------------------------------------------------------------

L1, L2 = 0.05, 0.04
P_BASE = np.array([0.08, 0.03, 0.06])


def _finger_fk(q):
    """Fingertip p_WF of a yaw-pitch-pitch finger at P_BASE."""
    r = L1 * np.cos(q[1]) + L2 * np.cos(q[1] + q[2])
    z = L1 * np.sin(q[1]) + L2 * np.sin(q[1] + q[2])
    return P_BASE + np.array([r * np.cos(q[0]), r * np.sin(q[0]), z])


def _finger_jacobian(q):
    r = L1 * np.cos(q[1]) + L2 * np.cos(q[1] + q[2])
    dr = [-L1 * np.sin(q[1]) - L2 * np.sin(q[1] + q[2]), -L2 * np.sin(q[1] + q[2])]
    dz = [L1 * np.cos(q[1]) + L2 * np.cos(q[1] + q[2]), L2 * np.cos(q[1] + q[2])]
    c, s = np.cos(q[0]), np.sin(q[0])
    return np.array(
        [
            [-r * s, dr[0] * c, dr[1] * c],
            [r * c, dr[0] * s, dr[1] * s],
            [0.0, dz[0], dz[1]],
        ]
    )


def test_test_finger_jacobian_is_true_jacobian():
    q = np.array([0.3, -0.4, 0.9])
    fd = np.column_stack(
        [(_finger_fk(q + 1e-6 * e) - _finger_fk(q - 1e-6 * e)) / 2e-6 for e in np.eye(3)]
    )
    np.testing.assert_allclose(_finger_jacobian(q), fd, atol=1e-9)


def test_quality_rate_matches_time_derivative_of_q():
    """With every c = 1, g . qdot = d/dt [w1 Q_o(FK(q)) + w2 Q_h(q)] along any qdot."""
    rng = np.random.default_rng(1)
    p_static = np.array([[0.03, 0.0, 0.01], [-0.015, 0.026, 0.0], [-0.015, -0.026, -0.01]])
    q_min, q_max = np.array([-0.6, -1.2, 0.0]), np.array([0.6, 0.8, 1.8])
    q_thres = default_q_thres(q_min, q_max)
    q_mid = 0.5 * (q_min + q_max)
    w1, w2 = 0.99, 0.01

    def overall(q):
        Q_o = object_grasp_quality(p_static, _finger_fk(q))
        return overall_quality(Q_o, hand_manipulability(q, q_min, q_max), w1, w2)

    outside = 0
    for _ in range(100):
        q = q_mid + 0.95 * q_thres * rng.uniform(-1, 1, 3)
        np.testing.assert_array_equal(joint_limit_weights(q, q_min, q_max, q_thres), 1.0)
        g = quality_rate_gradient(
            p_static, _finger_fk(q), _finger_jacobian(q), q, q_min, q_max, q_thres, w1, w2
        )
        for qdot in rng.normal(size=(3, 3)):
            h = 1e-6
            fd = (overall(q + h * qdot) - overall(q - h * qdot)) / (2 * h)
            assert g @ qdot == pytest.approx(fd, abs=1e-10)
        outside += np.any(object_grasp_quality_gradient(p_static, _finger_fk(q)) != 0)
    assert outside > 50  # the Q_o term, not only Q_h, was exercised


def test_quality_rate_weights_manipulability_near_a_limit():
    q_min, q_max = np.zeros(3), np.full(3, 4.0)
    q = np.array([0.1, 2.0, 2.0])  # joint 0 below the band, towards q_min
    zero_J = np.zeros((3, 3))
    g = quality_rate_gradient(
        P_UNIT, P_UNIT[0], zero_J, q, q_min, q_max, default_q_thres(q_min, q_max), 0.99, 0.01
    )
    unweighted = 0.01 * (2.0 - 0.1) / 16.0
    c0 = np.log(1.0 / 0.1) + 1.0
    np.testing.assert_allclose(g, [c0 * unweighted, 0.0, 0.0], rtol=1e-14)
    assert g[0] > 0.0  # pushes the joint back up, away from q_min


# --- §3 breaking-finger choice -----------------------------------------------------------------


def test_breaking_finger_is_the_one_near_its_limits():
    q_min, q_max = np.full((4, 3), -1.0), np.full((4, 3), 1.0)
    q = np.zeros((4, 3))
    q[2] = [0.9, -0.8, 0.1]
    side = 0.05
    square = np.array([[0, 0, 0], [side, 0, 0], [side, side, 0], [0, side, 0]], dtype=float)
    assert choose_breaking_finger(q, q_min, q_max, square, *PAPER) == 2
    q[2], q[0] = 0.0, [-0.95, 0.0, 0.0]
    assert choose_breaking_finger(q, q_min, q_max, square, *PAPER) == 0


def test_breaking_finger_skips_the_excluded_fingers():
    q_min, q_max = np.full((4, 3), -1.0), np.full((4, 3), 1.0)
    q = np.zeros((4, 3))
    q[2], q[0] = [0.9, -0.8, 0.1], [0.5, 0.5, 0.0]  # finger 2 nearest its limits, then 0
    side = 0.05
    square = np.array([[0, 0, 0], [side, 0, 0], [side, side, 0], [0, side, 0]], dtype=float)
    assert choose_breaking_finger(q, q_min, q_max, square, *PAPER, exclude=[2]) == 0
    assert choose_breaking_finger(q, q_min, q_max, square, *PAPER, exclude=[2, 0]) in (1, 3)
    # Excluding every finger leaves the paper's choice.
    assert choose_breaking_finger(q, q_min, q_max, square, *PAPER, exclude=[0, 1, 2, 3]) == 2


def test_breaking_finger_leaves_the_biggest_triangle_at_equal_manipulability():
    q_min, q_max = np.full((4, 3), -1.0), np.full((4, 3), 1.0)
    q = np.full((4, 3), 0.3)
    # Finger 1 sits inside the triangle of the others: without it the hull is unchanged.
    p_W = np.array([[0.0, 0.0, 0.0], [0.02, 0.01, 0.0], [0.06, 0.0, 0.0], [0.03, 0.05, 0.0]])
    assert choose_breaking_finger(q, q_min, q_max, p_W, *PAPER) == 1
    p_W[[1, 3]] = p_W[[3, 1]]
    assert choose_breaking_finger(q, q_min, q_max, p_W, *PAPER) == 3


def _on_circle(degrees, radius=0.04):
    """Contact points on a vertical cylinder at these azimuths, and their inward normals."""
    a = np.radians(degrees)
    n = -np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
    return -radius * n, n


def test_normal_gap_is_the_widest_angle_between_the_normals_in_their_plane():
    assert normal_gap(*_on_circle([0, 90, 270])) == pytest.approx(np.pi, abs=1e-12)
    assert normal_gap(*_on_circle([0, 120, 240])) == pytest.approx(2 * np.pi / 3, abs=1e-12)
    assert normal_gap(*_on_circle([65, 120, -13])) == pytest.approx(np.radians(227), abs=1e-12)
    # Tilted out of the contacts' plane, a normal counts by its in-plane direction only.
    p, n = _on_circle([0, 90, 270])
    n[1] = (n[1] + [0.0, 0.0, 1.0]) / np.sqrt(2.0)
    assert normal_gap(p, n) == pytest.approx(np.pi, abs=1e-12)
    # Collinear contacts have no plane.
    p[:, 1] = 0.0
    p[:, 0] = [0.0, 0.01, 0.02]
    assert normal_gap(p, n) == 2 * np.pi


def test_max_normal_gap_keeps_a_finger_whose_partners_can_squeeze():
    q_min, q_max = np.full((4, 3), -1.0), np.full((4, 3), 1.0)
    q = np.zeros((4, 3))
    q[3] = 0.99  # finger 3 at its limits: §3's weighted sum removes it ...
    p_W, n_W = _on_circle([0, 60, 120, 240])
    assert choose_breaking_finger(q, q_min, q_max, p_W, 0.98, 0.02, 0.0) == 3
    # ... leaving three contacts on one half (normals 240° apart); a gap of at most
    # π + 0.1 leaves fingers 0, 1 and 2, and of them the weighted sum removes finger 1 (the
    # others' triangle is equilateral).
    kept = choose_breaking_finger(q, q_min, q_max, p_W, 0.98, 0.02, max_normal_gap=np.pi + 0.1,
                                  n_W=n_W)
    assert kept == 1
    # No finger qualifies below 0.5 rad: the smallest gap (finger 1's, 120°) is taken.
    q[1] = 0.99
    assert choose_breaking_finger(q, q_min, q_max, p_W, 0.98, 0.02, max_normal_gap=0.5,
                                  n_W=n_W) == 1


def test_quality_rate_gradient_uses_the_joint_limit_weights():
    """eq. (7)'s joint terms (computed in floats for speed) are c_Ib (qbar - q) / range², with
    c_Ib exactly as joint_limit_weights gives it: inside the band, near and beyond both
    limits. With J = 0 only those terms remain."""
    import drake_gait.quality as quality

    rng = np.random.default_rng(5)
    q_min, q_max = np.radians([-10.0, -45.0, -10.0]), np.radians([135.0, 45.0, 170.0])
    q_thres = quality.default_q_thres(q_min, q_max)
    for _ in range(500):
        q = rng.uniform(q_min - 0.2, q_max + 0.2)
        c = quality.joint_limit_weights(q, q_min, q_max, q_thres)
        g = quality.quality_rate_gradient(P_UNIT, [0.5, 0.5, 0.0], np.zeros((3, 3)), q, q_min,
                                          q_max, q_thres, w1=0.99, w2=1.0)
        expected = c * (0.5 * (q_max + q_min) - q) / (q_max - q_min) ** 2
        np.testing.assert_allclose(g, expected, rtol=1e-12, atol=0)
