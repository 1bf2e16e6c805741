"""A sweep's results: results.csv, a row per trial, and the report drawn from its rows
(report.md, heatmap.png)."""

import csv
import dataclasses as dc
import io
import json
import os
import re
from collections import Counter
from pathlib import Path

import numpy as np

from drake_gait.run import atomic_write
from drake_gait.sweep.spec import Distribution, SweepError, SweepSpec, _flow

METRIC_COLUMNS = ("rotation_rad", "dropped", "drop_time_s", "gait_count", "max_position_error_m",
                  "max_orientation_error_rad", "realtime_factor")
WORST = 5
"""Trials listed in each of the report's worst-trial tables."""


# ---------------------------------------------------------------------------------------------
# results.csv.


# results.csv's columns: these, the spec's parameters, METRIC_COLUMNS, then these.
LEADING_COLUMNS = ("trial", "status", "reason", "success")
TRAILING_COLUMNS = ("exit_code", "wall_time_s", "run_dir")


def columns(spec: SweepSpec) -> list[str]:
    return [*LEADING_COLUMNS, *spec.parameters, *METRIC_COLUMNS, *TRAILING_COLUMNS]


def read_results(path: Path, header: list[str], ids: set[str]) -> tuple[list[dict], bool]:
    """The complete rows of results.csv, and whether the file holds anything else (a row cut
    short by a killed client, or one of no trial of this spec). Raises SweepError when its
    columns are not the spec's."""
    if not path.exists():
        return [], False
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames is None:
            return [], True
        if list(reader.fieldnames) != header:
            raise SweepError(f"{path}: its columns are not this spec's; pass --force to start "
                             "the sweep afresh")
        return _recorded(reader, ids)


def _recorded(reader: csv.DictReader, ids: set[str] | None) -> tuple[list[dict], bool]:
    """The rows of a results.csv that are complete, recorded as ok or failed, the first of
    their trial and of a trial in ``ids`` (any, when None); and whether any other was there."""
    rows, seen, extra = [], set(), False
    for row in reader:
        complete = None not in row and None not in row.values()
        if complete and (ids is None or row["trial"] in ids) and row["trial"] not in seen \
                and row["status"] in ("ok", "failed"):
            rows.append(row)
            seen.add(row["trial"])
        else:
            extra = True
    return rows, extra


def write_results(path: Path, header: list[str], rows: list[dict]) -> None:
    """Writes results.csv afresh (atomically) with ``rows``."""
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=header, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write(path, lambda f: f.write(text.getvalue().encode()))


def append_result(path: Path, header: list[str], row: dict) -> None:
    """Appends one row and syncs it: a sweep killed after this keeps the trial."""
    with open(path, "a", newline="", encoding="utf-8") as f:
        csv.DictWriter(f, fieldnames=header, lineterminator="\n").writerow(row)
        f.flush()
        os.fsync(f.fileno())


# ---------------------------------------------------------------------------------------------
# The report.


@dc.dataclass(frozen=True)
class Bin:
    label: str
    lo: float | None = None
    hi: float | None = None
    value: str | None = None

    def contains(self, text: str) -> bool:
        if self.value is not None:
            return text == self.value
        try:
            x = float(text)
        except ValueError:
            return False
        return self.lo <= x < self.hi or (x == self.hi and self.last)

    @property
    def last(self) -> bool:
        return self.label.endswith("]")


def parameter_bins(d: Distribution, n: int) -> list[Bin]:
    """The report's bins of one parameter: ``n`` equal-width ones over a uniform or integers
    range (fewer for a narrow integer range), one per distinct value otherwise."""
    if not d.numeric():
        values = list(dict.fromkeys(str(v) if not isinstance(v, (list, dict)) else _flow(v)
                                    for v in d.args))
        return [Bin(v, value=v) for v in values]
    lo, hi = d.args
    if d.kind == "integers":
        n = min(n, hi - lo + 1)
        if n == hi - lo + 1:
            return [Bin(str(v), value=str(v)) for v in range(lo, hi + 1)]
    if hi == lo:
        return [Bin(f"{lo:.3g}", value=str(lo))]
    edges = np.linspace(lo, hi, n + 1)
    return [Bin(f"[{a:.3g}, {b:.3g}{']' if i == n - 1 else ')'}", float(a), float(b))
            for i, (a, b) in enumerate(zip(edges[:-1], edges[1:]))]


def throughput(rows: list[dict], sessions: list[dict]) -> dict:
    """Trials per hour, two ways. ``per_hour``: over the campaign's elapsed time, the trials
    its sessions (sweep.json's; each a run of the command) finished over their wall time from
    the first trial submitted to the last finished, summed: what a campaign costs on its
    ``workers``. ``per_worker_hour``: from the trials' own wall times (results.csv's, each
    trial's process from start to exit), one worker's rate were it never idle: it leaves out
    dask's overhead and the workers idle while the last trials finish."""
    walls = [float(r["wall_time_s"]) for r in rows if r["wall_time_s"]]
    trials = sum(s["trials"] for s in sessions)
    elapsed = sum(s["elapsed_s"] for s in sessions)
    return {"sessions": len(sessions), "trials": trials, "elapsed_s": elapsed,
            "workers": sorted({s["workers"] for s in sessions}),
            "per_hour": 3600 * trials / elapsed if elapsed > 0 else None,
            "mean_wall_s": sum(walls) / len(walls) if walls else None,
            "per_worker_hour": 3600 * len(walls) / sum(walls) if sum(walls) > 0 else None}


def summarise(spec: SweepSpec, rows: list[dict], sessions: list[dict] = ()) -> dict:
    """The report's numbers: overall and per-bin success rates, the heatmap table, the worst
    trials and the failed ones, the throughput (over ``sessions``, sweep.json's)."""
    n = len(rows)
    successes = sum(r["success"] == "True" for r in rows)
    failed = [r for r in rows if r["status"] == "failed"]
    rate = successes / n if n else 0.0
    per_parameter = {}
    for name, d in spec.parameters.items():
        if not d.varied() or name == "seed":
            continue
        table = []
        for b in parameter_bins(d, spec.bins):
            inside = [r for r in rows if b.contains(r[name])]
            table.append((b.label, len(inside), sum(r["success"] == "True" for r in inside)))
        per_parameter[name] = table
    heat = None
    if spec.heatmap:
        x, y = spec.heatmap
        bx = parameter_bins(spec.parameters[x], spec.bins)
        by = parameter_bins(spec.parameters[y], spec.bins)
        counts = np.zeros((len(by), len(bx), 2), dtype=int)
        for r in rows:
            i = next((i for i, b in enumerate(by) if b.contains(r[y])), None)
            j = next((j for j, b in enumerate(bx) if b.contains(r[x])), None)
            if i is not None and j is not None:
                counts[i, j] += (1, r["success"] == "True")
        heat = {"x": x, "y": y, "x_labels": [b.label for b in bx],
                "y_labels": [b.label for b in by], "counts": counts}
    ran = [r for r in rows if r["status"] == "ok"]
    why = Counter(_why(r["reason"]) for r in ran if r["success"] != "True")
    lowest = sorted(ran, key=lambda r: float(r["rotation_rad"]))[:WORST]
    drops = sorted((r for r in ran if r["dropped"] == "True" and r["drop_time_s"]),
                   key=lambda r: float(r["drop_time_s"]))[:WORST]
    return {"trials": spec.trials, "recorded": n, "successes": successes, "rate": rate,
            "failed": failed, "complete": n == spec.trials,
            "met": n == spec.trials and rate >= spec.target,
            "per_parameter": per_parameter, "heatmap": heat, "lowest_rotation": lowest,
            "earliest_drops": drops, "why_not": why.most_common(),
            "throughput": throughput(rows, list(sessions))}


def _why(reason: str) -> str:
    """The kind of a trial's reason for not being a success: its words before the first
    number ("dropped", "position error", "goals reached")."""
    return re.split(r"\s*[-\d]", reason, maxsplit=1)[0].removesuffix(" at").rstrip(":")


def draw_heatmap(heat: dict, path: Path) -> None:
    """Success rate over the two heatmap parameters' bins, each cell labelled successes/trials
    (grey where no trial fell)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    counts = heat["counts"]
    with np.errstate(invalid="ignore"):
        rate = np.where(counts[..., 0] > 0, counts[..., 1] / np.maximum(counts[..., 0], 1),
                        np.nan)
    fig = Figure(figsize=(1.6 + 1.3 * len(heat["x_labels"]), 1.4 + 0.8 * len(heat["y_labels"])))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_facecolor("0.85")
    image = ax.imshow(np.ma.masked_invalid(rate), origin="lower", cmap="RdYlGn", vmin=0,
                      vmax=1, aspect="auto")
    for i in range(rate.shape[0]):
        for j in range(rate.shape[1]):
            if counts[i, j, 0]:
                ax.text(j, i, f"{counts[i, j, 1]}/{counts[i, j, 0]}", ha="center",
                        va="center", fontsize=9)
    ax.set_xticks(range(len(heat["x_labels"])), heat["x_labels"], rotation=30, ha="right",
                  fontsize=8)
    ax.set_yticks(range(len(heat["y_labels"])), heat["y_labels"], fontsize=8)
    ax.set_xlabel(heat["x"])
    ax.set_ylabel(heat["y"])
    ax.set_title(f"success rate ({int(counts[..., 0].sum())} trials)")
    fig.colorbar(image, ax=ax, label="success rate")
    fig.tight_layout()
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=120))


def success_rule(spec: SweepSpec) -> str:
    """The spec's success rule in words."""
    rule = ["not dropped"]
    if spec.success_rotation > 0:
        rule.append(f"rotation >= {spec.success_rotation:.3f} rad")
    rule.append(f"max position error after the lift <= {1e3 * spec.success_position_error:.1f} mm")
    if spec.success_orientation_error is not None:
        rule.append(f"max orientation error after the lift <= "
                    f"{spec.success_orientation_error:.3f} rad (with yaw goals: every goal "
                    f"reached instead)")
    return ", ".join(rule[:-1]) + " and " + rule[-1]


def format_report(spec: SweepSpec, s: dict) -> str:
    """report.md: the verdict, success per parameter bin, the heatmap, the worst trials, the
    throughput."""
    verdict = ("met" if s["met"] else "NOT met" if s["complete"] else
               f"not judged: only {s['recorded']} of {s['trials']} trials recorded")
    lines = [f"# Sweep: {spec.path.name}", "",
             f"Base scenario `{spec.base.name}`; {spec.trials} trials (master seed {spec.seed}"
             f"{', Latin-hypercube sampling' if spec.sampling == 'latin' else ''}); "
             f"success = {success_rule(spec)}.", "",
             f"**Success rate {100 * s['rate']:.1f} %** ({s['successes']} of {s['recorded']} "
             f"recorded trials; {len(s['failed'])} failed to run). Target "
             f"{100 * spec.target:.0f} %: {verdict}.", ""]
    if s["per_parameter"]:
        lines += ["## Success rate per parameter", ""]
        for name, table in s["per_parameter"].items():
            lines += [f"### {name}", "", "| bin | trials | successes | rate |", "|---|---|---|---|"]
            for label, n, k in table:
                lines.append(f"| {label} | {n} | {k} | {_percent(k, n)} |")
            lines.append("")
    if s["heatmap"] is not None:
        lines += ["## Heatmap", "", f"![success rate over {s['heatmap']['x']} and "
                                    f"{s['heatmap']['y']}](heatmap.png)", ""]
    params = [n for n, d in spec.parameters.items() if d.varied()]

    def trial_table(title, rows):
        if not rows:
            return []
        table = [f"## {title}", "",
                 "| trial | rotation (rad) | dropped at (s) | gaits | " +
                 " | ".join(params) + " | run dir |",
                 "|---" * (5 + len(params)) + "|"]
        for r in rows:
            table.append(f"| {r['trial']} | {_fixed(r['rotation_rad'])} | "
                         f"{_fixed(r['drop_time_s'], '.1f') or 'held'} | {r['gait_count']} | "
                         + " | ".join(_fixed(r[p]) for p in params)
                         + f" | [{r['run_dir']}]({r['run_dir']}) |")
        return [*table, ""]

    if s["why_not"]:
        lines += ["## Why trials that ran were not a success", "", "| reason | trials |",
                  "|---|---|", *(f"| {why} | {n} |" for why, n in s["why_not"]), ""]
    lines += trial_table("Lowest rotation", s["lowest_rotation"])
    lines += trial_table("Earliest drops", s["earliest_drops"])
    if s["failed"]:
        lines += ["## Trials that failed to run", "", "| trial | reason | run dir |",
                  "|---|---|---|"]
        for r in s["failed"]:
            lines.append(f"| {r['trial']} | {r['reason']} | [{r['run_dir']}]({r['run_dir']}) |")
        lines.append("")
    lines += _throughput_lines(s["throughput"])
    lines.append("Rows: `results.csv`, beside this report.")
    return "\n".join(lines) + "\n"


def _throughput_lines(t: dict) -> list[str]:
    lines = ["## Throughput", ""]
    if t["per_hour"] is not None:
        lo, hi = t["workers"][0], t["workers"][-1]
        workers = f"{lo}" if lo == hi else f"{lo}–{hi}"
        sessions = f" in {t['sessions']} sessions" if t["sessions"] > 1 else ""
        lines.append(f"- **{t['per_hour']:.1f} trials per hour** over the campaign's elapsed "
                     f"time: {t['trials']} trials in {t['elapsed_s'] / 3600:.2f} h{sessions}, "
                     f"first trial submitted to last finished, on {workers} workers (dask "
                     "worker threads: trials at once).")
    else:
        lines.append("- Trials per hour over the campaign's elapsed time: not recorded (no "
                     "session in sweep.json).")
    if t["per_worker_hour"] is not None:
        lines.append(f"- {t['per_worker_hour']:.1f} trials per hour per worker from the "
                     f"trials' own wall times (results.csv's wall_time_s, {t['mean_wall_s']:.1f} "
                     "s a trial on average).")
    return [*lines, ""]


def _percent(k: int, n: int) -> str:
    return f"{100 * k / n:.0f} %" if n else "—"


def _fixed(text: str, fmt: str = ".3g") -> str:
    """A number of results.csv, short; whole numbers (seeds, counts) and words as they are."""
    if text.lstrip("-").isdigit():
        return text
    try:
        return format(float(text), fmt)
    except ValueError:
        return text


def write_report(spec: SweepSpec, rows: list[dict], out: Path, stream) -> dict:
    """Writes report.md (and heatmap.png) from ``rows`` and the sessions in sweep.json, and
    writes a short summary to ``stream``."""
    try:
        sessions = json.loads((out / "sweep.json").read_text()).get("sessions", [])
    except (OSError, ValueError):
        sessions = []
    s = summarise(spec, rows, sessions)
    heatmap = out / "heatmap.png"
    if s["heatmap"] is not None:
        draw_heatmap(s["heatmap"], heatmap)
    else:
        heatmap.unlink(missing_ok=True)
    text = format_report(spec, s)
    atomic_write(out / "report.md", lambda f: f.write(text.encode()))
    verdict = "met" if s["met"] else ("NOT met" if s["complete"] else "not judged")
    stream.write(f"success rate {100 * s['rate']:.1f} % ({s['successes']} of "
                 f"{s['recorded']} trials of {s['trials']}; {len(s['failed'])} failed to "
                 f"run); target {100 * spec.target:.0f} %: {verdict}\n")
    for r in s["lowest_rotation"][:3]:
        drop = f", dropped at {_fixed(r['drop_time_s'], '.1f')} s" if r["drop_time_s"] else ""
        stream.write(f"  worst: trial {r['trial']} rotation {_fixed(r['rotation_rad'])} rad"
                     f"{drop}  {out / r['run_dir']}\n")
    for r in s["failed"][:3]:
        stream.write(f"  failed: trial {r['trial']}: {r['reason']}  {out / r['run_dir']}\n")
    written = ["results.csv", "report.md"] + (["heatmap.png"] if s["heatmap"] else [])
    stream.write(f"sweep outputs in {out}/: {' '.join(written)} trials/\n")
    return s
