"""SIGTERM and SIGINT at random moments end `dreamer-drake controller` and
`dreamer-drake robot-sim` cleanly: 20 trials (tests/signal_harness.py, inside a network
namespace the test creates), alternating the two commands, the signals and the phase
(start-up, waiting for the peer, running against it). Each: exit status 0, its metrics
JSON written, the stop reported; the controller's DAMP on the wire after the signal.
(robot-sim, the simulated motor server, just stops: its plant ends with it.)"""

import json
import sys
from pathlib import Path

import pytest

from test_hardware_processes import Proc, _scenario, netns

pytestmark = pytest.mark.slow

HERE = Path(__file__).resolve().parent


def test_signals_at_random_moments(tmp_path):
    scenario = _scenario(tmp_path)
    out = tmp_path / "trials.jsonl"
    with netns() as ns:
        harness = Proc(ns, tmp_path, "harness", [str(HERE / "signal_harness.py"), str(out),
                                                 str(scenario), str(tmp_path)])
        try:
            rc = harness.wait(600)
        finally:
            harness.stop()
    assert rc == 0, harness.err()[-3000:]
    trials = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(trials) == 20
    for t in trials:
        print(f"trial {t['trial']:2d} {t['kind']:10s} {t['phase']:8s} signal {t['signal']:2d}: "
              f"rc {t['rc']}, exit {t['exit_s']:.2f} s after it, DAMP after it "
              f"{t['damp_after_signal']}, metrics {t['metrics']}")
    for t in trials:
        assert t["reached"], t  # the phase it was to be signalled in
        assert t["rc"] == 0, t
        assert t["metrics"], t
        assert t["stopped_text"] or t["phase"] == "startup", t
        if t["kind"] == "controller":
            assert t["damp_after_signal"], t
    kinds = {(t["kind"], t["phase"]) for t in trials}
    assert len(kinds) == 6  # every command in every phase
