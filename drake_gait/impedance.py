"""Object impedance control with an integral term, eq. (11) of Fan et al.

The manipulation controller turns the desired object motion into the wrench the
fingers must apply to the object, ``F_des``, through the impedance law (11) and
the object dynamics (12b). With the paper's choice ``M^d = M_o`` (which removes
the inertia term and the need to measure the object's acceleration) they give

    F_des = M_o ẍ_des + g - B^d ė - K^d e - I^d ∫e dt,

with ``e = x_o - x_des`` the pose error and ``ė`` the spatial-velocity error.
The controller does not know the object's rotational inertia, so the
rotational part of ``M_o ẍ_des`` is taken as zero: only ``m a_des`` is fed
forward. The integral term is what absorbs a wrong belief about the mass and
sustained external pushes (the paper's reason for adding it).

Conventions (used throughout): every wrench and every 6-vector error is in the
paper's order ``[f_x, f_y, f_z, tau_x, tau_y, tau_z]`` -- force (or
translational part) first, as §6.2 writes the gain vectors -- expressed in the
world frame W, with torque about the object's tracked origin ``p_WO``. Note that
this is the opposite of Drake's ``SpatialForce``/``SpatialVelocity`` order.

The module is pure functions only (:func:`pose_error`, :func:`velocity_error`,
:func:`yaw_error`, :func:`saturate_error`, :func:`integrate_error` and
:func:`impedance_wrench`), over the gains of the scenario's ``controller.impedance``
(:class:`ImpedanceGains`, which has no values of its own);
``mass`` is always the object mass the controller BELIEVES (the scenario's
``controller.object_mass``), never the simulated one. The caller owns ``∫e dt``:
a LeafSystem keeps the integral in its own discrete state and calls the pure
functions, so that an output port evaluated twice in one step does not
integrate twice.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity

from drake_gait.scenario import ImpedanceConfig

__all__ = [
    "ImpedanceGains",
    "impedance_wrench",
    "integrate_error",
    "pose_error",
    "saturate_error",
    "velocity_error",
    "yaw_error",
]


class ImpedanceGains:
    """The diagonal gains of eq. (11) and their limits (a scenario's ``controller.impedance``,
    :class:`~drake_gait.scenario.ImpedanceConfig`, whose fields say what each is), as read-only
    (6,) arrays in the paper's order (force first): ``K``, ``B``, ``I``, ``integral_limit``
    (the anti-windup clamp on the integral *wrench*, ``|I^d ∫e|``, per component) and
    ``error_limit`` (the pose error is saturated at this (m, rad) before the law sees it, so a
    command the hand cannot follow asks for a bounded wrench: :func:`saturate_error`)."""

    def __init__(self, config: ImpedanceConfig):
        for name in ("K", "B", "I", "integral_limit", "error_limit"):
            value = np.array(getattr(config, name), dtype=float).reshape(-1)
            if value.shape != (6,):
                raise ValueError(f"ImpedanceGains.{name} must have 6 entries, got {value.size}")
            if not np.all(np.isfinite(value)) or np.any(value < 0):
                raise ValueError(f"ImpedanceGains.{name} must be finite and >= 0, got {value}")
            # Read-only: the gains must not change through the instance either.
            value.flags.writeable = False
            setattr(self, name, value)
        # Per-tick constants of the functions below, derived once, as float lists: they run
        # every control tick on 6-vectors, where each numpy call costs several µs in the loop.
        bound = np.zeros(6)
        has_gain = self.I > 0
        bound[has_gain] = self.integral_limit[has_gain] / self.I[has_gain]
        self._integral_bound = bound.tolist()
        self._K, self._B, self._I = self.K.tolist(), self.B.tolist(), self.I.tolist()
        self._error_bound = self.error_limit.tolist()


def saturate_error(e: np.ndarray, gains: ImpedanceGains, yaw: float) -> np.ndarray:
    """The pose error clamped componentwise to ``gains.error_limit``, after a yaw error ``yaw``
    (:func:`yaw_error`) beyond its limit is taken in on SO(3).

    The log map of a large yaw error reports the tilt turned about z by half the yaw (75° at
    2.6 rad): the tilt stiffness then pushes sideways to the tilt and, with the undistorted
    damping of ė, the object flutters. A rotation command the hand cannot follow (a stalled or
    lagging turn) gives just that while the tilt stays small, so beyond the limit the rotation
    error becomes ``R_swing Rz(±limit)``: the desired orientation turned about z towards the
    actual one, and the tilt (the swing) is the object axis's, whatever the yaw."""
    e = np.asarray(e, dtype=float).tolist()
    limit = gains._error_bound[5]
    if abs(yaw) > limit:
        q = _quaternion(e[3:])
        swing = _turned_about_z(q, -2.0 * math.atan2(q[3], q[0]))
        taken_in = _turned_about_z(swing, math.copysign(limit, yaw))
        e[3:] = _rotation_vector(taken_in)
    return np.array([min(max(x, -b), b) for x, b in zip(e, gains._error_bound)])


def yaw_error(rotation_vector: np.ndarray, previous: float) -> float:
    """The twist ψ about world z of the rotation error ``R_err = R_swing Rz(ψ)`` (of
    :func:`pose_error`'s rotation vector), unwrapped: of ψ + 2πn the one nearest ``previous``
    (the last tick's), so an object lagging its turn command by more than π is still behind it,
    not ahead, and is not turned back."""
    w, _, _, z = _quaternion(rotation_vector)
    psi = 2.0 * math.atan2(z, w)
    return psi + 2.0 * math.pi * round((previous - psi) / (2.0 * math.pi))


# Scalar math on 4-tuples: a tick's quaternion work costs ~10 µs, where numpy's per-call overhead
# on such small arrays took ~40 µs.
def _quaternion(rotation_vector) -> tuple[float, float, float, float]:
    """The unit quaternion (w, x, y, z), w >= 0, of a rotation vector (angle <= π)."""
    x, y, z = (float(c) for c in rotation_vector)
    angle = math.sqrt(x * x + y * y + z * z)
    k = 0.5 if angle < 1e-12 else math.sin(0.5 * angle) / angle
    return math.cos(0.5 * angle), k * x, k * y, k * z


def _rotation_vector(q) -> list[float]:
    """The rotation vector of a unit quaternion (w, x, y, z), w >= 0: _quaternion's inverse."""
    w, x, y, z = q
    sin_half = math.sqrt(x * x + y * y + z * z)
    k = 2.0 if sin_half < 1e-12 else 2.0 * math.atan2(sin_half, w) / sin_half
    return [k * x, k * y, k * z]


def _turned_about_z(q, angle: float) -> tuple[float, float, float, float]:
    """The quaternion q ⊗ Rz(angle), (w, x, y, z)."""
    c, s = math.cos(0.5 * angle), math.sin(0.5 * angle)
    w, x, y, z = q
    return w * c - z * s, x * c + y * s, y * c - x * s, z * c + w * s


def pose_error(X_WO: RigidTransform, X_WOd: RigidTransform) -> np.ndarray:
    """The pose error ``e = x_o - x_des`` of eq. (11), as a (6,) array in W.

    ``e = [p_WO - p_WOd, θ k]`` where ``θ k`` is the rotation vector (SO(3) log
    map) of ``R_WO R_WOdᵀ``, the rotation in W that carries the desired
    orientation onto the actual one. Unlike an Euler-angle difference it has no
    singularity or wrap-around, and ``-K e`` is a restoring torque about a
    fixed world axis, consistent with the angular-velocity error ``w - w_d``.
    """
    R_err = X_WO.rotation().multiply(X_WOd.rotation().inverse())
    angle_axis = R_err.ToAngleAxis()
    # In floats (the products and differences numpy's would be): one numpy call, not four.
    angle = angle_axis.angle()
    ax, ay, az = angle_axis.axis().tolist()
    (px, py, pz), (dx, dy, dz) = X_WO.translation().tolist(), X_WOd.translation().tolist()
    return np.array([px - dx, py - dy, pz - dz, angle * ax, angle * ay, angle * az])


def velocity_error(V_WO, V_WOd: SpatialVelocity) -> np.ndarray:
    """The velocity error ``ė = ẋ_o - ẋ_des`` of eq. (11), (6,) in W, in the paper's order
    ``[v_WO - v_WOd, w_WO - w_WOd]`` (translational first, unlike ``SpatialVelocity``), from
    the tracked twist ``V_WO`` = [v_WO; w_WO] (6, the TwistEstimator's order) and the desired
    one."""
    vx, vy, vz, wx, wy, wz = np.asarray(V_WO, dtype=float).tolist()
    # SpatialVelocity's coefficients are [w; v]: the paper's order puts v first.
    dx, dy, dz, ux, uy, uz = V_WOd.get_coeffs().tolist()
    return np.array([vx - ux, vy - uy, vz - uz, wx - dx, wy - dy, wz - dz])


def integrate_error(
    integral: np.ndarray, e: np.ndarray, dt: float, gains: ImpedanceGains
) -> np.ndarray:
    """One step of ``∫e dt`` with anti-windup: returns ``clamp(integral + e dt)``.

    The clamp keeps ``|I^d ∫e| <= gains.integral_limit`` per component; a row
    whose integral gain is zero contributes nothing, so its integral stays 0.
    """
    dt = float(dt)
    return np.array([min(max(i + x * dt, -b), b) for i, x, b in zip(
        np.asarray(integral, dtype=float).tolist(), np.asarray(e, dtype=float).tolist(),
        gains._integral_bound)])


def impedance_wrench(
    e: np.ndarray,
    e_dot: np.ndarray,
    integral: np.ndarray,
    a_WOd_translational: np.ndarray,
    mass: float,
    gains: ImpedanceGains,
    gravity: float = 9.81,
) -> np.ndarray:
    """F_des of eq. (11)+(12b) with ``M^d = M_o``, in the paper's order, in W.

    ``F_des = [m a_des; 0] + [0, 0, m g, 0, 0, 0] - B ė - K e - I ∫e``, where
    ``e``, ``ė`` and ``∫e`` are (6,) arrays ``[translational; rotational]``.
    The rotational feedforward is zero because the controller does not know
    the object's inertia; ``mass`` is the mass the controller believes.
    """
    ax, ay, az = np.asarray(a_WOd_translational, dtype=float).tolist()
    feedforward = (mass * ax, mass * ay, mass * az + mass * gravity, 0.0, 0.0, 0.0)
    return np.array([
        f - b * ed - k * x - i * s
        for f, b, ed, k, x, i, s in zip(
            feedforward, gains._B, np.asarray(e_dot, dtype=float).tolist(), gains._K,
            np.asarray(e, dtype=float).tolist(), gains._I,
            np.asarray(integral, dtype=float).tolist())
    ])
