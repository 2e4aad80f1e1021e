"""The paper's experiments at full length: every scenario of the README's results
table run as its file says, its metrics written as JSON and its plots (the main
signals, the experiment's figure) as PNG, a summary printed. `dreamer-drake benchmark
--experiments DIR [--jobs N]`.

Each run is a separate process (the runs share nothing; N of them at a time), so the
wall times and real-time factors are those of one run with N - 1 others beside it:
compare them within one invocation."""

from concurrent.futures import ProcessPoolExecutor
import json
import multiprocessing
from pathlib import Path
import platform

from dreamer_drake.scenario.plots import plot_experiment, plot_run
from dreamer_drake.scenario.run import run
from dreamer_drake.scenario.scenario import load_scenario

DIAGRAMS = Path(__file__).resolve().parents[2] / "diagrams"
# The results table's scenarios, in its order.
EXPERIMENTS = ("hand_rectangle", "balance_tilt", "balance_tilt_no_com", "posture_stability",
               "posture_stability_projection", "slope_7deg", "slope_16deg", "slope_max",
               "upper_body_compliance")
# The metrics the summary prints per run (all are in the JSON).
SUMMARY = ("fell", "fell_time_s", "com_error_max_m", "hand_error_rms_m", "hand_error_max_m",
           "hand_base_error_max_m", "distance_climbed_m", "base_speed_max_mps",
           "wheel_slip_fraction", "posture_error_final_rad", "realtime_factor", "wall_time_s")


def run_experiment(name: str, outdir: str, duration=None) -> dict:
    """Runs diagrams/<name>.yaml (for `duration` s, default the file's), writes
    <outdir>/<name>.json, .png and _experiment.png; returns the metrics."""
    scenario = load_scenario(DIAGRAMS / f"{name}.yaml")
    result = run(scenario=scenario, duration=duration, progress=False)
    out = Path(outdir)
    metrics = dict(result.metrics, scenario=name, state_source=scenario.state_source,
                   fsm_transitions=[list(t) for t in result.fsm_transitions])
    with open(out / f"{name}.json", "w") as f:
        json.dump(metrics, f, indent=2)
    plot_run(result, scenario, out / f"{name}.png")
    plot_experiment(result, scenario, out / f"{name}_experiment.png")
    return metrics


def run_experiments(outdir, jobs: int = 1, names=EXPERIMENTS, duration=None) -> dict:
    """Runs `names` (duration: a shortened run, for a smoke test), returns the summary."""
    unknown = [n for n in names if not (DIAGRAMS / f"{n}.yaml").is_file()]
    if unknown:
        raise ValueError(f"no scenario file for {unknown} in {DIAGRAMS}")
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    # Spawned, not forked: the caller may have threads (Drake, BLAS), and a fork of a
    # multi-threaded process can deadlock.
    with ProcessPoolExecutor(max_workers=max(1, jobs),
                             mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {n: pool.submit(run_experiment, n, str(out), duration) for n in names}
        results = {n: f.result() for n, f in futures.items()}
    summary = {"machine": f"{platform.node()} {platform.machine()}, Python "
                          f"{platform.python_version()}", "jobs": jobs,
               "runs": {n: {k: m.get(k) for k in SUMMARY} for n, m in results.items()}}
    with open(out / "summary.json", "w") as f:
        json.dump(summary, f, indent=2)
    _print(summary)
    return summary


def _fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "FELL" if value else "no"
    return f"{value:.4g}"


def _print(summary):
    print(f"machine: {summary['machine']}, {summary['jobs']} run(s) at a time")
    print("scenario".ljust(30) + " ".join(k[:12].rjust(12) for k in SUMMARY))
    for name, row in summary["runs"].items():
        print(name.ljust(30) + " ".join(_fmt(row[k]).rjust(12) for k in SUMMARY))
