"""`dreamer-drake controller` against a hostile robot (hardware/adversary.py), both
processes inside a network namespace the test creates (as test_hardware_processes.py):
valid statuses, then forged ones (stamped +1000 s, a sequence 10^9 ahead), each
malformed form and a flood of 10,000 random packets in 1 s beside the valid stream,
valid statuses again, then none. Asserted: the controller keeps running and exits
with 0 and its metrics on SIGTERM; no command carries a non-finite torque; every
fault is counted by reason; it runs (RUN) again once the attack is over; the first
DAMP goes out on the wire at most the watchdog (20 ms) plus one command period (5 ms)
after the last status (printed)."""

import json
import signal
import time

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
    assert rep["commands"]["valid"]["run"] > 0 and rep["commands"]["recover"]["run"] > 0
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
