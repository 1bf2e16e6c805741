"""The speed curve (docs/results/README.md): the paper's cylinder under the headline campaign's
tracker noise, commanded to turn at 0.1-0.8 rad/s, five noise seeds each, 66 s. Reruns:
``drake-gait sweep speed_curve --out out/speed_curve``, then ``python
docs/results/speed_curve/plot.py out/speed_curve/results.csv`` (it copies the rows here and
writes speed.png here)."""

import csv
import math
import shutil
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).parent
TRACKED = 0.05
"""rad: the orientation error within which a trial counts as tracked (issue 30's fast target)."""


def main(results: Path) -> None:
    if results.resolve() != (HERE / "results.csv").resolve():
        shutil.copyfile(results, HERE / "results.csv")
    with open(HERE / "results.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["status"] == "ok"]
    rates = sorted({float(r["task.yaw_rate"]) for r in rows})
    by_rate = {w: [r for r in rows if float(r["task.yaw_rate"]) == w] for w in rates}
    fig, (ax_s, ax_r) = plt.subplots(1, 2, figsize=(9, 3.2))

    def share(w: float, within: float = math.inf) -> float:
        """The fraction of rate w's trials that succeed within ``within`` rad of the command."""
        return sum(r["success"] == "True" and float(r["max_orientation_error_rad"]) <= within
                   for r in by_rate[w]) / len(by_rate[w])

    ax_s.plot(rates, [share(w) for w in rates], "o-", label="success: held, a turn, ≤ 10 mm")
    # The success rule does not judge the orientation: a turn that lags its command by π but
    # stays within 10 mm counts. Beside it, the trials that also kept within TRACKED rad.
    ax_s.plot(rates, [share(w, TRACKED) for w in rates], "s--",
              label=f"and within {TRACKED} rad of the command")
    ax_s.set(xlabel="commanded yaw rate (rad/s)", ylabel="fraction of trials",
             ylim=(-0.05, 1.05))
    ax_s.legend(fontsize=8, loc="center left")
    for w in rates:  # each trial: how much of the commanded turn it made
        made = [float(r["rotation_rad"]) / (66.0 * w) for r in by_rate[w]]
        ax_r.plot([w] * len(made), made, "o", color="tab:blue", alpha=0.6)
    ax_r.axhline(1.0, color="gray", ls="--", lw=0.8)
    ax_r.set(xlabel="commanded yaw rate (rad/s)", ylabel="rotation made / commanded",
             ylim=(0, 1.1))
    for ax in (ax_s, ax_r):
        ax.grid(alpha=0.3)
    counts = sorted({len(by_rate[w]) for w in rates})
    seeds = f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}–{counts[-1]}"
    fig.suptitle(f"Speed curve: the paper's cylinder, tracker noise 1 mm / 0.01 rad, {seeds} seeds")
    fig.tight_layout()
    fig.savefig(HERE / "speed.png", dpi=110)


if __name__ == "__main__":
    main(Path(sys.argv[1]))
