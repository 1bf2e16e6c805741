"""GraspQualityAnalyzer: the grasp-quality analysis of the paper's §3, and the gait's start/stop.

Every control period it evaluates Q_h (1), Q_o (2) and Q (3) from the hand's joint angles and the
tactile contact points, picks the breaking finger I_b by §3's rule (a finger already gaiting
continues), and decides whether a gait starts or ends. It reads only the hand's encoders, the
tactile sensors and the planner's optimal Q̇: nothing about the object (docs/design.md §2).
"""

import contextlib
import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_gait import quality
from drake_gait.hand import N_FINGERS, N_JOINTS, HandModel
from drake_gait.scenario import QualityConfig
from drake_gait.systems.timing import TickTimer

HOLD = 0
"""Mode: all four fingers hold the object."""
GAIT = 1
"""Mode: finger I_b relocates (the other three hold)."""
RELEASE = 2
"""Mode: the other three fingers take over the load of the finger about to relocate, before
it breaks contact (an extension: ``config.release_time``)."""

FIRM_CONTACT_FORCE = 0.2
"""Default normal force (N) every fingertip must exceed before a gait may start: a "static
contact" of §3 that can carry load, not a graze at the tactile threshold (0.05 N)."""

# Slack on the min-time comparisons, so that a time reached as a sum of periods still counts.
_TIME_TOL = 1e-9

_UNTIMED = contextlib.nullcontext()
"""The context of a tick without a TickTimer (reusable: it holds no state)."""

_NO_RELEASE = [-1.0, 0.0]
"""The ``release`` output outside RELEASE: no finger, no load."""


class GraspQualityAnalyzer(LeafSystem):
    """Grasp quality (eqs. (1)–(3)), the breaking finger I_b and the gait mode (§3).

    ``config`` is the scenario's ``controller.quality``. Each tick (the periodic update, every
    ``period``):

    - Q_h = hand_manipulability(q) over all twelve joints (1);
    - the candidate I_b is the gaiting finger in GAIT (§3: "that finger will continue its
      gaits") and the releasing one in RELEASE, else ``quality.choose_breaking_finger`` (its
      float core) of the four contact points, leaving out the fingers of the last
      ``config.gait_rest`` gaits and, with ``config.max_normal_gap`` > 0, those whose three
      partners' contact normals leave a wider gap (both extensions; 0 is §3's rule);
    - Q_o = 2 Area(hull(the other three contact points, proj(p_free))) (2), p_free the
      candidate's tactile contact point, or its fingertip-sphere centre when it is not in
      contact; Q = w1 Q_o + w2 Q_h (3).

    Transitions:

    - HOLD → GAIT with the candidate when gaits are enabled (``gaits``, the scenario's
      ``controller.gaits``), all four fingertips are in contact with a normal force
      >= ``firm_contact_force``, the hand has held for at least ``config.min_hold_time``, and
      Q < ``config.threshold`` (δ_Q) — or Q_h < −``config.hand_threshold`` (an extension:
      a larger object's Q crosses δ_Q later). With ``config.release_time`` > 0 (an extension)
      the hand goes through RELEASE first: for that long the candidate still holds, I_b stays
      −1, and ``release`` gives the candidate and the fraction of its load it may still carry,
      falling linearly from 1 to 0 (the ManipulationController caps its normal force so); then
      GAIT with the candidate. The paper breaks contact at once, and the other three fingers
      took over a load of 8 N or more abruptly: the object then slipped back by more than 0.1
      rad within 0.15 s in 7.9 % of such gaits, against 0.4–1.5 % below 8 N (measured over
      the headline campaign's 2298 gaits).
    - GAIT → HOLD when the gait has lasted at least ``config.min_gait_time``, the planner's
      optimal Q̇ is below ``config.rate_stop`` (δ of §4.2) — or below
      ``config.rate_stop_fraction`` of the gait's peak Q̇ so far (an extension) — or
      NaN (no plan), each for ``config.stop_window``, and the
      gaiting fingertip is back in firm contact (``firm_contact_force``, as for a gait's
      start). Not (9)'s f_des (``controller.gait_law.normal_force``): (9)'s force term is
      proportional, so the fingertip settles below its f_des (0.27–0.30 N of 0.6 on the
      paper's cylinder), and when the end waited for half of f_des a gait spent up to 0.3 s
      there with Q̇ = 0.

    Hysteresis is by dwell time only: every mode lasts at least its minimum time, so however Q
    or Q̇ hover around their thresholds the mode changes at most once per
    min(min_gait_time, min_hold_time). Dwell times rather than threshold bands, because Q̇ starts
    each gait near zero (LP (8d) ramps q̇ up from rest by σ per tick) and would otherwise end
    the gait it just started; and a band on Q would need a scale that differs per object.

    All outputs come from the discrete state (the previous tick's result): none has direct
    feedthrough, which breaks the analyzer → planner → analyzer loop. Each output is a state
    group of its own, exported with DeclareStateOutputPort, so reading one runs no Python (the
    planner, the controller and the mux read I_b every tick, the run's monitor the fault count
    after every simulator step). Before the first tick the quality is NaN. A tick with a non-finite
    input (±inf Q̇ included; a NaN Q̇ only means "no plan") keeps the previous state and
    counts a fault.

    .. pydrake_system::

        name: GraspQualityAnalyzer
        input_ports:
        - hand_state
        - in_contact
        - normal_force
        - p_TC
        - quality_rate
        output_ports:
        - breaking_finger
        - mode
        - quality
        - faults
        - release

    Ports: ``hand_state`` (24) [q, v]; ``in_contact`` (4) 0/1; ``normal_force`` (4) N;
    ``p_TC`` (12) the tactile contact location per fingertip in its frame T; ``quality_rate``
    (1) the planner's optimal Q̇ of this tick. ``breaking_finger`` (1) I_b, −1 while all four
    hold; ``mode`` (1) HOLD (0), GAIT (1) or RELEASE (2); ``quality`` (3) [Q_h, Q_o, Q];
    ``faults`` (1) the number of ticks skipped for non-finite inputs; ``release`` (2) [finger,
    fraction of its load it may still carry] during RELEASE, [−1, 0] otherwise.
    """

    def __init__(
        self,
        hand: HandModel,
        config: QualityConfig,
        period: float,
        gaits: bool,
        timer: TickTimer | None = None,
        firm_contact_force: float = FIRM_CONTACT_FORCE,
    ):
        super().__init__()
        self._hand = hand
        self._config = config
        self._timer = timer
        self._gaits = gaits
        self._firm_contact_force = firm_contact_force
        n_q = N_FINGERS * N_JOINTS
        # Eq. (1)'s per-joint constants, as floats for the per-tick float code.
        self._q_mid, self._q_range = quality._mid_and_range(hand.q_min.tolist(),
                                                            hand.q_max.tolist())

        self._hand_state = self.DeclareVectorInputPort("hand_state", 2 * n_q)
        self._in_contact = self.DeclareVectorInputPort("in_contact", N_FINGERS)
        self._normal_force = self.DeclareVectorInputPort("normal_force", N_FINGERS)
        self._p_TC = self.DeclareVectorInputPort("p_TC", 3 * N_FINGERS)
        self._quality_rate = self.DeclareVectorInputPort("quality_rate", 1)

        self._mode = self.DeclareDiscreteState([float(HOLD)])
        self._breaking = self.DeclareDiscreteState([-1.0])
        self._quality = self.DeclareDiscreteState(np.full(3, np.nan))
        """[Q_h, Q_o, Q] of the last tick."""
        self._faults = self.DeclareDiscreteState([0.0])
        self._release = self.DeclareDiscreteState(np.array(_NO_RELEASE))
        self._memory = self.DeclareDiscreteState([HOLD, -1.0, 0.0, 0.0, 0.0, -1.0, -1.0, -1.0])
        """Everything a tick reads, in one group (one pydrake read a tick, not one per group):
        [mode, the finger of the mode (the gaiting finger in GAIT, the releasing one in
        RELEASE, −1 in HOLD), the time the mode began (s), the last time the gaiting finger's Q̇
        was at least its stop threshold (s; see stop_window), the largest Q̇ of the running gait
        so far (see rate_stop_fraction), the fingers of the last three gaits, the latest
        first (−1: none yet)]. The mode and finger mirror the outputs: written with them."""
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

        self.DeclareStateOutputPort("breaking_finger", self._breaking)
        self.DeclareStateOutputPort("mode", self._mode)
        self.DeclareStateOutputPort("quality", self._quality)
        self.DeclareStateOutputPort("faults", self._faults)
        self.DeclareStateOutputPort("release", self._release)

    def _measure(self, context):
        return self._timer.measure(context) if self._timer else _UNTIMED

    def _update(self, context, discrete_state):
        """One tick. ``discrete_state`` starts as a copy of the current state: the tick reads its
        memory there and writes only the groups that change, through numpy views (a write of a
        list through set_value costs twice as much).

        In floats, each input converted once: inside the control loop (the physics step between
        ticks evicts the caches) each numpy or pydrake call costs 3–10 µs, a float operation
        ~0.1 µs.
        """
        with self._measure(context):
            mode, k, t_mode, t_gain, peak, *recent = discrete_state.value(self._memory).tolist()
            hand_state = self._hand_state.Eval(context)
            q_array = hand_state[: N_FINGERS * N_JOINTS]
            q = q_array.tolist()
            in_contact = self._in_contact.Eval(context).tolist()
            f_n = self._normal_force.Eval(context).tolist()
            p_TC = self._p_TC.Eval(context)
            (rate,) = self._quality_rate.Eval(context).tolist()
            if not all(map(math.isfinite, q + in_contact + f_n + p_TC.tolist())) or math.isinf(
                rate
            ):
                discrete_state.get_mutable_value(self._faults)[0] += 1.0
                return

            hand, cfg = self._hand, self._config
            hand.update(q_array)
            p_W, n_W = hand.contact_rows(p_TC, in_contact)
            Q_h, manipulability = quality._manipulabilities(q, self._q_mid, self._q_range)
            if mode == HOLD:
                k, partners = quality._breaking_finger(
                    manipulability, p_W, n_W, cfg.w1, cfg.w2, recent[: cfg.gait_rest],
                    cfg.max_normal_gap)
            else:
                k = int(k)
                partners = quality._partners(p_W, k)
            Q_o = quality._object_grasp_quality(partners, p_W[k])
            Q = quality.overall_quality(Q_o, Q_h, cfg.w1, cfg.w2)
            discrete_state.get_mutable_value(self._quality)[:] = (Q_h, Q_o, Q)

            firm = self._firm_contact_force
            if mode == HOLD:
                # The time last: with Q above δ_Q (most ticks) no call for it.
                if (
                    self._gaits
                    and (Q < cfg.threshold or 0.0 < cfg.hand_threshold < -Q_h)
                    and all(c > 0.5 and f >= firm for c, f in zip(in_contact, f_n))
                ):
                    t = context.get_time()
                    if t - t_mode >= cfg.min_hold_time - _TIME_TOL:
                        recent = [k, *recent[:-1]]
                        if cfg.release_time > 0.0:
                            discrete_state.get_mutable_value(self._mode)[0] = RELEASE
                            discrete_state.get_mutable_value(self._release)[:] = (k, 1.0)
                            discrete_state.get_mutable_value(self._memory)[:] = (
                                RELEASE, k, t, t_gain, peak, *recent)
                        else:
                            self._start_gait(discrete_state, k, t, recent)
            elif mode == RELEASE:
                t = context.get_time()
                share = 1.0 - (t - t_mode) / cfg.release_time
                if share <= _TIME_TOL:
                    self._start_gait(discrete_state, k, t, recent)
                    discrete_state.get_mutable_value(self._release)[:] = _NO_RELEASE
                else:
                    discrete_state.get_mutable_value(self._release)[1] = share
            else:
                # Q̇ below its threshold (δ, or the fraction of the gait's peak) must hold for a
                # whole stop_window: a single tick's dip (the LP's vertex switching, a tactile
                # blip) does not end a gait that still gains.
                t = context.get_time()
                dwell = t - t_mode
                top = rate if rate > peak else peak
                stop = max(cfg.rate_stop, cfg.rate_stop_fraction * top)
                gained = t if not (math.isnan(rate) or rate < stop) else t_gain
                no_gain = t - gained >= cfg.stop_window - _TIME_TOL
                # The LP's Q̇ can stay above δ for long while the three holding fingers keep
                # losing range; a gait also hands back after max_gait_time.
                done = no_gain or dwell >= cfg.max_gait_time - _TIME_TOL
                back = in_contact[k] > 0.5 and f_n[k] >= firm
                if dwell >= cfg.min_gait_time - _TIME_TOL and done and back:
                    discrete_state.get_mutable_value(self._mode)[0] = HOLD
                    discrete_state.get_mutable_value(self._breaking)[0] = -1
                    discrete_state.get_mutable_value(self._memory)[:] = (
                        HOLD, -1, t, gained, top, *recent)
                elif gained != t_gain or top != peak:
                    discrete_state.get_mutable_value(self._memory)[:] = (
                        GAIT, k, t_mode, gained, top, *recent)

    def _start_gait(self, discrete_state, k: int, t: float, recent: list) -> None:
        discrete_state.get_mutable_value(self._mode)[0] = GAIT
        discrete_state.get_mutable_value(self._breaking)[0] = k
        discrete_state.get_mutable_value(self._memory)[:] = (GAIT, k, t, t, 0.0, *recent)
