"""`drake-gait report DIR`: a run's figures regenerated, and a table of the paper's §6.3
results against this run's, from the files the run wrote (log.npz, metrics.json,
scenario.yaml)."""

import json
import sys
from pathlib import Path

import numpy as np

from drake_gait.hand import N_FINGERS, HandModel
from drake_gait.metrics import (
    LIMIT_TOL,
    fingertip_placement,
    longest_limit_hold,
    relocation_slides,
)
from drake_gait.plots import plot_disturbance, plot_run
from drake_gait.scenario import ScenarioError, load_scenario


def _fmt(value, unit="", scale=1.0, digits=3):
    return "—" if value is None else f"{scale * value:.{digits}f}{unit}"


def paper_table(metrics: dict, log: dict, hand: HandModel) -> list[tuple[str, str, str]]:
    """(quantity, the paper's §6.3, this run) rows."""
    gaiting = np.flatnonzero(np.asarray(log["breaking_finger"]) >= 0)
    first_gait = float(log["t"][gaiting[0]]) if len(gaiting) else None
    tick = (metrics.get("controller_tick_ms") or {}).get("median")
    dropped = f"dropped at {metrics['drop_time_s']:.1f} s" if metrics["dropped"] else "held"
    return [
        ("max position error after the lift", "0.005 m (Fig. 7)",
         _fmt(metrics["max_position_error_m"], " m", digits=4)),
        ("max orientation error after the lift", "< 0.02 rad (Fig. 7)",
         _fmt(metrics["max_orientation_error_rad"], " rad")),
        ("rotation", "continuous (Fig. 5b)",
         f"{_fmt(metrics['rotation_rad'], ' rad', digits=2)}, {dropped}"),
        ("finished relocations", "—", str(metrics["gait_count"])),
        ("first gait starts", "around 2 s", _fmt(first_gait, " s", digits=1)),
        ("LP's optimal Q̇ during gaits", "positive (Fig. 8)",
         _fmt(metrics.get("gait_quality_rate_positive"), " % of gait samples > 0", 100, 0)),
        ("measured Q over each relocation (end − start)", "rises (Fig. 8)",
         _gain(metrics.get("measured_quality_gain"))),
        ("controller time per step", "< 1 ms average", _fmt(tick, " ms median")),
        *_slide_rows(metrics, log, hand),
        *_placement_rows(metrics, log, hand),
        _limit_row(log, hand),
    ]


def _gain(gain: dict | None) -> str:
    """metrics.json's measured_quality_gain in words ("—" for a run written before it)."""
    if not gain or not gain["gaits"]:
        return "—"
    return (f"rose in {gain['rose']} of {gain['gaits']} "
            f"(median ΔQ {_fmt(gain['median_delta'], digits=6)})")


def _placement_rows(metrics: dict, log: dict, hand: HandModel) -> list[tuple[str, str, str]]:
    """How far the grasp was carried round the object and up it before any drop (grasp.png;
    the paper reports neither: its gaits keep the grasp where the hand can hold it)."""
    t = np.asarray(log["t"])
    n = len(t) if metrics["drop_time_s"] is None else int(np.searchsorted(
        t, metrics["drop_time_s"]))
    if n == 0:
        return []
    azimuth, height = fingertip_placement(log["q"][:n], log["object_pose"][:n],
                                          hand.fingertip_positions_at,
                                          hand.fingertip_positions_at(hand.q_mid))
    mean = np.degrees(azimuth.mean(axis=1))
    i = int(np.argmax(np.abs(mean)))
    top, k = np.unravel_index(int(np.argmax(height)), height.shape)
    shown = np.round(mean) + 0.0  # whole degrees; + 0.0 turns a rounded -0 into 0
    return [
        ("grasp carried round from the hand's home (mean of the fingertips)", "—",
         f"{shown[i]:.0f}° at most ({t[i]:.1f} s), {shown[-1]:.0f}° at the end"),
        ("highest fingertip above the object's origin", "—",
         f"{1e3 * height[top, k]:.0f} mm (finger {k}, {t[top]:.1f} s)"),
    ]


def _limit_row(log: dict, hand: HandModel) -> tuple[str, str, str]:
    """The longest a holding finger sat at a joint limit (the paper reports none: its gaits
    relieve a finger before its joints run out)."""
    hold = longest_limit_hold(log["t"], log["q"], log["breaking_finger"], hand.q_min,
                              hand.q_max)
    name = f"longest hold within {np.degrees(LIMIT_TOL):.0f}° of a joint limit"
    if hold is None:
        return name, "—", "none"
    seconds, finger, start, end = hold
    return name, "—", f"finger {finger}, {seconds:.1f} s ({start:.1f}–{end:.1f} s)"


def _slide_rows(metrics: dict, log: dict, hand: HandModel) -> list[tuple[str, str, str]]:
    """How far the relocations slid back, against how far they must to keep pace (the paper
    reports neither; without the pace the grasp creeps round with the object)."""
    if metrics["rotation_rad"] is None:
        return []

    slides = relocation_slides(log["q"], log["object_pose"], log["breaking_finger"],
                               hand.fingertip_positions_at)
    if not len(slides):
        return []
    return [
        ("mean relocation slide, object frame", "—", _fmt(-np.degrees(slides.mean()), "° back",
                                                          digits=0)),
        ("slide that keeps the grasp in place", "—", _fmt(
            np.degrees(N_FINGERS * metrics["rotation_rad"] / len(slides)), "° back", digits=0)),
    ]


def report(run_dir: Path) -> list[Path]:
    """Rewrites the figures and report.md in ``run_dir``; returns the files written."""
    run_dir = Path(run_dir)
    log = dict(np.load(run_dir / "log.npz"))
    metrics = json.loads((run_dir / "metrics.json").read_text())
    hand = HandModel()
    written = plot_run(log, run_dir, hand)
    scenario_path = run_dir / "scenario.yaml"
    scenario = None
    if scenario_path.exists():
        try:
            scenario = load_scenario(scenario_path)
        except ScenarioError as e:  # e.g. written by another version: the log still reports
            sys.stderr.write(f"drake-gait: {e}; the disturbance figure is left out\n")
    if scenario is not None and (scenario.disturbance or
                                 scenario.controller.object_mass != scenario.object.mass):
        written.append(plot_disturbance(log, scenario.disturbance, scenario.object.mass,
                                        scenario.controller.object_mass,
                                        run_dir / "disturbance.png"))
    lines = [f"# drake-gait run: {run_dir.name}", "",
             "| quantity | paper (§6.3) | this run |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in paper_table(metrics, log, hand)]
    lines += ["", "Figures: " + ", ".join(f"![{p.stem}]({p.name})" for p in written), ""]
    (run_dir / "report.md").write_text("\n".join(lines))
    return [*written, run_dir / "report.md"]
