"""Grasp-quality metrics of the paper's §3 and the quality rate of §4.2, in plain floats behind
functions that take anything numpy converts.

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


# Everything below is computed in plain floats: the analyzer runs it every control tick and the
# planner every gaiting tick, on 3-vectors and 12 joints, and inside the control loop (the
# physics step between ticks evicts the caches) each numpy call costs several µs, a float
# operation ~0.1 µs. The public functions convert each argument once and call the float core
# (the functions taking float lists), which the analyzer calls directly. Vectors are float
# sequences (x, y, z).

_FLOAT = np.dtype(float)

_PARTNERS = ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2))
"""The three fingers other than k, in increasing order (the order fixes the sign of their
triangle's normal)."""


def _floats(x, shape: tuple) -> list:
    """x broadcast to ``shape``, flattened to a float list (one numpy call for a float array
    already of that shape)."""
    if type(x) is not np.ndarray or x.dtype is not _FLOAT or x.shape != shape:
        x = np.broadcast_to(np.asarray(x, dtype=float), shape)
    return (x if x.ndim == 1 else x.ravel()).tolist()


def _rows(x, n: int) -> list:
    """x reshaped to ``n`` rows of three, as float lists: points (p_static, p_free, ...) or the
    rows of a 3x3 matrix (one numpy call for a float array already of that shape)."""
    if type(x) is not np.ndarray or x.dtype is not _FLOAT or x.shape != (n, 3):
        x = np.asarray(x, dtype=float).reshape(n, 3)
    return x.tolist()


def _vector(x) -> list:
    """A 3-vector (3,) or (1, 3) as a float list (one numpy call for a float array (3,))."""
    if type(x) is not np.ndarray or x.dtype is not _FLOAT or x.shape != (3,):
        x = np.asarray(x, dtype=float).reshape(3)
    return x.tolist()


def _limits(q, q_min, q_max):
    """q's shape, and q and its limits (broadcast against q) as flat float lists."""
    if type(q) is not np.ndarray:
        q = np.asarray(q, dtype=float)
    shape = q.shape
    return shape, _floats(q, shape), _floats(q_min, shape), _floats(q_max, shape)


def _mid_and_range(q_min: list, q_max: list) -> tuple[list, list]:
    """qbar = (q_max + q_min) / 2 and q_max - q_min per joint, the constants of eq. (1) and of
    c_Ib (§4.2)."""
    q_range = [hi - lo for lo, hi in zip(q_min, q_max)]
    if any(r <= 0.0 for r in q_range):
        raise ValueError("every joint needs q_max > q_min")
    return [0.5 * (hi + lo) for lo, hi in zip(q_min, q_max)], q_range


def _squared_offsets(q, q_mid, q_range) -> list:
    """((q - qbar) / (q_max - q_min))^2 per joint, the summands of eq. (1)."""
    squares = []
    for q_i, mid, r in zip(q, q_mid, q_range):
        x = (q_i - mid) / r
        squares.append(x * x)
    return squares


def _manipulabilities(q: list, q_mid: list, q_range: list) -> tuple[float, list]:
    """Q_h of eq. (1) and the four finger manipulabilities of §3, from a hand's twelve joints:
    Q_h is half the sum of the fingers' (which have no factor 1/2)."""
    s = _squared_offsets(q, q_mid, q_range)
    fingers = [-(s[i] + s[i + 1] + s[i + 2]) for i in (0, 3, 6, 9)]
    return 0.5 * (fingers[0] + fingers[1] + fingers[2] + fingers[3]), fingers


def hand_manipulability(q, q_min, q_max) -> float:
    """Q_h of eq. (1): -1/2 sum over all joints of ((q - qbar) / (q_max - q_min))^2.

    Works for any array shape (the whole hand (4, 3), one finger (3,), ...); q_min and q_max
    broadcast against q. Zero with every joint at mid-range, -1/8 per joint at a limit.
    """
    _, q, q_min, q_max = _limits(q, q_min, q_max)
    return -0.5 * sum(_squared_offsets(q, *_mid_and_range(q_min, q_max)), 0.0)


def finger_manipulability(q_f, q_min_f, q_max_f) -> float:
    """The per-finger manipulability of §3: -sum_i ((q^i - qbar^i) / (q_max^i - q_min^i))^2.

    As the paper writes it, without eq. (1)'s factor 1/2; it only ranks fingers against each
    other in :func:`choose_breaking_finger`.
    """
    _, q, q_min, q_max = _limits(q_f, q_min_f, q_max_f)
    return -sum(_squared_offsets(q, *_mid_and_range(q_min, q_max)), 0.0)


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


class _Triangle(NamedTuple):
    p: list  # three vertices
    e: list  # e[i] runs from vertex i to vertex i + 1; counter-clockwise about n
    n: tuple | None  # unit normal along (p_1 - p_0) x (p_2 - p_0), None if degenerate
    two_area: float
    degenerate: bool  # collinear (or coincident) vertices


def _triangle(p: list) -> _Triangle:
    # Scalar by scalar (the helpers above cost a Python call per vector operation): several
    # triangles per control tick.
    (x0, y0, z0), (x1, y1, z1), (x2, y2, z2) = p
    ax, ay, az = x1 - x0, y1 - y0, z1 - z0
    bx, by, bz = x2 - x1, y2 - y1, z2 - z1
    cx, cy, cz = x0 - x2, y0 - y2, z0 - z2
    dx, dy, dz = x2 - x0, y2 - y0, z2 - z0
    nx, ny, nz = ay * dz - az * dy, az * dx - ax * dz, ax * dy - ay * dx
    two_area = math.sqrt(nx * nx + ny * ny + nz * nz)
    longest_sq = max(ax * ax + ay * ay + az * az, bx * bx + by * by + bz * bz,
                     cx * cx + cy * cy + cz * cz)
    degenerate = longest_sq == 0.0 or two_area <= _COLLINEAR_REL_TOL * longest_sq
    n = None if degenerate else (nx / two_area, ny / two_area, nz / two_area)
    return _Triangle(p, [(ax, ay, az), (bx, by, bz), (cx, cy, cz)], n, two_area, degenerate)


def _partners(p: list, k: int) -> _Triangle:
    """The triangle of the contacts p of the three fingers other than k."""
    i, j, m = _PARTNERS[k]
    return _triangle([p[i], p[j], p[m]])


def _segment_quality(p_static: list, p_free) -> float:
    """Twice the area of hull(segment, p_free) when the static contacts are collinear.

    No plane is defined then, so nothing is projected: the hull lies in the plane through the
    segment and p_free, and its doubled area is |segment| * distance(p_free, segment's line).
    """
    pairs = ((0, 1), (1, 2), (2, 0))
    i, j = max(pairs, key=lambda ij: _dot(*2 * [_sub(p_static[ij[1]], p_static[ij[0]])]))
    c = _cross(_sub(p_static[j], p_static[i]), _sub(p_free, p_static[i]))
    return math.sqrt(_dot(c, c))


def _edge_excess(triangle: _Triangle, p_free):
    """Per-edge doubled area that hull(triangle, x) gains beyond the triangle, and its gradient.

    With n the unit normal of the triangle (vertices counter-clockwise about n) and e_i its
    edges, m_i = n x e_i is the in-plane *inward* normal of edge i scaled by |e_i|, and
    s_i(x) = m_i . (x - p_i) is twice the signed area of (p_i, p_i+1, x). Edge i is visible
    from x exactly when s_i < 0, and the hull then adds the triangle (p_i, p_i+1, x) of doubled
    area -s_i. Because m_i is in-plane, s_i(p_free) = s_i(proj(p_free)): the projection of
    eq. (2) comes for free.

    Returns the summed excess (a float) and its gradient (a float tuple).
    """
    nx, ny, nz = triangle.n
    fx, fy, fz = p_free
    excess, gx, gy, gz = 0.0, 0.0, 0.0, 0.0
    for (px, py, pz), (ex, ey, ez) in zip(triangle.p, triangle.e):
        mx, my, mz = ny * ez - nz * ey, nz * ex - nx * ez, nx * ey - ny * ex
        s_i = mx * (fx - px) + my * (fy - py) + mz * (fz - pz)
        if s_i < 0.0:
            excess -= s_i
            gx, gy, gz = gx - mx, gy - my, gz - mz
    return excess, (gx, gy, gz)


def _object_grasp_quality(triangle: _Triangle, p_free) -> float:
    """Q_o of eq. (2) for the triangle of the static contacts (see object_grasp_quality)."""
    if triangle.degenerate:
        return _segment_quality(triangle.p, p_free)
    return triangle.two_area + _edge_excess(triangle, p_free)[0]


def _object_grasp_quality_gradient(triangle: _Triangle, p_free) -> tuple:
    """dQ_o/dp_free of eq. (6) as a float tuple (see object_grasp_quality_gradient)."""
    if triangle.degenerate:
        return (0.0, 0.0, 0.0)
    return _edge_excess(triangle, p_free)[1]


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
    return _object_grasp_quality(_triangle(_rows(p_static, 3)), _vector(p_free))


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
    triangle = _triangle(_rows(p_static, 3))
    return np.array(_object_grasp_quality_gradient(triangle, _vector(p_free)))


def turned_back(points, centre, omega, lead_time: float,
                max_angle: float = math.inf) -> np.ndarray:
    """``points`` (n, 3) rotated about the axis through ``centre`` along ``omega`` (rad/s) by
    −min(|omega|·lead_time, max_angle): where points that turn with that angular velocity were
    ``lead_time`` seconds ago, but at most ``max_angle`` (rad) back (Rodrigues' formula). A
    zero rate or lead returns them unchanged."""
    wx, wy, wz = _vector(omega)
    rate = math.sqrt(wx * wx + wy * wy + wz * wz)
    if rate == 0.0 or lead_time == 0.0:
        return np.asarray(points, dtype=float)
    kx, ky, kz = wx / rate, wy / rate, wz / rate
    angle = -min(rate * lead_time, max_angle)
    c, s = math.cos(angle), math.sin(angle)
    t = 1.0 - c
    # R = c I + s [k]x + (1 - c) k kᵀ, applied to the rows of points - centre.
    R = (
        (c + t * kx * kx, t * kx * ky - s * kz, t * kx * kz + s * ky),
        (t * kx * ky + s * kz, c + t * ky * ky, t * ky * kz - s * kx),
        (t * kx * kz - s * ky, t * ky * kz + s * kx, c + t * kz * kz),
    )
    cx, cy, cz = _vector(centre)
    turned = []
    for x, y, z in _rows(points, len(points)):
        d = (x - cx, y - cy, z - cz)
        turned.append((cx + _dot(R[0], d), cy + _dot(R[1], d), cz + _dot(R[2], d)))
    return np.array(turned)


def remaining_grasp_quality(p_static) -> float:
    """Twice the area of the triangle of three contacts (§3's "grasp quality of remaining
    fingers"), scaled like Q_o of eq. (2) so the two compare directly."""
    return _triangle(_rows(p_static, 3)).two_area


def overall_quality(Q_o, Q_h, w1, w2) -> float:
    """Q of eq. (3): w1 Q_o + w2 Q_h (w1, w2 the scenario's ``controller.quality``)."""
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
    shape, q, q_min, q_max = _limits(q_f, q_min_f, q_max_f)
    q_mid, q_range = _mid_and_range(q_min, q_max)
    joints = zip(q, q_min, q_max, q_mid, q_range, _floats(q_thres_f, shape))
    return np.array([_limit_weight(*joint) for joint in joints]).reshape(shape)


def _limit_weight(q, q_min, q_max, q_mid, q_range, q_thres) -> float:
    """One joint's c_Ib (see joint_limit_weights)."""
    band_to_limit = 0.5 * q_range - q_thres
    if q_thres < 0.0 or band_to_limit <= 0.0:
        raise ValueError("need 0 <= q_thres < (q_max - q_min) / 2")
    offset = q - q_mid
    if offset < -q_thres:
        to_limit = q - q_min
    elif offset > q_thres:
        to_limit = q_max - q
    else:
        return 1.0
    return math.log(band_to_limit / max(to_limit, _LIMIT_DISTANCE_FLOOR * q_range)) + 1.0


def quality_rate_gradient(
    p_static, p_free, J_free, q_f, q_min_f, q_max_f, q_thres_f, w1, w2
) -> np.ndarray:
    """g (3,) with Qdot = g . qdot_Ib, the objective of LP (8a) as written in eq. (7).

    g = w1 J^T dQ_o/dp_free + w2 c_Ib * (qbar - q) / (q_max - q_min)^2, with J_free the 3x3
    translational Jacobian of the free fingertip p_WC w.r.t. its finger's three joints (so
    v_free = J_free qdot_Ib). Only the free finger's joints enter Qdot_h: they are the LP's
    decision variables. With every c_Ib = 1 this is exactly the gradient of
    w1 Q_o + w2 Q_h(finger I_b); c_Ib > 1 deliberately over-weights joints near their limits.
    """
    shape, q, q_min, q_max = _limits(q_f, q_min_f, q_max_f)
    q_mid, q_range = _mid_and_range(q_min, q_max)
    joints = zip(q, q_min, q_max, q_mid, q_range, _floats(q_thres_f, shape))
    gx, gy, gz = _object_grasp_quality_gradient(_triangle(_rows(p_static, 3)),
                                                _vector(p_free))
    J = _rows(J_free, 3)
    g = []
    for j, joint in enumerate(joints):
        q_j, _, _, mid, r, _ = joint
        rate_h = _limit_weight(*joint) * (mid - q_j) / (r * r)
        g.append(w1 * (gx * J[0][j] + gy * J[1][j] + gz * J[2][j]) + w2 * rate_h)
    return np.array(g)


def choose_breaking_finger(q, q_min, q_max, p_W, w1, w2, max_normal_gap, n_W=None,
                           exclude=()) -> int:
    """The finger I_b that should break contact next, by §3's rule.

    Finger k scores w1 * remaining_grasp_quality(the other three contacts)
    - w2 * finger_manipulability(finger k): the preferred finger has small manipulability (it
    is near its limits) and leaves a large triangle behind. Returns the argmax (the lowest
    index on a tie) among the fingers not in ``exclude`` (all four when it would leave none).

    Args:
        q, q_min, q_max: (4, 3) joint angles and limits (limits may broadcast).
        p_W: (4, 3) row k is finger k's contact point p_WC.
        w1, w2: eq. (3)'s weights.
        max_normal_gap, n_W: with a gap > 0 (rad) and (4, 3) inward contact normals, only the
            fingers whose remaining three contacts have a :func:`normal_gap` of at most
            ``max_normal_gap`` are candidates (or, when none has, the one of the smallest gap):
            an extension, since an area says nothing of whether the three can squeeze the
            object between them (three contacts on one half of it have a large triangle); 0
            is §3's rule.
        exclude: fingers that may not be chosen (the analyzer's rest rule; empty is §3's rule).

    §3's other rule, "a finger that is already free continues its gait", needs state and
    belongs to the grasp-quality analyzer system; this function is only the choice among four
    fingers in static contact.
    """
    _, q, q_min, q_max = _limits(np.asarray(q, dtype=float).reshape(4, 3), q_min, q_max)
    _, manipulability = _manipulabilities(q, *_mid_and_range(q_min, q_max))
    n = _rows(n_W, 4) if max_normal_gap > 0.0 else None
    return _breaking_finger(manipulability, _rows(p_W, 4), n, w1, w2, exclude,
                            max_normal_gap)[0]


def _breaking_finger(manipulability: list, p: list, n: list | None, w1: float, w2: float,
                     exclude, max_normal_gap: float) -> tuple[int, _Triangle]:
    """choose_breaking_finger of the four finger manipulabilities, contact points p and normals
    n (None without max_normal_gap), ``exclude`` any container of finger numbers; returns I_b
    and the triangle of its three partners (the static contacts of Q_o, eq. (2))."""
    candidates = [k for k in range(4) if k not in exclude] or [0, 1, 2, 3]
    triangles = {k: _partners(p, k) for k in candidates}
    # remaining_grasp_quality of the three partners is their triangle's doubled area.
    scores = {k: w1 * triangles[k].two_area - w2 * manipulability[k] for k in candidates}
    # Best first; sorted is stable, so on a tie the lowest index first, as np.argmax.
    ranked = sorted(candidates, key=scores.get, reverse=True)
    if max_normal_gap <= 0.0:
        return ranked[0], triangles[ranked[0]]
    # The best whose partners close their gap; the gaps in that order, as far as needed (most
    # ticks one: a gap costs several µs in the control loop).
    gaps = {}
    for k in ranked:
        gaps[k] = _normal_gap(triangles[k], [n[i] for i in _PARTNERS[k]])
        if gaps[k] <= max_normal_gap:
            return k, triangles[k]
    k = min(candidates, key=gaps.get)
    return k, triangles[k]


def normal_gap(p_static, n_static) -> float:
    """The widest angle (rad) between the inward normals of three contacts, as seen in the plane
    of the contacts: 2π minus the widest gap is the fan the normals span.

    The three can squeeze the object between them without friction only when the gap is below
    π (their normals then positively span the plane); the four-finger grasp of a cylinder, with
    one finger lifted, has a gap of π (two opposite fingers and one between), and friction
    closes gaps somewhat beyond it. Collinear contacts define no plane: 2π.
    """
    return _normal_gap(_triangle(_rows(p_static, 3)), _rows(n_static, 3))


def _normal_gap(triangle: _Triangle, n_static: list) -> float:
    """normal_gap of the triangle of three contacts and their normals."""
    if triangle.degenerate:
        return 2.0 * math.pi
    zx, zy, zz = triangle.n
    ex, ey, ez = triangle.e[0]
    norm = math.sqrt(ex * ex + ey * ey + ez * ez)
    xx, xy, xz = ex / norm, ey / norm, ez / norm
    yx, yy, yz = zy * xz - zz * xy, zz * xx - zx * xz, zx * xy - zy * xx
    a0, a1, a2 = sorted([math.atan2(nx * yx + ny * yy + nz * yz, nx * xx + ny * xy + nz * xz)
                         for nx, ny, nz in n_static])
    return max(a1 - a0, a2 - a1, 2.0 * math.pi + a0 - a2)
