"""The controller system through HardwareInterface, over LCM (memq://, one process),
to the simulated robot behind SimulatedRobotLcm, against scenario/run.py's direct
diagram: the same scenario (balance on flat ground with a 30 N push at 1 s, the
estimator in the loop, controller period 5 ms) for 3 s.

Stated tolerance: none, the two trajectories must be identical to the bit. The status
of the sample taken at t_k is published just after t_k and reaches the estimator's
tick at t_{k+1}, as over the direct wire; the command of the tick at t_k is published
just after t_k and the plant's step at t_{k+1} applies it, as over the direct wire
(the discrete plant reads the torques held before the controller's update of the same
instant). Doubles cross LCM unchanged. A link that delayed, reordered, lost or
rounded anything, or mapped a joint wrong, would change the trajectory.
"""

from pathlib import Path
import re

import numpy as np

import pytest

from dreamer_drake.scenario.loopback import run_loopback
from dreamer_drake.scenario.metrics_probe import SIGNALS
from dreamer_drake.scenario.run import run
from dreamer_drake.scenario.scenario import load_scenario

pytestmark = pytest.mark.slow

BALANCE_PUSH = (Path(__file__).resolve().parents[1] / "diagrams" / "balance_push.yaml").read_text()
BALANCE_PUSH = re.sub(r"^duration: .*$", "duration: 3.0", BALANCE_PUSH, flags=re.M)
DURATION = 3.0


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    from dreamer_drake.hardware.realtime import limit_blas_threads
    limit_blas_threads(1)
    path = tmp_path_factory.mktemp("loopback") / "balance_push.yaml"
    path.write_text(BALANCE_PUSH)
    scenario = load_scenario(path)
    direct = run(scenario=scenario, duration=DURATION, progress=False)
    lcm = run_loopback(load_scenario(path), duration=DURATION)
    return direct, lcm


def test_same_trajectory_as_the_direct_diagram(runs):
    direct, lcm = runs
    assert not direct.metrics["fell"] and not lcm.metrics["fell"]
    assert len(direct.times) >= round(DURATION / 0.01)
    np.testing.assert_array_equal(lcm.times, direct.times)
    for k, name in enumerate(SIGNALS):
        np.testing.assert_array_equal(lcm.signals[k], direct.signals[k], err_msg=name)
    np.testing.assert_array_equal(lcm.torques, direct.torques)
    for key in ("com_error_max_m", "com_error_rms_m", "tilt_max_deg", "base_speed_max_mps",
                "wheel_slip_max_mps", "posture_error_final_rad", "sim_time_s"):
        assert lcm.metrics[key] == direct.metrics[key], key
    # The motion is not trivial: the push moved the CoM, the motors worked.
    assert np.max(np.abs(lcm.applied)) > 1.0
    assert direct.metrics["com_error_max_m"] > 0.003


def test_link_counts(runs):
    _, lcm = runs
    link, robot = lcm.link, lcm.robot_link
    n_status = round(DURATION / 1e-3)  # one per sensor sample, plus the initial one
    assert link.valid == link.received and link.rejected_total == 0 and link.missed == 0
    assert n_status <= link.valid <= n_status + 1
    assert link.watchdog_trips == 0 and link.state == "ok"
    n_cmd = round(DURATION / 0.005)
    assert robot.valid == robot.received and robot.rejected_total == 0 and robot.missed == 0
    assert n_cmd <= robot.valid <= n_cmd + 1
    assert robot.mode == "run" and robot.watchdog_trips == 0
    assert [tr[1:3] for tr in robot.transitions] == [("waiting", "run")]
