"""The paper's figures for one run, drawn from its log (docs/design.md §6).

pose_error.png — Fig. 7: position and orientation error against time, gait windows shaded;
quality.png — Fig. 8: the LP's optimal Q̇, the analyzer's Q beside the Q measured from the
logged state afterwards (metrics.measured_quality) with each gait's two ends, and Q_h, Q_o;
contact.png — the fingertips' normal forces and the joints' travel within their limits;
grasp.png — where the fingertips hold the object: how far round from the hand's home, how high;
motion.png — for a commanded path that moves the object sideways or tilts it: its x-y offset and
its roll and pitch from the start, desired against actual.
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from drake_gait.metrics import (  # noqa: E402
    fingertip_placement,
    gait_ends,
    gait_windows,
    orientation_error,
    quat_to_rotation,
    unwrapped_yaw,
)

FINGER_COLOURS = ["tab:red", "tab:green", "tab:blue", "goldenrod"]


def _shade_gaits(ax, t, breaking_finger):
    """Shades each interval in which a finger is gaiting, in that finger's colour."""
    for start, end, k in gait_windows(breaking_finger):
        ax.axvspan(t[start], t[min(end + 1, len(t) - 1)], color=FINGER_COLOURS[k % 4],
                   alpha=0.15, lw=0)


def plot_run(log: dict, out: Path, hand) -> list[Path]:
    """Writes the figures of one run into ``out`` and returns their paths; ``hand`` a
    HandModel (the joint limits, and the fingertips' forward kinematics)."""
    t, pose, desired, b = log["t"], log["object_pose"], log["object_pose_desired"], \
        log["breaking_finger"]
    paths = []

    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    _error_panels(axes, t, pose, desired)
    axes[2].plot(t, unwrapped_yaw(pose), label="yaw")
    axes[2].plot(t, unwrapped_yaw(desired), "--", label="desired yaw")
    axes[2].set_ylabel("yaw (rad)")
    axes[2].legend(loc="upper left")
    paths.append(_finish(fig, axes, t, b, "Object pose errors (paper Fig. 7); shaded: a finger "
                         "is gaiting", out / "pose_error.png"))

    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    axes[0].plot(t, log["quality_rate"], ".", ms=2, color="tab:purple")
    axes[0].axhline(0.0, color="k", lw=0.8)
    axes[0].set_ylabel("optimal Q̇ of LP (8)")
    # Q on an axis of its own: beside Q_h its change over a gait (~1e-4) would not show.
    axes[1].plot(t, log["quality"][:, 2], color="tab:green", label="Q (analyzer)")
    if "quality_measured" in log:  # a log written before it was measured has none
        Q = log["quality_measured"][:, 2]
        axes[1].plot(t, Q, "k--", lw=0.8, label="Q measured from the log")
        ends = np.array(gait_ends(b), int).reshape(-1, 2)
        axes[1].plot(t[ends].T, Q[ends].T, "o-", color="k", ms=3, lw=1.5)  # each gait's ΔQ
    axes[1].set_ylabel("Q (3)")
    axes[1].legend(loc="upper right")
    for i, name in enumerate(["Q_h", "Q_o"]):
        axes[2].plot(t, log["quality"][:, i], label=name)
    axes[2].set_ylabel("Q_h (1), Q_o (2)")
    axes[2].legend(loc="lower right")
    paths.append(_finish(fig, axes, t, b, "LP (8)'s planned Q̇ and the grasp quality (paper "
                         "Fig. 8); dots: the measured Q before and at the end of each gait",
                         out / "quality.png"))

    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for k in range(4):
        axes[0].plot(t, log["normal_force"][:, k], color=FINGER_COLOURS[k], label=f"finger {k}")
    axes[0].set_ylabel("normal force (N)")
    axes[0].legend(loc="upper right", ncol=4)
    travel = (log["q"] - hand.q_min) / (hand.q_max - hand.q_min)
    for j in range(travel.shape[1]):
        axes[1].plot(t, travel[:, j], color=FINGER_COLOURS[j // 3], lw=0.8,
                     ls=["-", "--", ":"][j % 3])
    axes[1].set_ylim(-0.05, 1.05)
    axes[1].set_ylabel("joint travel (0 = lower, 1 = upper limit)")
    paths.append(_finish(fig, axes, t, b, "Fingertip forces and joint travel (J1 solid, J2 "
                         "dashed, J3 dotted)", out / "contact.png"))

    azimuth, height = fingertip_placement(log["q"], pose, hand.fingertip_positions_at,
                                          hand.fingertip_positions_at(hand.q_mid))
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for k in range(4):
        axes[0].plot(t, np.degrees(azimuth[:, k]), color=FINGER_COLOURS[k], label=f"finger {k}")
        axes[1].plot(t, 1e3 * height[:, k], color=FINGER_COLOURS[k])
    axes[0].plot(t, np.degrees(azimuth.mean(axis=1)), "k--", lw=1, label="mean")
    axes[0].set_ylabel("round from home (°)")
    axes[0].legend(loc="upper left", ncol=5)
    axes[1].set_ylabel("above the object's origin (mm)")
    paths.append(_finish(fig, axes, t, b, "Where the fingertips hold the object (hand frame; "
                         "home: the joints mid-range)", out / "grasp.png"))

    if len(t) and _moves_off_the_axis(desired):
        paths.append(_plot_motion(t, pose, desired, b, out / "motion.png"))
    return paths


def _moves_off_the_axis(desired: np.ndarray) -> bool:
    """Whether the desired path leaves the start's position sideways (0.1 mm) or tilts (1e-3)."""
    xy, tilt = _offset_and_tilt(desired, desired[0])
    return bool(np.abs(xy).max() > 1e-4 or np.abs(tilt).max() > 1e-3)


def _plot_motion(t, pose, desired, breaking_finger, path: Path) -> Path:
    """motion.png: the x-y offset and the tilt from the start, desired against actual."""
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for poses, style, who in ((pose, "-", ""), (desired, "--", "desired ")):
        xy, tilt = _offset_and_tilt(poses, desired[0])
        for i, name in enumerate("xy"):
            axes[0].plot(t, 1e3 * xy[:, i], style, color=f"C{i}", label=who + name)
        for i, name in enumerate(("roll", "pitch")):
            axes[1].plot(t, tilt[:, i], style, color=f"C{i + 2}", label=who + name)
    axes[0].set_ylabel("offset from the start (mm)")
    axes[1].set_ylabel("tilt (rad)")
    for ax in axes:
        ax.legend(loc="upper right", ncol=4)
    return _finish(fig, axes, t, breaking_finger, "The commanded path's offset and tilt, "
                   "desired (dashed) against actual", path)


def _offset_and_tilt(poses: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x-y offsets (N, 2) from ``start`` and roll, pitch (N, 2) of R R_startᵀ (poses as
    [x, y, z, qw, qx, qy, qz]; R = Rz(yaw) Ry(pitch) Rx(roll) R_start, as the path has them)."""
    R = quat_to_rotation(poses[:, 3:]) @ quat_to_rotation(start[None, 3:])[0].T
    tilt = np.stack([np.arctan2(R[:, 2, 1], R[:, 2, 2]), -np.arcsin(np.clip(R[:, 2, 0], -1, 1))],
                    axis=1)
    return poses[:, :2] - start[:2], tilt


def _error_panels(axes, t, pose, desired) -> None:
    """Position error per axis (mm) on axes[0], orientation error (rad) on axes[1]."""
    for i, name in enumerate("xyz"):
        axes[0].plot(t, 1e3 * (pose[:, i] - desired[:, i]), label=name)
    axes[0].set_ylabel("position error (mm)")
    axes[0].legend(loc="upper right", ncol=3)
    axes[1].plot(t, orientation_error(pose, desired), color="k")
    axes[1].set_ylabel("orientation error (rad)")


def _finish(fig, axes, t, breaking_finger, title: str, path: Path) -> Path:
    """Time axis, gait shading and grid on every panel, the title, then the file."""
    axes[-1].set_xlabel("time (s)")
    for ax in axes:
        _shade_gaits(ax, t, breaking_finger)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_disturbance(log: dict, windows, true_mass: float, believed_mass: float,
                     path: Path) -> Path:
    """The paper's Fig. 9 for this run: the object's position error against time under a mass
    the controller misjudges and external pushes (the push windows shaded)."""
    t, pose, desired = log["t"], log["object_pose"], log["object_pose_desired"]
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    _error_panels(axes, t, pose, desired)
    for w in windows:
        for ax in axes:
            ax.axvspan(w.start, w.end, facecolor="none", edgecolor="0.4", hatch="//", lw=0)
        axes[0].annotate(f"push {np.linalg.norm(w.force):.1f} N", (w.start, 0.0),
                         xytext=(3, 3), textcoords="offset points", fontsize=8)
    return _finish(fig, axes, t, log["breaking_finger"],
                   f"Mass {true_mass:.3f} kg, believed {believed_mass:.3f} kg "
                   "(paper Fig. 9); hatched: a push, tinted: a finger gaits", path)
