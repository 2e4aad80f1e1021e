"""The sensor checks (the module docstring of estimator.py, step 1): an IMU sample is
used only if finite, in range and not frozen; each encoder sample is accepted or
replaced by the joint's last good one."""

import numpy as np

from dreamer_drake.model.robot_indices import ENCODER_JOINTS


def check_imu(s, L, config, gyro, acc, active, messages) -> bool:
    """Whether the IMU sample (gyro, acc) is usable; updates the frozen-sample counter
    in the state s (layout L) and appends the fault's kind and message if not."""
    c = config
    sample = np.concatenate([gyro, acc])
    same = bool(np.array_equal(sample, s[L.imu_last]))
    s[L.imu_repeat] = s[L.imu_repeat] + 1 if same else 0
    s[L.imu_last] = sample
    if not np.all(np.isfinite(sample)):
        active.append("imu_nonfinite")
        messages.append(f"imu_nonfinite: gyro {gyro}, accel {acc}")
        return False
    a = float(np.linalg.norm(acc))
    if float(np.linalg.norm(gyro)) > c.gyro_max or not (c.accel_min <= a <= c.accel_max):
        active.append("imu_range")
        messages.append(imu_range_message(gyro, acc))
        return False
    if c.imu_frozen_ticks > 0 and s[L.imu_repeat][0] > c.imu_frozen_ticks:
        active.append("imu_frozen")
        messages.append(f"imu_frozen: the same sample for {int(s[L.imu_repeat][0]) + 1} "
                        "ticks")
        return False
    return True


def imu_range_message(gyro, acc) -> str:
    return (f"imu_range: |gyro| {np.linalg.norm(gyro):.3g} rad/s, "
            f"|accel| {np.linalg.norm(acc):.3g} m/s^2")


def encoder_message(kind, bad) -> str:
    """The message of an encoder fault of `kind` on the joints where `bad`."""
    return f"{kind}: {', '.join(ENCODER_JOINTS[i] for i in np.flatnonzero(bad))}"


def check_encoders(s, L, config, vlim, dt, q_in, v_in, active, messages, check_jumps=True):
    """Accepts each joint's sample or keeps its last good one; returns (q, v, ok).
    vlim: the joints' velocity limits. Jumps are checked once initialized (before, no
    sample is trusted enough to be the reference: an interface that starts with zeros
    would lock the estimate)."""
    c = config
    q_good, v_good, since = s[L.enc_q], s[L.enc_v], s[L.enc_since]
    finite = np.isfinite(q_in) & np.isfinite(v_in)
    with np.errstate(invalid="ignore"):
        v_max = np.maximum(c.encoder_margin * vlim + c.encoder_floor / dt,
                           c.encoder_max_speed)
        fast = finite & ~(np.abs(v_in) <= v_max)
        # The joint may have moved at its rated speed or at the speed reported (now or
        # at its last good sample), with the margin.
        speed = np.maximum(vlim, np.maximum(np.where(fast, 0.0, np.abs(v_in)),
                                            np.abs(v_good)))
        jump_limit = c.encoder_margin * speed * dt * (1.0 + since) + c.encoder_floor
        jump = finite & ~(np.abs(q_in - q_good) <= jump_limit) if check_jumps \
            else np.zeros(len(q_in), bool)
        fast = fast & ~jump
    ok = finite & ~jump & ~fast
    for kind, bad in (("encoder_nonfinite", ~finite), ("encoder_jump", jump),
                      ("encoder_velocity", fast)):
        if np.any(bad):
            active.append(kind)
            messages.append(encoder_message(kind, bad))
    q = np.where(ok, q_in, q_good)
    v = np.where(ok, v_in, v_good)
    s[L.enc_q] = q
    s[L.enc_v] = v
    s[L.enc_since] = np.where(ok, 0.0, since + 1.0)
    return q, v, ok
