"""The hardware link's timing, measured on a rehearsal: robot-sim and controller as two
processes in a network namespace made for the purpose (needs root and iproute2; no
packet leaves it), the balance scenario with a push, at several controller periods.

    python -m dreamer_drake.benchmarks.link [--periods 0.001 0.002 0.005]
        [--duration 5] [--json PATH]

Per period: the controller's status-to-command latency (a status's arrival to the
command computed from it going out: median, p99), the tick start jitter (lateness
after the tick was due: median, p99), overruns (commands later than one controller
period after their due time), ticks that did not get their status, watchdog trips,
the robot's round trip (status sent to command received) and the real-time rates of
both processes. `run_link_benchmark` returns the same as a list of dicts.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import uuid
from pathlib import Path

URL = "udpm://239.255.76.67:7667?ttl=0"
# The rehearsal scenario (diagrams/balance_push.yaml).
BALANCE_PUSH_YAML = (Path(__file__).resolve().parents[2] / "diagrams" / "balance_push.yaml").read_text()


def _ip(*args):
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


def rehearse(scenario_path, *, controller_period, duration, python=sys.executable,
             workdir=None, robot_args=(), controller_args=()):
    """Runs robot-sim and controller in a fresh network namespace; returns their
    --metrics-json dicts (robot, controller)."""
    workdir = Path(workdir or tempfile.mkdtemp(prefix="dreamer_link_"))
    ns = "ddbench" + uuid.uuid4().hex[:8]
    _ip("netns", "add", ns)
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    try:
        _ip("-n", ns, "link", "set", "lo", "up")
        _ip("-n", ns, "link", "set", "lo", "multicast", "on")
        _ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", "lo")
        common = ["--scenario", str(scenario_path), "--lcm-url", URL, "--quiet",
                  "--set", f"controller_period={controller_period}"]
        pre = ["ip", "netns", "exec", ns, python, "-m", "dreamer_drake.cli"]
        robot = subprocess.Popen(
            pre + ["robot-sim", *common, "--no-meshcat", "--duration", str(duration),
                   "--metrics-json", str(workdir / "robot.json"), *robot_args],
            env=env, stdout=subprocess.DEVNULL, stderr=open(workdir / "robot.err", "w"))
        ctrl = subprocess.Popen(
            pre + ["controller", *common, "--duration", str(duration),
                   "--metrics-json", str(workdir / "controller.json"), *controller_args],
            env=env, stdout=subprocess.DEVNULL, stderr=open(workdir / "controller.err", "w"))
        robot.wait(timeout=60 + 20 * duration)
        ctrl.wait(timeout=60)
        if robot.returncode or ctrl.returncode:
            raise RuntimeError(f"rehearsal failed (robot-sim {robot.returncode}, controller "
                               f"{ctrl.returncode}); see {workdir}")
    finally:
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)
    return (json.loads((workdir / "robot.json").read_text()),
            json.loads((workdir / "controller.json").read_text()))


def run_link_benchmark(periods=(0.001, 0.002, 0.005), duration=5.0, scenario_path=None):
    rows = []
    with tempfile.TemporaryDirectory(prefix="dreamer_link_") as tmp:
        if scenario_path is None:
            scenario_path = Path(tmp) / "balance_push.yaml"
            scenario_path.write_text(BALANCE_PUSH_YAML)
        for period in periods:
            work = Path(tmp) / f"p{period}"
            work.mkdir()
            r, c = rehearse(scenario_path, controller_period=period, duration=duration,
                            workdir=work)
            rows.append({
                "controller_period_s": period, "rate_hz": 1.0 / period,
                "latency_median_us": c["latency_median_us"],
                "latency_p99_us": c["latency_p99_us"],
                "jitter_median_us": c["loop_start_lateness_median_us"],
                "jitter_p99_us": c["loop_start_lateness_p99_us"],
                "overruns": c["overruns"], "commands": c["commands"],
                "ticks_without_status": c["loop_deadline_ticks"],
                "controller_tick_median_us": c["loop_tick_time_median_us"],
                "controller_watchdog_trips": sum(
                    1 for t in c["trip_times_s"]
                    if c["last_valid_status_time_s"] is None
                    or t < c["last_valid_status_time_s"]),
                "robot_watchdog_trips": sum(1 for tr in r["mode_transitions"]
                                            if tr[2] == "watchdog_damp"
                                            and tr[0] < duration - 0.1),
                "roundtrip_median_us": r["roundtrip_latency_median_us"],
                "roundtrip_p99_us": r["roundtrip_latency_p99_us"],
                "controller_realtime_rate": c["loop_realtime_rate"],
                "robot_realtime_rate": r["loop_realtime_rate"],
                "robot_tick_median_us": r["loop_tick_time_median_us"],
                "fell": r["fell"],
            })
    return rows


def format_rows(rows) -> str:
    def f(v, fmt=".0f"):
        return "-" if v is None else format(v, fmt)
    head = (f"{'rate':>6} {'latency med/p99 us':>19} {'jitter med/p99 us':>18} "
            f"{'overruns':>10} {'no status':>9} {'trips c/r':>9} {'round trip med/p99':>19} "
            f"{'rt rate c/r':>11} fell")
    lines = [head]
    for r in rows:
        lines.append(
            f"{r['rate_hz']:5.0f}  {f(r['latency_median_us']):>9}/{f(r['latency_p99_us']):<9} "
            f"{f(r['jitter_median_us']):>8}/{f(r['jitter_p99_us']):<9} "
            f"{r['overruns']:>4}/{r['commands']:<5} {r['ticks_without_status']:>9} "
            f"{r['controller_watchdog_trips']:>4}/{r['robot_watchdog_trips']:<4} "
            f"{f(r['roundtrip_median_us']):>9}/{f(r['roundtrip_p99_us']):<9} "
            f"{f(r['controller_realtime_rate'], '.2f'):>5}/{f(r['robot_realtime_rate'], '.2f'):<5} "
            f"{r['fell']}")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m dreamer_drake.benchmarks.link",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--periods", type=float, nargs="+", default=[0.001, 0.002, 0.005])
    p.add_argument("--duration", type=float, default=5.0)
    p.add_argument("--scenario", default=None)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    rows = run_link_benchmark(args.periods, args.duration, args.scenario)
    print(format_rows(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
