"""The base's linear velocity aided by the accelerometer (the module docstring of
estimator.py, step 4, velocity_fusion_*)."""

import numpy as np

from dreamer_drake.estimator.config import GRAVITY


def fused_velocity(s, L, config, dt, v_last, v_odometry, R, acc):
    """(v, a): the base's linear velocity (world), the last one v_last plus dt times the
    accelerometer's acceleration a = R (f - b) - g, pulled towards the odometry at
    velocity_fusion_gain by their difference r while |r| is under velocity_fusion_gate
    (over it the odometry is rejected: a slip), b learnt from r
    (velocity_fusion_bias_gain) meanwhile; the odometry taken as it is after
    velocity_fusion_max_slip over the gate. Updates the slip timer and b in s."""
    c = config
    a = R @ (acc - s[L.vel_acc_bias]) - np.array([0.0, 0.0, GRAVITY])
    v_pred = v_last + dt * a
    r = v_odometry - v_pred
    n = float(np.linalg.norm(r))
    if n <= c.velocity_fusion_gate:
        s[L.slip_time] = 0.0
        s[L.vel_acc_bias] -= (dt * c.velocity_fusion_bias_gain) * (R.T @ r)
    else:
        s[L.slip_time] += dt
        if s[L.slip_time][0] > c.velocity_fusion_max_slip:
            s[L.slip_time] = 0.0
            return v_odometry.copy(), a
        return v_pred, a  # the odometry rejected: the accelerometer alone
    return v_pred + (dt * c.velocity_fusion_gain) * r, a
