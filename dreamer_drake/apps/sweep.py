"""`dreamer-drake sweep SWEEP.yaml`: runs a sweep's perturbed runs on Dask, writes
OUT/runs.csv, OUT/summary.json and OUT/envelope.png, prints the summary table."""

import os
from pathlib import Path

from dreamer_drake.errors import UsageError
from dreamer_drake.sweep.engine import run_sweep
from dreamer_drake.sweep.report import format_table
from dreamer_drake.sweep.spec import SweepError, load_sweep

REPO_RESULTS = Path("results") / "sweeps"


def add_arguments(parser):
    parser.add_argument("sweep", help="sweep YAML file (see docs/sweeps.md)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N",
                       help="worker processes of a local Dask cluster (default: the CPU count)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="an existing Dask cluster's scheduler, e.g. tcp://host:8786")
    parser.add_argument("--out", metavar="DIR",
                        help=f"output directory (default: {REPO_RESULTS}/<sweep name>)")
    parser.add_argument("--resume", action="store_true",
                        help="go on with the runs not yet in DIR/runs.csv")
    parser.add_argument("--max-runs", type=int, metavar="N",
                        help="run at most N of the runs not yet done")


def main(args) -> int:
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers: must be >= 1, got {args.workers}")
    if args.max_runs is not None and args.max_runs < 1:
        raise UsageError(f"--max-runs: must be >= 1, got {args.max_runs}")
    try:
        sweep = load_sweep(args.sweep)
    except SweepError as e:
        raise UsageError(str(e)) from None
    out = Path(args.out) if args.out else REPO_RESULTS / sweep.name
    extra = f" ({sweep.duplicates} drawn twice, run once)" if sweep.duplicates else ""
    print(f"sweep {sweep.name}: {len(sweep.runs)} runs{extra} -> {out}", flush=True)
    try:
        outcome = run_sweep(sweep, out, workers=args.workers or os.cpu_count() or 1,
                            scheduler=args.scheduler, resume=args.resume,
                            max_runs=args.max_runs)
    except SweepError as e:
        raise UsageError(str(e)) from None
    print(format_table(outcome.summary))
    print(f"wrote {out / 'runs.csv'}, {out / 'summary.json'}, {out / 'envelope.png'}")
    return 130 if outcome.interrupted else 0
