"""Grasp-quality metrics of the paper's §3 and the quality rate of §4.2, in pure numpy.

Equation numbers are those of Fan et al., "Real-Time Finger Gaits Planning for Dexterous
Manipulation". A hand has 4 fingers x 3 joints, so joint arrays are (4, 3) (finger, joint)
or (3,) for one finger. Positions are in metres, expressed in the world frame W: ``p_WC`` are
the fingertip contact points, ``p_static`` the three that hold the object, ``p_free`` the
fingertip of the gaiting finger I_b.

Scaling: Q_o and the remaining grasp quality are both *twice* an area (m^2), so a remaining
triangle compares directly against the four-contact hull.
"""

import math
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
    q_min = np.asarray(q_min, dtype=float)
    q_max = np.asarray(q_max, dtype=float)
    if q_min.shape != q.shape:
        q_min = np.broadcast_to(q_min, q.shape)
    if q_max.shape != q.shape:
        q_max = np.broadcast_to(q_max, q.shape)
    q_range = q_max - q_min
    if (q_range <= 0.0).any():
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
    offset = _normalized_offset(q, q_min, q_max).ravel()
    return -0.5 * float(offset @ offset)


def finger_manipulability(q_f, q_min_f, q_max_f) -> float:
    """The per-finger manipulability of §3: -sum_i ((q^i - qbar^i) / (q_max^i - q_min^i))^2.

    As the paper writes it, without eq. (1)'s factor 1/2; it only ranks fingers against each
    other in :func:`choose_breaking_finger`.
    """
    offset = _normalized_offset(q_f, q_min_f, q_max_f).ravel()
    return -float(offset @ offset)


# The triangle geometry below runs several times per control tick on 3-vectors, so it is
# written in plain floats: each numpy call on a 3-vector costs ~1 µs (np.cross ~20 µs), a float
# operation ~0.05 µs. Vectors are tuples (x, y, z).


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _points(p, n: int) -> list:
    """``n`` points (rows of p) as float tuples."""
    rows = np.asarray(p, dtype=float).reshape(n, 3).tolist()
    return [tuple(r) for r in rows]


class _Triangle(NamedTuple):
    p: list  # three vertices (float tuples)
    e: list  # e[i] runs from vertex i to vertex i + 1
    normal: tuple  # (p_1 - p_0) x (p_2 - p_0): vertices are counter-clockwise about it
    two_area: float
    degenerate: bool  # collinear (or coincident) vertices


def _static_triangle(p_static) -> _Triangle:
    return _triangle(_points(p_static, 3))


def _triangle(p: list) -> _Triangle:
    e = [_sub(p[1], p[0]), _sub(p[2], p[1]), _sub(p[0], p[2])]
    normal = _cross(e[0], _sub(p[2], p[0]))
    two_area = math.sqrt(_dot(normal, normal))
    longest_sq = max(_dot(e_i, e_i) for e_i in e)
    degenerate = longest_sq == 0.0 or two_area <= _COLLINEAR_REL_TOL * longest_sq
    return _Triangle(p, e, normal, two_area, degenerate)


def _segment_quality(p_static: list, p_free: tuple) -> float:
    """Twice the area of hull(segment, p_free) when the static contacts are collinear.

    No plane is defined then, so nothing is projected: the hull lies in the plane through the
    segment and p_free, and its doubled area is |segment| * distance(p_free, segment's line).
    """
    pairs = ((0, 1), (1, 2), (2, 0))
    i, j = max(pairs, key=lambda ij: _dot(*2 * [_sub(p_static[ij[1]], p_static[ij[0]])]))
    c = _cross(_sub(p_static[j], p_static[i]), _sub(p_free, p_static[i]))
    return math.sqrt(_dot(c, c))


def _edge_excess(triangle: _Triangle, p_free: tuple):
    """Per-edge doubled area that hull(triangle, x) gains beyond the triangle, and its gradient.

    With n the unit normal of the triangle (vertices counter-clockwise about n) and e_i its
    edges, m_i = n x e_i is the in-plane *inward* normal of edge i scaled by |e_i|, and
    s_i(x) = m_i . (x - p_i) is twice the signed area of (p_i, p_i+1, x). Edge i is visible
    from x exactly when s_i < 0, and the hull then adds the triangle (p_i, p_i+1, x) of doubled
    area -s_i. Because m_i is in-plane, s_i(p_free) = s_i(proj(p_free)): the projection of
    eq. (2) comes for free.

    Returns the summed excess (a float) and its gradient (a float tuple).
    """
    a = triangle.two_area
    n = (triangle.normal[0] / a, triangle.normal[1] / a, triangle.normal[2] / a)
    excess, gx, gy, gz = 0.0, 0.0, 0.0, 0.0
    for p_i, e_i in zip(triangle.p, triangle.e):
        m = _cross(n, e_i)
        s_i = _dot(m, _sub(p_free, p_i))
        if s_i < 0.0:
            excess -= s_i
            gx, gy, gz = gx - m[0], gy - m[1], gz - m[2]
    return excess, (gx, gy, gz)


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
    (p_free,) = _points(p_free, 1)
    if triangle.degenerate:
        return _segment_quality(triangle.p, p_free)
    excess, _ = _edge_excess(triangle, p_free)
    return triangle.two_area + excess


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
    _, dQ_o = _edge_excess(triangle, _points(p_free, 1)[0])
    return np.array(dQ_o)


def turned_back(points, centre, omega, lead_time: float) -> np.ndarray:
    """``points`` (n, 3) rotated about the axis through ``centre`` along ``omega`` (rad/s) by
    −|omega|·lead_time: where points that turn with that angular velocity were ``lead_time``
    seconds ago (Rodrigues' formula). A zero rate or lead returns them unchanged."""
    points = np.asarray(points, dtype=float)
    wx, wy, wz = np.asarray(omega, dtype=float).reshape(3).tolist()
    rate = math.sqrt(wx * wx + wy * wy + wz * wz)
    if rate == 0.0 or lead_time == 0.0:
        return points
    kx, ky, kz = wx / rate, wy / rate, wz / rate
    angle = -rate * lead_time
    c, s = math.cos(angle), math.sin(angle)
    t = 1.0 - c
    # R = c I + s [k]x + (1 - c) k kᵀ, applied to the rows of points - centre.
    R_T = np.array([
        [c + t * kx * kx, t * kx * ky + s * kz, t * kx * kz - s * ky],
        [t * kx * ky - s * kz, c + t * ky * ky, t * ky * kz + s * kx],
        [t * kx * kz + s * ky, t * ky * kz - s * kx, c + t * kz * kz],
    ])
    return centre + (points - centre) @ R_T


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
    return _joint_limit_weights(*_limits(q_f, q_min_f, q_max_f), q_thres_f)


def _joint_limit_weights(q, q_min, q_max, q_range, q_thres) -> np.ndarray:
    q_thres = np.asarray(q_thres, dtype=float)
    band_to_limit = 0.5 * q_range - q_thres
    if (q_thres < 0.0).any() or (band_to_limit <= 0.0).any():
        raise ValueError("need 0 <= q_thres < (q_max - q_min) / 2")
    floor = _LIMIT_DISTANCE_FLOOR * q_range
    offset = q - 0.5 * (q_max + q_min)
    below = np.log(band_to_limit / np.maximum(q - q_min, floor)) + 1.0
    above = np.log(band_to_limit / np.maximum(q_max - q, floor)) + 1.0
    c = np.where(offset < -q_thres, below, np.where(offset > q_thres, above, 1.0))
    return np.broadcast_to(c, q.shape) if c.shape != q.shape else c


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
    q_thres = np.asarray(q_thres_f, dtype=float)
    if q_thres.shape != q.shape:
        q_thres = np.broadcast_to(q_thres, q.shape)
    gx, gy, gz = object_grasp_quality_gradient(p_static, p_free).tolist()
    J = np.asarray(J_free, dtype=float).reshape(3, 3).tolist()
    # In floats (the planner evaluates this every gaiting tick on 3 joints): w1 (dQ_o/dp)ᵀ J
    # plus w2 c_Ib (qbar - q) / range², c_Ib as joint_limit_weights computes it.
    g = []
    for j, (qi, lo, hi, r, th) in enumerate(zip(q.tolist(), q_min.tolist(), q_max.tolist(),
                                                 q_range.tolist(), q_thres.tolist())):
        if th < 0.0 or 0.5 * r - th <= 0.0:
            raise ValueError("need 0 <= q_thres < (q_max - q_min) / 2")
        joint = _limit_weight(qi, lo, hi, r, th) * (0.5 * (hi + lo) - qi) / (r * r)
        g.append(w1 * (gx * J[0][j] + gy * J[1][j] + gz * J[2][j]) + w2 * joint)
    return np.array(g)


def _limit_weight(q: float, q_min: float, q_max: float, q_range: float, q_thres: float) -> float:
    """One joint's c_Ib of joint_limit_weights, in floats (same formula, same floor)."""
    offset = q - 0.5 * (q_max + q_min)
    if -q_thres <= offset <= q_thres:
        return 1.0
    band_to_limit = 0.5 * q_range - q_thres
    floor = _LIMIT_DISTANCE_FLOOR * q_range
    to_limit = q - q_min if offset < -q_thres else q_max - q
    return math.log(band_to_limit / max(to_limit, floor)) + 1.0


def choose_breaking_finger(
    q, q_min, q_max, p_W, w1=0.99, w2=0.01, exclude=(), n_W=None, max_normal_gap=0.0
) -> int:
    """The finger I_b that should break contact next, by §3's rule.

    Finger k scores w1 * remaining_grasp_quality(the other three contacts)
    - w2 * finger_manipulability(finger k): the preferred finger has small manipulability (it
    is near its limits) and leaves a large triangle behind. Returns the argmax (the lowest
    index on a tie) among the fingers not in ``exclude`` (all four when it would leave none).

    Args:
        q, q_min, q_max: (4, 3) joint angles and limits (limits may broadcast).
        p_W: (4, 3) row k is finger k's contact point p_WC.
        exclude: fingers that may not be chosen (the analyzer's rest rule; empty is §3's rule).
        n_W, max_normal_gap: with (4, 3) inward contact normals and a gap > 0 (rad), only the
            fingers whose remaining three contacts have a :func:`normal_gap` of at most
            ``max_normal_gap`` are candidates (or, when none has, the one of the smallest gap):
            an extension, since an area says nothing of whether the three can squeeze the
            object between them (three contacts on one half of it have a large triangle).

    §3's other rule, "a finger that is already free continues its gait", needs state and
    belongs to the grasp-quality analyzer system; this function is only the choice among four
    fingers in static contact.
    """
    q = np.asarray(q, dtype=float).reshape(4, 3)
    offset = _normalized_offset(q, q_min, q_max)
    manipulability = (-(offset * offset).sum(axis=1)).tolist()  # finger_manipulability of each
    p = _points(p_W, 4)
    candidates = [k for k in range(4) if k not in exclude] or list(range(4))
    if max_normal_gap > 0.0:
        n = _points(n_W, 4)
        gaps = {k: _normal_gap([p[i] for i in range(4) if i != k],
                               [n[i] for i in range(4) if i != k]) for k in candidates}
        closed = [k for k in candidates if gaps[k] <= max_normal_gap]
        candidates = closed or [min(candidates, key=gaps.get)]
    scores = [
        w1 * _two_area(*(p[i] for i in range(4) if i != k)) - w2 * manipulability[k]
        for k in candidates
    ]
    return candidates[scores.index(max(scores))]  # the lowest index on a tie, as np.argmax


def normal_gap(p_static, n_static) -> float:
    """The widest angle (rad) between the inward normals of three contacts, as seen in the plane
    of the contacts: 2π minus the widest gap is the fan the normals span.

    The three can squeeze the object between them without friction only when the gap is below
    π (their normals then positively span the plane); the four-finger grasp of a cylinder, with
    one finger lifted, has a gap of π (two opposite fingers and one between), and friction
    closes gaps somewhat beyond it. Collinear contacts define no plane: 2π.
    """
    return _normal_gap(_points(p_static, 3), _points(n_static, 3))


def _normal_gap(p_static: list, n_static: list) -> float:
    """normal_gap of three contact points and normals given as float tuples."""
    triangle = _triangle(p_static)
    if triangle.degenerate:
        return 2.0 * math.pi
    a = triangle.two_area
    z = (triangle.normal[0] / a, triangle.normal[1] / a, triangle.normal[2] / a)
    x = triangle.e[0]
    norm = math.sqrt(_dot(x, x))
    x = (x[0] / norm, x[1] / norm, x[2] / norm)
    y = _cross(z, x)
    angles = sorted(math.atan2(_dot(n, y), _dot(n, x)) for n in n_static)
    return max(angles[1] - angles[0], angles[2] - angles[1], 2.0 * math.pi + angles[0] - angles[2])


def _two_area(a, b, c) -> float:
    """Twice the area of the triangle (a, b, c): remaining_grasp_quality of three points."""
    n = _cross(_sub(b, a), _sub(c, a))
    return math.sqrt(_dot(n, n))
