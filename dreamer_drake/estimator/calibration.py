"""Start-up and calibration (the module docstring of estimator.py, step 2): the first
pose, the start-up window's gains, the gyro bias about gravity (and, on a level map,
the accelerometer bias) from the window, the yaw bias tracked at standstill."""

import math

import numpy as np
from pydrake.math import RollPitchYaw, RotationMatrix

from dreamer_drake.estimator.attitude import roll_pitch_from_specific_force
from dreamer_drake.estimator.config import GRAVITY


def heading_quat(yaw) -> list:
    return [math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)]


def matrix_to_quat(R) -> list:
    quat = RotationMatrix(R).ToQuaternion()
    return [quat.w(), quat.x(), quat.y(), quat.z()]


def first_quat(config, acc, yaw0, map_R=None) -> list:
    """The orientation at the first IMU sample near |g|: on the map's plane (map_R, the
    base's orientation there) or the sample's tilt (init_from_accelerometer; else
    level), heading yaw0."""
    if map_R is not None:
        return matrix_to_quat(map_R)
    roll, pitch = (roll_pitch_from_specific_force(acc) if config.init_from_accelerometer
                   else (0.0, 0.0))
    quat = RollPitchYaw(roll, pitch, yaw0).ToQuaternion()
    return [quat.w(), quat.x(), quat.y(), quat.z()]


def startup_gains(config, gains, map_tilt) -> tuple[float, float]:
    """(kp, ki) of the start-up window: no integral; kp 0 on the map's plane (the
    accelerometer's bias is not known yet: gyro only), else kp_startup with a start
    from the accelerometer."""
    kp = gains.kp
    if map_tilt:
        kp = 0.0
    elif config.init_from_accelerometer:
        kp = max(kp, gains.kp_startup)
    return kp, 0.0


def accumulate_window(s, L, acc, gyro, R, omega_c) -> None:
    """One gated sample of the window: specific force, gyro minus the wheels' rate."""
    s[L.init_count] += 1
    s[L.init_acc] += acc
    s[L.init_gyro] += gyro - R.T @ omega_c


def close_window(s, L, config, map_R=None):
    """At the window's end: the gyro bias along gravity (calibrate_gyro_bias) and, on
    the map's plane (map_R: the base's orientation there), the accelerometer bias: the
    window's mean specific force minus gravity in that frame. Returns the calibrated
    orientation's quaternion, or None (the filter's kept)."""
    n = s[L.init_count][0]
    g_dir = s[L.init_acc] / np.linalg.norm(s[L.init_acc])
    quat = None
    if map_R is not None:
        quat = matrix_to_quat(map_R)
        g_ref = map_R.T @ np.array([0.0, 0.0, GRAVITY])
        s[L.acc_bias] = s[L.init_acc] / n - g_ref
        s[L.acc_f] = g_ref
        g_dir = g_ref / GRAVITY
    mean = s[L.init_gyro] / n
    s[L.bias] = (mean @ g_dir) * g_dir if config.calibrate_gyro_bias else 0.0
    s[L.initialized] = 1.0
    return quat


def track_yaw_bias(s, L, config, dt, gyro, R, omega_c, v_lin) -> None:
    """The gyro bias along gravity (body frame) towards gyro - the wheels' rate, while
    the base is near standstill."""
    c = config
    if (c.yaw_bias_tau > 0 and float(np.linalg.norm(omega_c)) < c.yaw_bias_max_rate
            and float(np.linalg.norm(v_lin)) < c.yaw_bias_max_speed):
        up = R[2, :]
        r = (gyro - R.T @ omega_c - s[L.bias]) @ up
        s[L.bias] += (dt / c.yaw_bias_tau) * r * up
