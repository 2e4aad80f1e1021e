"""Bad input to the estimator: NaN and frozen IMU samples, encoder jumps, implausible
velocities, a whole NaN bundle, an exception inside a tick. Each is flagged on
estimator_status (counted by kind), the estimate does not integrate the bad data (it
keeps its last good values, or dead-reckons with the sensors still good), it
recovers when good data returns, and no exception escapes.

Two settings:
  * synthetic bundles of a robot standing still and level (EstimatorCore.Step tick by
    tick, so every tick's status and state can be checked exactly);
  * the simulated robot driving with faults injected into its bundle, an estimator
    on the clean bundle alongside: after recovery the faulty-fed estimate stays within
    5 mm and 0.2 deg of the clean one.
"""

import math

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from dreamer_drake.estimator import Estimator, EstimatorConfig, EstimatorCore, EstimatorStatus
from dreamer_drake.estimator.harness import (
    HOLD_POSTURE, DrivePath, HoldAndDrive, base_twist_to_wheel_speeds, run_core,
    synthetic_bundles)
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import ENCODER_JOINTS
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE as B, SENSOR_BUNDLE_SIZE
from dreamer_drake.robot.sensors import SensorConfig
from dreamer_drake.robot.simulated_robot import SimulatedRobot

N = 600  # ticks of a synthetic run; the estimator initializes in the first 200
FAULT = 300  # first faulty tick


@pytest.fixture(scope="module")
def model():
    return ControlModel()


def quat(core, states):
    return states[:, core.layout.q][:, core._quat]


def tilt_deg(q):
    r = RollPitchYaw(Quaternion(q / np.linalg.norm(q)))
    return math.degrees(max(abs(r.roll_angle()), abs(r.pitch_angle())))


def flagged(statuses, kind):
    return np.array([kind in s.active for s in statuses])


def check_recovered(core, states, statuses, after):
    assert all(s.valid for s in statuses[after:]), [s.active for s in statuses[after:]
                                                   if not s.valid][:3]
    assert tilt_deg(quat(core, states)[-1]) < 0.3
    assert np.all(np.isfinite(states[:, core.layout.x]))


def test_clean_run_has_no_faults(model):
    core, states, statuses = run_core(model, synthetic_bundles(model))
    assert not statuses[150].valid and not statuses[150].initialized  # initializing
    check_recovered(core, states, statuses, 200)
    assert statuses[-1].faults == {}


def test_nan_imu_samples(model):
    b = synthetic_bundles(model)
    b[FAULT:FAULT + 20, B.gyro] = np.nan
    b[FAULT + 5, B.accelerometer] = np.inf
    core, states, statuses = run_core(model, b)
    bad = flagged(statuses, "imu_nonfinite")
    assert np.array_equal(np.flatnonzero(bad), np.arange(FAULT, FAULT + 20))
    assert statuses[-1].count("imu_nonfinite") == 20
    assert not any(s.valid for s in statuses[FAULT:FAULT + 20])
    assert "imu_nonfinite" in statuses[FAULT].last_fault
    # Not integrated: the orientation only dead-reckons with the wheels (at rest: the
    # encoder-velocity noise, < 1e-5 rad in 20 ms); the filter state is untouched.
    q = quat(core, states)
    assert np.abs(q[FAULT:FAULT + 20] - q[FAULT - 1]).max() < 1e-5
    L = core.layout
    assert np.array_equal(states[FAULT + 19, L.bias], states[FAULT - 1, L.bias])
    assert np.array_equal(states[FAULT + 19, L.acc_f], states[FAULT - 1, L.acc_f])
    check_recovered(core, states, statuses, FAULT + 20)


def test_frozen_imu(model):
    b = synthetic_bundles(model)
    b[FAULT:FAULT + 100, B.gyro] = b[FAULT, B.gyro]
    b[FAULT:FAULT + 100, B.accelerometer] = b[FAULT, B.accelerometer]
    config = EstimatorConfig()
    core, states, statuses = run_core(model, b, config)
    bad = flagged(statuses, "imu_frozen")
    # The same sample is tolerated imu_frozen_ticks (10) times, then flagged until it
    # changes: ticks FAULT+11 ... FAULT+99.
    n_ok = config.imu_frozen_ticks
    assert np.array_equal(np.flatnonzero(bad), np.arange(FAULT + n_ok + 1, FAULT + 100))
    assert statuses[-1].count("imu_frozen") == 100 - n_ok - 1
    q = quat(core, states)
    first = FAULT + n_ok + 1
    assert np.abs(q[first:FAULT + 100] - q[first - 1]).max() < 1e-4
    check_recovered(core, states, statuses, FAULT + 100)


def test_encoder_jump_glitch_is_held(model):
    b = synthetic_bundles(model)
    w1 = ENCODER_JOINTS.index("wheel_1")
    # 1 rad: more than wheel_1 can turn in the 5 ticks of the glitch (3 * 20 rad/s *
    # 5 ms = 0.3 rad); a smaller one that it could have turned would be accepted.
    b[FAULT:FAULT + 5, B.encoder_positions.start + w1] += 1.0
    core, states, statuses = run_core(model, b)
    bad = flagged(statuses, "encoder_jump")
    assert np.array_equal(np.flatnonzero(bad), np.arange(FAULT, FAULT + 5))
    assert "wheel_1" in statuses[FAULT].last_fault
    qi = model.indices.joints["wheel_1"].q
    x = states[:, core.layout.q]
    assert np.all(x[FAULT:FAULT + 5, qi] == x[FAULT - 1, qi])  # the last good angle
    pos = core._pos
    assert np.array_equal(x[FAULT:FAULT + 5][:, pos], np.tile(x[FAULT - 1, pos], (5, 1)))
    check_recovered(core, states, statuses, FAULT + 5)
    assert x[-1, qi] == pytest.approx(b[-1, B.encoder_positions.start + w1])


def test_encoder_offset_is_accepted_once_physically_reachable(model):
    """A persistent step (an encoder re-zeroed) of 0.05 rad on the hip (limit 0.175
    rad/s): flagged until the allowance margin * qd_max * dt * (1 + ticks since the
    last good sample) + floor covers it, (0.05 - 0.002) / (3 * 0.1745e-3) - 1 = 90.7
    ticks, then accepted."""
    b = synthetic_bundles(model)
    hip = ENCODER_JOINTS.index("hip_pitch")
    b[FAULT:, B.encoder_positions.start + hip] += 0.05
    core, states, statuses = run_core(model, b)
    bad = np.flatnonzero(flagged(statuses, "encoder_jump"))
    assert bad[0] == FAULT and np.array_equal(bad, np.arange(FAULT, FAULT + len(bad)))
    assert 89 <= len(bad) <= 93, len(bad)
    qh = model.indices.joints["hip_pitch"].q
    x = states[:, core.layout.q]
    assert np.all(x[bad, qh] == x[FAULT - 1, qh])
    assert x[-1, qh] == b[-1, B.encoder_positions.start + hip]
    check_recovered(core, states, statuses, bad[-1] + 1)


def test_implausible_wheel_velocity(model):
    b = synthetic_bundles(model)
    b[FAULT, B.encoder_velocities.start] = 1e6
    core, states, statuses = run_core(model, b)
    assert np.flatnonzero(flagged(statuses, "encoder_velocity")).tolist() == [FAULT]
    x = states[:, core.layout.x]
    bv = model.nq + model.indices.base_v
    assert np.abs(x[FAULT, bv]).max() < 0.05  # the odometry did not use it
    check_recovered(core, states, statuses, FAULT + 1)


def test_whole_bundle_nan_holds_everything(model):
    b = synthetic_bundles(model)
    b[FAULT:FAULT + 10] = np.nan
    core, states, statuses = run_core(model, b)
    for kind in ("imu_nonfinite", "encoder_nonfinite"):
        assert statuses[-1].count(kind) == 10
    x = states[:, core.layout.x]
    assert np.array_equal(x[FAULT:FAULT + 10], np.tile(x[FAULT - 1], (10, 1)))
    check_recovered(core, states, statuses, FAULT + 10)


class FlakyMap:
    """A terrain map that raises while `down`."""

    down = False

    def normal(self, x, y):
        if self.down:
            raise RuntimeError("map server down")
        return np.array([0.0, 0.0, 1.0])

    def height(self, x, y):
        return 0.0


def test_exception_inside_a_tick_is_caught(model):
    b = synthetic_bundles(model)
    flaky = FlakyMap()

    def before_tick(k):
        flaky.down = FAULT <= k < FAULT + 4

    core, states, statuses = run_core(model, b, terrain=flaky, before_tick=before_tick)
    bad = np.flatnonzero(flagged(statuses, "internal"))
    assert np.array_equal(bad, np.arange(FAULT, FAULT + 4))
    assert "map server down" in statuses[FAULT].last_fault
    x = states[:, core.layout.x]
    assert np.array_equal(x[FAULT:FAULT + 4], np.tile(x[FAULT - 1], (4, 1)))
    check_recovered(core, states, statuses, FAULT + 4)


def test_garbage_before_initialization(model):
    """NaN and zero bundles before the first good IMU sample: flagged, the estimate
    stays the initial guess, initialization happens on the good samples after."""
    b = synthetic_bundles(model, n=400)
    b[:30] = 0.0  # an unpowered interface: |accel| = 0 is out of range
    b[30:40] = np.nan
    core, states, statuses = run_core(model, b)
    assert statuses[39].count("imu_range") == 30 and statuses[39].count("imu_nonfinite") == 10
    assert not statuses[230].initialized  # 200 good samples needed, from tick 40
    assert statuses[-1].initialized and statuses[-1].valid
    assert np.all(np.isfinite(states[:, core.layout.x]))


class FaultInjector(LeafSystem):
    """Passes the sensor bundle through, corrupted in time windows: IMU NaN, IMU frozen
    (the sample at the window's start repeated), a wheel-encoder glitch."""

    def __init__(self, nan=(1.5, 1.52), frozen=(2.2, 2.3), glitch=(2.6, 2.605)):
        super().__init__()
        self._in = self.DeclareVectorInputPort("sensor_bundle", SENSOR_BUNDLE_SIZE)
        self._nan, self._frozen, self._glitch = nan, frozen, glitch
        self._held = None
        self.DeclareVectorOutputPort("sensor_bundle", SENSOR_BUNDLE_SIZE, self._Calc)

    def _Calc(self, context, output):
        t = context.get_time()
        x = self._in.Eval(context).copy()
        imu = np.r_[B.gyro, B.accelerometer]
        if self._nan[0] <= t < self._nan[1]:
            x[imu] = np.nan
        if self._frozen[0] <= t < self._frozen[1]:
            if self._held is None:
                self._held = x[imu].copy()
            x[imu] = self._held
        if self._glitch[0] <= t < self._glitch[1]:
            x[B.encoder_positions.start + ENCODER_JOINTS.index("wheel_1")] += 1.0  # > 0.3 rad
        output.SetFromVector(x)


@pytest.mark.slow
def test_faults_while_driving_recover_to_the_clean_estimate(model):
    path = DrivePath(segments=[(1.5, 0.0, 0.3, 0.0), (1.8, 0.6, 0.3, 0.0)], rest=0.5)
    W = base_twist_to_wheel_speeds(model)
    builder = DiagramBuilder()
    robot = builder.AddSystem(SimulatedRobot())
    hold = builder.AddSystem(HoldAndDrive(model, wheel_speeds=lambda t: W @ path.twist(t)))
    builder.Connect(robot.GetOutputPort("true_state"), hold.get_input_port())
    builder.Connect(hold.get_output_port(), robot.GetInputPort("motor_torques"))
    injector = builder.AddSystem(FaultInjector())
    builder.Connect(robot.GetOutputPort("sensor_bundle"), injector.get_input_port())
    clean = builder.AddSystem(Estimator(model))
    faulty = builder.AddSystem(Estimator(model))
    builder.Connect(robot.GetOutputPort("sensor_bundle"), clean.get_input_port())
    builder.Connect(injector.get_output_port(), faulty.get_input_port())
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    robot.SetStanding(robot.GetMyMutableContextFromRoot(ctx), joints=HOLD_POSTURE)
    sim = Simulator(diagram, ctx)
    sim.AdvanceTo(path.duration)  # no exception escapes
    xc = clean.GetOutputPort("estimated_state").Eval(clean.GetMyContextFromRoot(ctx))
    xf = faulty.GetOutputPort("estimated_state").Eval(faulty.GetMyContextFromRoot(ctx))
    status = faulty.GetOutputPort("estimator_status").Eval(faulty.GetMyContextFromRoot(ctx))
    pos = model.indices.base_q[4:7]
    dp = np.linalg.norm(xf[pos[:2]] - xc[pos[:2]])
    yaw = lambda x: RollPitchYaw(Quaternion(x[:4] / np.linalg.norm(x[:4]))).yaw_angle()
    dyaw = math.degrees(abs(yaw(xf) - yaw(xc)))
    tilt = math.degrees(np.max(np.abs(
        RollPitchYaw(Quaternion(xf[:4] / np.linalg.norm(xf[:4]))).vector()[:2]
        - RollPitchYaw(Quaternion(xc[:4] / np.linalg.norm(xc[:4]))).vector()[:2])))
    print(f"faulty vs clean estimate after recovery: {dp * 1000:.2f} mm, yaw {dyaw:.3f} deg, "
          f"tilt {tilt:.3f} deg; faults {status.faults}")
    assert status.count("imu_nonfinite") == 20
    assert status.count("imu_frozen") == 100 - EstimatorConfig().imu_frozen_ticks - 1
    assert status.count("encoder_jump") == 5
    assert status.valid
    assert dp < 0.005 and dyaw < 0.2 and tilt < 0.2
    assert clean.GetOutputPort("estimator_status").Eval(clean.GetMyContextFromRoot(ctx)).faults == {}


def test_fast_real_motion_is_not_a_fault(model):
    """A joint really moving faster than its rating (the wrist at 20 rad/s, 29 x: the
    simulated motors have no speed limit; 30 rad/s was measured on the 7 deg climb) is
    accepted: its angle and the velocity its encoder reports agree, so it is not a
    jump; the estimate follows it. The same angles with the velocity reading left at
    zero are a jump (the glitch case above)."""
    w = ENCODER_JOINTS.index("right_j5")
    qi = model.indices.joints["right_j5"].q
    for reported in (20.0, 0.0):
        b = synthetic_bundles(model)
        ramp = 20.0 * 0.001 * np.arange(1, 41)  # 40 ms at 20 rad/s
        b[FAULT:FAULT + 40, B.encoder_positions.start + w] += ramp
        b[FAULT + 40:, B.encoder_positions.start + w] += ramp[-1]
        b[FAULT:FAULT + 40, B.encoder_velocities.start + w] = reported
        core, states, statuses = run_core(model, b)
        jumps = np.flatnonzero(flagged(statuses, "encoder_jump"))
        if reported:
            assert jumps.size == 0 and not any(s.active for s in statuses[FAULT:]), \
                statuses[FAULT + 5].last_fault
            x = states[:, core.layout.q]
            assert np.allclose(x[FAULT:FAULT + 40, qi] - x[FAULT - 1, qi], ramp, atol=2e-3)
        else:
            assert jumps.size > 0 and jumps[0] == FAULT
