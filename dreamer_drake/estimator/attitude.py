"""The attitude filter: a Mahony complementary filter on SO(3) in the IMU (= base_link)
frame, with the accelerometer low-passed in a frame that turns with the body (the
module docstring of estimator.py, step 3); the quaternion helpers ([w, x, y, z])."""

import math

import numpy as np

from dreamer_drake.estimator.config import GRAVITY


def quat_multiply(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def quat_to_matrix(q):
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def quat_exp(w, dt):
    """Unit quaternion of the rotation w * dt (body frame)."""
    angle = math.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2) * dt
    if angle < 1e-12:
        return np.array([1.0, 0.5 * w[0] * dt, 0.5 * w[1] * dt, 0.5 * w[2] * dt])
    s = math.sin(0.5 * angle) / (angle / dt)
    return np.array([math.cos(0.5 * angle), s * w[0], s * w[1], s * w[2]])


def roll_pitch_from_specific_force(f) -> tuple[float, float]:
    """Roll and pitch (Drake's RollPitchYaw, R = Rz(yaw) Ry(pitch) Rx(roll)) of a body at
    rest whose accelerometer reads f (body frame): f / |f| = R^T e_z."""
    return (math.atan2(f[1], f[2]), math.atan2(-f[0], math.hypot(f[1], f[2])))


def cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def dead_reckon(quat, omega_body, dt) -> np.ndarray:
    """quat turned by the body-frame angular velocity omega_body for dt, normalized."""
    quat = quat_multiply(quat, quat_exp(omega_body, dt))
    return quat / np.linalg.norm(quat)


def mahony_update(quat, gyro, acc, bias, acc_f, acc_lp, kp, ki, gains, dt):
    """One tick of the filter from a good IMU sample (gyro, acc: bias-corrected
    accelerometer); bias, acc_f: the filter's state (updated in place); acc_lp: the
    base's low-passed acceleration (world). Returns (quat, w = gyro - bias, |e|: the
    tilt error of the correction, 0 if the accelerometer was gated out):
        w = gyro - b,
        f <- f - dt w x f,   f <- f + dt / (tau + dt) (acc - f),
        a_ref = g e_z + c a_lp,   e = f x (R^T a_ref) / |a_ref|^2,
        w_c = w + kp e,   q <- q (x) exp(w_c dt / 2),   b <- b - ki e dt (|e| < gate)."""
    R = quat_to_matrix(quat)
    w = gyro - bias
    # Low-pass of the accelerometer whose state turns with the body (from the gyro),
    # so it smooths vibration without lagging a rotation.
    alpha = dt / (gains.accel_filter_tau + dt)
    f = acc_f - dt * cross(w, acc_f)
    f = f + alpha * (acc - f)
    acc_f[:] = f
    a_ref = np.array([0.0, 0.0, GRAVITY]) + gains.accel_compensation * acc_lp
    a_ref_norm = float(np.linalg.norm(a_ref))
    w_c = w.copy()
    tilt_error = 0.0
    if abs(float(np.linalg.norm(f)) - a_ref_norm) <= gains.accel_gate:
        # Linear in f (not f / |f|): zero-mean vibration averages out.
        e = cross(f, R.T @ a_ref) / (a_ref_norm * a_ref_norm)
        w_c += kp * e
        tilt_error = float(np.linalg.norm(e))
        if tilt_error < gains.integral_gate:
            bias -= ki * e * dt
    quat = quat_multiply(quat, quat_exp(w_c, dt))
    quat /= np.linalg.norm(quat)
    return quat, w, tilt_error
