"""What a run achieved, computed from its logged simulation only (docs/design.md §6)."""

import numpy as np

from drake_gait import quality
from drake_gait.hand import N_FINGERS, N_JOINTS, HandModel
from drake_gait.scenario import QualityConfig
from drake_gait.sim.tactile import CONTACT_THRESHOLD

DROP_HEIGHT = 0.02
""""fell": the object is this far (m) below the height the task wants it at — well below its
lifted height, and beyond what a mass the controller underestimates sags it during the lift."""
DROP_PEDESTAL_CLEARANCE = 0.001
""""on_pedestal": after the lift, the object's lowest point is at most this high (m) above the
pedestal's top, where it sat at t = 0, while the desired pose holds it higher..."""
DROP_PEDESTAL_TIME = 0.5
"""...for this long (s): the pedestal carries it, not the hand."""
DROP_POSITION_ERROR = 0.025
""""position_error": after the lift, |p_WO − p_WOd| exceeds this (m) — more than twice the
acceptance bound on a held run (10 mm), so the grasp has lost the object's position."""
DROP_NO_CONTACT_TIME = 0.2
""""no_contact": no fingertip has touched the object for this long (s)."""
DROP_REASONS = {
    "fell": "fell well below its lifted height",
    "on_pedestal": "rests on the pedestal, not in the hand",
    "position_error": "is far off its desired position",
    "no_contact": "no fingertip touches it",
}
"""Each drop rule's name (metrics.json's ``drop_reason``) and what it means, in the order in
which a tie at one sample is broken."""


def quat_to_rotation(q_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) from unit quaternions (N, 4) [w, x, y, z]."""
    q = q_wxyz / np.linalg.norm(q_wxyz, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], 1)


def unwrapped_yaw(pose: np.ndarray) -> np.ndarray:
    """The object's yaw about world z (rad), unwrapped over time, from poses (N, 7)."""
    R = quat_to_rotation(pose[:, 3:7])
    return np.unwrap(np.arctan2(R[:, 1, 0], R[:, 0, 0]))


def orientation_error(pose: np.ndarray, pose_desired: np.ndarray) -> np.ndarray:
    """Angle (rad) of R_WO·R_WOdᵀ at each sample."""
    dot = np.abs(np.sum(pose[:, 3:7] * pose_desired[:, 3:7], axis=1))
    dot /= np.linalg.norm(pose[:, 3:7], axis=1) * np.linalg.norm(pose_desired[:, 3:7], axis=1)
    return 2 * np.arccos(np.clip(dot, -1.0, 1.0))


def position_error(pose: np.ndarray, pose_desired: np.ndarray) -> np.ndarray:
    """|p_WO − p_WOd| (m) at each sample."""
    return np.linalg.norm(pose[:, :3] - pose_desired[:, :3], axis=1)


def drop_time(t: np.ndarray, pose: np.ndarray, pose_desired: np.ndarray,
              normal_force: np.ndarray, lift_duration: float,
              pedestal_clearance) -> tuple[float | None, str | None]:
    """The first time the object counts as dropped, and by which rule of DROP_REASONS, or
    (None, None). The earliest rule to fire names the drop.

    "fell": the object is more than DROP_HEIGHT below the desired height at that sample.
    "on_pedestal": from ``lift_duration`` on, the object's lowest point has been at most
    DROP_PEDESTAL_CLEARANCE above the pedestal's top (lower counts too: pressed into it) while
    the desired pose's is higher, for DROP_PEDESTAL_TIME.
    "position_error": from ``lift_duration`` on, |p_WO − p_WOd| > DROP_POSITION_ERROR.
    "no_contact": no fingertip has pressed on it above the tactile threshold for
    DROP_NO_CONTACT_TIME.
    A stretch's time counts from its first sample. ``pedestal_clearance(poses)`` gives the
    height (m) of the object's lowest point above the pedestal's top at poses (n, 7) (the sim
    side's ``World.pedestal_clearance``). A NaN desired pose never counts towards a drop.
    """
    t = np.asarray(t, dtype=float)
    if len(t) == 0:
        return None, None
    lifted = t >= lift_duration
    with np.errstate(invalid="ignore"):
        fell = pose[:, 2] < pose_desired[:, 2] - DROP_HEIGHT
        on_pedestal = lifted & (pedestal_clearance(pose) <= DROP_PEDESTAL_CLEARANCE) & (
            pedestal_clearance(pose_desired) > DROP_PEDESTAL_CLEARANCE)
        off = lifted & (position_error(pose, pose_desired) > DROP_POSITION_ERROR)
    untouched = ~np.any(np.asarray(normal_force) > CONTACT_THRESHOLD, axis=1)
    fired = {
        "fell": _first_time(t, fell),
        "on_pedestal": _first_time(t, _lasted(t, on_pedestal, DROP_PEDESTAL_TIME)),
        "position_error": _first_time(t, off),
        "no_contact": _first_time(t, _lasted(t, untouched, DROP_NO_CONTACT_TIME)),
    }
    fired = [(fired[why], why) for why in DROP_REASONS if fired[why] is not None]
    if not fired:
        return None, None
    return min(fired, key=lambda c: c[0])  # min keeps the first of a tie: DROP_REASONS' order


def _lasted(t: np.ndarray, condition: np.ndarray, duration: float) -> np.ndarray:
    """Whether, at each sample, ``condition`` has held since a sample at least ``duration``
    (s) earlier, without a break."""
    # Start time of the stretch each sample belongs to (-inf where the condition fails).
    starts = np.where(condition & ~np.r_[False, condition[:-1]], t, -np.inf)
    starts = np.maximum.accumulate(starts)
    return condition & (t - starts >= duration - 1e-9)


def _first_time(t: np.ndarray, flags: np.ndarray) -> float | None:
    """The time of the first sample flagged, or None."""
    hits = np.flatnonzero(flags)
    return float(t[hits[0]]) if len(hits) else None


def gait_windows(breaking_finger: np.ndarray) -> list[tuple[int, int, int]]:
    """(first sample, last sample, finger) of each stretch in which one finger is gaiting, in
    order; a stretch whose last sample is the log's last is still running."""
    b = np.asarray(breaking_finger)
    if not len(b):
        return []
    edges = np.flatnonzero(np.diff(b)) + 1
    return [(int(start), int(end) - 1, int(b[start]))
            for start, end in zip(np.r_[0, edges], np.r_[edges, len(b)]) if b[start] >= 0]


def finished_gait_windows(breaking_finger: np.ndarray) -> list[tuple[int, int, int]]:
    """gait_windows of the relocations that handed back (to −1 or another finger)."""
    last = len(breaking_finger) - 1
    return [w for w in gait_windows(breaking_finger) if w[1] < last]


def gait_count(breaking_finger: np.ndarray) -> int:
    """Finished finger relocations: each time a gaiting finger hands back (to −1 or another)."""
    return len(finished_gait_windows(breaking_finger))


def measured_quality(log: dict, hand: HandModel, config: QualityConfig) -> np.ndarray:
    """[Q_h, Q_o, Q] (N, 3) of eqs. (1)–(3) at every logged sample, recomputed after the run
    from the logged state alone: the joint angles ``q``, the tactile contact locations ``p_TC``
    and, for which fingertips touch, ``normal_force`` against the tactile threshold.

    The breaking finger I_b of Q_o is the logged ``breaking_finger`` while one gaits and at the
    sample just before its gait (when all four still hold: :func:`quality_gains` measures each
    gait from there), else §3's choice (``quality.choose_breaking_finger`` with the weights and
    normal gap of ``config``, the scenario's ``controller.quality``; the analyzer's
    ``gait_rest`` memory is not replayed). Where the
    analyzer's logged ``quality`` is what the controller acted on, this is what the grasp was,
    sample by sample, so a gait's net change of Q can be read from it. ``hand`` is the hand's model
    (``update`` is called on it); a sample with a non-finite input gives NaN.
    """
    q_min, q_max = (limits.reshape(N_FINGERS, N_JOINTS) for limits in (hand.q_min, hand.q_max))
    rows = []
    breaking = np.asarray(log["breaking_finger"]).copy()
    for start, _, k in gait_windows(breaking):
        if start > 0:
            breaking[start - 1] = k
    for q, p_TC, f_n, b in zip(np.asarray(log["q"], dtype=float),
                               np.asarray(log["p_TC"], dtype=float),
                               np.asarray(log["normal_force"], dtype=float), breaking):
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(p_TC))
                and np.all(np.isfinite(f_n))):
            rows.append((np.nan, np.nan, np.nan))
            continue
        hand.update(q)
        p_W, n_W = hand.contact_points(p_TC, f_n > CONTACT_THRESHOLD)
        k = int(b) if b >= 0 else quality.choose_breaking_finger(
            q.reshape(N_FINGERS, N_JOINTS), q_min, q_max, p_W, config.w1, config.w2, n_W=n_W,
            max_normal_gap=config.max_normal_gap)
        Q_h = quality.hand_manipulability(q, hand.q_min, hand.q_max)
        Q_o = quality.object_grasp_quality(np.delete(p_W, k, axis=0), p_W[k])
        rows.append((Q_h, Q_o, quality.overall_quality(Q_o, Q_h, config.w1, config.w2)))
    return np.array(rows, dtype=float).reshape(-1, 3)


def quality_gains(Q: np.ndarray, breaking_finger: np.ndarray) -> np.ndarray:
    """Each finished gait's net change of the measured Q (its ``measured_quality`` column 2):
    Q at the gait's last sample less Q at the sample before its first, the last with all four
    fingertips holding (at the first the breaking finger's force has just fallen below the
    tactile threshold, and its contact point jumps to its sphere's centre). Both ends have the
    gaiting finger as I_b, so this is what LP (8)'s planned Q̇ (eq. (7)) promised to raise, net
    of what the holding fingers lost meanwhile as they turned the object."""
    Q = np.asarray(Q, dtype=float)
    return np.array([Q[end] - Q[before] for before, end in gait_ends(breaking_finger)],
                    dtype=float)


def gait_ends(breaking_finger: np.ndarray) -> list[tuple[int, int]]:
    """(the sample before, the last sample) of each finished gait: where its ΔQ is measured."""
    return [(max(start - 1, 0), end) for start, end, _ in finished_gait_windows(breaking_finger)]


def quality_gain_summary(deltas: np.ndarray) -> dict:
    """metrics.json's ``measured_quality_gain``: how many finished gaits, how many raised the
    measured Q (ΔQ > 0), that fraction, the median ΔQ and every gait's ΔQ (None where it could
    not be measured; the fraction and median are over the gaits that could)."""
    deltas = np.asarray(deltas, dtype=float)
    measured = deltas[np.isfinite(deltas)]
    rose = int(np.sum(measured > 0))
    return {
        "gaits": len(deltas),
        "rose": rose,
        "fraction_rose": rose / len(measured) if len(measured) else None,
        "median_delta": float(np.median(measured)) if len(measured) else None,
        "deltas": deltas.tolist(),
    }


LIMIT_TOL = np.radians(3.0)
"""A joint this close to a limit (rad) is at it, for longest_limit_hold."""


def longest_limit_hold(t: np.ndarray, q: np.ndarray, breaking_finger: np.ndarray, q_min,
                       q_max) -> tuple[float, int, float, float] | None:
    """The longest stretch in which a finger that is not gaiting has a joint within LIMIT_TOL
    of a limit: (seconds, finger, first time, last time), or None when no finger ever is. Such a
    finger cannot follow the object, and while it is passed over (or cannot lift off) the
    rotation stalls: the mark of most held runs that fall short (CHANGELOG.md)."""
    q = np.asarray(q, dtype=float)
    near = ((q - q_min < LIMIT_TOL) | (q_max - q < LIMIT_TOL)).reshape(len(q), -1, N_JOINTS)
    near = near.any(axis=2)  # (samples, fingers)
    n = near.shape[1]
    holding = np.asarray(breaking_finger)[:, None] != np.arange(n)
    best = None
    for k in range(n):
        # gait_windows finds the stretches of one non-negative value: here finger k held at a limit.
        for start, end, _ in gait_windows(np.where(near[:, k] & holding[:, k], k, -1)):
            if best is None or t[end] - t[start] > best[0]:
                best = (float(t[end] - t[start]), k, float(t[start]), float(t[end]))
    return best


def relocation_slides(q: np.ndarray, pose: np.ndarray, breaking_finger: np.ndarray,
                      fingertip_positions) -> np.ndarray:
    """How far each finished relocation moved its fingertip around the object (rad), one per
    gait in order: the change of the fingertip centre's azimuth about the object's z axis, in
    the object's frame, from the gait's first sample to its last (negative: against the turn).

    q (N, 12) and pose (N, 7) are the logged joint angles and object poses;
    ``fingertip_positions(q_i)`` gives the four fingertip centres in W (4, 3), forward
    kinematics evaluated only at each gait's two ends. To keep the grasp where it is while the
    object turns by Δψ, the four fingers' relocations must together slide -4 Δψ: each finger
    holds through the other three's gaits and turns with the object meanwhile."""
    slides = []
    for start, end, k in finished_gait_windows(breaking_finger):
        ends = [start, end]
        R = quat_to_rotation(pose[ends, 3:7])
        p_W = np.array([fingertip_positions(q[i])[k] for i in ends])
        p_O = np.einsum("nji,nj->ni", R, p_W - pose[ends, :3])
        azimuth = np.arctan2(p_O[:, 1], p_O[:, 0])
        slides.append((azimuth[1] - azimuth[0] + np.pi) % (2 * np.pi) - np.pi)
    return np.array(slides)


def fingertip_placement(q: np.ndarray, pose: np.ndarray, fingertip_positions,
                        home: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where the four fingertips hold the object, at every sample, in the hand's frame W:
    (azimuth, height), each (N, 4).

    azimuth: each fingertip centre's azimuth about the vertical through the object's origin,
    less that of its finger's ``home`` fingertip (4, 3) about the vertical through the home
    fingertips' centroid (rad, unwrapped over time, positive along +z): how far the grasp has
    been carried round from where the hand's joints are mid-range. height: the fingertip
    centre's height above the object's origin (m). ``fingertip_positions(q_i)`` gives the four
    fingertip centres in W (4, 3)."""
    tips = np.array([fingertip_positions(q_i) for q_i in np.asarray(q, dtype=float)])
    tips = tips.reshape(-1, 4, 3)  # an empty log gives shape (0,): make it (0, 4, 3)
    home = np.asarray(home, dtype=float)
    r = tips - np.asarray(pose, dtype=float)[:, None, :3]
    r0 = home - home.mean(axis=0)
    azimuth = np.arctan2(r[..., 1], r[..., 0]) - np.arctan2(r0[:, 1], r0[:, 0])
    azimuth = np.unwrap((azimuth + np.pi) % (2 * np.pi) - np.pi, axis=0)
    return azimuth, r[..., 2]


def compute_metrics(log: dict, lift_duration: float, pedestal_clearance, wall_time_s: float,
                    controller_tick_ms: dict | None, solver_failures: int) -> dict:
    """The metrics.json of docs/design.md §6 from a run's log arrays (any length, even empty: a run
    stopped at its first step still reports). Values that cannot be computed are None.
    ``pedestal_clearance`` as for :func:`drop_time`."""
    t, pose, desired = log["t"], log["object_pose"], log["object_pose_desired"]
    dropped_at, reason = drop_time(t, pose, desired, log["normal_force"], lift_duration,
                                   pedestal_clearance)
    metrics = {
        "dropped": dropped_at is not None,
        "drop_time_s": dropped_at,
        "drop_reason": reason,
        "rotation_rad": None,
        "lift_m": None,
        "max_position_error_m": None,
        "max_orientation_error_rad": None,
        "max_yaw_rad": None,
        "gait_count": gait_count(log["breaking_finger"]),
        "gait_quality_rate_positive": None,
        "measured_quality_gain": quality_gain_summary(
            quality_gains(log["quality_measured"][:, 2], log["breaking_finger"])),
        "sim_time_s": float(t[-1] - t[0]) if len(t) else 0.0,
        "wall_time_s": wall_time_s,
        "realtime_factor": None,
        "controller_tick_ms": controller_tick_ms,
        "solver_failures": solver_failures,
    }
    if wall_time_s > 0:
        metrics["realtime_factor"] = metrics["sim_time_s"] / wall_time_s
    if len(t) == 0:
        return metrics
    after = t >= lift_duration
    if not np.any(after):
        after = np.ones_like(t, dtype=bool)
    yaw = unwrapped_yaw(pose)
    gaiting = np.asarray(log["breaking_finger"]) >= 0
    rate = np.asarray(log["quality_rate"])[gaiting]
    metrics.update(
        max_yaw_rad=float(np.max(yaw - yaw[0])),
        gait_quality_rate_positive=float(np.mean(rate > 0)) if len(rate) else None,
        rotation_rad=float(yaw[-1] - yaw[0]),
        lift_m=float(pose[-1, 2] - pose[0, 2]),
        max_position_error_m=_max(position_error(pose, desired)[after]),
        max_orientation_error_rad=_max(orientation_error(pose, desired)[after]),
    )
    return metrics


def goal_metrics(t: np.ndarray, pose: np.ndarray, goals: list[float], tolerance: float,
                 dwell: float) -> dict:
    """How the object met a sequence of yaw goals (rad, from its start), from the logged truth:
    goal k counts as reached when, after goal k-1 was, the object's yaw has stayed within
    ``tolerance`` of it for ``dwell`` s. ``goals_total``: how many were set;
    ``goal_times_s``: when each was reached;
    ``goals_per_minute``: the goals reached per minute up to the last of them;
    ``median_goal_time_s``: the median time from one goal (or the start) to the next."""
    yaw = unwrapped_yaw(pose) - unwrapped_yaw(pose)[0] if len(t) else np.zeros(0)
    times, start = [], 0
    for goal in goals:
        near = np.abs(yaw[start:] - goal) <= tolerance
        hits = np.flatnonzero(_lasted(t[start:], near, dwell))
        if not len(hits):
            break
        start += int(hits[0])
        times.append(float(t[start]))
    gaps = np.diff([t[0] if len(t) else 0.0, *times])
    return {
        "goals_total": len(goals),
        "goals_reached": len(times),
        "goal_times_s": times,
        "goals_per_minute": 60.0 * len(times) / (times[-1] - t[0]) if times else 0.0,
        "median_goal_time_s": float(np.median(gaps)) if times else None,
    }


def _max(values: np.ndarray) -> float | None:
    """The largest finite value, or None when there is none."""
    finite = values[np.isfinite(values)]
    return float(np.max(finite)) if len(finite) else None


def json_safe(value):
    """``value`` with every non-finite float replaced by None and numpy scalars made Python
    ones, so that ``json.dumps(..., allow_nan=False)`` writes strict JSON."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value
