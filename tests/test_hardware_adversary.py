"""Both ends against a hostile other side, all processes inside a network namespace
the test creates (as test_hardware_processes.py).

`dreamer-drake controller` against a hostile robot (hardware/adversary.py), both
processes inside a network namespace the test creates (as test_hardware_processes.py):
valid statuses, then forged ones (stamped +1000 s, a sequence 10^9 ahead), each
malformed form and a flood of 10,000 random packets in 1 s beside the valid stream,
valid statuses again, then none. Asserted: the controller keeps running and exits
with 0 and its metrics on SIGTERM; no command carries a non-finite torque; every
fault is counted by reason; it runs (RUN) again once the attack is over; the first
DAMP goes out on the wire at most the watchdog (20 ms) plus one command period (5 ms)
after the last status (printed).

`dreamer-drake robot-sim` driven by the real controller, with a shared link key,
against a hostile second controller (adversary.py --play controller): a second
session at 1 kHz, a sequence hijack with a MAC it cannot make, 1e6 N m and NaN
commands signed with the key under the real session (a broken controller), a flood of
10,000 random packets in 1 s. Asserted: robot-sim keeps running and exits with 0 and
its metrics; each of them is rejected and counted by reason (unauthenticated,
foreign_session, over_limit, nonfinite, bad_fingerprint / malformed); the second
source alarm is raised in its statuses and its output; no torque applied is
non-finite or over its motor's limit; RUN again, the alarm gone, after the attack."""

import json
import os
import signal
import time

import numpy as np
import pytest

from test_hardware_processes import URL, Proc, _scenario, cli, netns

pytestmark = pytest.mark.slow

def _wait_for(proc, text, timeout):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if text in proc.err():
            return
        if proc.p.poll() is not None:
            pytest.fail(f"{proc.name} ended early:\n{proc.err()[-3000:]}")
        time.sleep(0.05)
    pytest.fail(f"{proc.name}: no '{text}' in {timeout} s:\n{proc.err()[-2000:]}")


@pytest.fixture(scope="module")
def attacked(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("adversary")
    scenario = _scenario(tmp)
    with netns() as ns:
        ctrl = Proc(ns, tmp, "controller", cli(
            "controller", "--scenario", str(scenario), "--lcm-url", URL, "--duration", "0",
            "--quiet", "--metrics-json", str(tmp / "controller.json")))
        try:
            _wait_for(ctrl, "waiting for status", 120)
            probe = Proc(ns, tmp, "probe", ["-m", "dreamer_drake.hardware.adversary", "--probe",
                                            "--lcm-url", URL, "--report-json",
                                            str(tmp / "probe.json")])
            _wait_for(probe, "probe listening", 60)
            robot = Proc(ns, tmp, "adversary", [
                "-m", "dreamer_drake.hardware.adversary", "--lcm-url", URL,
                "--report-json", str(tmp / "adversary.json")])
            assert robot.wait(120) == 0, robot.err()[-3000:]
            assert ctrl.p.poll() is None, "the controller died:\n" + ctrl.err()[-3000:]
            ctrl.p.send_signal(signal.SIGTERM)
            rc = ctrl.wait(60)
            probe.p.send_signal(signal.SIGTERM)
            assert probe.wait(30) == 0, probe.err()[-2000:]
        finally:
            ctrl.stop()
            probe.stop()
    return dict(rc=rc, err=ctrl.err(), report=json.loads((tmp / "adversary.json").read_text()),
                probe=json.loads((tmp / "probe.json").read_text()),
                metrics=json.loads((tmp / "controller.json").read_text()))


def test_controller_survives_a_hostile_robot(attacked):
    m, rep = attacked["metrics"], attacked["report"]
    print(f"\nsent {rep['sent']}; commands by phase {rep['commands']}; controller rejected "
          f"{m['rejected_by_reason']}, {m['statuses_valid']} valid statuses, real-time "
          f"rate {m['loop_realtime_rate']:.2f}")
    assert attacked["rc"] == 0, attacked["err"][-3000:]
    assert "stopped by signal" in attacked["err"]
    rejected = m["rejected_by_reason"]
    sent = rep["sent"]
    # Forged stamps and sequences: each one rejected (none moved the clock).
    assert rejected.get("time_jump", 0) >= sent["forged_time"] == 100
    assert rejected.get("sequence_jump", 0) + rejected.get("time_jump", 0) \
        >= sent["forged_time"] + sent["forged_sequence"]
    # Malformed forms and the flood: every packet counted (a few random packets
    # that happen to carry the fingerprint are impossible: 2^-64).
    assert rejected.get("bad_fingerprint", 0) + rejected.get("malformed", 0) >= \
        sent["malformed"] + sent["flood"] - 50, rejected  # (the socket may drop some)
    assert m["rejected_messages"] == sum(rejected.values())
    for phase, counts in rep["commands"].items():
        assert counts["nonfinite"] == 0, (phase, counts)
    # Running before and after the attack; DAMP once the statuses stop.
    by_phase = rep["commands"]
    assert by_phase.get("valid", {}).get("run", 0) > 0, by_phase
    assert by_phase.get("recover", {}).get("run", 0) > 0, by_phase
    wire = attacked["probe"]["damp_after_last_status_ms"]
    assert wire is not None and rep["damp_after_last_status_ms"] is not None
    bound_ms = 1e3 * (m["watchdog_timeout_s"] + m["controller_period_s"])
    print(f"last status -> first DAMP on the wire: {wire:.1f} ms (bound {bound_ms:g} ms; "
          f"{rep['damp_after_last_status_ms']:.1f} ms on the hostile robot's clock) at "
          f"real-time rate {m['loop_realtime_rate']:.2f}; controller's wall watchdog: "
          f"{m['wall_watchdog_trips']} trips, longest "
          f"{m['wall_watchdog_trip_delay_max_ms']:.1f} ms")
    # The watchdog's bound, on the wire, however far behind the controller's ticks are.
    assert wire <= bound_ms
    assert m["wall_watchdog_failure"] == ""


KEY = "link-key-for-the-adversary-test-0123456789"


@pytest.fixture(scope="module")
def second_controller(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("second_controller")
    scenario = _scenario(tmp)
    saved = os.environ.get("DREAMER_LINK_KEY")
    os.environ["DREAMER_LINK_KEY"] = KEY  # the processes' environment
    try:
        with netns() as ns:
            robot = Proc(ns, tmp, "robot", cli(
                "robot-sim", "--scenario", str(scenario), "--lcm-url", URL, "--no-meshcat",
                "--duration", "60", "--quiet", "--metrics-json", str(tmp / "robot.json"),
                "--log", str(tmp / "robot.npz")))
            ctrl = Proc(ns, tmp, "controller", cli(
                "controller", "--scenario", str(scenario), "--lcm-url", URL, "--duration",
                "0", "--quiet", "--watchdog-ms", "60"))
            try:
                _wait_for(robot, "first command", 180)
                attacker = Proc(ns, tmp, "attacker", [
                    "-m", "dreamer_drake.hardware.adversary", "--play", "controller",
                    "--lcm-url", URL, "--report-json", str(tmp / "attacker.json")])
                assert attacker.wait(120) == 0, attacker.err()[-3000:]
                assert robot.p.poll() is None, "robot-sim died:\n" + robot.err()[-3000:]
                # The alarm holds for 1 s of the robot's time after the last foreign
                # packet (several seconds of wall time on a slow machine).
                _wait_for(robot, "second command source gone", 120)
                robot.p.send_signal(signal.SIGTERM)
                rc = robot.wait(60)
            finally:
                robot.stop()
                ctrl.stop()
    finally:
        if saved is None:
            del os.environ["DREAMER_LINK_KEY"]
        else:
            os.environ["DREAMER_LINK_KEY"] = saved
    return dict(rc=rc, err=robot.err(), ctrl_err=ctrl.err(),
                report=json.loads((tmp / "attacker.json").read_text()),
                metrics=json.loads((tmp / "robot.json").read_text()),
                log=dict(np.load(tmp / "robot.npz")))


def test_robot_survives_a_hostile_second_controller(second_controller):
    from dreamer_drake.model import ControlModel
    r, rep = second_controller["metrics"], second_controller["report"]
    sent, rejected = rep["sent"], r["commands_rejected_by_reason"]
    print(f"\nattacker sent {sent}; robot-sim rejected {rejected}, {r['commands_valid']} valid, "
          f"alarms {r['second_source_alarms']}, real-time rate {r['loop_realtime_rate']:.2f}; "
          f"statuses by phase {rep['statuses']}")
    assert second_controller["rc"] == 0, second_controller["err"][-3000:]
    assert "stopped by signal" in second_controller["err"]
    assert not r["fell"] and r["authenticated"] and rep["authenticated"]
    assert "link authenticated" in second_controller["ctrl_err"]
    assert rep["real_session"] == f"{int(r['controller_session']):x}"
    # Every attack counted by its reason (a few may be lost from a full socket buffer
    # when this machine stalls robot-sim: 95 %).
    # (With the key the MAC is checked first: the flood's random packets are
    # unauthenticated, as the hijack's.)
    assert rejected.get("foreign_session", 0) >= 0.95 * sent["second"] > 0
    assert rejected.get("unauthenticated", 0) >= 0.95 * (sent["hijack"] + sent["flood"])
    assert sent["hijack"] > 0 and sent["flood"] > 0
    # The s+1 forgeries that reach the robot before the real s+1 are rejected for
    # their content, the later ones for their sequence (old_sequence, or
    # time_backwards); either way none is applied (the torque log, below).
    assert rejected.get("over_limit", 0) > 0 and rejected.get("nonfinite", 0) > 0
    late = sum(rejected.get(k, 0) for k in ("old_sequence", "time_backwards"))
    assert rejected.get("over_limit", 0) + rejected.get("nonfinite", 0) + late >= \
        0.95 * (sent["huge"] + sent["nan"]), rejected
    assert r["commands_dropped_by_inbox"] == 0
    # The alarm: in the statuses from the attack on, reported, gone after it. (The
    # attacker, a busy Python process, may hear no status in a phase when this
    # machine is loaded: the phases are taken together.)
    after = [rep["statuses"].get(ph, {}) for ph in ("attack", "recover")]
    assert sum(d.get("second_source", 0) for d in after) > 0, rep["statuses"]
    assert r["second_source_alarms"] >= 1 and "SECOND COMMAND SOURCE" in \
        second_controller["err"]
    assert not r["second_source_now"]  # (gone: the fixture waited for it)
    # Never a non-finite or over-limit torque applied.
    tau = second_controller["log"]["torques"]
    limits = np.asarray(ControlModel().indices.effort_limits)
    assert np.all(np.isfinite(tau))
    assert np.all(np.abs(tau) <= limits[:, None] * (1 + 1e-9)), np.abs(tau).max(axis=1)
    # The real controller kept the motors: RUN before and after the attack, and at
    # the end (robot-sim's own record).
    assert rep["statuses"]["valid"]["run"] > 0, rep["statuses"]
    assert sum(d.get("run", 0) for d in after) > 0, rep["statuses"]
    assert r["motor_mode"] == "run", r["mode_transitions"]
