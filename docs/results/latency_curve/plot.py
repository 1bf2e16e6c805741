"""The latency curve (docs/results/README.md): the paper's cylinder with the 60 Hz tracker, one
66 s run per latency. Reruns: ``drake-gait run cylinder --set sensors.tracker_latency=L
--out out/latency/L --no-recording`` for each L, then ``python docs/results/latency_curve/plot.py
out/latency`` (it reads each run's metrics.json, writes results.csv and latency.png here)."""

import csv
import json
import sys
from pathlib import Path

import matplotlib

from drake_gait.estimation import HISTORY

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).parent
KEYS = ("latency_s", "dropped", "rotation_rad", "max_position_error_m",
        "max_orientation_error_rad", "gait_count")


def main(runs: Path) -> None:
    rows = []
    for path in sorted(runs.glob("*/metrics.json")):
        m = json.loads(path.read_text())
        scenario = (path.parent / "scenario.yaml").read_text()
        latency = float(scenario.split("tracker_latency:")[1].split()[0])
        rows.append({"latency_s": latency, **{k: m[k] for k in KEYS[1:]}})
    rows.sort(key=lambda r: r["latency_s"])
    with open(HERE / "results.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, KEYS)
        writer.writeheader()
        writer.writerows(rows)
    ms = [1e3 * r["latency_s"] for r in rows]
    fig, (ax_p, ax_r) = plt.subplots(1, 2, figsize=(9, 3.2))
    ax_p.plot(ms, [1e3 * r["max_position_error_m"] for r in rows], "o-")
    ax_p.axhline(5.0, color="gray", ls="--", lw=0.8)
    ax_p.set(xlabel="tracker latency (ms)", ylabel="max position error (mm)", yscale="log")
    ax_r.plot(ms, [r["max_orientation_error_rad"] for r in rows], "o-")
    ax_r.axhline(0.02, color="gray", ls="--", lw=0.8)
    ax_r.set(xlabel="tracker latency (ms)", ylabel="max orientation error (rad)", yscale="log")
    for ax, key, scale in ((ax_p, "max_position_error_m", 1e3),
                           (ax_r, "max_orientation_error_rad", 1.0)):
        ax.axvline(1e3 * HISTORY, color="tab:red", ls=":", lw=0.8)
        for x, r in zip(ms, rows):
            if r["dropped"]:
                ax.annotate("dropped", (x, scale * r[key]), textcoords="offset points",
                            xytext=(0, 6), ha="center", color="tab:red")
    fig.suptitle("Paper's cylinder, 60 Hz pose-only tracker, 66 s (dashed: the paper's bounds; "
                 "dotted: the estimator's history)", fontsize=9)
    fig.tight_layout()
    fig.savefig(HERE / "latency.png", dpi=110)


if __name__ == "__main__":
    main(Path(sys.argv[1]))
