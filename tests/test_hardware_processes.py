"""The hardware rehearsal across processes: `dreamer-drake robot-sim` and
`dreamer-drake controller` (and `link-status`, and the lossy relay), each started by
the test inside a network namespace it creates (loopback up, multicast on, a route for
224.0.0.0/4 to lo), over udpm://239.255.76.67:7667?ttl=0: no packet leaves it.

Scenario: balance on flat ground with a 30 N push at 1 s, the estimator in the loop,
controller period 5 ms (the paper's 200 Hz: at 1 kHz the Python controller's tick,
0.5-1 ms, plus the estimator's leaves no time on this 2-core machine).

  nominal   10 s: the robot does not fall; the status -> command latency (median,
            p99) and the real-time rates are measured and printed; the metrics are
            within the stated tolerance of the same scenario run in one process
            (scenario/run.py); link-status sees both streams; when the robot-sim
            stops first, the controller's watchdog trips and it sends MODE_DAMP.
  lossy     10% of the statuses dropped, one with a NaN and one with a missing joint
            (a relay between the two): the run completes, the two are rejected and
            counted by reason, no command has a NaN (the robot rejected none). The
            controller's inbox delivers the status each tick asks for, the newest at
            or before its time; the relay holds the statuses after a corrupted one
            back for 40 ms, so that one is delivered even when it comes after its
            tick, and the controller's watchdog is 60 ms here to ride over that.
  kill      the controller is killed (SIGKILL) mid-run: the robot-sim goes to joint
            damping within its watchdog time (50 ms) plus one plant period (1 ms) of
            the last valid command, then off after 2 s, and it does not fall.

The processes run as fast as this machine lets them (target: real time); the
controller follows the robot's clock (--clock status), so a robot-sim slower than real
time is rehearsed consistently; the rates achieved are printed with the results.
"""

import json
import math
import os
import re
import shutil
import subprocess
import sys
import time
import uuid
from contextlib import contextmanager

import numpy as np
import pytest
from pathlib import Path

pytestmark = pytest.mark.slow

URL = "udpm://239.255.76.67:7667?ttl=0"
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BALANCE_PUSH = (Path(__file__).resolve().parents[1] / "diagrams" / "balance_push.yaml").read_text()
ROBOT_WATCHDOG = 0.050
PLANT_PERIOD = 0.001
# Metrics of the cross-process run against the in-process run of the same scenario:
# the link adds a variable delay (a command reaches the plant 1-3 plant steps after
# its tick instead of exactly 1, more on a slow machine), which changes the response
# to the push a little. (It failed twice in CI before the StatusInbox: the estimator
# skipped half the samples of its start-up calibration, CoM rms 7.2 mm against 2.2.)
COM_MAX_TOL = (0.3, 0.002)  # relative, absolute (m)
COM_RMS_TOL = (0.3, 0.002)
TILT_MAX_TOL_DEG = 0.15


def _run(*args, check=True):
    return subprocess.run(list(args), check=check, capture_output=True, text=True)


@contextmanager
def netns():
    if shutil.which("ip") is None:
        pytest.fail("needs iproute2's `ip` for the network namespace (.ci/run installs it)")
    name = "ddtest" + uuid.uuid4().hex[:8]
    r = _run("ip", "netns", "add", name, check=False)
    if r.returncode != 0:
        pytest.fail(f"cannot create a network namespace (needs root): {r.stderr.strip()}")
    try:
        _run("ip", "-n", name, "link", "set", "lo", "up")
        _run("ip", "-n", name, "link", "set", "lo", "multicast", "on")
        _run("ip", "-n", name, "route", "add", "224.0.0.0/4", "dev", "lo")
        yield name
    finally:
        _run("ip", "netns", "del", name, check=False)


class Proc:
    def __init__(self, ns, tmp, name, args):
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
                   PYTHONUNBUFFERED="1")
        self.name = name
        self.out_path = tmp / f"{name}.out"
        self.err_path = tmp / f"{name}.err"
        self.p = subprocess.Popen(["ip", "netns", "exec", ns, sys.executable, *args],
                                  cwd=REPO, env=env, stdout=open(self.out_path, "w"),
                                  stderr=open(self.err_path, "w"))

    def wait(self, timeout):
        try:
            return self.p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.p.kill()
            self.p.wait()
            pytest.fail(f"{self.name} did not finish in {timeout} s:\n{self.err()[-3000:]}")

    def err(self):
        return self.err_path.read_text()

    def stop(self):
        if self.p.poll() is None:
            self.p.terminate()
            try:
                self.p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()


def cli(*args):
    return ["-m", "dreamer_drake.cli", *args]


def _scenario(tmp):
    path = tmp / "balance_push.yaml"
    path.write_text(BALANCE_PUSH)
    return path


def _wait_robot_time(robot, t_min, timeout):
    """Waits until robot-sim's status line reports simulated time >= t_min."""
    deadline = time.time() + timeout
    pattern = re.compile(r"\[robot-sim\] t = +([0-9.]+) s  motors")
    while time.time() < deadline:
        times = [float(m) for m in pattern.findall(robot.err())]
        if times and times[-1] >= t_min:
            return times[-1]
        if robot.p.poll() is not None:
            pytest.fail(f"robot-sim ended early:\n{robot.err()[-3000:]}")
        time.sleep(0.1)
    pytest.fail(f"robot-sim did not reach t = {t_min} s in {timeout} s:\n{robot.err()[-2000:]}")


@pytest.fixture(scope="module")
def nominal(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("nominal")
    scenario = _scenario(tmp)
    with netns() as ns:
        robot = Proc(ns, tmp, "robot", cli(
            "robot-sim", "--scenario", str(scenario), "--lcm-url", URL, "--no-meshcat",
            "--duration", "10", "--quiet", "--metrics-json", str(tmp / "robot.json"),
            "--log", str(tmp / "robot.npz")))
        ctrl = Proc(ns, tmp, "controller", cli(
            "controller", "--scenario", str(scenario), "--lcm-url", URL, "--duration", "10.3",
            "--quiet", "--metrics-json", str(tmp / "controller.json")))
        monitor = Proc(ns, tmp, "monitor", cli(
            "link-status", "--lcm-url", URL, "--duration", "600", "--interval", "1", "--json"))
        try:
            assert robot.wait(240) == 0, robot.err()[-3000:]
            assert ctrl.wait(60) == 0, ctrl.err()[-3000:]
            # The monitor listens for the whole run, however slow this machine is
            # (it failed CI when its wall-clock duration, 25 s, ended before a run
            # at x0.18); one more interval so that it reports the last statuses.
            time.sleep(1.5)
        finally:
            monitor.stop()
            robot.stop()
            ctrl.stop()
    reports = [json.loads(line) for line in monitor.out_path.read_text().splitlines()
               if line.startswith("{")]
    return dict(robot=json.loads((tmp / "robot.json").read_text()),
                controller=json.loads((tmp / "controller.json").read_text()),
                monitor=reports, log=dict(np.load(tmp / "robot.npz")), scenario=scenario)


def test_nominal_balance_for_10_s(nominal):
    r, c = nominal["robot"], nominal["controller"]
    print(f"\nrobot-sim: real-time rate {r['loop_realtime_rate']:.2f}, tick median "
          f"{r['loop_tick_time_median_us']:.0f} us p99 {r['loop_tick_time_p99_us']:.0f} us, "
          f"{r['loop_slips']} slips")
    print(f"controller: real-time rate {c['loop_realtime_rate']:.2f}, overruns "
          f"{c['overruns']} of {c['commands']} ticks, ticks without a fresh status "
          f"{c['loop_deadline_ticks']}")
    print(f"status -> command latency (controller: status arrival -> command sent): "
          f"median {c['latency_median_us']:.0f} us, p99 {c['latency_p99_us']:.0f} us")
    print(f"round trip (robot: status sent -> command received): median "
          f"{r['roundtrip_latency_median_us']:.0f} us, p99 {r['roundtrip_latency_p99_us']:.0f} us")
    assert not r["fell"], r
    assert r["sim_time_s"] >= 10.0 - 1e-6
    assert r["loop_stopped_by"] == "duration"
    for key in ("latency_median_us", "latency_p99_us"):
        assert c[key] is not None and 0 < c[key] < 1e6, (key, c[key])
    assert c["latency_count"] > 1000  # ~2000 commands answered a known status
    assert 0 < r["roundtrip_latency_median_us"] <= r["roundtrip_latency_p99_us"]
    assert c["rejected_messages"] == 0
    # The robot rejects none of the controller's commands, except (on a machine so
    # loaded that the controller's watchdog trips while the controller is preempted
    # holding the command gate's lock) one that went out after the watchdog's DAMP
    # numbered past it, an old sequence: at most one per such trip.
    rejected = r["commands_rejected_by_reason"]
    print(f"robot rejected {rejected}; controller's wall watchdog: {c['wall_watchdog_trips']} "
          f"trips, {c['watchdog_lock_timeouts']} without the gate's lock")
    assert set(rejected) <= {"old_sequence"}, rejected
    assert rejected.get("old_sequence", 0) <= c["watchdog_lock_timeouts"], rejected
    # The robot ran on the controller's commands the whole 10 s. A watchdog trips
    # when this (shared, 2-core) machine stalls a process longer than its timeout
    # (20 ms controller side, 50 ms robot side; none on an idle machine, up to ~10
    # in 10 s measured at a load average of 12): each trip is printed and must have
    # recovered at once.
    tr = r["mode_transitions"]
    assert tr[0][1:3] == ["waiting", "run"]
    # (The controller's watchdog is on the wall clock: on a machine so loaded that
    # robot-sim leaves more than 20 ms between statuses, it trips on each such gap and
    # the robot damps for a moment: measured 2166 trips in this run at real-time x0.07.)
    early = [t for t in tr[1:] if t[0] < c["last_valid_status_time_s"] - 0.1]
    print(f"robot mode changes during the run: {len(early)}")
    for k, a in enumerate(early):
        if a[1] == "run":  # left RUN: back to RUN within 0.5 s (or the run ended)
            back = [b for b in tr[k + 2:] if b[2] == "run"]
            assert (back and back[0][0] - a[0] < 0.5) or \
                a[0] > c["last_valid_status_time_s"] - 0.6, (a, tr)
    trips = [t for t in c["trip_times_s"] if t < c["last_valid_status_time_s"]]
    print(f"controller watchdog trips during the run: {len(trips)}")
    assert len(c["recover_times_s"]) == len(trips)
    for t_trip, t_back in zip(trips, c["recover_times_s"]):
        assert 0 < t_back - t_trip < 0.5
    assert r["commands_valid"] >= 0.9 * 10.0 / 0.005
    assert c["fsm_transitions"] and c["fsm_transitions"][0][2] == "balance"
    # Every status reaches the controller's estimator in order (StatusInbox): on the
    # loopback nothing is lost, so a status is missed only when it came after the
    # tick that needed it had gone ahead without it (a deadline tick). Measured at
    # real-time x0.36 (a CPU hog beside the test): 172 missed, 350 deadline ticks of
    # 10300; with the newest-only DrakeLcm subscription it was 5306 missed.
    print(f"statuses: {c['statuses_valid']} valid, {c['statuses_missed']} missed, "
          f"{c['loop_deadline_ticks']} deadline ticks, {c['statuses_skipped_for_lag']} "
          f"skipped for the 50 ms lag bound")
    assert c["statuses_undecodable"] == 0
    # (or, after a stall of the controller longer than the robot's patience, passed
    # over for the lag bound)
    assert c["statuses_missed"] <= c["loop_deadline_ticks"] + c["statuses_skipped_for_lag"], c


def test_controller_watchdog_when_the_robot_stops(nominal):
    # The robot-sim ends at t = 10 s, the controller runs to 10.3 s: no status for more
    # than 20 ms -> a trip, reported, and MODE_DAMP commands.
    c = nominal["controller"]
    last = c["last_valid_status_time_s"]
    final = [t for t in c["trip_times_s"] if t > last]
    assert len(final) == 1 and c["final_link_state"] == "stale", c["trip_times_s"]
    # In the controller's clock: the first decoder tick more than 20 ms after the
    # last valid status.
    assert 0.020 < final[0] - last <= 0.020 + 0.001 + 1e-9, (final, last)
    assert c["damp_commands"] > 0


def test_metrics_match_the_in_process_run(nominal):
    from dreamer_drake.hardware.realtime import limit_blas_threads
    from dreamer_drake.scenario.run import run
    from dreamer_drake.scenario.scenario import load_scenario
    limit_blas_threads(1)
    direct = run(scenario=load_scenario(nominal["scenario"]), progress=False).metrics
    r = nominal["robot"]
    print(f"\ncom_error_max_m: in process {direct['com_error_max_m']:.4f}, across "
          f"processes {r['com_error_max_m']:.4f}; com_error_rms_m "
          f"{direct['com_error_rms_m']:.4f} / {r['com_error_rms_m']:.4f}; tilt_max_deg "
          f"{direct['tilt_max_deg']:.3f} / {r['tilt_max_deg']:.3f}")
    assert r["fell"] == direct["fell"] is False
    for key, (rel, ab) in (("com_error_max_m", COM_MAX_TOL), ("com_error_rms_m", COM_RMS_TOL)):
        assert abs(r[key] - direct[key]) <= rel * direct[key] + ab, (key, r[key], direct[key])
    assert abs(r["tilt_max_deg"] - direct["tilt_max_deg"]) <= TILT_MAX_TOL_DEG


def test_link_status_monitor(nominal):
    reports = [m for m in nominal["monitor"] if m["link"] == "up" and m["command_mode"] == "run"]
    assert reports, nominal["monitor"]
    rates = [m["status_rate_hz"] for m in reports]
    print(f"\nlink-status: status {min(rates):.0f}-{max(rates):.0f} Hz, command "
          f"{min(m['command_rate_hz'] for m in reports):.0f}-"
          f"{max(m['command_rate_hz'] for m in reports):.0f} Hz, latency median "
          f"{np.median([m['latency_median_us'] for m in reports if m['latency_median_us']]):.0f} us")
    rate = nominal["robot"]["loop_realtime_rate"]
    whole = reports[1:-1]  # whole intervals of the run
    assert len(whole) >= 3
    # 1000 statuses and 200 commands per second of robot time.
    assert np.median([m["status_rate_hz"] for m in whole]) > 0.7 * 1000 * rate
    assert np.median([m["command_rate_hz"] for m in whole]) > 0.7 * 200 * rate
    for m in whole:  # both streams flowed in every interval
        assert m["status_rate_hz"] > 0 and m["command_rate_hz"] > 0
        assert m["latency_median_us"] is not None
    assert np.mean([m["robot_mode"] == "run" and m["robot_watchdog"] == "ok"
                    for m in whole]) >= 0.75
    # It heard (nearly) every status the robot published: the loopback loses none,
    # a listener that falls behind can lose a few from its socket buffer.
    published = nominal["robot"]["statuses_published"]
    heard = max(m["status_total"] for m in nominal["monitor"])
    print(f"statuses heard by link-status: {heard} of {published} published")
    assert 0.9 * published <= heard <= published, (heard, published)


@pytest.fixture(scope="module")
def lossy(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("lossy")
    scenario = _scenario(tmp)
    with netns() as ns:
        relay = Proc(ns, tmp, "relay", ["-m", "dreamer_drake.hardware.faults", "--lcm-url", URL,
                                        "--from", "DREAMER_STATUS_RAW", "--to", "DREAMER_STATUS",
                                        "--drop", "0.1", "--nan-at", "1500",
                                        "--missing-joint-at", "2500", "--seed", "3",
                                        "--hold-ms", "40",
                                        "--stats-json", str(tmp / "relay.json")])
        robot = Proc(ns, tmp, "robot", cli(
            "robot-sim", "--scenario", str(scenario), "--lcm-url", URL, "--no-meshcat",
            "--duration", "5", "--quiet", "--status-channel", "DREAMER_STATUS_RAW",
            "--metrics-json", str(tmp / "robot.json"), "--log", str(tmp / "robot.npz")))
        ctrl = Proc(ns, tmp, "controller", cli(
            "controller", "--scenario", str(scenario), "--lcm-url", URL, "--duration", "5",
            "--watchdog-ms", "60", "--quiet", "--metrics-json", str(tmp / "controller.json")))
        try:
            assert robot.wait(180) == 0, robot.err()[-3000:]
            assert ctrl.wait(60) == 0, ctrl.err()[-3000:]
        finally:
            relay.stop()
            robot.stop()
            ctrl.stop()
    return dict(robot=json.loads((tmp / "robot.json").read_text()),
                controller=json.loads((tmp / "controller.json").read_text()),
                relay=json.loads((tmp / "relay.json").read_text()),
                log=dict(np.load(tmp / "robot.npz")))


def test_lossy_link(lossy):
    r, c, relay = lossy["robot"], lossy["controller"], lossy["relay"]
    print(f"\nrelay: {relay}; controller: {c['statuses_valid']} valid, "
          f"{c['statuses_missed']} missed, rejected {c['rejected_by_reason']}; "
          f"real-time rate {r['loop_realtime_rate']:.2f}")
    assert r["sim_time_s"] >= 5.0 - 1e-6 and not r["fell"]
    assert relay["nan"] == 1 and relay["missing_joint"] == 1
    assert 0.07 < relay["dropped"] / (relay["received"] - relay["held"]) < 0.13
    # Both corrupted statuses reach a tick and are rejected, once each, and nothing
    # else is. (Before the StatusInbox, with the newest-only subscriber, a corrupted
    # status that a good one overtook was never decoded: this checked "at least one".)
    rejected = c["rejected_by_reason"]
    assert rejected == {"nonfinite": 1, "missing_name": 1}, rejected
    assert c["rejected_messages"] == sum(rejected.values())
    assert c["statuses_missed"] >= 0.5 * relay["dropped"]
    # No NaN went out: the robot rejected no command, applied finite torques only.
    assert r["commands_rejected"] == 0 and r["commands_valid"] >= 0.9 * 5.0 / 0.005
    assert np.all(np.isfinite(lossy["log"]["torques"]))
    # The drops alone do not trip a watchdog (a loaded machine's stalls may: then
    # they recovered).
    trips = [t for t in c["trip_times_s"] if t < c["last_valid_status_time_s"]]
    assert len(c["recover_times_s"]) == len(trips) <= 3, c
    assert r["motor_mode"] in ("run", "damp", "watchdog_damp")


@pytest.fixture(scope="module")
def killed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("kill")
    scenario = _scenario(tmp)
    with netns() as ns:
        robot = Proc(ns, tmp, "robot", cli(
            "robot-sim", "--scenario", str(scenario), "--lcm-url", URL, "--no-meshcat",
            "--duration", "6", "--metrics-json", str(tmp / "robot.json")))
        ctrl = Proc(ns, tmp, "controller", cli(
            "controller", "--scenario", str(scenario), "--lcm-url", URL, "--duration", "60",
            "--quiet"))
        try:
            t_kill = _wait_robot_time(robot, 2.0, timeout=120)
            ctrl.p.kill()
            ctrl.p.wait()
            assert robot.wait(120) == 0, robot.err()[-3000:]
        finally:
            robot.stop()
            ctrl.stop()
    return dict(robot=json.loads((tmp / "robot.json").read_text()), t_kill=t_kill,
                err=robot.err())


def test_killed_controller_robot_damps(killed):
    r = killed["robot"]
    tr = r["mode_transitions"]
    print(f"\nkilled the controller at robot t ~ {killed['t_kill']:.2f} s; transitions {tr}")
    assert tr[0][1:3] == ["waiting", "run"]
    assert [t[1:3] for t in tr[-2:]] == [["run", "watchdog_damp"],
                                        ["watchdog_damp", "watchdog_off"]], tr
    # Before the kill this loaded machine may stall the controller for longer than a
    # watchdog time; each such trip must have recovered.
    for a, b in zip(tr[1:-2:2], tr[2:-2:2]):
        assert (a[1], b[2]) == ("run", "run") and a[2] == b[1], tr
    t_damp, t_off = tr[-2][0], tr[-1][0]
    t_last = r["last_valid_command_time_s"]
    assert t_last >= killed["t_kill"] - 1.0
    assert ROBOT_WATCHDOG < t_damp - t_last <= ROBOT_WATCHDOG + PLANT_PERIOD + 1e-9
    assert abs(t_off - t_damp - 2.0) <= PLANT_PERIOD + 1e-9
    assert "watchdog_damp" in killed["err"]  # reported as it happened
    # Damping, then motors off: the torso and arm sag, the base stays upright.
    assert not r["fell"] and r["sim_time_s"] >= 6.0 - 1e-6
    print(f"after the kill: tilt max {r['tilt_max_deg']:.2f} deg, CoM error max "
          f"{r['com_error_max_m']:.3f} m")
