"""Sensor bundle <-> status message and torques <-> command: exact round trips, the
mapping by name (any order), and every rejection reason."""

import math

import numpy as np
import pytest

from dreamer_drake.hardware.lcmtypes import (
    MODE_DAMP, MODE_RUN, dreamer_command_t, dreamer_status_t)
from dreamer_drake.hardware.messages import (
    MessageError, command_from_torques, decode_command, decode_status, peek_command,
    peek_status, status_from_bundle)
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, ENCODER_JOINTS
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE, SENSOR_BUNDLE_SIZE


def bundle(seed=0):
    x = np.random.default_rng(seed).normal(size=SENSOR_BUNDLE_SIZE)
    x[SENSOR_BUNDLE.motor_enable] = (1.0, 0.0)
    return x


def wire(msg):
    return type(msg).decode(msg.encode())


def test_status_round_trip_is_exact():
    x = bundle()
    msg = wire(status_from_bundle(x, utime=1000, sequence=7, mode=MODE_RUN,
                                  last_command_sequence=3))
    assert msg.joint_names == list(ENCODER_JOINTS)
    assert msg.actuator_names == list(ACTUATED_JOINTS)
    np.testing.assert_array_equal(decode_status(msg), x)
    assert peek_status(msg.encode()) == (1000, 7)


def test_status_is_mapped_by_name():
    x = bundle(1)
    msg = status_from_bundle(x, utime=0, sequence=1)
    order = np.random.default_rng(2).permutation(len(ENCODER_JOINTS))
    msg.joint_names = [msg.joint_names[i] for i in order]
    msg.position = [msg.position[i] for i in order]
    msg.velocity = [msg.velocity[i] for i in order]
    aorder = np.arange(len(ACTUATED_JOINTS))[::-1]
    msg.actuator_names = [msg.actuator_names[i] for i in aorder]
    msg.measured_torque = [msg.measured_torque[i] for i in aorder]
    np.testing.assert_array_equal(decode_status(wire(msg)), x)


def _status():
    return status_from_bundle(bundle(3), utime=5, sequence=9)


def _drop_joint(msg, k):
    msg.num_joints -= 1
    for name in ("joint_names", "position", "velocity"):
        v = list(getattr(msg, name))
        del v[k]
        setattr(msg, name, v)


@pytest.mark.parametrize("case, reason", [
    ("missing_joint", "missing_name"), ("unknown_joint", "unknown_name"),
    ("duplicate_joint", "duplicate_name"), ("missing_actuator", "missing_name"),
    ("nan_position", "nonfinite"), ("inf_velocity", "nonfinite"),
    ("nan_torque", "nonfinite"), ("nan_gyro", "nonfinite"), ("inf_accel", "nonfinite"),
    ("short_positions", "size"), ("imu_size", "size")])
def test_status_rejections(case, reason):
    msg = _status()
    if case == "missing_joint":
        _drop_joint(msg, 4)
    elif case == "unknown_joint":  # one joint too many
        msg.num_joints += 1
        msg.joint_names = list(msg.joint_names) + ["left_j0"]
        msg.position = list(msg.position) + [0.0]
        msg.velocity = list(msg.velocity) + [0.0]
    elif case == "duplicate_joint":
        msg.joint_names = list(msg.joint_names)
        msg.joint_names[2] = msg.joint_names[3]
    elif case == "missing_actuator":
        msg.num_actuators -= 1
        msg.actuator_names = msg.actuator_names[:-1]
        msg.measured_torque = msg.measured_torque[:-1]
    elif case == "nan_position":
        msg.position[5] = math.nan
    elif case == "inf_velocity":
        msg.velocity[0] = math.inf
    elif case == "nan_torque":
        msg.measured_torque[11] = math.nan
    elif case == "nan_gyro":
        msg.imu_angular_velocity[1] = math.nan
    elif case == "inf_accel":
        msg.imu_linear_acceleration[2] = -math.inf
    elif case == "short_positions":
        msg.position = msg.position[:-1]  # not encodable: only an in-process message
    elif case == "imu_size":
        msg.imu_angular_velocity = [0.0, 0.0]
    if case not in ("short_positions", "imu_size"):
        msg = wire(msg)
    with pytest.raises(MessageError) as e:
        decode_status(msg)
    assert e.value.reason == reason, str(e.value)


def test_command_round_trip_and_rejections():
    tau = np.linspace(-3.0, 4.0, len(ACTUATED_JOINTS))
    msg = wire(command_from_torques(tau, utime=11, sequence=12, status_sequence=10,
                                    mode=MODE_RUN))
    mode, out = decode_command(msg)
    assert mode == MODE_RUN
    np.testing.assert_array_equal(out, tau)
    assert peek_command(msg.encode()) == (11, 12, 10)
    bad = command_from_torques(tau, utime=0, sequence=1, status_sequence=-1, mode=MODE_DAMP)
    bad.torque[3] = math.nan
    with pytest.raises(MessageError) as e:
        decode_command(wire(bad))
    assert e.value.reason == "nonfinite"
    bad = command_from_torques(tau, utime=0, sequence=1, status_sequence=-1, mode=7)
    with pytest.raises(MessageError) as e:
        decode_command(wire(bad))
    assert e.value.reason == "bad_mode"
    bad = command_from_torques(tau, utime=0, sequence=1, status_sequence=-1, mode=MODE_RUN)
    bad.actuator_names = list(bad.actuator_names)
    bad.actuator_names[0] = "thorax_pitch"  # not a motor: wheel_0 is missing
    with pytest.raises(MessageError) as e:
        decode_command(wire(bad))
    assert e.value.reason == "missing_name"
    bad = command_from_torques(tau, utime=0, sequence=1, status_sequence=-1, mode=MODE_RUN)
    bad.num_actuators += 1
    bad.actuator_names = list(bad.actuator_names) + ["thorax_pitch"]
    bad.torque = list(bad.torque) + [0.0]
    with pytest.raises(MessageError) as e:
        decode_command(wire(bad))
    assert e.value.reason == "unknown_name"
    empty = dreamer_command_t()
    with pytest.raises(MessageError) as e:
        decode_command(empty)
    assert e.value.reason == "missing_name"


def test_status_default_message_is_not_valid():
    with pytest.raises(MessageError):
        decode_status(dreamer_status_t())
