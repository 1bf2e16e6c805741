"""`drake-gait eval`: the acceptance scenarios of the paper's §6.3 and beyond, run and judged.

Each scenario runs as its own `drake-gait run` process (two at a time on this 2-core machine);
every verdict is computed from the run's metrics.json, which is computed from its log.
"""

import dataclasses as dc
import json
import math
import subprocess
import sys
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from drake_gait import SCENARIOS_DIR

TWO_TURNS = 4 * math.pi


@dc.dataclass(frozen=True)
class Target:
    """One pass/fail criterion on a run's metrics."""

    name: str
    passed: Callable[[dict], bool]


def _at_most(key: str, bound: float) -> Target:
    return Target(f"{key} <= {bound:g}", lambda m: m[key] is not None and m[key] <= bound)


def _at_least(key: str, bound: float) -> Target:
    return Target(f"{key} >= {bound:g}", lambda m: m[key] is not None and m[key] >= bound)


HELD = Target("not dropped", lambda m: not m["dropped"])
MAX_POSITION_ERROR = 0.010
"""m: every row's bound on the position error after the lift (some rows' are tighter); a run
held farther off its path than this has not done its task."""
ON_PATH = _at_most("max_position_error_m", MAX_POSITION_ERROR)
PAPER = (HELD, _at_least("rotation_rad", TWO_TURNS), _at_most("max_position_error_m", 0.005),
         _at_most("max_orientation_error_rad", 0.02), _at_least("gait_count", 8),
         _at_least("gait_quality_rate_positive", 0.95))
ROBUST = (HELD, _at_least("rotation_rad", TWO_TURNS), ON_PATH,
          _at_most("max_orientation_error_rad", 0.04))
GENERAL = (HELD, _at_least("rotation_rad", 2 * math.pi), ON_PATH)
TWO_TURNS_TRACKED = (HELD, _at_least("rotation_rad", TWO_TURNS), ON_PATH,
                     _at_most("max_orientation_error_rad", 0.05))
"""Two turns within 10 mm and 0.05 rad: issue 30's turn at twice the paper's speed, issue 31's
box and prism."""
TRACKED = (HELD, _at_most("max_position_error_m", 0.005),
           _at_most("max_orientation_error_rad", 0.03))
"""A commanded path followed closely (issue 30's reversal, circle and tilt)."""

ACCEPTANCE: dict[str, tuple[Target, ...]] = {  # built-in scenarios' names
    "cylinder": PAPER,
    "ellipsoid": PAPER,
    "cylinder_no_gaits": (HELD, ON_PATH,
                          Target("max_yaw_rad < pi/2", lambda m: m["max_yaw_rad"] < math.pi / 2)),
    "robust_heavy": ROBUST,
    "robust_light": ROBUST,
    "robust_heavy50": ROBUST,
    "robust_light50": ROBUST,
    "robust_sensing": ROBUST,
    "sphere": GENERAL,
    "capsule": GENERAL,
    "ellipsoid_wide": GENERAL,
    "cylinder_small": GENERAL,
    "cylinder_large": GENERAL,
    # Commanded paths (issue 30) and objects with edges or from meshes (issue 31).
    "reversal": TRACKED,
    "circle_tilt": TRACKED,
    "fast": TWO_TURNS_TRACKED,
    "goals": (HELD, _at_least("goals_reached", 20), ON_PATH),
    "prism_hex": TWO_TURNS_TRACKED,
    "bottle": GENERAL,
    "egg": GENERAL,
}
"""What ``drake-gait eval`` runs and judges by default: every row passes today."""

ON_REQUEST: dict[str, tuple[Target, ...]] = {
    # The paper's controller as written (every extension off, §6.2's values) against the
    # paper's own targets: the baseline the extensions are measured against
    # (docs/extensions.md). It fails them, so it runs only when named.
    "cylinder_paper": PAPER,
    # Boxes (issue 31), the paper's "future work": a tactile normal that turns fast over an
    # edge. Not held yet (docs/design.md §5).
    "box_rounded": TWO_TURNS_TRACKED,
    "box_sharp": GENERAL,
}
TARGETS = {**ACCEPTANCE, **ON_REQUEST}


def run_one(name: str, out: Path, overrides: list[str]) -> dict:
    """Runs one acceptance scenario into out/<name> and returns its metrics (or an error)."""
    run_dir = out / name
    cmd = [sys.executable, "-m", "drake_gait.cli", "run", str(SCENARIOS_DIR / f"{name}.yaml"),
           "--out", str(run_dir), "--no-recording", "--force"]
    for item in overrides:
        cmd += ["--set", item]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    metrics_path = run_dir / "metrics.json"
    if not metrics_path.exists():
        return {"error": proc.stderr.strip().splitlines()[-1] if proc.stderr else "no output"}
    return json.loads(metrics_path.read_text())


def evaluate(out: Path, names: list[str], overrides: list[str], jobs: int = 2,
             progress=sys.stderr) -> list[dict]:
    """Runs ``names`` (keys of TARGETS) and returns one row per scenario with its verdicts."""
    out.mkdir(parents=True, exist_ok=True)

    def job(name):
        metrics = run_one(name, out, overrides)
        if progress:
            progress.write(f"  finished {name}\n")
            progress.flush()
        return name, metrics

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        results = list(pool.map(job, names))
    rows = []
    for name, metrics in results:
        if "error" in metrics:
            rows.append({"scenario": name, "metrics": metrics, "checks": {"ran": False}})
            continue
        checks = {t.name: bool(t.passed(metrics)) for t in TARGETS[name]}
        rows.append({"scenario": name, "metrics": metrics, "checks": checks})
    return rows


def format_table(rows: list[dict]) -> str:
    """A plain-text table: the headline numbers of each run and its failed targets."""
    head = (f"{'scenario':24} {'rotation':>9} {'pos err':>8} {'ori err':>8} {'gaits':>5} "
            f"{'Qdot>0':>6} {'dropped':>7} {'RTF':>5}  verdict")
    lines = [head, "-" * len(head)]
    for row in rows:
        m, checks = row["metrics"], row["checks"]
        if "error" in m:
            lines.append(f"{row['scenario']:24} did not run: {m['error']}")
            continue

        def num(key, scale=1.0, fmt="{:.3f}", m=m):
            return "—" if m.get(key) is None else fmt.format(scale * m[key])

        failed = [name for name, ok in checks.items() if not ok]
        verdict = "PASS" if not failed else "FAIL: " + "; ".join(failed)
        lines.append(
            f"{row['scenario']:24} {num('rotation_rad', fmt='{:.2f} rad'):>9} "
            f"{num('max_position_error_m', 1e3, '{:.1f}mm'):>8} "
            f"{num('max_orientation_error_rad', fmt='{:.3f}'):>8} {m['gait_count']:>5} "
            f"{num('gait_quality_rate_positive', 100, '{:.0f}%'):>6} "
            f"{'yes' if m['dropped'] else 'no':>7} {num('realtime_factor', fmt='{:.2f}'):>5}"
            f"  {verdict}")
    return "\n".join(lines)


def main(args) -> int:
    # cylinder.yaml names the cylinder too, as eval's names were the files' once.
    names = [n.removesuffix(".yaml") for n in args.scenarios] or list(ACCEPTANCE)
    unknown = [n for n in names if n not in TARGETS]
    if unknown:
        sys.stderr.write(f"drake-gait: unknown acceptance scenario {unknown[0]!r}; one of "
                         f"{', '.join(TARGETS)}\n")
        return 2
    rows = evaluate(args.out, names, args.overrides, args.jobs)
    print(format_table(rows))
    (args.out / "eval.json").write_text(json.dumps(rows, indent=2) + "\n")
    print(f"\nruns and eval.json in {args.out}/")
    return 0 if all(all(row["checks"].values()) for row in rows) else 1
