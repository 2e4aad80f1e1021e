"""The sensor bundle: one vector port with every measurement the controller side reads,
in the same layout from the simulated robot and from the hardware interface.

Layout (SENSOR_BUNDLE_SIZE = 50 values):
  encoder_positions   15  rad, ENCODER_JOINTS order (wheels, torso incl. thorax, arm)
  encoder_velocities  15  rad/s, same order
  measured_torques    12  N m, ACTUATED_JOINTS order (applied motor torques)
  gyro                 3  rad/s, base IMU frame (= base_link frame)
  accelerometer        3  m/s^2, specific force in the IMU frame (+g up at rest)
  motor_enable         2  1.0/0.0: upper body motors, base (wheel) motors
"""

from dataclasses import dataclass

import numpy as np

from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, ENCODER_JOINTS


@dataclass(frozen=True)
class SensorBundleLayout:
    encoder_positions: slice = slice(0, 15)
    encoder_velocities: slice = slice(15, 30)
    measured_torques: slice = slice(30, 42)
    gyro: slice = slice(42, 45)
    accelerometer: slice = slice(45, 48)
    motor_enable: slice = slice(48, 50)
    size: int = 50


SENSOR_BUNDLE = SensorBundleLayout()
SENSOR_BUNDLE_SIZE = SENSOR_BUNDLE.size
assert len(ENCODER_JOINTS) == 15 and len(ACTUATED_JOINTS) == 12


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
