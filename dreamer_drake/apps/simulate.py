"""`dreamer-drake simulate SCENARIO.yaml`: runs a scenario, prints its metrics."""

import json
import time

import numpy as np
from pydrake.geometry import Meshcat

from dreamer_drake.apps.arguments import number
from dreamer_drake.apps.scenario_arg import load_scenario_arg
from dreamer_drake.errors import UsageError
import dreamer_drake.scenario.run as scenario_run
from dreamer_drake.scenario.metrics_probe import SIGNALS
from dreamer_drake.scenario.plots import experiment_plot_path, plot_experiment, plot_run
from dreamer_drake.scenario.report import format_files, format_metrics
from dreamer_drake.scenario.scenario import DIAGRAMS


def add_arguments(parser):
    parser.add_argument("scenario", help="scenario YAML file or the name of one in "
                        "diagrams/ (`dreamer-drake scenarios` lists them)")
    parser.add_argument("--duration", type=number(float, low=0, low_open=True, unit="s"),
                        metavar="S", help="simulated time (s), overrides the file")
    shown = parser.add_mutually_exclusive_group()
    shown.add_argument("--no-meshcat", action="store_true", help="run without Meshcat")
    shown.add_argument("--html", metavar="PATH",
                       help="write a self-contained Meshcat replay (recorded by Meshcat: "
                            "not with --no-meshcat)")
    parser.add_argument("--keep-open", action="store_true",
                        help="after the run keep the Meshcat page open with the run's "
                             "replay loaded, until Ctrl-C (not with --no-meshcat)")
    parser.add_argument("--wait-for-page", action="store_true",
                        help="start the run once a browser has the Meshcat page open "
                             "(not with --no-meshcat)")
    parser.add_argument("--metrics-json", metavar="PATH", help="write the metrics as JSON")
    parser.add_argument("--plot", metavar="PATH", help="write a PNG of the main signals, and the experiment's figures "
                             "(those of its paper counterpart) beside it as "
                             "PATH_experiment.png")
    parser.add_argument("--log", metavar="PATH", help="write the logged signals (.npz)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scenario field, e.g. --set terrain.slope_deg=16 "
                             "(fields: diagrams/FIELDS.md)")
    parser.add_argument("--realtime", type=number(float, low=0), default=0.0, metavar="R",
                        help="target real-time rate (0: as fast as possible)")


def main(args) -> int:
    scenario, path = load_scenario_arg(args.scenario, args.set)
    for option, wanted in (("--keep-open", args.keep_open),
                           ("--wait-for-page", args.wait_for_page)):
        if wanted and args.no_meshcat:
            raise UsageError(f"{option} is about the Meshcat page: not with --no-meshcat")
    meshcat = None
    if not args.no_meshcat:
        meshcat = Meshcat()
        print(f"Meshcat: {meshcat.web_url()}", flush=True)
        if args.wait_for_page:
            wait_for_page(meshcat)
    result = scenario_run.run(scenario=scenario, meshcat=meshcat, duration=args.duration,
                 realtime_rate=args.realtime, html_path=args.html,
                 record=args.keep_open)
    m = result.metrics
    if m["fell"]:
        print(f"The robot FELL at t = {m['fell_time_s']:.2f} s; the run stopped there.")
    for t, before, after, reason in result.fsm_transitions:
        print(f"  t = {t:6.3f} s  skill {before} -> {after}  ({reason})")
    print()
    print(format_metrics(m, path.stem if path.parent.resolve() == DIAGRAMS else "",
                         shortened=args.duration is not None
                         and args.duration < scenario.duration - 1e-9))
    if args.metrics_json:
        with open(args.metrics_json, "w") as f:
            json.dump(m, f, indent=2)
    if args.log:
        np.savez(args.log, t=result.times, torques=result.torques,
                 **{name: result.signals[k] for k, name in enumerate(SIGNALS)})
    experiment_plot = None
    if args.plot:
        plot_run(result, scenario, args.plot)
        experiment_plot = experiment_plot_path(args.plot)
        plot_experiment(result, scenario, experiment_plot)
    written = format_files({"metrics": args.metrics_json, "replay": args.html,
                            "plot": args.plot, "experiment plot": experiment_plot,
                            "log": args.log})
    if written:
        print(written, flush=True)
    if args.keep_open:
        keep_open(meshcat)
    return 0


def wait_for_page(meshcat):
    """Returns once a browser is connected to the Meshcat page."""
    print(f"waiting for a browser at {meshcat.web_url()} ...", flush=True)
    while meshcat.GetNumActiveConnections() == 0:
        time.sleep(0.1)


def keep_open(meshcat):
    """Keeps the process, and so the Meshcat page with the replay, until Ctrl-C."""
    print(f"Meshcat keeps the run's replay at {meshcat.web_url()} until Ctrl-C",
          flush=True)
    try:
        while True:
            time.sleep(0.2)
    except KeyboardInterrupt:
        print("stopped", flush=True)
