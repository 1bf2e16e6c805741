"""drake-gait: simulate the finger-gait controller, judge it on the acceptance scenarios, time it.

Exit codes (docs/design.md §6): 0 the run finished and the object was held; 2 bad input (one line on
stderr naming the field, no traceback); 3 the object was dropped or the simulation failed
(outputs still written); 130/143 stopped by Ctrl-C/SIGTERM (outputs still written); 1 anything
else.
"""

import argparse
import signal
import sys
from pathlib import Path

from drake_gait import SCENARIOS_DIR, SWEEPS_DIR
from drake_gait.scenario import PRESETS, ScenarioError, builtin_names, load_scenario

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    """argparse, but bad arguments exit 2 with one line, like every other bad input."""

    def error(self, message):
        sys.stderr.write(f"drake-gait: {message}\n")
        sys.exit(EXIT_BAD_INPUT)


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        port = 0
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"expected a port number 1-65535, got {text!r}")
    return port


def _host(text: str) -> str:
    if not text.strip() or any(c.isspace() for c in text):
        raise argparse.ArgumentTypeError(f"expected a host name or address, got {text!r}")
    return text


def main(argv=None) -> int:
    parser = _Parser(prog="drake-gait", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="simulate a scenario and write its outputs")
    run.add_argument("scenario", help="a scenario YAML file, or a built-in scenario's name "
                                      f"({', '.join(builtin_names(SCENARIOS_DIR))})")
    run.add_argument("--out", type=Path, required=True, help="output directory")
    run.add_argument("--set", dest="overrides", action="append", default=[],
                     metavar="KEY.PATH=VALUE", help="override one scenario field (repeatable)")
    run.add_argument("--preset", choices=sorted(PRESETS),
                     help="start from a named set of values, under the scenario's own and "
                          "--set's (paper: §6.2's values, every extension off); the same as "
                          "--set preset=NAME")
    run.add_argument("--meshcat", action="store_true",
                     help="serve live Meshcat while the run goes (on localhost by default)")
    run.add_argument("--meshcat-host", type=_host, default=None, metavar="HOST",
                     help="interface for live Meshcat (default localhost; 0.0.0.0 serves every "
                          "interface); implies --meshcat")
    run.add_argument("--meshcat-port", type=_port, default=None, metavar="PORT",
                     help="port for live Meshcat; implies --meshcat")
    run.add_argument("--no-recording", action="store_true",
                     help="skip recording.html (faster)")
    run.add_argument("--force", action="store_true",
                     help="write into an --out directory that is not empty (replacing a run "
                          "in it)")
    # `bench` owns its arguments (drake_gait/bench.py); it is listed here for --help.
    sub.add_parser("bench", add_help=False,
                   help="time the controller tick, the LP and QP, and the closed loop against "
                        "the plant alone (drake-gait bench --help)")
    rep = sub.add_parser("report", help="regenerate a run's figures and a table of the paper's "
                                         "results against it (report.md)")
    rep.add_argument("dir", type=Path, help="a run's output directory")
    ev = sub.add_parser("eval", help="run the acceptance scenarios and judge them against the "
                                     "targets (exit 1 when one fails)")
    ev.add_argument("scenarios", nargs="*", metavar="NAME",
                    help="built-in acceptance scenarios, e.g. cylinder (default: all)")
    ev.add_argument("--out", type=Path, default=Path("out/eval"), help="where the runs go")
    ev.add_argument("--set", dest="overrides", action="append", default=[],
                    metavar="KEY.PATH=VALUE", help="override a field in every scenario")
    ev.add_argument("--jobs", type=int, default=2, help="runs at once (default 2)")
    sw = sub.add_parser("sweep", help="run a Monte-Carlo robustness campaign on dask and report "
                                      "its success rate (exit 1 below the spec's target)")
    sw.add_argument("spec", nargs="?", help="a sweep spec YAML file, or a built-in spec's name "
                                            f"({', '.join(builtin_names(SWEEPS_DIR))})")
    sw.add_argument("--out", type=Path, help="sweep directory: results.csv, report.md, "
                                             "heatmap.png, trials/ (rerun to resume)")
    sw.add_argument("--scheduler", metavar="ADDRESS", default=None,
                    help="an existing dask scheduler (default: a local cluster)")
    sw.add_argument("--workers", type=int, default=2,
                    help="workers of the local cluster (default 2)")
    sw.add_argument("--force", action="store_true",
                    help="discard an earlier sweep of another spec in --out")
    sw.add_argument("--report-only", type=Path, default=None, metavar="DIR",
                    help="only redraw the report of the sweep in DIR from its results.csv")
    sw.add_argument("--compare", type=Path, nargs=2, default=None, metavar=("A", "B"),
                    help="compare sweep B with sweep A trial by trial (the same trials, e.g. "
                         "two controllers): outcomes, trials gained and lost, a sign test")
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["bench"]:
        from drake_gait.bench import main as bench

        return bench(argv[1:])
    try:
        args = parser.parse_args(argv)
        if args.command == "run":
            return _run(args)
        if args.command == "report":
            return _report(args.dir)
        if args.command == "eval":
            from drake_gait.evaluate import main as evaluate

            return evaluate(args)
        if args.command == "sweep":
            from drake_gait.sweep import main as sweep

            return sweep(args)
    except KeyboardInterrupt as e:  # before the run (or its simulation) started: nothing written
        signum = getattr(e, "signum", signal.SIGINT)
        sys.stderr.write(f"drake-gait: {signal.Signals(signum).name}; stopped before the "
                         "simulation started\n")
        return 128 + signum
    return 1


def _report(run_dir: Path) -> int:
    from drake_gait.report import report

    if not (run_dir / "log.npz").exists() or not (run_dir / "metrics.json").exists():
        return _bad(f"{run_dir}: not a run's output directory (no log.npz / metrics.json)")
    for path in report(run_dir):
        print(path)
    return 0


def _bad(message: str) -> int:
    sys.stderr.write(f"drake-gait: {message}\n")
    return EXIT_BAD_INPUT


def _run(args) -> int:
    try:
        preset = [f"preset={args.preset}"] if args.preset else []
        scenario = load_scenario(args.scenario, [*preset, *args.overrides])
    except ScenarioError as e:
        return _bad(str(e))
    created = not args.out.exists()
    problem = _prepare_out(args.out, args.force)
    if problem:
        return _bad(problem)
    from drake_gait.run import run_scenario, start_meshcat

    meshcat = None
    if args.meshcat or args.meshcat_host or args.meshcat_port:
        host = args.meshcat_host or "localhost"
        try:
            meshcat = start_meshcat(args.meshcat_port, host)
        except RuntimeError as e:
            where = f"{host}:{args.meshcat_port}" if args.meshcat_port else host
            return _bad(f"--meshcat: cannot serve Meshcat on {where} "
                        f"({' '.join(str(e).split())})")
        print(f"Meshcat (live): {meshcat.web_url()}", flush=True)
    try:
        metrics, code = run_scenario(scenario, args.out, meshcat, record=not args.no_recording)
    except ValueError as e:  # the world cannot be built for this object (e.g. out of reach)
        if created and not any(args.out.iterdir()):
            args.out.rmdir()  # leave nothing behind for a bad input
        return _bad(" ".join(str(e).split()))
    _summarise(args, metrics)
    return code


def _prepare_out(out: Path, force: bool) -> str | None:
    """Makes ``out`` ready for a run, or says why it cannot be. A directory that holds anything
    is only written into with --force, and then the files of an earlier run are removed first,
    so that every output in it comes from this run."""
    from drake_gait.run import OUTPUTS

    if out.exists() and not out.is_dir():
        return f"--out {out}: exists and is not a directory"
    if out.is_dir():
        try:
            entries = list(out.iterdir())
        except OSError as e:
            return f"--out {out}: cannot read ({e.strerror or e})"
        if entries and not force:
            what = "already holds a run" if (out / "metrics.json").exists() else "is not empty"
            return f"--out {out}: {what}; pass --force to overwrite it"
        for name in OUTPUTS:
            try:
                (out / name).unlink(missing_ok=True)
            except OSError as e:
                return f"--out {out}: cannot remove the earlier {name} ({e.strerror or e})"
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".drake-gait-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        return f"--out {out}: cannot write there ({e.strerror or e})"
    return None


def _summarise(args, m: dict) -> None:
    def number(key, scale=1.0, fmt=".3f"):
        return "n/a" if m.get(key) is None else format(scale * m[key], fmt)

    stopped = m.get("stopped")
    if stopped == "error":
        sys.stderr.write(f"drake-gait: the simulation failed: {m.get('error')}; outputs up to "
                         f"then are in {args.out}/ (traceback in error.log)\n")
    state = {"SIGINT": "INTERRUPTED", "SIGTERM": "TERMINATED", "error": "FAILED"}.get(
        stopped, "DROPPED" if m["dropped"] else "held")
    if m["dropped"] and m.get("drop_time_s") is not None:
        state += f" at t = {m['drop_time_s']:.2f} s"
    print(f"{state}: rotation {number('rotation_rad')} rad, "
          f"lift {number('lift_m', 1e3, '.1f')} mm, "
          f"max errors {number('max_position_error_m', 1e3, '.1f')} mm / "
          f"{number('max_orientation_error_rad')} rad, gaits {m['gait_count']}, "
          f"solver failures {m['solver_failures']}, "
          f"real-time factor {number('realtime_factor', fmt='.2f')}")
    from drake_gait.run import OUTPUTS

    # _prepare_out removed an earlier run's outputs, so what is there is this run's.
    files = [name for name in OUTPUTS if (args.out / name).exists()]
    print(f"outputs in {args.out}/: {' '.join(files)}")


if __name__ == "__main__":
    sys.exit(main())
