"""ManipulationController: the paper's §5 — impedance (11) → force QP (12) → τ = J_hᵀ f* + N(q).

A thin LeafSystem over the pure modules :mod:`drake_gait.impedance` and
:mod:`drake_gait.force_qp`. It sees only what docs/design.md §2 allows the controller: joint
encoders, the tactile readings, the TwistEstimator's object pose and twist, the desired motion
and the scenario's ``controller:`` section (including the object mass it *believes*). Kinematics
and gravity come from the controller's own hand-only :class:`~drake_gait.hand.HandModel`.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialAcceleration, SpatialVelocity
from pydrake.systems.framework import EventStatus, LeafSystem, ValueProducer

from drake_gait.force_qp import ContactForceQp
from drake_gait.hand import FINGERTIP_RADIUS, N_FINGERS, N_JOINTS, HandModel
from drake_gait.impedance import (
    ImpedanceGains,
    impedance_wrench,
    integrate_error,
    pose_error,
    saturate_error,
    velocity_error,
    yaw_error,
)
from drake_gait.scenario import ForceQpConfig, ImpedanceConfig
from drake_gait.systems.timing import TickTimer

N_Q = N_FINGERS * N_JOINTS


@dataclass
class _Tick:
    """Everything one control tick computes: the outputs and the next discrete state."""

    tau: np.ndarray  # (12,) joint torques
    F_des: np.ndarray  # (6,) paper order, W
    f: np.ndarray  # (4, 3) f*, on the object, W
    integral: np.ndarray  # (6,) ∫e dt after this tick
    last_normal: np.ndarray  # (4, 3) the last inward normal each fingertip sensed (0: none)
    fault: bool  # no new force solution this tick
    release_load: float = np.nan  # the releasing finger's normal force when its release began
    yaw_error: float = 0.0  # the unwrapped yaw error (impedance.yaw_error) of this tick

    @classmethod
    def empty(cls) -> _Tick:
        return cls(
            np.zeros(N_Q),
            np.zeros(6),
            np.zeros((N_FINGERS, 3)),
            np.zeros(6),
            np.zeros((N_FINGERS, 3)),
            False,
        )

    def memory(self) -> np.ndarray:
        """The next discrete memory, in the layout of _MEMORY."""
        return np.concatenate(
            (self.integral, self.f.reshape(-1), self.last_normal.reshape(-1), self.tau, self.F_des,
             [self.release_load, self.yaw_error])
        )


# Layout of the memory group: ∫e, f* (f_prev of the next tick), the last sensed normals, τ and
# F_des of the last good tick, the releasing finger's load (NaN: no release under way) and the
# unwrapped yaw error.
_INTEGRAL = slice(0, 6)
_F_PREV = slice(6, 18)
_LAST_NORMAL = slice(18, 30)
_TAU_PREV = slice(30, 42)
_F_DES_PREV = slice(42, 48)
_RELEASE_LOAD = 48
_YAW_ERROR = 49
_MEMORY_SIZE = 50


def _skew(w: np.ndarray) -> np.ndarray:
    """[w]×, the matrix with [w]× r = w × r."""
    wx, wy, wz = w.tolist()
    return np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])


class ManipulationController(LeafSystem):
    """Joint torques that make the object follow the desired motion (the paper's §5).

    ``impedance`` and ``force_qp`` are the scenario's ``controller.impedance`` and
    ``controller.force_qp``. Every tick (``period``):

    1. Impedance with the integral term, eq. (11) with ``M^d = M_o`` and (12b):
       ``F_des = [m a_des; 0] + [0, 0, m g, 0, 0, 0] - B ė - K e - I ∫e``, with ``e`` the tracked
       pose's error (:func:`~drake_gait.impedance.pose_error`), ``m = object_mass`` (what the
       controller believes) and ``g`` the hand model's gravity. ``∫e`` is advanced by
       ``e · period`` and clamped (:func:`~drake_gait.impedance.integrate_error`).
    2. The force QP (12) over the contacts the tactile sensors infer
       (:meth:`~drake_gait.hand.HandModel.surface_points`), with μ = ``force_qp.friction``,
       ``force_qp.pyramid_edges``, ``force_qp.alpha``, the squeeze margin
       ``force_qp.min_normal_force`` and the previous tick's f* as f_prev. A finger takes part
       when it is in contact and is not the breaking finger I_b. A finger under release (the
       analyzer's RELEASE, an extension) is capped at its share of the normal force it carried
       when the release began: the other three take its load over before it lifts off.
    3. ``τ_k = J_k(q, p_TC_k)ᵀ f*_k + N_k(q)`` for each finger in the QP (plus
       ``J_kᵀ D (v_obj − J_k q̇_k)`` with ``D = force_qp.contact_damping`` > 0, an extension: see
       ``ForceQpConfig``). The breaking finger gets τ = 0 (the gait planner commands it,
       through the TorqueCommandMux). A holding
       finger out of contact pushes with ``closing_force`` (the scenario's
       ``controller.gait_law.normal_force``, (9)'s f_des) along the last inward
       normal it sensed (towards the tracked object origin if it never touched) plus its
       gravity torque, so that it closes on the object again.

    Outputs are computed once per context (one cache entry) from the inputs and the discrete
    state; the periodic update, at ``period`` with offset 0, evaluates that same entry
    and stores ``∫e``, f*, the last normals, τ, F_des and the failure count. A tick whose QP
    fails or whose inputs are not finite keeps the previous forces (f = f_prev, ``∫e`` held)
    and counts a failure; if the hand's own inputs are not finite it holds the previous τ.

    .. pydrake_system::

        name: ManipulationController
        input_ports:
        - hand_state
        - in_contact
        - p_TC
        - breaking_finger
        - X_WO
        - V_WO
        - X_WOd
        - V_WOd
        - A_WOd
        - release
        output_ports:
        - tau
        - F_des
        - f
        - qp_failures
    """

    def __init__(
        self,
        hand: HandModel,
        impedance: ImpedanceConfig,
        force_qp: ForceQpConfig,
        object_mass: float,
        period: float,
        closing_force: float,
        timer: TickTimer | None = None,
    ):
        super().__init__()
        if not (np.isfinite(object_mass) and object_mass > 0):
            raise ValueError(f"object_mass must be a positive number, got {object_mass}")
        self._hand = hand
        self._force_qp = force_qp
        self._closing_force = float(closing_force)
        self._mass = float(object_mass)
        self._period = float(period)
        self._gains = ImpedanceGains(impedance)
        self._gravity = -float(hand.plant.gravity_field().gravity_vector()[2])
        # The QP's coefficients are per-solve scratch; f_prev lives in the discrete state.
        self._qp = ContactForceQp(force_qp, N_FINGERS)
        self._timer = timer

        self._hand_state = self.DeclareVectorInputPort("hand_state", 2 * N_Q)
        self._in_contact = self.DeclareVectorInputPort("in_contact", N_FINGERS)
        self._p_TC = self.DeclareVectorInputPort("p_TC", 3 * N_FINGERS)
        self._breaking = self.DeclareVectorInputPort("breaking_finger", 1)
        self._X_WO = self.DeclareAbstractInputPort("X_WO", AbstractValue.Make(RigidTransform()))
        self._V_WO = self.DeclareVectorInputPort("V_WO", 6)  # [v; ω], the paper's order
        self._X_WOd = self.DeclareAbstractInputPort("X_WOd", AbstractValue.Make(RigidTransform()))
        self._V_WOd = self.DeclareAbstractInputPort("V_WOd", AbstractValue.Make(SpatialVelocity()))
        self._A_WOd = self.DeclareAbstractInputPort(
            "A_WOd", AbstractValue.Make(SpatialAcceleration())
        )
        self._release = self.DeclareVectorInputPort("release", 2)

        # The tick-to-tick memory is one state group (one write per tick, not six), laid out
        # by _MEMORY; the failure count is its own group, exported as the qp_failures port.
        memory = np.zeros(_MEMORY_SIZE)
        memory[_RELEASE_LOAD] = np.nan
        self._memory = self.DeclareDiscreteState(memory)
        self._failures = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)

        self._tick = self.DeclareCacheEntry(
            description="tick",
            value_producer=ValueProducer(
                allocate=AbstractValue.Make(_Tick.empty()).Clone, calc=self._calc_tick
            ),
            prerequisites_of_calc={self.all_input_ports_ticket(), self.xd_ticket()},
        )
        self.DeclareVectorOutputPort("tau", N_Q, self._calc_tau)
        self.DeclareVectorOutputPort("F_des", 6, self._calc_F_des)
        self.DeclareVectorOutputPort("f", 3 * N_FINGERS, self._calc_f)
        self.DeclareStateOutputPort("qp_failures", self._failures)

    def _measure(self, context):
        return self._timer.measure(context) if self._timer else contextlib.nullcontext()

    def _calc_tick(self, context, value):
        value.set_value(self._compute(context))

    def _compute(self, context) -> _Tick:
        memory = context.get_discrete_state(self._memory).value()
        integral = memory[_INTEGRAL]
        f_prev = memory[_F_PREV].reshape(N_FINGERS, 3)
        last_normal = memory[_LAST_NORMAL].reshape(N_FINGERS, 3)
        F_des_prev = memory[_F_DES_PREV]
        # Floats, not np.float64: round() of the latter (yaw_error) costs several µs.
        release_load, yaw = memory[_RELEASE_LOAD:_YAW_ERROR + 1].tolist()

        # The small inputs as floats and the checks in floats: inside the loop each numpy call
        # costs several µs, a float operation ~0.1 µs.
        x = self._hand_state.Eval(context)
        contact_reading = self._in_contact.Eval(context).tolist()
        p_TC_flat = self._p_TC.Eval(context)
        p_TC = p_TC_flat.reshape(N_FINGERS, 3)
        (breaking,) = self._breaking.Eval(context).tolist()
        release = self._release.Eval(context).tolist()
        if not all(map(math.isfinite, [*x.tolist(), *contact_reading, *p_TC_flat.tolist(),
                                       breaking, *release])):
            # Without trustworthy encoders or tactile readings no new torque can be computed.
            return _Tick(
                memory[_TAU_PREV].copy(),
                F_des_prev.copy(),
                f_prev.copy(),
                integral.copy(),
                last_normal.copy(),
                True,
                release_load,
                yaw,
            )
        I_b = round(breaking)
        in_contact = [c > 0.5 for c in contact_reading]
        active = list(in_contact)
        if 0 <= I_b < N_FINGERS:
            active[I_b] = False

        hand = self._hand
        hand.update(x[:N_Q])
        p_WC, n_W = hand.surface_points(p_TC)  # read-only

        X_WO = self._X_WO.Eval(context)
        V_WO = self._V_WO.Eval(context)
        X_WOd = self._X_WOd.Eval(context)
        V_WOd = self._V_WOd.Eval(context)
        a_WOd = self._A_WOd.Eval(context).translational()
        # Every entry of both poses and twists reaches e or ė (the rotation error through its
        # quaternion), so a non-finite input shows there: checking e, ė costs one call where
        # checking the four inputs costs four conversions.
        e = pose_error(X_WO, X_WOd)
        e_dot = velocity_error(V_WO, V_WOd)
        e_floats = e.tolist()
        object_ok = all(map(math.isfinite, e_floats + e_dot.tolist() + a_WOd.tolist()))
        p_WO = None
        if object_ok:
            p_WO = X_WO.translation()
            yaw = yaw_error(e_floats[3:], yaw)
            e = saturate_error(e, self._gains, yaw)
            integral_new = integrate_error(integral, e, self._period, self._gains)
            F_des = impedance_wrench(
                e, e_dot, integral_new, a_WOd, self._mass, self._gains, self._gravity
            )
            c = self._force_qp
            k_r = round(release[0])
            f_max = None
            if 0 <= k_r < N_FINGERS and active[k_r]:
                if not math.isfinite(release_load):
                    release_load = max(float(n_W[k_r] @ f_prev[k_r]), 0.0)
                f_max = np.full(N_FINGERS, np.inf)
                f_max[k_r] = release[1] * release_load
            else:
                release_load = np.nan
            solution = self._qp.solve(
                F_des, p_WC, n_W, p_WO, c.friction, np.array(active), f_min=c.min_normal_force,
                f_prev=f_prev, f_max=f_max,
            )
            f, fault = solution.f, not solution.success
        else:
            integral_new, F_des, f, fault = integral.copy(), F_des_prev.copy(), f_prev.copy(), True

        # Where a holding finger that lost its contact should push to close again.
        last_normal_new = np.array([n if c else m for n, m, c in zip(
            n_W.tolist(), last_normal.tolist(), in_contact)])
        J = hand.contact_jacobians(p_TC)
        # f*_k of the fingers in the QP, else 0
        force = [row if a else (0.0, 0.0, 0.0) for row, a in zip(f.tolist(), active)]
        if object_ok and self._force_qp.contact_damping > 0.0:
            # Slip damping: a viscous force on each holding fingertip towards the velocity of
            # the object's point it touches (tracked twist), so a fingertip that slides on the
            # object is braked rather than carried on by its own inertia.
            w = V_WO[3:]
            r = p_WC - p_WO
            v_obj = V_WO[:3] + r @ _skew(-w)  # w × r, row by row
            v_tip = (J @ x[N_Q:].reshape(N_FINGERS, N_JOINTS, 1))[:, :, 0]
            force = (np.array(force) + np.where(np.array(active)[:, None],
                                                self._force_qp.contact_damping
                                                * (v_obj - v_tip), 0.0)).tolist()
        # τ = N(q) + J_kᵀ f_k per finger, in floats (inside the loop each numpy call on these
        # 3-vectors costs several µs).
        tau = hand.gravity_compensation().tolist()
        for k, (J_k, (fx, fy, fz)) in enumerate(zip(J.tolist(), force)):
            if k == I_b:
                # The breaking finger: the planner's torque replaces this one.
                tau[N_JOINTS * k : N_JOINTS * (k + 1)] = (0.0, 0.0, 0.0)
                continue
            if not active[k]:
                n = self._closing_direction(k, last_normal[k], p_WO)
                if n is None:
                    continue
                R_WT = hand.fingertip_frames()[1][k]
                p_TQ = FINGERTIP_RADIUS * (n @ R_WT)  # the sphere's point facing n
                (fx, fy, fz), J_k = (self._closing_force * n).tolist(), \
                    hand.jacobian(k, p_TQ).tolist()
            (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = J_k
            i = N_JOINTS * k
            tau[i] += fx * a0 + fy * b0 + fz * c0
            tau[i + 1] += fx * a1 + fy * b1 + fz * c1
            tau[i + 2] += fx * a2 + fy * b2 + fz * c2
        tau = np.array(tau)
        return _Tick(tau, F_des, np.array(f), integral_new, last_normal_new, fault, release_load,
                     yaw)

    def _closing_direction(self, k: int, last_normal: np.ndarray, p_WO) -> np.ndarray | None:
        norm = np.linalg.norm(last_normal)
        if norm > 1e-9:
            return last_normal / norm
        if p_WO is None:
            return None
        d = p_WO - self._hand.X_WT(k).translation()
        norm = np.linalg.norm(d)
        return d / norm if norm > 1e-9 else None

    def _update(self, context, discrete_state):
        with self._measure(context):
            tick: _Tick = self._tick.Eval(context)
            discrete_state.get_mutable_vector(self._memory).SetFromVector(tick.memory())
            if tick.fault:
                failures = context.get_discrete_state(self._failures).GetAtIndex(0)
                discrete_state.get_mutable_vector(self._failures).SetAtIndex(0, failures + 1.0)
        return EventStatus.Succeeded()

    # The outputs are not timed on their own (TickTimer): at a tick they run inside an update.
    def _calc_tau(self, context, output):
        output.SetFromVector(self._tick.Eval(context).tau)

    def _calc_F_des(self, context, output):
        output.SetFromVector(self._tick.Eval(context).F_des)

    def _calc_f(self, context, output):
        output.SetFromVector(self._tick.Eval(context).f.reshape(-1))
