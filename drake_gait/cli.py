"""The ``drake-gait`` command line."""

import argparse
import sys
from pathlib import Path

from drake_gait.scenario import ScenarioError, load_scenario

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    """argparse, but bad arguments exit 2 with one line, like every other bad input."""

    def error(self, message):
        sys.stderr.write(f"drake-gait: {message}\n")
        sys.exit(EXIT_BAD_INPUT)


def main(argv=None) -> int:
    parser = _Parser(prog="drake-gait", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="simulate a scenario and write its outputs")
    run.add_argument("scenario", type=Path, help="scenario YAML (sim/scenarios/*.yaml)")
    run.add_argument("--out", type=Path, required=True, help="output directory")
    run.add_argument("--set", dest="overrides", action="append", default=[],
                     metavar="KEY.PATH=VALUE", help="override one scenario field (repeatable)")
    run.add_argument("--meshcat", action="store_true",
                     help="serve live Meshcat on localhost while the run goes")
    run.add_argument("--meshcat-port", type=int, default=None, help="port for --meshcat")
    run.add_argument("--no-recording", action="store_true",
                     help="skip recording.html (faster)")
    run.add_argument("--force", action="store_true",
                     help="write into an --out directory that already holds a run")
    args = parser.parse_args(argv)
    if args.command == "run":
        return _run(args)
    return 1


def _run(args) -> int:
    try:
        scenario = load_scenario(args.scenario, args.overrides)
    except ScenarioError as e:
        sys.stderr.write(f"drake-gait: {e}\n")
        return EXIT_BAD_INPUT
    if (args.out / "metrics.json").exists() and not args.force:
        sys.stderr.write(f"drake-gait: --out {args.out} already holds a run; "
                         "pass --force to overwrite it\n")
        return EXIT_BAD_INPUT
    from drake_gait.run import run_scenario, start_meshcat

    meshcat = None
    if args.meshcat:
        meshcat = start_meshcat(args.meshcat_port)
        print(f"Meshcat (live): {meshcat.web_url()}", flush=True)
    try:
        metrics, code = run_scenario(scenario, args.out, meshcat, record=not args.no_recording)
    except ValueError as e:  # the world cannot be built for this object (e.g. out of reach)
        sys.stderr.write(f"drake-gait: {e}\n")
        return EXIT_BAD_INPUT
    state = "DROPPED" if metrics["dropped"] else "held"
    m = metrics
    print(f"{state}: rotation {m['rotation_rad']:.3f} rad, lift {1e3 * m['lift_m']:.1f} mm, "
          f"max errors {1e3 * m['max_position_error_m']:.1f} mm / "
          f"{m['max_orientation_error_rad']:.3f} rad, gaits {m['gait_count']}, "
          f"real-time factor {m['realtime_factor']:.2f}")
    print(f"outputs in {args.out}/: metrics.json log.npz "
          f"{'' if args.no_recording else 'recording.html '}pose_error.png quality.png contact.png")
    return code


if __name__ == "__main__":
    sys.exit(main())
