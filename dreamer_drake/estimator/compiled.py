"""The compiled tick (dreamer_drake._core.EstimatorTick) behind EstimatorCore: the same
arithmetic as the reference's step modules, on the same state vector. The wheels'
kinematics are rebuilt from the control model once (each wheel a revolute child of the
floating base: its centre and axle fixed in the base frame), so a tick makes no pydrake
call; the map must be a model.terrain.Terrain (its boards are rebuilt in C++)."""

import numpy as np

from dreamer_drake import _core
from dreamer_drake.estimator.checks import encoder_message, imu_range_message
from dreamer_drake.estimator.config import FAULT_KINDS, EstimatorGains
from dreamer_drake.model.terrain import Terrain
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE as B

_CONFIG_FIELDS = (
    "period", "init_samples", "init_from_accelerometer", "calibrate_gyro_bias",
    "calibrate_accel_bias", "yaw_bias_tau", "yaw_bias_max_rate", "yaw_bias_max_speed",
    "wheel_deflection", "terrain_position_gain", "rolling_creep", "velocity_fusion_gain",
    "velocity_fusion_bias_gain", "velocity_fusion_gate", "velocity_fusion_max_slip",
    "velocity_fusion_tilt_gate", "imu_frozen_ticks", "gyro_max", "accel_min", "accel_max",
    "encoder_margin", "encoder_floor", "encoder_max_speed", "corner_band",
    "calibration_max_tilt_deg", "terrain_position_step", "terrain_position_min_slope",
    "terrain_position_max", "terrain_position_search", "terrain_position_search_gate",
    "level_start")
_ENCODER_KINDS = ("encoder_nonfinite", "encoder_jump", "encoder_velocity")


def wheel_geometry(core):
    """(p_BC, a_B, radius): per wheel (rows), its centre and axle in the base frame, from
    the control model's plant with the base at the origin."""
    plant = core.model.plant
    ctx = plant.CreateDefaultContext()
    q = plant.GetDefaultPositions().copy()
    q[core._quat] = [1.0, 0.0, 0.0, 0.0]
    q[core._pos] = 0.0
    plant.SetPositions(ctx, q)
    p, a = [], []
    for body in core.kinematics.wheel_bodies:
        X = plant.EvalBodyPoseInWorld(ctx, body)
        p.append(X.translation())
        a.append(X.rotation().matrix()[:, 2])  # the axle (WheelKinematics.Rows)
    return np.array(p), np.array(a), core.kinematics.radius.copy()


def ramp_of(terrain):
    """(foot_x, angle, length, width) of a model.terrain.Terrain, for the C++ map."""
    c = terrain.config
    return np.array([terrain.ramp_foot_x, terrain.ramp_angle(), c.ramp_length, c.ramp_width])


class CompiledTick:
    """EstimatorCore's tick on the compiled core; Tick() has _Step's contract (appends
    the faults' kinds and messages)."""

    @staticmethod
    def Make(core):
        """The compiled tick for `core`, or None where it cannot run it (a map that is
        not a model.terrain.Terrain)."""
        if core.terrain is not None and not isinstance(core.terrain, Terrain):
            return None
        return CompiledTick(core)

    def __init__(self, core):
        self.core = core
        L, c = core.layout, core.config
        layout = [getattr(L, name).start for name in L.COMPILED_FIELDS] + [L.size]
        bundle = [B.encoder_positions.start, B.encoder_velocities.start,
                  B.measured_torques.start, B.gyro.start, B.accelerometer.start]
        idx = core.model.indices
        wheel_v = idx.v_indices(["wheel_0", "wheel_1", "wheel_2"])
        indices = dict(
            nq=core.nq, nv=core.nv, quat=int(core._quat[0]), pos=int(core._pos[0]),
            base_v=int(core._base_v[0]), q_thorax=int(core._q_thorax),
            q_hip=int(core._q_hip), v_thorax=int(core._v_thorax), v_hip=int(core._v_hip),
            enc_q=[int(i) for i in core._enc_q], enc_v=[int(i) for i in core._enc_v],
            wheels=[int(i) for i in core._wheels],
            wheel_motors=[int(i) for i in core._wheel_motors],
            wheel_v=[int(i) for i in wheel_v])
        for name, block in (("quat", core._quat), ("pos", core._pos), ("base_v", core._base_v)):
            if not np.array_equal(block, np.arange(block[0], block[0] + len(block))):
                raise ValueError(f"estimator: the base's {name} indices are not contiguous")
        config = {name: float(getattr(c, name)) for name in _CONFIG_FIELDS}
        config["angular_velocity_gyro"] = float(c.angular_velocity_source == "gyro")
        p_BC, a_B, radius = wheel_geometry(core)
        self.geometry = (p_BC, a_B, radius)
        self._tick = _core.EstimatorTick(
            layout, bundle, indices, p_BC, a_B, radius, core._vlim.astype(float), config,
            ramp_of(core.terrain) if core.terrain is not None else None)
        self._imu_repeat = L.imu_repeat.start

    def Tick(self, s, bundle, gains, initial_pose, active, messages) -> np.ndarray:
        if isinstance(gains, EstimatorGains):
            gains = gains.ToVector()
        s_new, bits, masks = self._tick(s, bundle, gains, np.asarray(initial_pose, float))
        if bits:
            self._Messages(s, bundle, bits, masks, active, messages)
        return s_new

    def _Messages(self, s, bundle, bits, masks, active, messages):
        """The faults' kinds and messages as the reference words them."""
        gyro, acc = bundle[B.gyro], bundle[B.accelerometer]
        for k, kind in enumerate(FAULT_KINDS):
            if not bits & (1 << k):
                continue
            active.append(kind)
            if kind == "imu_nonfinite":
                messages.append(f"imu_nonfinite: gyro {gyro}, accel {acc}")
            elif kind == "imu_range":
                messages.append(imu_range_message(gyro, acc))
            elif kind == "imu_frozen":
                # The repeat count of this tick: the last one plus this sample.
                messages.append(f"imu_frozen: the same sample for "
                                f"{int(s[self._imu_repeat]) + 2} ticks")
            else:
                messages.append(encoder_message(kind, masks[_ENCODER_KINDS.index(kind)]))
