"""The `dreamer-drake` console script.

Each subcommand lives in its own module, which provides
    add_arguments(parser)  -- declares the subcommand's options on an argparse parser;
    main(args) -> int      -- runs it (raises UsageError for a bad option value).
To add a subcommand, add one line to SUBCOMMANDS.
"""

import argparse
import importlib
import sys

from dreamer_drake.errors import UsageError

# name -> (module, one-line help)
SUBCOMMANDS = {
    "view": ("dreamer_drake.view", "show the robot standing on a terrain in Meshcat"),
    "simulate": ("dreamer_drake.simulate", "run a scenario (diagrams/*.yaml), print its metrics"),
    "scenarios": ("dreamer_drake.scenarios_command",
                  "list the scenarios; with NAME, what one runs and where things start"),
    "benchmark": ("dreamer_drake.benchmark_command", "time the controller and estimator ticks"),
    "controller": ("dreamer_drake.controller_process",
                   "run a scenario's controller system in real time against the robot over LCM"),
    "robot-sim": ("dreamer_drake.robot_sim_process",
                  "the simulated robot behind the LCM channels, in real time"),
    "sweep": ("dreamer_drake.sweep.command", "run a sweep of perturbed scenario runs on Dask"),
    "link-status": ("dreamer_drake.hardware.link_monitor",
                    "show the live state of the LCM link (rates, latency, drops, watchdogs)"),
}

PROG = "dreamer-drake"


class _Parser(argparse.ArgumentParser):
    # One-line errors: "<prog>: error: <message> (see <prog> --help)".
    def error(self, message, see=None):
        self.exit(2, f"{self.prog}: error: {message} (see {see or self.prog + ' --help'})\n")


def number(kind=float, *, low=None, high=None, low_open=False, unit=""):
    """An argparse type: a finite number of `kind` in [low, high] ((low, high] when
    low_open), so that every numeric option is range-checked in one form:
    "argument --x: 'v' is out of range [low, high] unit"."""
    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"'{text}' is not {'an integer' if kind is int else 'a number'}") from None
        bad = value != value or value in (float("inf"), float("-inf")) or \
            (low is not None and (value <= low if low_open else value < low)) or \
            (high is not None and value > high)
        if bad:
            lo = "(" if low_open else "["
            span = f"{lo}{'-inf' if low is None else low}, " + \
                ("inf)" if high is None else f"{high}]")
            raise argparse.ArgumentTypeError(
                f"{text} is out of range {span}{' ' + unit if unit else ''}")
        return value
    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description="Prioritized whole-body compliant control "
                     "of the Dreamer wheeled humanoid on Drake.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True,
                                parser_class=_Parser)
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(p)
        p.set_defaults(_main=module.main, _parser=p)
    return parser


def main(argv=None) -> int:
    # One BLAS thread: our matrices are small and OpenBLAS's thread pool slows the
    # closed loop several times over on a loaded 2-core machine.
    from dreamer_drake.hardware.realtime import limit_blas_threads
    limit_blas_threads(1)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args._main(args) or 0
    except UsageError as e:
        args._parser.error(str(e), see=e.see)


if __name__ == "__main__":
    sys.exit(main())
