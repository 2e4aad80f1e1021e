"""EstimatorCore: one tick of the estimator (the module docstring of estimator.py),
independent of the systems framework, on one of two backends: "compiled" (the C++ core,
dreamer_drake._core.EstimatorTick) or "reference" (this package's numpy code, one module
per step: checks, calibration, attitude, odometry, fusion, terrain_map)."""

import math

import numpy as np

from dreamer_drake.estimator.attitude import dead_reckon, mahony_update, quat_to_matrix
from dreamer_drake.estimator.calibration import (
    accumulate_window, close_window, first_quat, heading_quat, startup_gains,
    track_yaw_bias)
from dreamer_drake.estimator.checks import check_encoders, check_imu
from dreamer_drake.estimator.compiled import CompiledTick, wheel_geometry
from dreamer_drake.estimator.config import (
    GRAVITY, EstimatorConfig, EstimatorGains, EstimatorStatus)
from dreamer_drake.estimator.fusion import fused_velocity
from dreamer_drake.estimator.odometry import WheelKinematics, creep, odometry
from dreamer_drake.estimator.support import SIZE as SUPPORT_SIZE, SupportGeometry
from dreamer_drake.estimator.terrain_map import TerrainMapAid, base_plane_normals
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, ENCODER_JOINTS, WHEEL_JOINTS, WIRE
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE, SENSOR_BUNDLE_SIZE

BACKENDS = ("compiled", "reference")


class _Layout:
    """Slices of the estimator's discrete state vector."""

    FIELDS = ("q", "v", "normals", "bias", "v_odo_prev", "slip_time", "vel_acc_bias",
              "tilt_error_lp", "acc_lp", "acc_f", "acc_bias", "enc_q", "enc_v",
              "enc_since", "imu_last", "imu_repeat", "init_count", "init_acc",
              "init_gyro", "started", "initialized", "corner_motion", "support")
    # The compiled tick's fields: the support block after them is the reference's alone
    # (support.py, run after either backend's tick).
    COMPILED_FIELDS = FIELDS[:-1]

    def __init__(self, nq, nv, n_enc):
        sizes = dict(q=nq, v=nv, normals=9, bias=3, v_odo_prev=3, slip_time=1,
                     vel_acc_bias=3, tilt_error_lp=1, acc_lp=3, acc_f=3, acc_bias=3,
                     enc_q=n_enc, enc_v=n_enc, enc_since=n_enc, imu_last=6, imu_repeat=1,
                     init_count=1, init_acc=3, init_gyro=3, started=1, initialized=1,
                     corner_motion=3, support=SUPPORT_SIZE)
        start = 0
        for name in self.FIELDS:
            setattr(self, name, slice(start, start + sizes[name]))
            start += sizes[name]
        self.x = slice(0, nq + nv)
        self.size = start


class EstimatorCore:
    """The estimator's arithmetic: Step() maps (state vector, sensor bundle, gains,
    initial pose) to the next state and status. backend "compiled" (default) or
    "reference"; the compiled tick takes no map or a model.terrain.Terrain (its boards
    are rebuilt in C++): with any other map object the tick is the reference's
    (self.backend says which runs)."""

    def __init__(self, model, config: EstimatorConfig | None = None, terrain=None,
                 backend: str = "compiled"):
        if backend not in BACKENDS:
            raise ValueError(f"estimator backend '{backend}' unknown, allowed {list(BACKENDS)}")
        self.config = config or EstimatorConfig()
        self.config.Validate()
        self.model = model
        self.terrain = terrain
        idx = model.indices
        self.nq, self.nv = model.nq, model.nv
        self.layout = _Layout(self.nq, self.nv, len(ENCODER_JOINTS))
        self.dt = float(self.config.period)
        self._quat = idx.base_q[:4]
        self._pos = idx.base_q[4:7]
        self._base_v = idx.base_v
        self._enc_q = idx.q_indices(ENCODER_JOINTS)
        self._enc_v = idx.v_indices(ENCODER_JOINTS)
        self._vlim = np.array([idx.joints[n].velocity_limit for n in ENCODER_JOINTS])
        self._wheels = np.array([ENCODER_JOINTS.index(n) for n in WHEEL_JOINTS])
        self._wheel_motors = np.array([ACTUATED_JOINTS.index(n) for n in WHEEL_JOINTS])
        self._q_thorax = idx.joints[WIRE[1]].q
        self._q_hip = idx.joints[WIRE[0]].q
        self._v_thorax = idx.joints[WIRE[1]].v
        self._v_hip = idx.joints[WIRE[0]].v
        self._J_lin = self._base_v[3:6]
        self._J_ang = self._base_v[0:3]
        joint_cols = np.ones(self.nv, bool)
        joint_cols[self._base_v] = False
        self._joint_cols = np.flatnonzero(joint_cols)
        self.kinematics = WheelKinematics(model)
        self._wheel_radius = np.asarray(model.wheel_radius, float)
        # The map's part (None without a map: the normals are the base's plane).
        self.map = TerrainMapAid(terrain, self.config, self.kinematics.radius) \
            if terrain is not None else None
        # Without a map: the support geometry from the robot's own senses (support.py),
        # or the base's plane under every wheel (support_geometry False).
        self.support = None
        if terrain is None and self.config.support_geometry:
            self.support = SupportGeometry(wheel_geometry(self)[0], self.config)
        self._compiled = None
        if backend == "compiled":
            self._compiled = CompiledTick.Make(self)
        self.backend = "compiled" if self._compiled is not None else "reference"

    # ---- initial state -------------------------------------------------------------
    def DefaultState(self, initial_pose) -> np.ndarray:
        """The state before the first sample: level, at the initial pose, joints zero."""
        L = self.layout
        s = np.zeros(L.size)
        q = self.model.plant.GetDefaultPositions().copy()
        x, y, z, yaw = initial_pose
        q[self._quat] = heading_quat(yaw)
        q[self._pos] = [x, y, z]
        s[L.q] = q
        s[L.normals] = np.tile([0.0, 0.0, 1.0], 3)
        s[L.enc_since] = 1e12  # no good sample yet: any first sample is accepted
        s[L.imu_last] = np.nan
        s[L.support] = SupportGeometry.Initial()
        return s

    # ---- one tick ------------------------------------------------------------------
    def Step(self, s: np.ndarray, bundle: np.ndarray, gains, initial_pose,
             status: EstimatorStatus, t: float):
        """Returns (next state, status). gains: EstimatorGains or its ToVector().
        Never raises."""
        active, messages = [], []
        try:
            bundle = np.asarray(bundle, float)
            if bundle.shape != (SENSOR_BUNDLE_SIZE,):
                raise ValueError(f"sensor bundle has shape {bundle.shape}, expected "
                                 f"({SENSOR_BUNDLE_SIZE},)")
            if self._compiled is not None:
                s_new = self._compiled.Tick(s, bundle, gains, initial_pose, active, messages)
            else:
                if not isinstance(gains, EstimatorGains):
                    gains = EstimatorGains.FromVector(gains)
                s_new = self._Step(s.copy(), bundle, gains, initial_pose, active, messages)
            if self.support is not None:
                self._Support(s_new)
            if not np.all(np.isfinite(s_new[self.layout.x])):
                raise FloatingPointError("non-finite estimate")
        except Exception as err:  # noqa: BLE001 - no exception may escape a tick
            s_new = s.copy()
            active.append("internal")
            messages.append(f"internal: {type(err).__name__}: {err}")
        initialized = bool(s_new[self.layout.initialized][0] > 0.5)
        faults = status.faults
        if active:
            faults = dict(faults)
            for kind in active:
                faults[kind] = faults.get(kind, 0) + 1
        status = EstimatorStatus(
            t=t, valid=initialized and not active, initialized=initialized,
            faults=faults, active=tuple(active),
            last_fault="; ".join(messages) if messages else status.last_fault,
            last_fault_time=t if messages else status.last_fault_time,
            slipping=bool(s_new[self.layout.slip_time][0] > 0.0))
        return s_new, status

    # ---- the units on this core's model (the reference's; also used by tests) ---------
    def WheelRows(self, q, normals) -> np.ndarray:
        """The 6 wheel rows of J_c at q (odometry.WheelKinematics.Rows)."""
        return self.kinematics.Rows(q, normals)

    def Creep(self, measured_torques) -> np.ndarray:
        """The rolling rows' slip from the measured motor torques (ACTUATED_JOINTS)."""
        return creep(self.config.rolling_creep,
                     np.asarray(measured_torques, float)[self._wheel_motors],
                     self._wheel_radius)

    def Odometry(self, q, v, normals, omega_world, source=None, slip=None):
        """(v_lin, omega, omega of the constraints) at q (odometry.odometry)."""
        return odometry(self.WheelRows(q, normals), v, self._joint_cols, self._base_v,
                        omega_world, source or self.config.angular_velocity_source, slip)

    def Normals(self, q, centres=None, motion=(0.0, 0.0, 0.0)) -> np.ndarray:
        """Per-wheel terrain normals at q: the map's at the wheel centres (centres, if
        already computed; motion: the wheels' crossing of the ramp's foot), else the
        base's plane."""
        if self.map is None:
            return base_plane_normals(q[self._quat])
        if centres is None:
            centres = self.kinematics.Centres(q)
        return self.map.Normals(centres, motion)

    def CornerMotion(self, q, centres, v, was) -> np.ndarray:
        return self.map.CornerMotion(q[self._pos], centres, v[self._J_ang], v[self._J_lin],
                                     was)

    def TerrainPositionError(self, q, centres) -> np.ndarray:
        return self.map.PositionError(quat_to_matrix(q[self._quat])[:, 2], centres)

    def _Support(self, s) -> None:
        """The support geometry's step (support.py) on the tick's new state s, in place:
        the normals from the final orientation and linear velocity (both backends; not
        before the first usable IMU sample)."""
        L = self.layout
        if s[L.started][0] < 0.5:
            return
        q, v = s[L.q], s[L.v]
        s[L.normals] = self.support.Step(s[L.support], quat_to_matrix(q[self._quat]),
                                         v[self._J_lin], self.dt)

    # ---- the reference tick -----------------------------------------------------------
    def _Step(self, s, bundle, gains, initial_pose, active, messages):
        L, c, dt, B = self.layout, self.config, self.dt, SENSOR_BUNDLE
        gyro, acc = bundle[B.gyro], bundle[B.accelerometer]
        imu_ok = check_imu(s, L, c, gyro, acc, active, messages)
        acc = acc - s[L.acc_bias]  # zero until calibrated
        enc_q, enc_v, enc_ok = check_encoders(
            s, L, c, self._vlim, dt, bundle[B.encoder_positions],
            bundle[B.encoder_velocities], active, messages,
            check_jumps=s[L.initialized][0] > 0.5)
        wheels_ok = bool(np.all(enc_ok[self._wheels]))
        slip = self.Creep(bundle[B.measured_torques])
        q = s[L.q].copy()
        v = s[L.v].copy()
        q[self._enc_q] = enc_q
        v[self._enc_v] = enc_v
        q[self._q_thorax] = q[self._q_hip]  # the wire
        v[self._v_thorax] = v[self._v_hip]
        x0, y0, z0, yaw0 = initial_pose
        # Tilt reference of the start: the map's plane (then the accelerometer's bias is
        # measured against it), else the accelerometer.
        map_tilt = (s[L.initialized][0] < 0.5 and c.calibrate_accel_bias
                    and (self.map.IsLevel(x0, y0) if self.map is not None
                         else c.level_start))
        gated = imu_ok and abs(float(np.linalg.norm(acc)) - GRAVITY) <= gains.accel_gate
        if s[L.started][0] < 0.5:
            if not gated:
                # Nothing to start from yet (no IMU sample near |g|: an interface
                # starting up, or the bounce of a robot just set down): the guess.
                q[self._quat] = heading_quat(yaw0)
                q[self._pos] = [x0, y0, z0]
                v[self._base_v] = 0.0
                s[L.q], s[L.v] = q, v
                s[L.normals] = self.Normals(q)
                return s
            q[self._pos] = [x0, y0, z0 - c.wheel_deflection]
            map_R = None
            if map_tilt:
                q[self._quat] = heading_quat(yaw0)
                map_R = TerrainMapAid.Orientation(q[self._quat], self.Normals(q))
            q[self._quat] = first_quat(c, acc, yaw0, map_R)
            s[L.acc_f] = acc
            s[L.started] = 1.0
            s[L.normals] = self.Normals(q)
        startup = s[L.initialized][0] < 0.5
        kp, ki = startup_gains(c, gains, map_tilt) if startup else (gains.kp, gains.ki)
        # Orientation (Mahony).
        tilt_error = 0.0  # |e| of this tick's correction (0: none made)
        R = quat_to_matrix(q[self._quat])
        omega_world = None
        if imu_ok:
            quat, w, tilt_error = mahony_update(q[self._quat], gyro, acc, s[L.bias],
                                                s[L.acc_f], s[L.acc_lp], kp, ki, gains, dt)
            q[self._quat] = quat
            R = quat_to_matrix(quat)
            omega_world = R @ w
        if startup and wheels_ok:
            # The gyro bias about gravity: the mean over the window of the gyro minus
            # the wheels' angular velocity (the constraint model), along gravity. The
            # accelerometer-observable part is left to the integral term: a robot
            # settling on its rollers rocks, and its rocking rate is not the bias.
            _, _, omega_c = self.Odometry(q, v, s[L.normals], None, "constraints", slip)
            if gated:
                accumulate_window(s, L, acc, gyro, R, omega_c)
            if s[L.init_count][0] >= c.init_samples:
                map_R = TerrainMapAid.Orientation(q[self._quat], s[L.normals]) if map_tilt \
                    else None
                quat = close_window(s, L, c, map_R)
                if quat is not None:
                    q[self._quat] = quat
                    R = map_R
        # Base twist from the constraint model, position by integration.
        centres = None  # the wheel centres at the final q, where computed on the way
        if wheels_ok:
            source = c.angular_velocity_source if imu_ok else "constraints"
            v_lin, omega, omega_c = self.Odometry(q, v, s[L.normals], omega_world, source,
                                                  slip)
            if imu_ok and not startup:
                track_yaw_bias(s, L, c, dt, gyro, R, omega_c, v_lin)
            if not imu_ok:
                # No usable IMU sample: dead-reckon the orientation with the wheels'
                # angular velocity (the yaw rate on a plane) rather than hold it.
                q[self._quat] = dead_reckon(q[self._quat], R.T @ omega, dt)
            if source == "constraints":
                omega_world = omega
            v[self._J_ang] = omega_world
            was_slipping = s[L.slip_time][0] > 0.0
            # The filter's tilt error low-passed over 0.5 s: a bump's spike does not
            # turn the fusion off, a start that is still converging does.
            s[L.tilt_error_lp] += (dt / 0.5) * (tilt_error - s[L.tilt_error_lp])
            if (imu_ok and not startup and c.velocity_fusion_gain > 0
                    and s[L.tilt_error_lp][0] < c.velocity_fusion_tilt_gate):
                v_hat, a_imu = fused_velocity(s, L, c, dt, s[L.v][self._J_lin], v_lin, R,
                                              acc)
            else:
                v_hat, a_imu = v_lin, None
                s[L.slip_time] = 0.0
            v[self._J_lin] = v_hat
            q[self._pos] = q[self._pos] + v_hat * dt
            # The base's acceleration for accel_compensation: the odometry's, but the
            # accelerometer's own while (or just after) the odometry is rejected.
            if a_imu is not None and (was_slipping or s[L.slip_time][0] > 0.0):
                a_raw = a_imu
            else:
                a_raw = (v_lin - s[L.v_odo_prev]) / dt
            s[L.v_odo_prev] = v_lin
            if startup and gated:
                # The window's mean specific force is gravity plus the base's mean
                # acceleration (a controller starting up moves the base a few mm/s):
                # removed here, it does not enter the accelerometer bias.
                s[L.init_acc] -= R.T @ a_raw
            alpha = dt / (gains.accel_filter_tau + dt)
            s[L.acc_lp] += alpha * (a_raw - s[L.acc_lp])
            if (c.terrain_position_gain > 0 and imu_ok and not startup
                    and self.map is not None and self.map.has_heights):
                centres = self.kinematics.Centres(q)
                shift = dt * c.terrain_position_gain * self.TerrainPositionError(q, centres)
                q[self._pos[:2]] += shift
                centres[:, :2] += shift  # the base translated: its wheels with it
        elif omega_world is not None:
            v[self._J_ang] = omega_world  # linear part: the last good one, p held
        # (neither: orientation, position and twist all held)
        s[L.q], s[L.v] = q, v
        if self.config.corner_band > 0 and self.map is not None:
            if centres is None:
                centres = self.kinematics.Centres(q)
            s[L.corner_motion] = self.CornerMotion(q, centres, v, s[L.corner_motion])
        s[L.normals] = self.Normals(q, centres, s[L.corner_motion])
        return s
