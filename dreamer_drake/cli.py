"""The `dreamer-drake` console script.

Each subcommand lives in its own module of dreamer_drake/apps/, which provides
    add_arguments(parser)  -- declares the subcommand's options on an argparse parser;
    main(args) -> int      -- runs it (raises errors.UsageError for a bad option value).
To add a subcommand, add one line to SUBCOMMANDS.
"""

import argparse
import importlib
import sys

from dreamer_drake.errors import UsageError
from dreamer_drake.hardware.realtime import limit_blas_threads

# name -> (module, one-line help)
SUBCOMMANDS = {
    "view": ("dreamer_drake.apps.view", "show the robot standing on a terrain in Meshcat"),
    "simulate": ("dreamer_drake.apps.simulate",
                 "run a scenario (diagrams/*.yaml), print its metrics"),
    "scenarios": ("dreamer_drake.apps.scenarios",
                  "list the scenarios; with NAME, what one runs and where things start"),
    "benchmark": ("dreamer_drake.apps.benchmark", "time the controller and estimator ticks"),
    "controller": ("dreamer_drake.apps.controller",
                   "run a scenario's controller system in real time against the robot over LCM"),
    "robot-sim": ("dreamer_drake.apps.robot_sim",
                  "the simulated robot behind the LCM channels, in real time"),
    "sweep": ("dreamer_drake.apps.sweep", "run a sweep of perturbed scenario runs on Dask"),
    "link-status": ("dreamer_drake.apps.link_status",
                    "show the live state of the LCM link (rates, latency, drops, watchdogs)"),
}

PROG = "dreamer-drake"


class _Parser(argparse.ArgumentParser):
    # One-line errors: "<prog>: error: <message> (see <prog> --help)".
    def error(self, message, see=None):
        self.exit(2, f"{self.prog}: error: {message} (see {see or self.prog + ' --help'})\n")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser, with the options of `command` only (None: of every subcommand): a
    subcommand's module, and all it imports, is loaded when it runs or shows its help."""
    parser = _Parser(prog=PROG, description="Prioritized whole-body compliant control "
                     "of the Dreamer wheeled humanoid on Drake.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True,
                                parser_class=_Parser)
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if command is None or name == command:
            module = importlib.import_module(module_name)
            module.add_arguments(p)
            p.set_defaults(_main=module.main, _parser=p)
    return parser


def main(argv=None) -> int:
    # One BLAS thread: our matrices are small and OpenBLAS's thread pool slows the
    # closed loop several times over on a loaded 2-core machine.
    limit_blas_threads(1)
    argv = sys.argv[1:] if argv is None else list(argv)
    # The subcommand is the first word that is not an option (the top level has -h only).
    command = next((a for a in argv if not a.startswith("-")), "")
    parser = build_parser(command if command in SUBCOMMANDS else "")
    args = parser.parse_args(argv)
    try:
        return args._main(args) or 0
    except UsageError as e:
        args._parser.error(str(e), see=e.see)


if __name__ == "__main__":
    sys.exit(main())
