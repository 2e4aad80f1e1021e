"""`dreamer-drake simulate SCENARIO.yaml`: runs a scenario, prints its metrics."""

import json
import sys

import numpy as np

from dreamer_drake.cli import UsageError


def add_arguments(parser):
    parser.add_argument("scenario", help="scenario YAML file (see diagrams/README.md)")
    parser.add_argument("--duration", type=float, help="simulated time (s), overrides the file")
    parser.add_argument("--no-meshcat", action="store_true", help="run without Meshcat")
    parser.add_argument("--metrics-json", metavar="PATH", help="write the metrics as JSON")
    parser.add_argument("--html", metavar="PATH", help="write a self-contained Meshcat replay")
    parser.add_argument("--plot", metavar="PATH", help="write a PNG of the main signals")
    parser.add_argument("--log", metavar="PATH", help="write the logged signals (.npz)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scenario field, e.g. --set terrain.slope_deg=16")
    parser.add_argument("--realtime", type=float, default=0.0,
                        help="target real-time rate (0: as fast as possible)")


def main(args) -> int:
    from dreamer_drake.scenario.run import make_skills, run
    from dreamer_drake.scenario.scenario import apply_overrides, load_scenario
    try:
        scenario = load_scenario(args.scenario)
        if args.set:
            scenario = apply_overrides(scenario, args.set)
    except (ValueError, FileNotFoundError) as e:
        raise UsageError(str(e)) from None
    try:
        # The skills (initial_skill, start_skill events, skills: section) are checked
        # when the diagram is built; check them here, before anything runs.
        make_skills(scenario)
    except (ValueError, KeyError) as e:
        raise UsageError(f"{args.scenario}: {e}") from None
    if args.duration is not None and not args.duration > 0:
        raise UsageError(f"--duration: must be > 0 s, got {args.duration}")
    if args.html and args.no_meshcat:
        # The replay is Meshcat's recording: without Meshcat no file would be written.
        raise UsageError("--html: the replay is recorded by Meshcat; drop --no-meshcat")
    meshcat = None
    if not args.no_meshcat:
        from pydrake.geometry import Meshcat
        meshcat = Meshcat()
        print(f"Meshcat: {meshcat.web_url()}", flush=True)
    result = run(scenario=scenario, meshcat=meshcat, duration=args.duration,
                 realtime_rate=args.realtime, html_path=args.html)
    m = result.metrics
    if m["fell"]:
        print(f"The robot FELL at t = {m['fell_time_s']:.2f} s; the run stopped there.")
    for t, before, after, reason in result.fsm_transitions:
        print(f"  t = {t:6.3f} s  skill {before} -> {after}  ({reason})")
    print(json.dumps(m, indent=2))
    if args.metrics_json:
        with open(args.metrics_json, "w") as f:
            json.dump(m, f, indent=2)
    if args.log:
        from dreamer_drake.scenario.metrics_probe import SIGNALS
        np.savez(args.log, t=result.times, torques=result.torques,
                 **{name: result.signals[k] for k, name in enumerate(SIGNALS)})
    if args.plot:
        from dreamer_drake.scenario.plots import plot_run
        plot_run(result, scenario, args.plot)
    return 0
