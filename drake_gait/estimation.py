"""The object's pose and twist at the control tick, from the camera's late frames and the grasp.

The tracker reports poses only (docs/design.md §2): a frame every 1/60 s, each one ``latency`` late.
Impedance (11) needs the object's twist ẋ_o and its pose now, and its rotational rows close a
loop of ~20 Hz (K^d = 10 N·m/rad on the paper's cylinder, ~5e-4 kg·m²): a pose that is 10–30 ms
old, or a twist differenced from 60 Hz frames, turns that loop unstable (measured: the cylinder
rocked at ~20 Hz and was dropped within 0.6 s). The hand itself senses the object's motion with
no delay: a fingertip that holds the object without slipping moves with it, so its contact point
has the object's velocity there.

**Grasp twist.** With the holding fingertips' contact points p_WCᵢ (tactile, FK) and their
velocities vᵢ = Jᵢ(q, p_TCᵢ) q̇ᵢ (encoders), the object's twist [v_WO; ω_WO] is the least-squares
solution of

    vᵢ = v_WO + ω_WO × (p_WCᵢ − p_WO),   i over the fingers that hold,

which needs three contacts not on one line (else the twist is taken as zero).

**Pose.** The estimate X̂ = (p̂, q̂) is carried from tick to tick at that twist,
``p̂ ← p̂ + v T_s``, ``q̂ ← exp(ω T_s) ⊗ q̂``, and each new frame z (captured at t_z) pulls it
back to the camera: the residual against the estimate *of the frame's own time*, kept in a
history of ``HISTORY`` s,

    r_p = p_z − p̂(t_z),   r_θ = log(q_z ⊗ q̂(t_z)*)      (a rotation vector, W)

corrects the current estimate and its history alike by α of it: ``p̂ ← p̂ + α r_p``,
``q̂ ← exp(α r_θ) ⊗ q̂``. That is a complementary filter: the grasp gives the fast motion, the
camera the drift-free pose, and the camera's latency costs only the age of its corrections.

Quaternions are [w, x, y, z] (unit, R_WO's); the per-tick arithmetic is in plain floats.
"""

import math

import numpy as np

FRAME_SIZE = 8
"""One tracker frame: [p_WO (3), the quaternion of R_WO as wxyz (4), its capture time (1, s)]."""
HISTORY = 0.1
"""Seconds of past estimates kept: a frame older than this is compared with the oldest."""


def quaternion_multiply(a, b) -> list:
    """The Hamilton product a ⊗ b (the rotation b, then a); each a sequence [w, x, y, z] of
    floats, or of arrays to multiply many at once."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return [aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw]


def quaternion_exp(theta) -> list:
    """The unit quaternion of the rotation by |θ| about θ / |θ|."""
    x, y, z = theta
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-12:
        return [1.0, 0.5 * x, 0.5 * y, 0.5 * z]  # sin(|θ|/2) / |θ| → 1/2
    s = math.sin(0.5 * angle) / angle
    return [math.cos(0.5 * angle), s * x, s * y, s * z]


def quaternion_log(q) -> list:
    """The rotation vector θ (|θ| ≤ π) of a unit quaternion: the inverse of quaternion_exp."""
    w, x, y, z = q
    if w < 0.0:  # q and −q are one rotation: take the shorter way round
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return [2.0 * x, 2.0 * y, 2.0 * z]
    scale = 2.0 * math.atan2(s, w) / s
    return [scale * x, scale * y, scale * z]


def normalised(q) -> list:
    n = math.sqrt(sum(c * c for c in q))
    return [c / n for c in q]


def grasp_twist(J: np.ndarray, qdot: np.ndarray, p_WC: np.ndarray, p_WO, holding) -> list:
    """[v_WO; ω_WO] (6) from the fingers that hold (module docstring), or zeros when they are
    fewer than three or on one line.

    J (4, 3, 3): each fingertip's Jacobian at its contact point; qdot (12,); p_WC (4, 3);
    holding: four bools. The least squares splits about the contacts' centroid c: with
    dᵢ = p_WCᵢ − c and uᵢ = vᵢ − v̄ (v̄ the mean contact velocity), ω solves the 3 × 3
    ``Σ (|dᵢ|² I − dᵢ dᵢᵀ) ω = Σ dᵢ × uᵢ`` and ``v_WO = v̄ + ω × (p_WO − c)``; in floats.
    """
    rows = [k for k in range(len(holding)) if holding[k]]
    if len(rows) < 3:
        return [0.0] * 6
    J, qdot, p_WC = J.tolist(), np.asarray(qdot).reshape(-1).tolist(), p_WC.tolist()
    v, p = [], []
    for k in rows:
        q0, q1, q2 = qdot[3 * k:3 * k + 3]
        v.append([a * q0 + b * q1 + c * q2 for a, b, c in J[k]])
        p.append(p_WC[k])
    n = len(rows)
    # Each coordinate's sum over the contacts (zip: one pass, where a generator per coordinate
    # costs a few µs more in the loop).
    cx, cy, cz = [sum(c) / n for c in zip(*p)]
    mx, my, mz = [sum(c) / n for c in zip(*v)]
    sxx = syy = szz = sxy = sxz = syz = bx = by = bz = 0.0
    for (px, py, pz), (vx, vy, vz) in zip(p, v):
        dx, dy, dz, ux, uy, uz = px - cx, py - cy, pz - cz, vx - mx, vy - my, vz - mz
        sxx += dx * dx
        syy += dy * dy
        szz += dz * dz
        sxy += dx * dy
        sxz += dx * dz
        syz += dy * dz
        bx += dy * uz - dz * uy
        by += dz * ux - dx * uz
        bz += dx * uy - dy * ux
    # M = Σ (|d|² I − d dᵀ), symmetric; ω = M⁻¹ b by its adjugate.
    m00, m11, m22, m01, m02, m12 = syy + szz, sxx + szz, sxx + syy, -sxy, -sxz, -syz
    a00, a01, a02 = m11 * m22 - m12 * m12, m02 * m12 - m01 * m22, m01 * m12 - m02 * m11
    a11, a12, a22 = m00 * m22 - m02 * m02, m02 * m01 - m00 * m12, m00 * m11 - m01 * m01
    det = m00 * a00 + m01 * a01 + m02 * a02
    if not det > 1e-6 * ((m00 + m11 + m22) / 3.0) ** 3:  # on one line: ω about it is unknown
        return [0.0] * 6
    wx = (a00 * bx + a01 * by + a02 * bz) / det
    wy = (a01 * bx + a11 * by + a12 * bz) / det
    wz = (a02 * bx + a12 * by + a22 * bz) / det
    rx, ry, rz = (float(p_WO[i]) - c for i, c in enumerate((cx, cy, cz)))
    return [mx + wy * rz - wz * ry, my + wz * rx - wx * rz, mz + wx * ry - wy * rx, wx, wy, wz]


def propagate(p, q, V, dt: float) -> tuple[list, list]:
    """(p, q) carried over dt at the twist V = [v; ω]: p + v dt, exp(ω dt) ⊗ q."""
    vx, vy, vz, wx, wy, wz = V
    q = quaternion_multiply(quaternion_exp([wx * dt, wy * dt, wz * dt]), q)
    return [p[0] + vx * dt, p[1] + vy * dt, p[2] + vz * dt], normalised(q)


def frame_residual(frame, p, q) -> tuple[list, list]:
    """(r_p, r_θ) of a frame [p_z, q_z, t_z] against the estimate (p, q) of its time."""
    q_z = normalised(frame[3:7])
    r_theta = quaternion_log(quaternion_multiply(q_z, [q[0], -q[1], -q[2], -q[3]]))
    return [z - e for z, e in zip(frame[:3], p)], r_theta


def corrected(poses: np.ndarray, dp, dtheta) -> np.ndarray:
    """Poses (n, 7) [p, q], each moved by dp and turned by exp(dθ) ⊗ q."""
    q = np.array(quaternion_multiply(quaternion_exp(dtheta), poses[:, 3:].T)).T
    return np.hstack([poses[:, :3] + np.asarray(dp, dtype=float),
                      q / np.linalg.norm(q, axis=1, keepdims=True)])
