"""Grasp-quality metrics of the paper's §3 and the quality rate of §4.2, in pure numpy.

Equation numbers are those of Fan et al., "Real-Time Finger Gaits Planning for Dexterous
Manipulation". A hand has 4 fingers x 3 joints, so joint arrays are (4, 3) (finger, joint)
or (3,) for one finger. Positions are in metres, expressed in the world frame W: ``p_WC`` are
the fingertip contact points, ``p_static`` the three that hold the object, ``p_free`` the
fingertip of the gaiting finger I_b.

Scaling: Q_o and the remaining grasp quality are both *twice* an area (m^2), so a remaining
triangle compares directly against the four-contact hull.
"""

from typing import NamedTuple

import numpy as np

# A triangle whose doubled area is below this fraction of its squared longest edge is treated
# as a segment: its unit normal would be dominated by rounding.
_COLLINEAR_REL_TOL = 1e-12

# Distance to a joint limit, as a fraction of the joint's range, below which c_Ib's log is
# clipped. ln(0.25 / 1e-9) + 1 ~ 20: large enough to dominate the rate, still finite.
_LIMIT_DISTANCE_FLOOR = 1e-9


def _limits(q, q_min, q_max):
    q = np.asarray(q, dtype=float)
    q_min = np.broadcast_to(np.asarray(q_min, dtype=float), q.shape)
    q_max = np.broadcast_to(np.asarray(q_max, dtype=float), q.shape)
    q_range = q_max - q_min
    if np.any(q_range <= 0.0):
        raise ValueError("every joint needs q_max > q_min")
    return q, q_min, q_max, q_range


def _normalized_offset(q, q_min, q_max):
    """(q - qbar) / (q_max - q_min), the summand of eq. (1)."""
    q, q_min, q_max, q_range = _limits(q, q_min, q_max)
    return (q - 0.5 * (q_max + q_min)) / q_range


def hand_manipulability(q, q_min, q_max) -> float:
    """Q_h of eq. (1): -1/2 sum over all joints of ((q - qbar) / (q_max - q_min))^2.

    Works for any array shape (the whole hand (4, 3), one finger (3,), ...); q_min and q_max
    broadcast against q. Zero with every joint at mid-range, -1/8 per joint at a limit.
    """
    return -0.5 * float(np.sum(_normalized_offset(q, q_min, q_max) ** 2))


def finger_manipulability(q_f, q_min_f, q_max_f) -> float:
    """The per-finger manipulability of §3: -sum_i ((q^i - qbar^i) / (q_max^i - q_min^i))^2.

    As the paper writes it, without eq. (1)'s factor 1/2; it only ranks fingers against each
    other in :func:`choose_breaking_finger`.
    """
    return -float(np.sum(_normalized_offset(q_f, q_min_f, q_max_f) ** 2))


class _Triangle(NamedTuple):
    p: np.ndarray  # (3, 3) vertices, one per row
    e: np.ndarray  # (3, 3) e[i] runs from vertex i to vertex i + 1
    normal: np.ndarray  # (p_1 - p_0) x (p_2 - p_0): vertices are counter-clockwise about it
    two_area: float
    degenerate: bool  # collinear (or coincident) vertices


def _static_triangle(p_static) -> _Triangle:
    p_static = np.asarray(p_static, dtype=float).reshape(3, 3)
    e = np.roll(p_static, -1, axis=0) - p_static
    normal = np.cross(e[0], -e[2])
    two_area = float(np.linalg.norm(normal))
    longest_sq = float(np.max(np.sum(e**2, axis=1)))
    degenerate = longest_sq == 0.0 or two_area <= _COLLINEAR_REL_TOL * longest_sq
    return _Triangle(p_static, e, normal, two_area, degenerate)


def _segment_quality(p_static, p_free):
    """Twice the area of hull(segment, p_free) when the static contacts are collinear.

    No plane is defined then, so nothing is projected: the hull lies in the plane through the
    segment and p_free, and its doubled area is |segment| * distance(p_free, segment's line).
    """
    pairs = ((0, 1), (1, 2), (2, 0))
    i, j = max(pairs, key=lambda ij: np.sum((p_static[ij[1]] - p_static[ij[0]]) ** 2))
    return float(np.linalg.norm(np.cross(p_static[j] - p_static[i], p_free - p_static[i])))


def _edge_excess(triangle, p_free):
    """Per-edge doubled area that hull(triangle, x) gains beyond the triangle, and its gradient.

    With n the unit normal of the triangle (vertices counter-clockwise about n) and e_i its
    edges, m_i = n x e_i is the in-plane *inward* normal of edge i scaled by |e_i|, and
    s_i(x) = m_i . (x - p_i) is twice the signed area of (p_i, p_i+1, x). Edge i is visible
    from x exactly when s_i < 0, and the hull then adds the triangle (p_i, p_i+1, x) of doubled
    area -s_i. Because m_i is in-plane, s_i(p_free) = s_i(proj(p_free)): the projection of
    eq. (2) comes for free.
    """
    m = np.cross(triangle.normal / triangle.two_area, triangle.e)
    s = np.einsum("ij,ij->i", m, p_free - triangle.p)
    visible = s < 0.0
    return np.where(visible, -s, 0.0), -m[visible].sum(axis=0)


def object_grasp_quality(p_static, p_free) -> float:
    """Q_o of eq. (2): 2 Area(hull(p_1, p_2, p_3, proj(p_free))).

    Args:
        p_static: (3, 3) rows are the static contact points p_WC of the three holding fingers.
        p_free: (3,) the free fingertip p_WC of finger I_b; it is projected onto their plane.

    With proj(p_free) inside the triangle this is the triangle's doubled area; outside, the
    hull is the triangle plus one triangle from proj(p_free) to each edge it can see (one edge
    beyond an edge, two in a vertex region). Collinear static contacts define no plane: the
    value is then twice the area of hull(their segment, p_free), unprojected, and finite.
    """
    triangle = _static_triangle(p_static)
    p_free = np.asarray(p_free, dtype=float).reshape(3)
    if triangle.degenerate:
        return _segment_quality(triangle.p, p_free)
    excess, _ = _edge_excess(triangle, p_free)
    return triangle.two_area + float(excess.sum())


def object_grasp_quality_gradient(p_static, p_free) -> np.ndarray:
    """dQ_o/dp_free (3,), the vector with Qdot_o = (dQ_o/dp_free) . v_free of eq. (6).

    Eq. (6) writes one edge, ||p_2 - p_3|| n_1. In general the gradient is the sum over the
    edges visible from proj(p_free) of |e| n_e, n_e the in-plane outward unit normal of e: zero
    inside the triangle, one edge's term beyond it, two terms in a vertex region. It lies in
    the triangle's plane, so motion along the normal (which the projection discards) does not
    change Q_o. On a kink (proj(p_free) exactly on an edge's line) the one-sided gradient from
    inside that edge is returned. Collinear static contacts give zero: with no plane there is
    no in-plane direction to recommend.
    """
    triangle = _static_triangle(p_static)
    if triangle.degenerate:
        return np.zeros(3)
    _, dQ_o = _edge_excess(triangle, np.asarray(p_free, dtype=float).reshape(3))
    return dQ_o


def remaining_grasp_quality(p_static) -> float:
    """Twice the area of the triangle of three contacts (§3's "grasp quality of remaining
    fingers"), scaled like Q_o of eq. (2) so the two compare directly."""
    return _static_triangle(p_static).two_area


def overall_quality(Q_o, Q_h, w1=0.99, w2=0.01) -> float:
    """Q of eq. (3): w1 Q_o + w2 Q_h (w1, w2 the paper's §6.2 weights by default)."""
    return float(w1 * Q_o + w2 * Q_h)


def default_q_thres(q_min, q_max) -> np.ndarray:
    """The paper's threshold q_thres = 0.25 (q_max - q_min) for c_Ib (§6.2)."""
    return 0.25 * (np.asarray(q_max, dtype=float) - np.asarray(q_min, dtype=float))


def joint_limit_weights(q_f, q_min_f, q_max_f, q_thres_f) -> np.ndarray:
    """c_Ib of §4.2 (the weights in eq. (7)), one per joint of the free finger.

    1 while |q - qbar| <= q_thres; below the band ln((qbar - q_min - q_thres) / (q - q_min)) + 1,
    above it ln((q_max - qbar - q_thres) / (q_max - q)) + 1. Both logs are 0 at the band edges,
    so c is continuous and grows without bound towards a limit. The distance to the limit is
    floored at a tiny fraction of the range so that at or beyond a limit c stays finite (~20)
    and still pushes the joint back.

    Requires 0 <= q_thres < (q_max - q_min) / 2, else the band would reach the limits.
    """
    q, q_min, q_max, q_range = _limits(q_f, q_min_f, q_max_f)
    q_thres = np.broadcast_to(np.asarray(q_thres_f, dtype=float), q.shape)
    band_to_limit = 0.5 * q_range - q_thres
    if np.any(q_thres < 0.0) or np.any(band_to_limit <= 0.0):
        raise ValueError("need 0 <= q_thres < (q_max - q_min) / 2")
    floor = _LIMIT_DISTANCE_FLOOR * q_range
    offset = q - 0.5 * (q_max + q_min)
    below = np.log(band_to_limit / np.maximum(q - q_min, floor)) + 1.0
    above = np.log(band_to_limit / np.maximum(q_max - q, floor)) + 1.0
    return np.where(offset < -q_thres, below, np.where(offset > q_thres, above, 1.0))


def quality_rate_gradient(
    p_static, p_free, J_free, q_f, q_min_f, q_max_f, q_thres_f, w1=0.99, w2=0.01
) -> np.ndarray:
    """g (3,) with Qdot = g . qdot_Ib, the objective of LP (8a) as written in eq. (7).

    g = w1 J^T dQ_o/dp_free + w2 c_Ib * (qbar - q) / (q_max - q_min)^2, with J_free the 3x3
    translational Jacobian of the free fingertip p_WC w.r.t. its finger's three joints (so
    v_free = J_free qdot_Ib). Only the free finger's joints enter Qdot_h: they are the LP's
    decision variables. With every c_Ib = 1 this is exactly the gradient of
    w1 Q_o + w2 Q_h(finger I_b); c_Ib > 1 deliberately over-weights joints near their limits.
    """
    q, q_min, q_max, q_range = _limits(q_f, q_min_f, q_max_f)
    J_free = np.asarray(J_free, dtype=float).reshape(3, 3)
    c = joint_limit_weights(q, q_min, q_max, q_thres_f)
    dQ_o = object_grasp_quality_gradient(p_static, p_free)
    return w1 * (J_free.T @ dQ_o) + w2 * c * (0.5 * (q_max + q_min) - q) / q_range**2


def choose_breaking_finger(q, q_min, q_max, p_W, w1=0.99, w2=0.01) -> int:
    """The finger I_b that should break contact next, by §3's rule.

    Finger k scores w1 * remaining_grasp_quality(the other three contacts)
    - w2 * finger_manipulability(finger k): the preferred finger has small manipulability (it
    is near its limits) and leaves a large triangle behind. Returns the argmax (the lowest
    index on a tie).

    Args:
        q, q_min, q_max: (4, 3) joint angles and limits (limits may broadcast).
        p_W: (4, 3) row k is finger k's contact point p_WC.

    §3's other rule, "a finger that is already free continues its gait", needs state and
    belongs to the grasp-quality analyzer system; this function is only the choice among four
    fingers in static contact.
    """
    q = np.asarray(q, dtype=float).reshape(4, 3)
    q_min = np.broadcast_to(np.asarray(q_min, dtype=float), q.shape)
    q_max = np.broadcast_to(np.asarray(q_max, dtype=float), q.shape)
    p_W = np.asarray(p_W, dtype=float).reshape(4, 3)
    scores = [
        w1 * remaining_grasp_quality(np.delete(p_W, k, axis=0))
        - w2 * finger_manipulability(q[k], q_min[k], q_max[k])
        for k in range(4)
    ]
    return int(np.argmax(scores))
