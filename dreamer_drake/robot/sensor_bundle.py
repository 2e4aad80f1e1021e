"""The sensor bundle: one vector port with every measurement the controller side reads,
in the same layout from the simulated robot and from the hardware interface.

Layout (SENSOR_BUNDLE_SIZE = 46 values; the block sizes are derived from the joint
lists of robot_indices.py, the one source of truth):
  encoder_positions   13  rad, ENCODER_JOINTS order (wheels, torso incl. thorax, arm)
  encoder_velocities  13  rad/s, same order
  measured_torques    12  N m, ACTUATED_JOINTS order (applied motor torques)
  gyro                 3  rad/s, base IMU frame (= base_link frame)
  accelerometer        3  m/s^2, specific force in the IMU frame (+g up at rest)
  motor_enable         2  1.0/0.0: upper body motors, base (wheel) motors
"""

import numpy as np

from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, ENCODER_JOINTS

_BLOCKS = (("encoder_positions", len(ENCODER_JOINTS)),
           ("encoder_velocities", len(ENCODER_JOINTS)),
           ("measured_torques", len(ACTUATED_JOINTS)),
           ("gyro", 3),
           ("accelerometer", 3),
           ("motor_enable", 2))


class SensorBundleLayout:
    """Slices of each block in the bundle vector (read-only attributes)."""

    __slots__ = tuple(name for name, _ in _BLOCKS) + ("size",)

    def __init__(self):
        start = 0
        for name, n in _BLOCKS:
            object.__setattr__(self, name, slice(start, start + n))
            start += n
        object.__setattr__(self, "size", start)

    def __setattr__(self, name, value):
        raise AttributeError("SensorBundleLayout is read-only")

    def __repr__(self):
        return "SensorBundleLayout(" + ", ".join(
            f"{n}={getattr(self, n).start}:{getattr(self, n).stop}" for n, _ in _BLOCKS) \
            + f", size={self.size})"


SENSOR_BUNDLE = SensorBundleLayout()
SENSOR_BUNDLE_SIZE = SENSOR_BUNDLE.size
assert len(ENCODER_JOINTS) == 13 and len(ACTUATED_JOINTS) == 12 and SENSOR_BUNDLE_SIZE == 46


def pack_sensor_bundle(encoder_positions, encoder_velocities, measured_torques, gyro,
                       accelerometer, motor_enable=(1.0, 1.0)) -> np.ndarray:
    x = np.empty(SENSOR_BUNDLE_SIZE)
    L = SENSOR_BUNDLE
    x[L.encoder_positions] = encoder_positions
    x[L.encoder_velocities] = encoder_velocities
    x[L.measured_torques] = measured_torques
    x[L.gyro] = gyro
    x[L.accelerometer] = accelerometer
    x[L.motor_enable] = motor_enable
    return x
