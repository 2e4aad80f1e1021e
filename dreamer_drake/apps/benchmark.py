"""`dreamer-drake benchmark [--json [PATH]] [--ticks N] [--scenarios [--seconds S]
[--only NAME ...] [--no-meshcat]] [--experiments DIR [--jobs N]]`."""

from dreamer_drake.benchmarks.controller import run_benchmark, run_scenario_benchmark
from dreamer_drake.errors import UsageError
from dreamer_drake.scenario.experiments import run_experiments
from dreamer_drake.scenario.scenario import DIAGRAMS


def add_arguments(parser):
    parser.add_argument("--json", metavar="PATH", nargs="?", const="-",
                        help="write the figures as JSON to PATH (no PATH: to standard "
                             "output, instead of the table)")
    parser.add_argument("--ticks", type=int, default=2000, help="controller ticks timed")
    parser.add_argument("--quick", action="store_true", help="few ticks (a smoke run)")
    parser.add_argument("--scenarios", action="store_true",
                        help="instead: every scenario's real-time factor (Meshcat off and "
                             "on) and its share of wall time per system")
    parser.add_argument("--seconds", type=float, default=2.0,
                        help="with --scenarios: simulated seconds per run (default 2)")
    parser.add_argument("--only", metavar="NAME", nargs="+",
                        help="with --scenarios: only these scenarios of diagrams/")
    parser.add_argument("--no-meshcat", action="store_true",
                        help="with --scenarios: skip the run with Meshcat on")
    parser.add_argument("--experiments", metavar="DIR",
                        help="instead: the paper's experiments at full length, metrics JSON "
                             "and plots into DIR, a summary printed (tens of minutes)")
    parser.add_argument("--jobs", type=int, default=1,
                        help="with --experiments: runs at a time (one process each)")


def main(args) -> int:
    if args.experiments:
        if args.jobs < 1:
            raise UsageError(f"--jobs: at least 1, got {args.jobs}")
        run_experiments(args.experiments, jobs=args.jobs)
        return 0
    if args.scenarios:
        if not args.seconds > 0:
            raise UsageError(f"--seconds: must be > 0, got {args.seconds}")
        known = sorted(p.stem for p in DIAGRAMS.glob("*.yaml"))
        unknown = [n for n in args.only or () if n not in known]
        if unknown:
            raise UsageError(f"--only: no scenario {unknown} in diagrams/; have {known}")
        run_scenario_benchmark(0.5 if args.quick else args.seconds, json_path=args.json,
                               meshcat=not args.no_meshcat, names=args.only)
        return 0
    if args.ticks < 100:
        raise UsageError(f"--ticks: at least 100, got {args.ticks}")
    if args.json == "-":
        raise UsageError("--json: give a PATH (JSON to standard output only with --scenarios)")
    run_benchmark(ticks=args.ticks, json_path=args.json, quick=args.quick)
    return 0
