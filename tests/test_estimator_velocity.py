"""The accelerometer-aided base velocity (EstimatorConfig.velocity_fusion_*): a wheel
that spins without moving the base (slip) or a wheel encoder's reading that disagrees
with the IMU moves the estimate far less than the odometry alone; at rest an
uncalibrated accelerometer bias is learnt, not integrated into a drift.

Synthetic bundles (tests/test_estimator_faults.py): the robot stands still and level,
sensor noise and biases on; the estimator is ticked directly."""

import numpy as np
import pytest

from dreamer_drake.estimator import EstimatorConfig
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import ENCODER_JOINTS
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE as B
from dreamer_drake.estimator.harness import run_core, synthetic_bundles

N = 1500
SLIP = 1000  # first tick of the slip
SLIP_TICKS = 100  # 0.1 s
SLIP_SPEED = 5.0  # rad/s of wheel_0 (0.5 m/s at its rim)


@pytest.fixture(scope="module")
def model():
    return ControlModel()


def slip_bundles(model):
    b = synthetic_bundles(model, n=N)
    w = ENCODER_JOINTS.index("wheel_0")
    turn = SLIP_SPEED * 0.001 * np.arange(1, SLIP_TICKS + 1)
    b[SLIP:SLIP + SLIP_TICKS, B.encoder_positions.start + w] += turn
    b[SLIP + SLIP_TICKS:, B.encoder_positions.start + w] += turn[-1]
    b[SLIP:SLIP + SLIP_TICKS, B.encoder_velocities.start + w] = SLIP_SPEED
    return b


def base_errors(model, core, states, ticks):
    """(max |v_xy|, final |p_xy|) of the base over `ticks` (the robot is at rest at the
    origin: both are errors)."""
    x = states[:, core.layout.x]
    bv = model.nq + model.indices.base_v[3:5]
    return (float(np.abs(x[ticks][:, bv]).max()),
            float(np.linalg.norm(x[-1, core._pos[:2]])))


def test_a_slipping_wheel_barely_moves_the_fused_estimate(model):
    b = slip_bundles(model)
    window = np.arange(SLIP, N)
    fused = run_core(model, b)
    odometry = run_core(model, b, EstimatorConfig(velocity_fusion_gain=0.0))
    v_f, p_f = base_errors(model, fused[0], fused[1], window)
    v_o, p_o = base_errors(model, odometry[0], odometry[1], window)
    print(f"slip of wheel_0 at {SLIP_SPEED} rad/s for {SLIP_TICKS} ms: odometry "
          f"|v| {v_o:.3f} m/s, |p| {1e3 * p_o:.1f} mm; fused |v| {v_f:.3f} m/s, "
          f"|p| {1e3 * p_f:.1f} mm")
    # The odometry takes the spin for base motion (a third of the rim speed: one
    # wheel of three).
    assert v_o > 0.15 and p_o > 0.015
    assert v_f < 0.25 * v_o and p_f < 0.25 * p_o
    # After the slip the fused estimate is back at rest and the slip was flagged as
    # such only while it lasted (no fault: the sensors are fine).
    x = fused[1][:, fused[0].layout.x]
    assert np.abs(x[-1, model.nq + model.indices.base_v[3:5]]).max() < 0.01
    assert not any(s.active for s in fused[2][SLIP:])
    slipping = np.flatnonzero([s.slipping for s in fused[2]])
    assert slipping.size and slipping[0] >= SLIP and slipping[-1] < SLIP + SLIP_TICKS + 20
    assert not any(s.slipping for s in odometry[2])


def test_uncalibrated_accelerometer_bias_does_not_drift_the_position(model):
    """No terrain map, so no level calibration: the accelerometer's bias (20-30 mg) is
    unknown; the fusion learns it (velocity_fusion_bias_gain) instead of integrating
    it (a plain complementary filter would leave bias / gain of velocity, ~1.5 mm/s,
    and a position drift)."""
    b = synthetic_bundles(model, n=N)
    core, states, statuses = run_core(model, b)
    x = states[:, core.layout.x]
    p = x[:, core._pos]
    v = x[:, model.nq + model.indices.base_v[3:6]]
    late = np.arange(N - 500, N)
    print(f"at rest, uncalibrated: |v| max {np.abs(v[late]).max() * 1e3:.2f} mm/s over the "
          f"last 0.5 s; position drift in it {np.abs(p[-1] - p[N - 500]).max() * 1e3:.3f} mm")
    assert np.abs(v[late]).max() < 1e-3
    assert np.abs(p[-1] - p[N - 500]).max() < 2e-4
