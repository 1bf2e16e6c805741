"""``drake-gait sweep --compare A B``: two sweeps' outcomes on the same trials (e.g. two
controllers), the trials B gained and lost, and the paired sign test on them."""

import csv
import math
from pathlib import Path

from drake_gait.sweep.results import LEADING_COLUMNS, METRIC_COLUMNS, TRAILING_COLUMNS, _recorded
from drake_gait.sweep.spec import SweepError


def sign_test(gained: int, lost: int) -> float:
    """The exact two-sided sign (McNemar) test's p-value for paired trials of which ``gained``
    succeed only under B and ``lost`` only under A: the chance of a split at least this uneven
    if each such trial were a fair coin."""
    n, k = gained + lost, min(gained, lost)
    return min(1.0, 2.0 * sum(math.comb(n, i) for i in range(k + 1)) / 2.0 ** n) if n else 1.0


def _recorded_rows(path: Path) -> tuple[list[str], list[dict]]:
    """The sampled parameters' columns and the complete rows of a results.csv (``path`` is the
    file or its sweep directory)."""
    path = path / "results.csv" if path.is_dir() else path
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            header = reader.fieldnames or []
            if not {*LEADING_COLUMNS, "dropped"} <= set(header):
                raise SweepError(f"--compare {path}: not a sweep's results.csv")
            rows, _ = _recorded(reader, None)
    except (OSError, UnicodeDecodeError) as e:
        raise SweepError(f"--compare {path}: cannot read it ({e})") from e
    fixed = {*LEADING_COLUMNS, *METRIC_COLUMNS, *TRAILING_COLUMNS}
    return [c for c in header if c not in fixed], rows


OUTCOMES = ("success", "dropped", "held, not a success", "failed to run")


def _outcome(row: dict) -> str:
    """One of OUTCOMES for a results.csv row."""
    if row["status"] != "ok":
        return "failed to run"
    if row["success"] == "True":
        return "success"
    return "dropped" if row["dropped"] == "True" else "held, not a success"


def compare_sweeps(a: Path, b: Path) -> dict:
    """B's outcomes against A's on the trials both have recorded. The two sweeps may differ in
    their overrides (the controller under test) but must have sampled the same trials: a
    parameter both record that differs on a shared trial is a SweepError."""
    (params_a, rows_a), (params_b, rows_b) = _recorded_rows(a), _recorded_rows(b)
    by_id = {r["trial"]: r for r in rows_a}
    shared = [n for n in params_a if n in params_b]
    pairs = sorted(((by_id[r["trial"]], r) for r in rows_b if r["trial"] in by_id),
                   key=lambda p: p[0]["trial"])
    for ra, rb in pairs:
        differ = [n for n in shared if ra[n] != rb[n]]
        if differ:
            raise SweepError(f"--compare: trial {ra['trial']} is not the same trial in {a} and "
                             f"{b} ({differ[0]}: {ra[differ[0]]} against {rb[differ[0]]})")

    counts = {side: {k: sum(_outcome(p[i]) == k for p in pairs) for k in OUTCOMES}
              for i, side in enumerate("ab")}
    gained = [rb for ra, rb in pairs if _outcome(rb) == "success" != _outcome(ra)]
    lost = [rb for ra, rb in pairs if _outcome(ra) == "success" != _outcome(rb)]
    return {"a": a, "b": b, "trials": len(pairs), "counts": counts, "gained": gained,
            "lost": lost, "p": sign_test(len(gained), len(lost))}


def format_p(p: float) -> str:
    """A p-value to two decimals, or to two significant digits below 0.01 (where two decimals
    would print a clear result as 0.00)."""
    return f"{p:.2f}" if p >= 0.01 else f"{p:.1e}"


def format_comparison(c: dict) -> str:
    """The paired comparison as a short markdown table and the trials that changed."""
    lines = [f"Paired comparison over the {c['trials']} trials both sweeps recorded", "",
             f"| outcome | A: {c['a']} | B: {c['b']} |", "|---|---|---|"]
    lines += [f"| {k} | {c['counts']['a'][k]} | {c['counts']['b'][k]} |" for k in OUTCOMES]
    lines.append("")
    for word, rows in (("gained", c["gained"]), ("lost", c["lost"])):
        lines.append(f"B {word} {len(rows)}" + (": " if rows else "") + ", ".join(
            r["trial"] + ("" if word == "gained" else f" ({r['reason']})") for r in rows))
    lines.append(f"sign test on the {len(c['gained']) + len(c['lost'])} trials that changed: "
                 f"p = {format_p(c['p'])} (two-sided; the chance of a split this uneven were "
                 "either outcome a coin toss)")
    return "\n".join(lines) + "\n"
