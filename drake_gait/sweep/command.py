"""``drake-gait sweep``: run a sweep (resuming it), ``--report-only`` redraw its report, or
``--compare`` two sweeps; and the exit codes."""

import json
import signal
import sys
from pathlib import Path

from drake_gait.run import EXIT_BAD_INPUT, EXIT_OK, EXIT_SIGNAL, Stop
from drake_gait.sweep.compare import compare_sweeps, format_comparison
from drake_gait.sweep.results import columns, read_results, write_report
from drake_gait.sweep.running import _handling, _interrupt, prepare_dir, run_sweep
from drake_gait.sweep.spec import SweepError, load_spec, make_trials, parse_spec, trial_ids

EXIT_BELOW_TARGET = 1


def _bad(message: str) -> int:
    sys.stderr.write(f"drake-gait: {message}\n")
    return EXIT_BAD_INPUT


def report_only(out: Path) -> int:
    """Redraws the report of the sweep in ``out`` from its sweep.json and results.csv."""
    if not (out / "sweep.json").is_file():
        return _bad(f"--report-only {out}: not a sweep directory (no sweep.json)")
    try:
        meta = json.loads((out / "sweep.json").read_text())
        spec = parse_spec(meta["spec_text"], Path(meta["spec"]))
    except (OSError, ValueError, KeyError, TypeError) as e:
        return _bad(f"--report-only {out}: cannot read its sweep.json ({e})")
    ids = set(trial_ids(spec))
    try:
        rows, _ = read_results(out / "results.csv", columns(spec), ids)
    except SweepError as e:
        return _bad(str(e))
    s = write_report(spec, rows, out, sys.stdout)
    return EXIT_OK if s["met"] else EXIT_BELOW_TARGET


def compare(a: Path, b: Path) -> int:
    """``--compare A B``: prints B's outcomes against A's on the same trials."""
    try:
        sys.stdout.write(format_comparison(compare_sweeps(a, b)))
    except SweepError as e:
        return _bad(str(e))
    return EXIT_OK


def main(args) -> int:
    """``drake-gait sweep``: 0 the sweep finished and met its target, 1 below it, 2 bad input,
    130 (Ctrl-C) or 143 (SIGTERM) interrupted (the rows so far kept in results.csv; the same
    command resumes)."""
    if args.report_only is not None or args.compare is not None:
        if args.spec is not None or (args.report_only is not None and args.compare is not None):
            return _bad("--report-only DIR and --compare A B take no SPEC, nor each other")
        return (report_only(args.report_only) if args.report_only is not None
                else compare(*args.compare))
    if args.spec is None or args.out is None:
        return _bad("sweep: needs SPEC and --out DIR (or --report-only DIR, or --compare A B)")
    if args.workers < 1:
        return _bad(f"--workers: must be >= 1, got {args.workers}")
    try:
        spec = load_spec(args.spec)
        trials = make_trials(spec)
        done = prepare_dir(args.out, spec, trials, args.force)
    except SweepError as e:
        return _bad(str(e))
    try:
        with _handling(signal.SIGTERM, _interrupt):
            rows = run_sweep(spec, trials, args.out, done, args.scheduler, args.workers,
                             sys.stderr)
    except KeyboardInterrupt as e:
        signum = e.signum if isinstance(e, Stop) else signal.SIGINT
        n = len(read_results(args.out / "results.csv", columns(spec),
                             {t.id for t in trials})[0])
        sys.stderr.write(f"\ndrake-gait: {signal.Signals(signum).name}; {n} of {spec.trials} "
                         f"trials are in {args.out / 'results.csv'}; run the same command to "
                         "resume\n")
        return EXIT_SIGNAL[signum]
    except OSError as e:  # e.g. no scheduler at --scheduler
        return _bad(f"--scheduler {args.scheduler}: {e}" if args.scheduler else str(e))
    s = write_report(spec, rows, args.out, sys.stdout)
    return EXIT_OK if s["met"] else EXIT_BELOW_TARGET
