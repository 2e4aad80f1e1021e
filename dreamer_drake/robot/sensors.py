"""Simulated sensors of Dreamer: base IMU (Drake's Gyroscope and Accelerometer on
base_link), joint encoders (every joint of ENCODER_JOINTS, wheels included), measured
motor torques and the motor-enable flags, sampled with a zero-order hold at the sensor
rate and packed into the sensor bundle (dreamer_drake.robot.sensor_bundle).

What each channel models (SensorConfig holds every figure):
  gyro           Drake Gyroscope on base_link (IMU frame = base_link frame): the body's
                 angular velocity in the IMU frame, through the IMU's low-pass filter
                 (imu_bandwidth_hz), + constant bias + white noise.
  accelerometer  Drake Accelerometer on base_link with the plant's gravity passed in, so
                 it reads the specific force (+9.81 along the IMU's up axis at rest),
                 through the same low-pass, + constant bias + white noise.
  encoder pos.   the joint angle quantized to `encoder_resolution` (no other noise).
  encoder vel.   encoder_velocity_mode "measured" (default): the plant's true joint
                 velocity + white noise (a motor controller that reports a velocity);
                 "finite_difference": (quantized q_k - quantized q_{k-1}) / sample_period,
                 as a plain incremental encoder read at the sensor rate gives it.
  torques        the motor torques actually applied: the motor-limit saturation's output
                 (ACTUATED_JOINTS order), + optional white noise.
  motor_enable   constant flags from the config (upper body, base).

Sampling: one LeafSystem (SensorSampler) samples all channels at t = k * sample_period
(periodic discrete update; an initialization event takes the first sample at the
initial state) and outputs the held sample. At the default 1 kHz (the plant's step), a
periodic reader (the estimator) at t_k reads a bundle of the same plant state as
SimulatedRobot's true_state read at t_k (tests/test_sensors.py); at a longer sample
period the held sample ages by up to one period.

Noise is reproducible: sample k's noise is drawn from a counter-based generator keyed by
(seed, k // 1000), so the same seed gives the same noise in every run and every context.
"""

from dataclasses import dataclass, field
import math

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import Accelerometer, Gyroscope

from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, BASE_BODY, ENCODER_JOINTS
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE, SENSOR_BUNDLE_SIZE

ENCODER_VELOCITY_MODES = ("measured", "finite_difference")


@dataclass
class SensorConfig:
    # Sensor sample period (s): the bundle is a zero-order hold at this rate (1 kHz).
    sample_period: float = 0.001
    # Bandwidth (Hz) of the IMU's internal digital low-pass filter on gyro and
    # accelerometer (first order, at the sample rate; MEMS IMUs offer 20-500 Hz);
    # 0: none. It keeps the rollers' contact spikes (up to ~6 g for 1 ms in the
    # simulation) from aliasing into the samples, as the part's filter does.
    imu_bandwidth_hz: float = 100.0
    # Master switch of the noise and bias terms below (False: ideal sensors, only the
    # encoder quantization and the sampling remain).
    noise: bool = True
    # Seed of the noise generator (same seed, same noise).
    seed: int = 0
    # Gyro white noise per sample (rad/s, std): 0.003 rad/s at 1 kHz is a noise density
    # of ~0.008 deg/s/sqrt(Hz), a good MEMS IMU.
    gyro_noise_std: float = 0.003
    # Gyro constant bias (rad/s, IMU frame): ~0.1 deg/s per axis, an uncalibrated MEMS
    # gyro's turn-on bias.
    gyro_bias: list[float] = field(default_factory=lambda: [0.0017, -0.0012, 0.0015])
    # Accelerometer white noise per sample (m/s^2, std): ~2 mg.
    accel_noise_std: float = 0.02
    # Accelerometer constant bias (m/s^2, IMU frame): 2-3 mg, a calibrated MEMS part.
    # A bias b tilts the gravity direction by ~|b_xy| / g (0.12 deg here); no
    # estimator can remove it without an external reference.
    accel_bias: list[float] = field(default_factory=lambda: [0.02, -0.015, 0.03])
    # Encoder quantization step (rad): 16 bits per joint turn.
    encoder_resolution: float = 2 * math.pi / 2 ** 16
    # "measured" (true velocity + noise) or "finite_difference" (of quantized positions).
    encoder_velocity_mode: str = "measured"
    # White noise of the "measured" encoder velocities (rad/s, std).
    encoder_velocity_noise_std: float = 0.01
    # White noise of the measured torques (N m, std).
    torque_noise_std: float = 0.0
    # Motor-enable flags reported in the bundle: upper body motors, base (wheel) motors.
    motor_enable: list[float] = field(default_factory=lambda: [1.0, 1.0])
    # Constant offset of an encoder's position (rad) by joint name (ENCODER_JOINTS), a
    # calibration error; applied before the quantization, whatever `noise` says.
    encoder_bias: dict[str, float] = field(default_factory=dict)

    def Validate(self, where: str = "sensors") -> None:
        if not self.sample_period > 0:
            raise ValueError(f"{where}.sample_period: must be > 0 s, got {self.sample_period}")
        if not (self.imu_bandwidth_hz >= 0 and math.isfinite(self.imu_bandwidth_hz)):
            raise ValueError(f"{where}.imu_bandwidth_hz: must be finite and >= 0, got "
                             f"{self.imu_bandwidth_hz}")
        for name in ("gyro_noise_std", "accel_noise_std", "encoder_velocity_noise_std",
                     "torque_noise_std", "encoder_resolution"):
            value = getattr(self, name)
            if not (value >= 0 and math.isfinite(value)):
                raise ValueError(f"{where}.{name}: must be finite and >= 0, got {value}")
        for name, n in (("gyro_bias", 3), ("accel_bias", 3), ("motor_enable", 2)):
            value = np.asarray(getattr(self, name), float)
            if value.shape != (n,) or not np.all(np.isfinite(value)):
                raise ValueError(f"{where}.{name}: must be {n} finite numbers, got "
                                 f"{getattr(self, name)}")
        for name, value in self.encoder_bias.items():
            if name not in ENCODER_JOINTS:
                raise ValueError(f"{where}.encoder_bias.{name}: no encoder on '{name}'; "
                                 f"allowed {list(ENCODER_JOINTS)}")
            if not math.isfinite(value):
                raise ValueError(f"{where}.encoder_bias.{name}: must be finite, got {value}")
        if self.encoder_velocity_mode not in ENCODER_VELOCITY_MODES:
            raise ValueError(f"{where}.encoder_velocity_mode: unknown mode "
                             f"'{self.encoder_velocity_mode}', allowed "
                             f"{list(ENCODER_VELOCITY_MODES)}")


_NOISE_BLOCK = 1000  # samples per generator block
# Noise vector of one sample: gyro 3, accel 3, encoder velocities 15, torques 12.
_N_GYRO, _N_ACC, _N_ENC, _N_TAU = 3, 3, len(ENCODER_JOINTS), len(ACTUATED_JOINTS)
_NOISE_WIDTH = _N_GYRO + _N_ACC + _N_ENC + _N_TAU


class SensorSampler(LeafSystem):
    """Samples the IMU, encoders and torques at the sensor rate into the sensor bundle.

      in   plant_state      the simulated plant's full state (q, v)
      in   gyro             3, Drake Gyroscope's measurement (rad/s, IMU frame)
      in   accelerometer    3, Drake Accelerometer's measurement (m/s^2, IMU frame)
      in   applied_torques  12, ACTUATED_JOINTS order (after the motor limits)
      out  sensor_bundle    50, the layout of sensor_bundle.py
    """

    def __init__(self, sim_indices, config: SensorConfig | None = None):
        super().__init__()
        self.config = config or SensorConfig()
        self.config.Validate()
        c = self.config
        self._q_idx = sim_indices.q_indices(ENCODER_JOINTS)
        self._v_idx = sim_indices.nq + sim_indices.v_indices(ENCODER_JOINTS)
        self._period = float(c.sample_period)
        self._res = float(c.encoder_resolution)
        self._encoder_bias = np.array([c.encoder_bias.get(n, 0.0) for n in ENCODER_JOINTS])
        self._fd = c.encoder_velocity_mode == "finite_difference"
        on = 1.0 if c.noise else 0.0
        self._gyro_bias = on * np.asarray(c.gyro_bias, float)
        self._accel_bias = on * np.asarray(c.accel_bias, float)
        self._std = on * np.concatenate([
            np.full(_N_GYRO, c.gyro_noise_std), np.full(_N_ACC, c.accel_noise_std),
            np.full(_N_ENC, 0.0 if self._fd else c.encoder_velocity_noise_std),
            np.full(_N_TAU, c.torque_noise_std)])
        self._any_noise = bool(np.any(self._std > 0))
        # First-order low-pass y += alpha (x - y) at the sample rate.
        self._alpha = 1.0 if c.imu_bandwidth_hz <= 0 else \
            1.0 - math.exp(-2 * math.pi * c.imu_bandwidth_hz * self._period)
        self._block = (None, None)  # (block index, scaled noise samples): a pure cache
        self._no_noise = np.zeros(_NOISE_WIDTH)
        self._no_noise.flags.writeable = False
        self._motor_enable = np.asarray(c.motor_enable, float)
        self._x_in = self.DeclareVectorInputPort(
            "plant_state", sim_indices.nq + sim_indices.nv)
        self._gyro_in = self.DeclareVectorInputPort("gyro", 3)
        self._accel_in = self.DeclareVectorInputPort("accelerometer", 3)
        self._tau_in = self.DeclareVectorInputPort("applied_torques", len(ACTUATED_JOINTS))
        # State: the held bundle, the previous quantized positions (finite
        # differences), the IMU low-pass state (gyro, accel; no bias or noise), the
        # sample counter.
        self._n = SENSOR_BUNDLE_SIZE
        self._prev = slice(self._n, self._n + _N_ENC)
        self._imu = slice(self._n + _N_ENC, self._n + _N_ENC + 6)
        self._state_size = self._n + _N_ENC + 6 + 1
        self._out = np.empty(self._state_size)  # _Measure's work buffer
        self._state = self.DeclareDiscreteState(self._state_size)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._Sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._Initialize)
        self.DeclareVectorOutputPort("sensor_bundle", self._n, self._Output,
                                     prerequisites_of_calc={self.xd_ticket()})

    def _noise(self, k: int) -> np.ndarray:
        """Sample k's noise (a row of a block drawn once per _NOISE_BLOCK samples;
        read-only)."""
        if not self._any_noise:
            return self._no_noise
        block, i = divmod(max(k, 0), _NOISE_BLOCK)
        if self._block[0] != block:
            gen = np.random.Generator(np.random.Philox(key=int(self.config.seed),
                                                       counter=block))
            self._block = (block, gen.standard_normal((_NOISE_BLOCK, _NOISE_WIDTH)) * self._std)
        return self._block[1][i]

    def _Measure(self, context, held) -> np.ndarray:
        """The next state from the plant's outputs (held: the current state, None at
        initialization). Returns a work buffer of this system, overwritten by the next
        call (the caller copies it into the state)."""
        k = int(round(context.get_time() / self._period))
        x = self._x_in.Eval(context)
        w = self._noise(k)
        L = SENSOR_BUNDLE
        out = self._out
        q = out[self._prev]  # the quantized positions, also held for finite differences
        np.add(x[self._q_idx], self._encoder_bias, out=q)
        if self._res > 0:
            np.divide(q, self._res, out=q)
            np.round(q, out=q)
            np.multiply(q, self._res, out=q)
        qd = out[L.encoder_velocities]
        if self._fd:
            if held is None:
                qd[:] = 0.0
            else:
                np.subtract(q, held[self._prev], out=qd)
                np.divide(qd, self._period, out=qd)
        else:
            np.add(x[self._v_idx], w[6:6 + _N_ENC], out=qd)
        out[L.encoder_positions] = q
        imu = out[self._imu]  # the low-pass state (no bias or noise)
        imu[:3] = self._gyro_in.Eval(context)
        imu[3:] = self._accel_in.Eval(context)
        if held is not None:
            before = held[self._imu]
            imu -= before
            imu *= self._alpha
            imu += before
        np.add(self._tau_in.Eval(context), w[6 + _N_ENC:], out=out[L.measured_torques])
        g = out[L.gyro]
        np.add(imu[:3], self._gyro_bias, out=g)
        g += w[0:3]
        a = out[L.accelerometer]
        np.add(imu[3:], self._accel_bias, out=a)
        a += w[3:6]
        out[L.motor_enable] = self._motor_enable
        out[-1] = k
        return out

    def _Initialize(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            self._Measure(context, None))

    def _Sample(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            self._Measure(context, context.get_discrete_state(self._state).value()))

    def _Output(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._state).value()[:self._n])


@dataclass
class SimulatedSensors:
    gyroscope: Gyroscope
    accelerometer: Accelerometer
    sampler: SensorSampler


def AddSimulatedSensors(builder, sim, applied_torques_port,
                        config: SensorConfig | None = None) -> SimulatedSensors:
    """Adds the base IMU (Drake Gyroscope + Accelerometer on base_link, gravity from the
    plant) and the SensorSampler to `builder`, wired to the simulated plant `sim`
    (a SimulatedPlant) and to `applied_torques_port` (12, ACTUATED_JOINTS order).
    The bundle is sampler.get_output_port()."""
    plant = sim.plant
    base = plant.GetBodyByName(BASE_BODY, sim.model_instance)
    X_BS = RigidTransform()  # IMU frame = base_link frame (sensor_bundle.py)
    gyro = builder.AddNamedSystem("base_gyroscope", Gyroscope(base, X_BS))
    accel = builder.AddNamedSystem("base_accelerometer", Accelerometer(
        base, X_BS, plant.gravity_field().gravity_vector()))
    builder.Connect(plant.get_body_poses_output_port(), gyro.get_body_poses_input_port())
    builder.Connect(plant.get_body_spatial_velocities_output_port(),
                    gyro.get_body_velocities_input_port())
    builder.Connect(plant.get_body_poses_output_port(), accel.get_body_poses_input_port())
    builder.Connect(plant.get_body_spatial_velocities_output_port(),
                    accel.get_body_velocities_input_port())
    builder.Connect(plant.get_body_spatial_accelerations_output_port(),
                    accel.get_body_accelerations_input_port())
    sampler = builder.AddNamedSystem("sensor_sampler", SensorSampler(sim.indices, config))
    builder.Connect(plant.get_state_output_port(), sampler.GetInputPort("plant_state"))
    builder.Connect(gyro.get_measurement_output_port(), sampler.GetInputPort("gyro"))
    builder.Connect(accel.get_measurement_output_port(), sampler.GetInputPort("accelerometer"))
    builder.Connect(applied_torques_port, sampler.GetInputPort("applied_torques"))
    return SimulatedSensors(gyro, accel, sampler)
