"""Benchmark figures of the estimator for `dreamer-drake benchmark`:

  benchmark_estimator(ticks, terrain, backend)  -> estimator_tick_median_us,
      estimator_tick_p99_us: the wall time of one estimator tick (the LeafSystem's
      periodic update: input port, parameters, state in and out, EstimatorCore.Step), on
      a synthetic bundle of a robot driving and turning with the default sensor noise;
      without a terrain map, or with one (the flat board of the scenarios); on the
      compiled or the reference backend.
  odometry_figures()  -> odometry_position_error_pct, odometry_heading_error_deg: the
      odometry test's drive (tests/test_estimator.py; about 2.3 m with turns, default
      sensor noise), simulated (~10-15 s of wall time).
"""

import time

import numpy as np

from dreamer_drake.estimator.estimator import Estimator
from dreamer_drake.estimator.harness import (
    HOLD_POSTURE, base_twist_to_wheel_speeds, odometry_figures)
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import ENCODER_JOINTS, WHEEL_JOINTS
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE as B, SENSOR_BUNDLE_SIZE
from dreamer_drake.robot.sensors import SensorConfig

__all__ = ["benchmark_estimator", "odometry_figures", "driving_bundles"]


def driving_bundles(model, n, period=1e-3, twist=(0.3, 0.25, 0.1), seed=0) -> np.ndarray:
    """n sensor bundles of the robot driving at a constant body twist (wz, vx, vy) on
    flat ground, level, with the default sensor noise and biases."""
    cfg = SensorConfig()
    rng = np.random.default_rng(seed)
    w = base_twist_to_wheel_speeds(model) @ np.asarray(twist, float)
    q0 = model.DefaultPositions(joints=HOLD_POSTURE)[model.indices.q_indices(ENCODER_JOINTS)]
    wheels = [ENCODER_JOINTS.index(n_) for n_ in WHEEL_JOINTS]
    t = np.arange(n) * period
    out = np.zeros((n, SENSOR_BUNDLE_SIZE))
    q = np.tile(q0, (n, 1))
    q[:, wheels] += np.outer(t, w)
    v = np.zeros((n, len(ENCODER_JOINTS)))
    v[:, wheels] = w
    res = cfg.encoder_resolution
    out[:, B.encoder_positions] = np.round(q / res) * res
    out[:, B.encoder_velocities] = v + rng.normal(0, cfg.encoder_velocity_noise_std, v.shape)
    out[:, B.gyro] = np.array([0.0, 0.0, twist[0]]) + np.asarray(cfg.gyro_bias) \
        + rng.normal(0, cfg.gyro_noise_std, (n, 3))
    # Centripetal specific force of the base origin: w x v in the base frame.
    vx, vy = twist[1], twist[2]
    a = np.array([-twist[0] * vy, twist[0] * vx, 9.81])
    out[:, B.accelerometer] = a + np.asarray(cfg.accel_bias) \
        + rng.normal(0, cfg.accel_noise_std, (n, 3))
    out[:, B.motor_enable] = 1.0
    return out


def benchmark_estimator(ticks: int = 2000, terrain=None, backend: str = "compiled") -> dict:
    """Median and 99th percentile of the estimator's tick time (microseconds) over
    `ticks` ticks after initialization (the 200 initialization ticks, at rest, are run
    first and not timed); terrain: an optional terrain map (the scenarios give the
    simulated robot's; it adds the per-wheel normals and the terrain-aided position)."""
    model = ControlModel()
    est = Estimator(model, terrain=terrain, backend=backend)
    ctx = est.CreateDefaultContext()
    n_init = est.config.init_samples
    rest = driving_bundles(model, n_init, twist=(0.0, 0.0, 0.0), seed=1)
    drive = driving_bundles(model, ticks)
    port = est.get_input_port()
    state = ctx.Clone()
    times = []
    for k, bundle in enumerate(np.vstack([rest, drive])):
        ctx.SetTime(k * est.config.period)
        port.FixValue(ctx, bundle)
        t0 = time.perf_counter()
        est._Update(ctx, state.get_mutable_state())
        dt = time.perf_counter() - t0
        ctx.SetStateAndParametersFrom(state)
        if k >= n_init:
            times.append(dt)
    status = est.GetOutputPort("estimator_status").Eval(ctx)
    if not (status.valid and status.initialized):
        raise RuntimeError(f"estimator benchmark: the estimator is not valid at the end: "
                           f"{status}")
    us = np.array(times) * 1e6
    return {"estimator_tick_median_us": float(np.median(us)),
            "estimator_tick_p99_us": float(np.percentile(us, 99)),
            "estimator_ticks": int(len(us))}
