"""Conversions between the sensor bundle / motor torques and the LCM messages, and the
checks a received message must pass (pure functions, shared by both ends of the link).

A status message is decoded into the sensor bundle (robot/sensor_bundle.py) by NAME:
every joint of ENCODER_JOINTS and every actuator of ACTUATED_JOINTS must be present
exactly once, and no other name; every number finite. A command is decoded into the
12 motor torques (ACTUATED_JOINTS order) by the same rules, and its mode must be one
of MODE_OFF, MODE_DAMP, MODE_RUN. A message that fails raises MessageError, whose
`reason` is one of REJECT_REASONS (the key under which the receiver counts it). A
packet that did not decode at all (guard.py: bad_fingerprint, malformed) reaches
these functions as an Undecodable message, which raises its own MessageError.
"""

from functools import lru_cache
import math
import struct

import numpy as np

from dreamer_drake.hardware.lcmtypes import (
    MODE_DAMP, MODE_NAMES, MODE_OFF, MODE_RUN, dreamer_command_t, dreamer_status_t)
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, ENCODER_JOINTS
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE, SENSOR_BUNDLE_SIZE

STATUS_CHANNEL = "DREAMER_STATUS"
COMMAND_CHANNEL = "DREAMER_COMMAND"

# Every reason a receiver rejects a message for (the keys of its `rejected` counts):
# content (these functions), bytes (guard.py), order and time (order.py), the motor
# server's own checks (simulated_robot_lcm.py) and the session (session.py).
REJECT_REASONS = ("missing_name", "unknown_name", "duplicate_name", "size", "nonfinite",
                  "bad_mode", "bad_fingerprint", "malformed", "old_sequence",
                  "sequence_jump", "time_backwards", "time_jump", "over_limit",
                  "unknown_status", "stale_status", "unauthenticated", "foreign_session")
MODES = (MODE_OFF, MODE_DAMP, MODE_RUN)

_JOINTS = list(ENCODER_JOINTS)
_ACTUATORS = list(ACTUATED_JOINTS)


class MessageError(ValueError):
    def __init__(self, reason: str, detail: str):
        assert reason in REJECT_REASONS
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


@lru_cache(maxsize=64)
def _name_map(names: tuple, expected: tuple, what: str):
    """Index into `names` of each expected name; raises MessageError."""
    seen = {}
    for k, n in enumerate(names):
        if n in seen:
            raise MessageError("duplicate_name", f"{what} '{n}' appears twice")
        seen[n] = k
    missing = [n for n in expected if n not in seen]
    if missing:
        raise MessageError("missing_name", f"{what}s {missing} missing")
    unknown = [n for n in names if n not in expected]
    if unknown:
        raise MessageError("unknown_name", f"unknown {what}s {unknown}")
    return np.array([seen[n] for n in expected], dtype=int)


def _map(names, expected, what):
    try:
        return _name_map(tuple(names), tuple(expected), what)
    except MessageError:
        raise
    except TypeError:  # unhashable or not strings
        raise MessageError("size", f"{what} names are not a list of strings") from None


def _finite(what, values):
    a = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(a)):
        bad = int(np.flatnonzero(~np.isfinite(a))[0])
        raise MessageError("nonfinite", f"{what}[{bad}] = {a.flat[bad]}")
    return a


def status_from_bundle(bundle, *, utime: int, sequence: int, mode: int = MODE_RUN,
                       last_command_sequence: int = -1,
                       second_source: bool = False) -> dreamer_status_t:
    """The status message of one sensor-bundle sample."""
    x = np.asarray(bundle, dtype=float)
    L = SENSOR_BUNDLE
    msg = dreamer_status_t()
    msg.utime = int(utime)
    msg.sequence = int(sequence)
    msg.num_joints = len(_JOINTS)
    msg.joint_names = _JOINTS
    msg.position = x[L.encoder_positions].tolist()
    msg.velocity = x[L.encoder_velocities].tolist()
    msg.num_actuators = len(_ACTUATORS)
    msg.actuator_names = _ACTUATORS
    msg.measured_torque = x[L.measured_torques].tolist()
    msg.imu_angular_velocity = x[L.gyro].tolist()
    msg.imu_linear_acceleration = x[L.accelerometer].tolist()
    enable = x[L.motor_enable]
    msg.upper_body_enabled = bool(enable[0] > 0.5)
    msg.base_enabled = bool(enable[1] > 0.5)
    msg.mode = int(mode)
    msg.last_command_sequence = int(last_command_sequence)
    msg.second_source = bool(second_source)
    msg.session = 0
    msg.mac = bytes(32)  # (session.py signs)
    return msg


def status_present(msg) -> bool:
    """False for the receiver's default (never-received) message."""
    return not (msg.sequence == 0 and msg.utime == 0 and msg.num_joints == 0
                and msg.num_actuators == 0)


def _raise_undecodable(msg) -> None:
    error = getattr(msg, "error", None)  # only guard.py's Undecodable messages have one
    if error is not None:
        raise error


def decode_status(msg) -> np.ndarray:
    """The sensor bundle (46) of a status message; raises MessageError."""
    _raise_undecodable(msg)
    if not (msg.num_joints == len(msg.joint_names) == len(msg.position) == len(msg.velocity)):
        raise MessageError("size", f"num_joints {msg.num_joints}, {len(msg.joint_names)} names, "
                           f"{len(msg.position)} positions, {len(msg.velocity)} velocities")
    if not (msg.num_actuators == len(msg.actuator_names) == len(msg.measured_torque)):
        raise MessageError("size", f"num_actuators {msg.num_actuators}, "
                           f"{len(msg.actuator_names)} names, {len(msg.measured_torque)} torques")
    if len(msg.imu_angular_velocity) != 3 or len(msg.imu_linear_acceleration) != 3:
        raise MessageError("size", "IMU vectors must have 3 values")
    jmap = _map(msg.joint_names, _JOINTS, "joint")
    amap = _map(msg.actuator_names, _ACTUATORS, "actuator")
    L = SENSOR_BUNDLE
    x = np.empty(SENSOR_BUNDLE_SIZE)
    x[L.encoder_positions] = _finite("position", msg.position)[jmap]
    x[L.encoder_velocities] = _finite("velocity", msg.velocity)[jmap]
    x[L.measured_torques] = _finite("measured_torque", msg.measured_torque)[amap]
    x[L.gyro] = _finite("imu_angular_velocity", msg.imu_angular_velocity)
    x[L.accelerometer] = _finite("imu_linear_acceleration", msg.imu_linear_acceleration)
    x[L.motor_enable] = (1.0 if msg.upper_body_enabled else 0.0,
                         1.0 if msg.base_enabled else 0.0)
    return x


def command_from_torques(torques, *, utime: int, sequence: int, status_sequence: int,
                         mode: int) -> dreamer_command_t:
    msg = dreamer_command_t()
    msg.utime = int(utime)
    msg.sequence = int(sequence)
    msg.status_sequence = int(status_sequence)
    msg.mode = int(mode)
    msg.num_actuators = len(_ACTUATORS)
    msg.actuator_names = _ACTUATORS
    msg.torque = [float(v) for v in torques]
    msg.session = 0
    msg.mac = bytes(32)  # (session.py signs)
    return msg


def command_present(msg) -> bool:
    return not (msg.sequence == 0 and msg.utime == 0 and msg.num_actuators == 0)


def decode_command(msg) -> tuple[int, np.ndarray]:
    """(mode, torques (12, ACTUATED_JOINTS order)) of a command; raises MessageError.
    The torques are checked in every mode (a sender that puts NaN anywhere is broken)."""
    _raise_undecodable(msg)
    if msg.mode not in MODES:
        raise MessageError("bad_mode", f"mode {msg.mode}, allowed {MODE_NAMES}")
    if not (msg.num_actuators == len(msg.actuator_names) == len(msg.torque)):
        raise MessageError("size", f"num_actuators {msg.num_actuators}, "
                           f"{len(msg.actuator_names)} names, {len(msg.torque)} torques")
    amap = _map(msg.actuator_names, _ACTUATORS, "actuator")
    return int(msg.mode), _finite("torque", msg.torque)[amap]


# Raw-bytes peeks (after the 8-byte fingerprint: utime, sequence, ... as big-endian
# int64), for latency probes that must not decode whole messages.
def peek_status_sequence(data: bytes) -> int:
    return struct.unpack_from(">q", data, 16)[0]


def peek_command(data: bytes) -> tuple[int, int, int]:
    """(utime, sequence, status_sequence) of a command's bytes."""
    return struct.unpack_from(">qqq", data, 8)


def peek_status(data: bytes) -> tuple[int, int]:
    """(utime, sequence) of a status's bytes."""
    return struct.unpack_from(">qq", data, 8)


def utime_of(t: float) -> int:
    return int(math.floor(t * 1e6 + 0.5))


__all__ = ["STATUS_CHANNEL", "COMMAND_CHANNEL", "REJECT_REASONS", "MessageError",
           "status_from_bundle", "decode_status", "status_present", "command_from_torques",
           "decode_command", "command_present", "peek_status_sequence", "peek_command",
           "peek_status", "utime_of", "MODE_OFF", "MODE_DAMP", "MODE_RUN", "MODE_NAMES"]
