"""`dreamer-drake benchmark [--json PATH] [--ticks N]`."""

from dreamer_drake.cli import UsageError


def add_arguments(parser):
    parser.add_argument("--json", metavar="PATH", help="write the figures as JSON")
    parser.add_argument("--ticks", type=int, default=2000, help="controller ticks timed")
    parser.add_argument("--quick", action="store_true", help="few ticks (a smoke run)")
    parser.add_argument("--scenarios", action="store_true",
                        help="also the real-time factor of every scenario, Meshcat off and on")
    parser.add_argument("--experiments", metavar="DIR",
                        help="instead: the paper's experiments at full length, metrics JSON "
                             "and plots into DIR, a summary printed (tens of minutes)")
    parser.add_argument("--jobs", type=int, default=1,
                        help="with --experiments: runs at a time (one process each)")


def main(args) -> int:
    if args.experiments:
        if args.jobs < 1:
            raise UsageError(f"--jobs: at least 1, got {args.jobs}")
        from dreamer_drake.scenario.experiments import run_experiments
        run_experiments(args.experiments, jobs=args.jobs)
        return 0
    if args.ticks < 100:
        raise UsageError(f"--ticks: at least 100, got {args.ticks}")
    from dreamer_drake.benchmark import run_benchmark
    run_benchmark(ticks=args.ticks, json_path=args.json, quick=args.quick,
                  scenarios=args.scenarios)
    return 0
