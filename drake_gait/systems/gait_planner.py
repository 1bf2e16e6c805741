"""FingerGaitPlanner: the velocity-level finger-gait planner of the paper's §4.2.

LP (8) picks the gaiting finger's joint velocities q̇_des that raise the overall quality Q fastest
while its fingertip slides along the surface (8c), and the velocity-force law (9) turns them into
joint torques that also keep a light normal force on the surface. The surface normal comes from
the tactile reading and the fingertip's known shape, never from the object (docs/design.md §2).
"""

import contextlib
import math
from typing import NamedTuple

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from drake_gait import quality
from drake_gait.gait_lp import GaitLp, orthonormal_rows
from drake_gait.hand import FINGERTIP_RADIUS, N_FINGERS, N_JOINTS, HandModel, finger_slice
from drake_gait.scenario import GaitLawConfig, GaitLpConfig, QualityConfig
from drake_gait.systems.timing import TickTimer

# Layout of the memory group of the discrete state: [qdot_des_prev (3), finger]. The
# failure count and the last tick's Q̇ are groups of their own, exported as state output ports
# (no Python runs to read them: the run's monitor reads the count after every simulator step).
_QDOT = slice(0, 3)
_FINGER = 3
_STATE_SIZE = 4


class PlannerTick(NamedTuple):
    """One tick's result of the planner (the cached computation behind its outputs)."""

    tau: np.ndarray
    """(12,) joint torques, zero outside the gaiting finger's three joints."""
    qdot_des: np.ndarray
    """(3,) the command of LP (8) (or the ramp towards rest after a failure), rad/s."""
    quality_rate: float
    """g . qdot_des, the predicted Q̇ of eq. (7); NaN when no finger gaits."""
    finger: int
    """The gaiting finger I_b, −1 when idle."""
    failed: bool
    """The LP (8) failed (or an input was not finite) this tick."""
    grasp_height: float = np.nan
    """The grasp plane's height above the tracked object's origin (m); NaN when idle."""


def _idle_tick() -> PlannerTick:
    return PlannerTick(np.zeros(N_FINGERS * N_JOINTS), np.zeros(3), np.nan, -1, False)


_IDLE = _idle_tick()
"""The tick of every control period in which all four fingers hold (read-only, shared)."""
for _array in (_IDLE.tau, _IDLE.qdot_des):
    _array.flags.writeable = False
_IDLE_MEMORY = [0.0, 0.0, 0.0, -1.0]
"""The memory group after an idle tick (no finger, q̇_prev zero), as floats: compared with a
tolist every idle tick, where np.array_equal costs several µs more in the loop."""


class FingerGaitPlanner(LeafSystem):
    """LP (8) and the velocity-force law (9) for the breaking finger I_b.

    ``quality_config``, ``lp_config`` and ``law_config`` are the scenario's
    ``controller.quality`` (eq. (7)'s weights), ``controller.gait_lp`` and
    ``controller.gait_law``. For I_b >= 0, each evaluation (cached per context):

    - J = J(q_Ib), the translational Jacobian of the fingertip point at the tactile contact
      location (the sphere's centre when the fingertip is not in contact);
    - g from eq. (7) (``quality.quality_rate_gradient``) with the other three tactile contact
      points as the static ones and p_free the fingertip's contact point (sphere centre when
      not in contact), as in ``GraspQualityAnalyzer``; with ``quality_config.turn_lead_time``
      > 0 (an extension) the static ones as they were that long ago, had they turned with the
      desired angular velocity (``quality.turned_back`` about the four contacts' centroid),
      but by at most ``quality_config.turn_lead_limit`` (rad);
    - n_Ib: the tactile normal when in contact, else the unit vector from the fingertip centre
      towards the centroid of the other three contact points — inferred from the hand alone;
    - LP (8) with a = Jᵀ n_Ib, (8b) |q̇| <= qdot_max, (8d) |q̇ − q̇_prev|∞ <= σ, where
      q̇_prev is the previous tick's command of the *same* finger (zeros after I_b changed).
      With ``lp_config.sigma_brake`` > 0 (an extension) a joint slows towards rest by up to
      that much per tick (``GaitLp.solve``).
      With ``lp_config.finger_clearance`` > 0 (an extension) LP (8) also has clearance rows
      that keep the fingertip from closing on the other fingertips (``_clearance``).
      On failure the finger does not keep its last velocity: q̇_des moves from q̇_prev
      towards zero by σ per tick, and the failure is counted;
    - eq. (9) plus gravity compensation:
      τ_Ib = K_v∘(q̇_des − q̇_act) + K_f∘(Jᵀ n_Ib) (f_des − f_act) + N_Ib(q),
      f_des = ``law_config.normal_force``, f_act the fingertip's tactile normal force. The
      paper's (9) has no gravity term, but its §5 torque τ = J_hᵀ f* + N(q) has, and (9)
      replaces that torque for finger I_b; without N_Ib the finger would sag by N/K_v.
      With ``law_config.grasp_plane_stiffness`` > 0 (an extension) also −k d Jᵀ n_p: a spring
      that pulls the fingertip back onto the grasp plane (``_grasp_plane``: square to the tracked
      object's z axis n_p, at the height the first gait found the grasp at; d the fingertip's
      signed distance from it).

    With I_b < 0 (all four hold) τ = 0, q̇_des = 0 and Q̇ = NaN. A non-finite input while
    gaiting counts as a failure: τ = 0, q̇_des ramps towards zero, Q̇ = NaN.

    The periodic update (every ``period``) stores q̇_des, I_b, the failure count and
    (once, at the first gait) the grasp plane's height; the outputs are computed from the
    inputs and that memory, so they serve the plant at every step between two ticks without
    moving q̇_prev more than once per tick.

    .. pydrake_system::

        name: FingerGaitPlanner
        input_ports:
        - hand_state
        - in_contact
        - normal_force
        - p_TC
        - breaking_finger
        - V_WOd
        - X_WO
        output_ports:
        - tau
        - qdot_des
        - quality_rate
        - last_quality_rate
        - lp_failures

    Ports: ``hand_state`` (24) [q, v]; ``in_contact`` (4) 0/1; ``normal_force`` (4) N;
    ``p_TC`` (12) the tactile contact locations in the fingertip frames; ``breaking_finger``
    (1) I_b from the analyzer, −1 when none; ``V_WOd`` the desired spatial velocity of the
    object (the task's command, read only for ``quality_config.turn_lead_time``); ``X_WO`` the
    tracked object pose (read only for the grasp plane). ``tau`` (12) N·m;
    ``qdot_des`` (3) rad/s; ``quality_rate`` (1) g·q̇_des; ``last_quality_rate`` (1) the Q̇ of
    the last tick, held until the next (what a log should record: the value the analyzer acted
    on, without planning again at the logger's time); ``lp_failures`` (1) failed ticks so far.
    """

    def __init__(self, hand: HandModel, quality_config: QualityConfig, lp_config: GaitLpConfig,
                 law_config: GaitLawConfig, period: float, timer: TickTimer | None = None):
        super().__init__()
        self._hand = hand
        self._quality, self._bounds, self._law = quality_config, lp_config, law_config
        self._timer = timer
        # Per-joint gains of (9), as floats (the tick's torque is float arithmetic).
        self._Kv = np.broadcast_to(np.asarray(law_config.Kv, dtype=float), (N_JOINTS,)).tolist()
        self._Kf = np.broadcast_to(np.asarray(law_config.Kf, dtype=float), (N_JOINTS,)).tolist()
        self._lp = GaitLp()
        n_q = N_FINGERS * N_JOINTS
        self._others = [[i for i in range(N_FINGERS) if i != k] for k in range(N_FINGERS)]
        # Per-finger joint limits and c_Ib's thresholds (eq. (7)): per-tick constants.
        self._q_min = hand.q_min.reshape(N_FINGERS, N_JOINTS)
        self._q_max = hand.q_max.reshape(N_FINGERS, N_JOINTS)
        self._q_thres = quality.default_q_thres(self._q_min, self._q_max)

        self._hand_state = self.DeclareVectorInputPort("hand_state", 2 * n_q)
        self._in_contact = self.DeclareVectorInputPort("in_contact", N_FINGERS)
        self._normal_force = self.DeclareVectorInputPort("normal_force", N_FINGERS)
        self._p_TC = self.DeclareVectorInputPort("p_TC", 3 * N_FINGERS)
        self._breaking_finger = self.DeclareVectorInputPort("breaking_finger", 1)
        self._V_WOd = self.DeclareAbstractInputPort(
            "V_WOd", AbstractValue.Make(SpatialVelocity.Zero()))
        self._X_WO = self.DeclareAbstractInputPort("X_WO", AbstractValue.Make(RigidTransform()))

        x0 = np.zeros(_STATE_SIZE)
        x0[_FINGER] = -1.0
        self._state_index = self.DeclareDiscreteState(BasicVector(x0))
        self._last_rate = self.DeclareDiscreteState([np.nan])
        self._grasp_height = self.DeclareDiscreteState([np.nan])
        self._failures = self.DeclareDiscreteState([0.0])
        self._tick = self.DeclareCacheEntry(
            description="planner_tick",
            value_producer=ValueProducer(
                allocate=AbstractValue.Make(_idle_tick()).Clone, calc=self._calc_tick
            ),
            prerequisites_of_calc={self.all_sources_ticket()},
        )
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

        from_tick = {self._tick.ticket()}
        self.DeclareVectorOutputPort("tau", n_q, self._calc_tau, prerequisites_of_calc=from_tick)
        self.DeclareVectorOutputPort(
            "qdot_des", 3, self._calc_qdot_des, prerequisites_of_calc=from_tick
        )
        self.DeclareVectorOutputPort(
            "quality_rate", 1, self._calc_quality_rate, prerequisites_of_calc=from_tick
        )
        self.DeclareStateOutputPort("last_quality_rate", self._last_rate)
        self.DeclareStateOutputPort("lp_failures", self._failures)

    def set_memory(self, context, qdot_prev=None, finger=None, lp_failures=None):
        """Overwrites parts of the planner's memory in ``context`` (tests, benchmarks)."""
        x = self._state(context).copy()
        if qdot_prev is not None:
            x[_QDOT] = qdot_prev
        if finger is not None:
            x[_FINGER] = finger
        context.SetDiscreteState(self._state_index, x)
        if lp_failures is not None:
            context.SetDiscreteState(self._failures, [float(lp_failures)])

    def memory(self, context) -> dict:
        """The stored q̇_prev, finger and failure count, by name."""
        x = self._state(context)
        return {
            "qdot_prev": x[_QDOT].copy(),
            "finger": int(x[_FINGER]),
            "lp_failures": int(context.get_discrete_state(self._failures).GetAtIndex(0)),
        }

    def _measure(self, context):
        return self._timer.measure(context) if self._timer else contextlib.nullcontext()

    def _state(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state_index).get_value()

    def _calc_tick(self, context, value):
        value.set_value(self._plan(context))

    def _plan(self, context) -> PlannerTick:
        b = float(self._breaking_finger.Eval(context)[0])  # a float: np.float64's round is slow
        if not (math.isfinite(b) and 0 <= round(b) < N_FINGERS):
            return _IDLE
        k = round(b)
        x = self._state(context)
        same_finger = int(x[_FINGER]) == k
        qdot_prev = x[_QDOT] if same_finger else np.zeros(3)
        lp, law = self._bounds, self._law

        hand_state = self._hand_state.Eval(context)
        in_contact = self._in_contact.Eval(context)
        f_n = self._normal_force.Eval(context)
        p_TC = self._p_TC.Eval(context)
        # Checked in floats: an isfinite over a concatenation costs ~20 µs in the loop.
        contact = in_contact.tolist()
        if not all(map(math.isfinite, [*hand_state.tolist(), *contact, *f_n.tolist(),
                                       *p_TC.tolist()])):
            return PlannerTick(
                np.zeros(N_FINGERS * N_JOINTS), self._ramp(qdot_prev), np.nan, k, True
            )

        n_q = N_FINGERS * N_JOINTS
        q, v = hand_state[:n_q], hand_state[n_q:]
        s = finger_slice(k)
        hand = self._hand
        hand.update(q)
        p_W, n_W = hand.contact_points(p_TC, in_contact)
        touching = contact[k] > 0.5
        J = hand.contact_jacobians(p_TC)[k] if touching else hand.jacobian(k)
        p_static = p_W[self._others[k]]  # np.delete costs ~5 µs a call
        q_min, q_max = self._q_min[k], self._q_max[k]
        p_aim = p_static
        weights = self._quality
        if weights.turn_lead_time > 0.0:
            omega = self._V_WOd.Eval(context).rotational()
            centre = p_W.sum(axis=0) * (1.0 / N_FINGERS)  # np.mean costs ~3 µs more
            p_aim = quality.turned_back(p_static, centre, omega, weights.turn_lead_time,
                                        weights.turn_lead_limit)
        g = quality.quality_rate_gradient(
            p_aim, p_W[k], J, q[s], q_min, q_max, self._q_thres[k], weights.w1, weights.w2)
        if touching:
            n = n_W[k]
        else:
            # Off the surface, the object is where the three holding fingers hold it: towards
            # their centroid. (The last sensed normal goes stale as the object turns on: a
            # fingertip pushed along it was measured to miss the object and drift to its limits,
            # and its gait never ended.)
            toward = p_static.sum(axis=0) * (1.0 / 3.0) - p_W[k]
            n = toward / max(math.sqrt(toward @ toward), 1e-12)
        a = J.T @ n
        rows = a[None, :]
        X_WO = self._X_WO.Eval(context)
        n_plane, grasp_height = self._grasp_plane(context, X_WO, p_static)
        if lp.keep_grasp_plane:
            # Extension: the fingertip also moves parallel to the grasp plane. Q_o (2) sees only
            # the projection onto the holding contacts' plane (near the grasp plane), so without
            # this row the LP's vertex drifts the fingertip along its normal (down the cylinder,
            # ~8 mm per gait, measured) until the finger runs out of reach.
            rows = np.vstack([a, J.T @ n_plane])
        # (8d) is measured from the previous command projected onto this tick's constraints:
        # the tactile normal turns as the fingertip slides, and the previous command, tangent
        # to the old plane, would otherwise leave the σ-box off the new one (an infeasible LP).
        basis = orthonormal_rows(rows)
        qdot_prev = qdot_prev - basis.T @ (basis @ qdot_prev)

        if touching:
            clearance = self._clearance(k, v) if lp.finger_clearance > 0.0 else None
            sol = self._lp.solve(
                g, rows, qdot_prev, -lp.qdot_max, lp.qdot_max, lp.sigma, lp.sigma_brake,
                clearance)
            failed = not sol.success
            qdot_des = sol.qdot_des if sol.success else self._ramp(qdot_prev)
        else:
            # Off the surface the tangent plane of (8c) is stale, and moving along it leaves a
            # convex object further behind: the fingertip slows to rest (8d) while the force
            # term of (9) brings it back — the paper's "short-range jumps" (§4.2).
            failed = False
            qdot_des = self._ramp(qdot_prev)

        # The paper's force error, unclamped. (An earlier clamp to ±f_des kept a fingertip that
        # the object pressed on from yielding: a gait often starts with its finger at a joint
        # limit and the object pushed against it by the holding fingers' integral term; the
        # fingertip kept ~5 N, stuck by friction and dragged the object backwards, 0.3 to 1.2
        # rad in one gait, in all 10 runs of the headline campaign that fell short of a turn.
        # Without it such stuck gaits fell from 3.8 % to 0.7 % of the campaign's gaits, and
        # fingertips were off the surface no more often — measured.)
        f_error = law.normal_force - float(f_n[k])
        i = N_JOINTS * k
        terms = zip(self._Kv, self._Kf, qdot_des.tolist(), v[s].tolist(), a.tolist(),
                    hand.gravity_compensation()[s].tolist())
        tau_k = [kv * (qd - vj) + kf * aj * f_error + N for kv, kf, qd, vj, aj, N in terms]
        if law.grasp_plane_stiffness > 0.0:
            # Extension of (9): a spring along the plane's normal pulls the fingertip back onto
            # the grasp plane. The velocity row above plans no motion off the plane, but (9)'s
            # soft K_v does not hold the finger to the plan: friction from the turning object
            # pushed the fingertip up the cylinder by up to 16 mm in a gait, and the grasp
            # climbed to the cylinder's top edge in 58 s (measured).
            offset = n_plane @ (p_W[k] - X_WO.translation()) - grasp_height
            pull = law.grasp_plane_stiffness * offset
            tau_k = [t - pull * jn for t, jn in zip(tau_k, (J.T @ n_plane).tolist())]
        tau = np.zeros(n_q)
        tau[i : i + N_JOINTS] = tau_k
        return PlannerTick(tau, qdot_des, float(g @ qdot_des), k, failed, grasp_height)

    def _grasp_plane(self, context, X_WO, p_static) -> tuple[np.ndarray, float]:
        """The grasp plane: its unit normal in W, the tracked object's z axis, and its height
        above the object's origin, that of the three holding contacts' centroid at the first
        gait's first tick, kept from then on.

        Anchored in the object's frame, the plane does not move with the fingertips. (Through
        the three holding contacts themselves, it rose with each gaiting fingertip's small lead
        above it, 2–4 mm a gait, and the grasp climbed: 18–20 mm by 66 s on the paper's
        cylinder, 21–29 mm on its ellipsoid, whose 3-D curvature then tilts the contact normals
        down and the holding fingers squeezed at their 2 N·m limits and slipped — measured.)"""
        normal = X_WO.rotation().matrix()[:, 2]
        height = context.get_discrete_state(self._grasp_height).GetAtIndex(0)
        if not np.isfinite(height):
            height = float(normal @ (p_static.mean(axis=0) - X_WO.translation()))
        return normal, height

    def _clearance(self, k: int, v: np.ndarray):
        """The clearance rows of LP (8) for gaiting finger k (an extension), or None.

        Fingertip spheres of radius r closer than 2r + ``lp_config.finger_clearance`` have touched
        (the measured precursor of most drops: a relocating fingertip backs into its trailing
        neighbour, whose tactile sensor then reads a fingertip for the object). For each other
        fingertip j the centre distance d may shrink only as fast as a braking fingertip can
        still stop at d_min: ḋ = u · (J_k q̇ − v_j) >= −sqrt(2 b (d − d_min)), u the unit vector
        from j to k, v_j fingertip j's measured velocity and b = ``lp_config.clearance_braking``.
        The bound is capped at 0 (below).
        """
        hand = self._hand
        p_WT = hand.fingertip_frames()[0]
        d_min = 2.0 * FINGERTIP_RADIUS + self._bounds.finger_clearance
        J_tips = hand.jacobian_at_tips()
        others = self._others[k]
        offset = p_WT[k] - p_WT[others]  # (3, 3): from each other fingertip j to k
        d = np.sqrt((offset * offset).sum(axis=1))
        keep = d > 0.0
        if not keep.all():
            others, offset, d = [j for j, ok in zip(others, keep) if ok], offset[keep], d[keep]
            if not others:
                return None
        u = offset / d[:, None]
        v_j = (J_tips[others] @ v.reshape(N_FINGERS, N_JOINTS)[others][:, :, None])[:, :, 0]
        C = u @ J_tips[k]
        # Capped at 0: inside d_min the rows forbid closing in further but never demand
        # backing away, which would override the gait's own direction along its path.
        brake = np.sqrt(2.0 * self._bounds.clearance_braking * np.maximum(d - d_min, 0.0))
        c = np.minimum((u * v_j).sum(axis=1) - brake, 0.0)
        return C, c

    def _ramp(self, qdot_prev):
        """One tick of (8d)'s rate limit from qdot_prev towards rest."""
        sigma = self._bounds.sigma
        return qdot_prev - np.clip(qdot_prev, -sigma, sigma)

    def _update(self, context, discrete_state):
        with self._measure(context):
            tick = self._tick.Eval(context)
            if tick is _IDLE and self._state(context).tolist() == _IDLE_MEMORY:
                return  # all four hold, as at the last tick: the memory stays as it is
            x = np.empty(_STATE_SIZE)
            x[_QDOT] = tick.qdot_des
            x[_FINGER] = tick.finger
            discrete_state.get_mutable_vector(self._state_index).SetFromVector(x)
            discrete_state.get_mutable_vector(self._last_rate).SetAtIndex(0, tick.quality_rate)
            if np.isfinite(tick.grasp_height):
                discrete_state.get_mutable_vector(self._grasp_height).SetAtIndex(
                    0, tick.grasp_height)
            if tick.failed:
                failures = context.get_discrete_state(self._failures).GetAtIndex(0)
                discrete_state.get_mutable_vector(self._failures).SetAtIndex(0, failures + 1.0)

    def _calc_tau(self, context, output):
        output.SetFromVector(self._tick.Eval(context).tau)

    def _calc_qdot_des(self, context, output):
        output.SetFromVector(self._tick.Eval(context).qdot_des)

    def _calc_quality_rate(self, context, output):
        output.SetAtIndex(0, self._tick.Eval(context).quality_rate)
