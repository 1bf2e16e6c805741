"""What a run achieved, computed from its logged simulation only (DESIGN §4)."""

import numpy as np

from drake_gait.systems.tactile import CONTACT_THRESHOLD

DROP_HEIGHT = 0.02
"""A drop: the object falls this far (m) below its starting height..."""
DROP_NO_CONTACT_TIME = 0.2
"""...or no fingertip touches it for this long (s)."""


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


def drop_time(t: np.ndarray, pose: np.ndarray, normal_force: np.ndarray) -> float | None:
    """The first time the object counts as dropped, or None."""
    low = np.flatnonzero(pose[:, 2] < pose[0, 2] - DROP_HEIGHT)
    first = t[low[0]] if len(low) else None
    untouched = ~np.any(normal_force > CONTACT_THRESHOLD, axis=1)
    start = None
    for ti, free in zip(t, untouched):
        if free and start is None:
            start = ti
        elif not free:
            start = None
        if start is not None and ti - start >= DROP_NO_CONTACT_TIME:
            first = ti if first is None else min(first, ti)
            break
    return first


def gait_count(breaking_finger: np.ndarray) -> int:
    """Finished finger relocations: each time a gaiting finger hands back (to −1 or another)."""
    b = np.asarray(breaking_finger)
    return int(np.sum((b[:-1] >= 0) & (b[1:] != b[:-1])))


def compute_metrics(log: dict, lift_duration: float, wall_time_s: float,
                    controller_tick_ms: dict | None, solver_failures: int) -> dict:
    """The metrics.json of DESIGN §4 from a run's log arrays."""
    t, pose, desired = log["t"], log["object_pose"], log["object_pose_desired"]
    after = t >= lift_duration
    if not np.any(after):
        after = np.ones_like(t, dtype=bool)
    yaw = unwrapped_yaw(pose)
    dropped_at = drop_time(t, pose, log["normal_force"])
    sim_time = float(t[-1] - t[0]) if len(t) else 0.0
    return {
        "dropped": dropped_at is not None,
        "drop_time_s": dropped_at,
        "rotation_rad": float(yaw[-1] - yaw[0]),
        "lift_m": float(pose[-1, 2] - pose[0, 2]),
        "max_position_error_m": float(np.max(position_error(pose, desired)[after])),
        "max_orientation_error_rad": float(np.max(orientation_error(pose, desired)[after])),
        "gait_count": gait_count(log["breaking_finger"]),
        "sim_time_s": sim_time,
        "wall_time_s": wall_time_s,
        "realtime_factor": sim_time / wall_time_s if wall_time_s > 0 else None,
        "controller_tick_ms": controller_tick_ms,
        "solver_failures": solver_failures,
    }
