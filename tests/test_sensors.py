"""Simulated sensors (dreamer_drake/robot/sensors.py) on the SimulatedRobot: the bundle
layout, the IMU (Drake Gyroscope + Accelerometer on base_link) against the simulated
plant's own kinematics, encoders, applied torques, noise/bias statistics, the seed,
the sample-and-hold and the finite-difference velocity mode.

Tolerances (each stated where used) come from the figures of the SensorConfig: the
quantization step of the encoders, the noise std (statistics over N samples: mean
within 4 std / sqrt(N), std within 15 %), and for the noise-free IMU the plant's own
kinematics (the robot is held still, so the specific force is g within the settling
vibration, < 0.05 m/s^2 once settled).
"""

import math

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink

from dreamer_drake.estimator.harness import (
    HOLD_POSTURE, SLOPE_POSTURE, HoldAndDrive, base_twist_to_wheel_speeds)
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, ENCODER_JOINTS
from dreamer_drake.model.simulated_plant import SimulatedPlantConfig
from dreamer_drake.model.terrain import TerrainConfig
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE as B, SENSOR_BUNDLE_SIZE
from dreamer_drake.robot.sensors import SensorConfig
from dreamer_drake.robot.simulated_robot import SimulatedRobot

G = 9.81


@pytest.fixture(scope="module")
def model():
    return ControlModel()


def run(model, sensor_config, duration, wheel_twist=None, terrain=None, x=0.0,
        joints=HOLD_POSTURE, torques=None, log_period=0.001):
    """Runs the simulated robot held by HoldAndDrive (or fed constant `torques`) and
    returns (times, bundles, true states, robot, context)."""
    builder = DiagramBuilder()
    config = SimulatedPlantConfig(terrain=terrain or TerrainConfig())
    robot = builder.AddSystem(SimulatedRobot(config, sensor_config))
    if torques is None:
        W = base_twist_to_wheel_speeds(model)
        twist = np.zeros(3) if wheel_twist is None else np.asarray(wheel_twist, float)
        hold = builder.AddSystem(HoldAndDrive(
            model, wheel_speeds=lambda t: W @ twist * min(1.0, max(0.0, t - 0.3) / 0.3),
            posture=joints))
        builder.Connect(robot.GetOutputPort("true_state"), hold.get_input_port())
        builder.Connect(hold.get_output_port(), robot.GetInputPort("motor_torques"))
    else:
        src = builder.AddSystem(ConstantVectorSource(np.asarray(torques, float)))
        builder.Connect(src.get_output_port(), robot.GetInputPort("motor_torques"))
    bundle_log = builder.AddSystem(VectorLogSink(SENSOR_BUNDLE_SIZE, log_period))
    state_log = builder.AddSystem(VectorLogSink(model.nq + model.nv, log_period))
    builder.Connect(robot.GetOutputPort("sensor_bundle"), bundle_log.get_input_port())
    builder.Connect(robot.GetOutputPort("true_state"), state_log.get_input_port())
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    robot.SetStanding(robot.GetMyMutableContextFromRoot(ctx), x=x, joints=joints)
    Simulator(diagram, ctx).AdvanceTo(duration)
    b = bundle_log.FindLog(ctx)
    return b.sample_times(), b.data(), state_log.FindLog(ctx).data(), robot, ctx


def rotation(q_wxyz):
    q = np.asarray(q_wxyz, float)
    return RotationMatrix(Quaternion(q / np.linalg.norm(q))).matrix()


def test_bundle_port_and_layout():
    robot = SimulatedRobot()
    port = robot.GetOutputPort("sensor_bundle")
    assert port.size() == SENSOR_BUNDLE_SIZE == 46
    blocks = [B.encoder_positions, B.encoder_velocities, B.measured_torques, B.gyro,
              B.accelerometer, B.motor_enable]
    assert [s.stop - s.start for s in blocks] == [len(ENCODER_JOINTS)] * 2 + [
        len(ACTUATED_JOINTS), 3, 3, 2]
    assert blocks[0].start == 0 and all(a.stop == b.start for a, b in zip(blocks, blocks[1:]))
    assert blocks[-1].stop == SENSOR_BUNDLE_SIZE
    # The existing ports are still there.
    for name in ("true_state", "true_terrain_normals", "plant_state", "query_object",
                 "contact_results"):
        robot.GetOutputPort(name)
    for name in ("motor_torques", "external_forces"):
        robot.GetInputPort(name)


@pytest.fixture(scope="module")
def ideal_rest(model):
    """Noise off, IMU filter off: 1 s held still on flat ground."""
    return run(model, SensorConfig(noise=False, imu_bandwidth_hz=0.0), 1.0)


def test_accelerometer_reads_plus_g_at_rest_and_gyro_zero(ideal_rest):
    t, s, x, _, _ = ideal_rest
    late = t > 0.5
    acc = s[B.accelerometer][:, late]
    gyro = s[B.gyro][:, late]
    # Specific force in the IMU frame = R^T (0, 0, g) at rest (tolerance 0.05 m/s^2,
    # the settled robot's vibration); the gyro reads the base's (tiny) rate.
    for k in np.flatnonzero(late)[::50]:
        expected = rotation(x[:4, k]).T @ np.array([0.0, 0.0, G])
        assert np.allclose(s[B.accelerometer][:, k], expected, atol=0.05), (
            s[B.accelerometer][:, k], expected)
    assert abs(acc[2].mean() - G) < 0.02
    assert np.abs(gyro).max() < 0.02


def test_encoders_are_the_quantized_joint_angles_and_velocities(model, ideal_rest):
    t, s, x, _, _ = ideal_rest
    res = SensorConfig().encoder_resolution
    q_true = x[model.indices.q_indices(ENCODER_JOINTS)]
    v_true = x[model.nq + model.indices.v_indices(ENCODER_JOINTS)]
    # Read at the same instant, the bundle holds the plant state that true_state shows
    # (no latency at the 1 kHz default; exact velocities with the noise off).
    err = s[B.encoder_positions] - q_true
    assert np.abs(err).max() <= 0.5 * res + 1e-12
    steps = s[B.encoder_positions] / res
    assert np.allclose(steps, np.round(steps), atol=1e-6)
    assert np.array_equal(s[B.encoder_velocities], v_true)
    assert not np.array_equal(s[B.encoder_velocities][:, 1:], v_true[:, :-1])
    assert np.all(s[B.motor_enable] == 1.0)


def test_gyro_and_accelerometer_follow_the_plant_while_turning(model):
    """Driving forward while turning: the noise-free gyro equals R^T w (w the true base
    angular velocity in world, from true_state) within 1e-9 rad/s; the accelerometer
    equals R^T (a + g e_z) with a from the true base velocities (central differences,
    error O(dt) on a vibrating base: the mean over 0.3 s within 0.05 m/s^2)."""
    t, s, x, _, _ = run(model, SensorConfig(noise=False, imu_bandwidth_hz=0.0), 1.2,
                        wheel_twist=(0.6, 0.2, 0.0))
    w_world = x[model.nq + 0:model.nq + 3]
    gyro = s[B.gyro]
    for k in range(1, len(t), 37):
        assert np.allclose(gyro[:, k], rotation(x[:4, k]).T @ w_world[:, k], atol=1e-9)
    assert gyro[2, t > 0.9].mean() > 0.4  # it did turn
    v = x[model.nq + 3:model.nq + 6]
    a = np.gradient(v, t, axis=1)
    pred = np.array([rotation(x[:4, k]).T @ (a[:, k] + [0.0, 0.0, G]) for k in range(len(t))]).T
    window = (t > 0.9) & (t < 1.2)
    assert np.allclose(s[B.accelerometer][:, window].mean(axis=1),
                       pred[:, window].mean(axis=1), atol=0.05)
    # Not vacuous: the base accelerates (roller bumps, turning) by far more than the
    # tolerance.
    assert np.abs(pred[:2, window]).mean() > 0.2


def test_accelerometer_on_the_16_deg_ramp(model):
    """Held on the ramp: the mean specific force over 1.0-1.5 s equals the mean of
    R^T (a + g e_z) from the true state within 0.02 m/s^2 (0.1 deg of tilt), and the
    reading is tilted by the ramp's 16 deg within 1 deg (the base sits steeper on the
    compliant rollers of the loaded rear wheels and still rocks slowly)."""
    t, s, x, _, _ = run(model, SensorConfig(noise=False, imu_bandwidth_hz=0.0), 1.5,
                        terrain=TerrainConfig(kind="slope", slope_deg=16.0), x=1.4,
                        joints=SLOPE_POSTURE)
    late = t > 1.0
    a = np.gradient(x[model.nq + 3:model.nq + 6], t, axis=1)
    pred = np.mean([rotation(x[:4, k]).T @ (a[:, k] + [0.0, 0.0, G])
                    for k in np.flatnonzero(late)], axis=0)
    f = s[B.accelerometer][:, late].mean(axis=1)
    assert np.allclose(f, pred, atol=0.02), (f, pred)
    pitch = math.degrees(math.atan2(-f[0], math.hypot(f[1], f[2])))
    assert pitch == pytest.approx(-16.0, abs=1.0)


def test_measured_torques_are_the_saturated_commands(model):
    limits = ControlModel().indices.effort_limits
    command = np.linspace(-2.0, 2.0, len(ACTUATED_JOINTS)) * limits  # half beyond limits
    t, s, _, _, _ = run(model, SensorConfig(noise=False), 0.01, torques=command)
    assert np.allclose(s[B.measured_torques][:, -1], np.clip(command, -limits, limits))


def test_noise_and_bias_statistics_and_seed(model):
    cfg = SensorConfig()
    t, s, x, _, _ = run(model, cfg, 1.0)
    t2, s2, _, _, _ = run(model, SensorConfig(), 0.2)
    t3, s3, _, _, _ = run(model, SensorConfig(seed=1), 0.2)
    _, ideal, _, _, _ = run(model, SensorConfig(noise=False), 1.0)
    late = t > 0.4
    n = int(late.sum())
    for block, bias, std in ((B.gyro, cfg.gyro_bias, cfg.gyro_noise_std),
                             (B.accelerometer, cfg.accel_bias, cfg.accel_noise_std)):
        d = s[block][:, late] - ideal[block][:, late]
        # Mean within 4 std/sqrt(n) of the bias; the std within 15 % of the config's.
        assert np.allclose(d.mean(axis=1), bias, atol=4 * std / math.sqrt(n)), d.mean(axis=1)
        assert np.allclose(d.std(axis=1), std, rtol=0.15), d.std(axis=1)
    dv = s[B.encoder_velocities][:, late] - ideal[B.encoder_velocities][:, late]
    assert np.allclose(dv.std(axis=1), cfg.encoder_velocity_noise_std, rtol=0.15)
    # Same seed, same samples (a different run of the same diagram); another seed differs.
    k = len(t2)
    assert np.array_equal(s[:, :k], s2)
    assert not np.allclose(s3[B.gyro], s2[B.gyro])


def test_sample_and_hold_at_a_slower_rate(model):
    """At 500 Hz (samples at t = 0, 2, 4 ms ...) the bundle read at 1 kHz holds each
    sample for two reads (t = 2j + 1 and 2j + 2 ms read the sample of 2j ms)."""
    t, s, _, _, _ = run(model, SensorConfig(sample_period=0.002), 0.1)
    ms = np.round(t * 1000).astype(int)
    for i in np.flatnonzero((ms > 20) & (ms < 90) & (ms % 2 == 1)):
        assert np.array_equal(s[:, i], s[:, i + 1])
        assert not np.array_equal(s[B.gyro, i], s[B.gyro, i - 1])


def test_finite_difference_velocity_mode(model):
    """encoder_velocity_mode "finite_difference": the velocities are the differences
    of the quantized positions over the sample period (exactly), and their mean over
    the drive matches the true wheel speed within 1 %."""
    cfg = SensorConfig(noise=False, encoder_velocity_mode="finite_difference")
    t, s, x, _, _ = run(model, cfg, 1.0, wheel_twist=(0.0, 0.25, 0.0))
    q, qd = s[B.encoder_positions], s[B.encoder_velocities]
    assert np.allclose(qd[:, 1:], np.diff(q, axis=1) / cfg.sample_period, atol=1e-9)
    wv = model.nq + model.indices.v_indices(ENCODER_JOINTS[:3])
    late = t > 0.7
    true_mean = x[wv][:, late].mean(axis=1)
    assert np.abs(true_mean[1:]).min() > 1.0  # wheels 1 and 2 turn
    assert np.allclose(qd[:3, late].mean(axis=1), true_mean, rtol=0.01, atol=0.02)


def test_config_validation():
    with pytest.raises(ValueError, match="encoder_velocity_mode"):
        SimulatedRobot(sensor_config=SensorConfig(encoder_velocity_mode="magic"))
    with pytest.raises(ValueError, match="gyro_bias"):
        SimulatedRobot(sensor_config=SensorConfig(gyro_bias=[0.0, 1.0]))
    with pytest.raises(ValueError, match="sample_period"):
        SimulatedRobot(sensor_config=SensorConfig(sample_period=0.0))


def test_config_loads_from_yaml():
    from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
    cfg = yaml_load_typed(schema=SensorConfig, data=(
        "{gyro_bias: [0.1, 0.2, 0.3], seed: 4, encoder_velocity_mode: finite_difference}"))
    assert cfg.gyro_bias == [0.1, 0.2, 0.3] and cfg.seed == 4
    assert cfg.encoder_velocity_mode == "finite_difference"
    cfg.Validate()
    again = yaml_load_typed(schema=SensorConfig, data=yaml_dump_typed(cfg))
    assert again == cfg
