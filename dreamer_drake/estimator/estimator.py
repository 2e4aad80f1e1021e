"""The state estimator: sensor bundle in; the control model's state (q, v), the per-wheel
terrain normals and a status out (docs/design.md section 5).

Ports
  in   sensor_bundle      46, robot/sensor_bundle.py layout
  out  estimated_state    q (20) then v (19) of the control model: exactly the layout
                          of SimulatedRobot's true_state
  out  terrain_normals    9, the unit terrain normal under wheel i in rows 3i..3i+2
  out  estimator_status   AbstractValue[EstimatorStatus]

It is a discrete system: one periodic unrestricted update per sensor sample (default
period 1 ms); the outputs are the state of the last tick (zero-order hold).

Per tick (EstimatorCore.Step):
1. Checks. IMU: every value finite, |gyro| <= gyro_max, accel_min <= |accel| <=
   accel_max, and not frozen (the 6 IMU values bitwise identical to the previous
   sample for more than imu_frozen_ticks consecutive ticks). Encoders, per joint:
   finite, |qd| <= max(margin * qd_max + floor / dt, encoder_max_speed), and no jump:
   |q - q_good| <= margin * s * dt * (1 + ticks since q_good) + floor, where q_good is
   the joint's last accepted sample, qd_max its velocity limit from the model and s
   the largest of qd_max, |qd| reported now and at q_good (jumps are checked once
   initialized). A persistent offset is therefore accepted once it is within what the
   joint could have travelled since; a glitch shorter than that is rejected.
2. Start-up. Until the first IMU sample with ||accel| - g| <= accel_gate (the bounce
   of a robot just set down is skipped), the estimate is the guess: level, the given
   heading and position, the joints from the encoders. From that sample on, the base
   sits wheel_deflection below the rigid-wheel height (the wheels' compression under
   the robot's weight). Its roll and pitch: with a terrain map and
   calibrate_accel_bias (the default), the map's plane under the wheels; the window
   then runs on the gyro alone (kp 0) and, at its end, the accelerometer bias is the
   window's mean specific force, minus the base's mean acceleration from the
   odometry, minus gravity seen from the map's plane (a level calibration: the
   robot starts at rest on known ground). Without a map: the tilt of that first
   sample (init_from_accelerometer; else level), then for the first init_samples
   samples (0.2 s, the start-up window) the filter's kp raised to kp_startup (10
   rad/s: the first sample's noise and the robot's rocking are averaged out in ~0.1
   s; not with a level start, which keeps kp). Yaw is the given heading. The integral
   term is off in the window, and the gyro bias about gravity is measured: the
   window's mean of (gyro - the wheels' angular velocity from the constraint model),
   along gravity (calibrate_gyro_bias). Referencing the wheels makes the calibration
   right even if the robot turns during the window (a controller starting up); the
   accelerometer-observable part of the bias is left to the integral term. After the
   window the bias about gravity keeps tracking gyro - wheels (time constant
   yaw_bias_tau) while the base is near standstill (yaw_bias_max_rate,
   yaw_bias_max_speed). The status is
   valid from the end of the window.
3. Orientation: a Mahony complementary filter on SO(3) in the IMU (= base_link) frame,
   with the accelerometer low-passed (time constant tau) in a frame that turns with
   the body (so the low-pass smooths the rollers' vibration without lagging a
   rotation):
       w = gyro - b,
       f <- f - dt w x f,   f <- f + dt / (tau + dt) (accel - f),
       a_ref = g e_z + c a_lp,   e = f x (R^T a_ref) / |a_ref|^2,
       w_c = w + kp e,   q <- q (x) exp(w_c dt / 2),   b <- b - ki e dt,
   with a_lp the base's linear acceleration from the odometry, low-passed with the
   same tau (c = accel_compensation, 0 or 1: removes the base's own acceleration,
   centripetal included, from the gravity reference while driving), the correction
   skipped when ||f| - |a_ref|| > accel_gate. e is linear in f (no f / |f|), so
   zero-mean vibration averages out instead of biasing the tilt; the integral runs
   only while |e| < integral_gate (0.01 rad), so a large start-up error does not wind
   the bias up. Defaults: kp = 2 rad/s, ki = 0.5 rad/s^2, tau = 0.1 s. Near
   convergence f is constant at rest and the tilt error obeys the PI loop s^2 + kp s
   + ki = 0 (roots -1.71 and -0.29 rad/s): a constant gyro bias, which would leave
   bias / kp of tilt (0.05 deg for 0.1 deg/s), is learnt in ~3.4 s. From a level start
   on a 16 deg ramp the error decays at kp (0.5 s time constant) until the gate opens.
   Yaw is not observable from gravity: the heading is the integrated gyro, its bias
   about gravity calibrated at start and then tracked against the wheels (step 2).
4. Base twist (odometry) through the constraint model: with the new orientation and
   the encoder joint speeds, J_c v = 0 (the 3 rolling + 3 normal rows of
   MakeDreamerConstraints, computed by EstimatorCore.WheelRows without the J̇v terms,
   tested equal; the wire row is met by q_thorax = q_hip) is solved for the base
   part: angular_velocity_source "gyro" (default): w = R (gyro - b) and the linear
   velocity is the least-squares solution of the 6 wheel rows; "constraints": all 6
   base velocities from the 6 wheel rows (also used while the IMU is bad). With
   rolling_creep k the rolling rows are u^T v_m = -k tau / R instead of 0: the
   contact slips along the rolling direction in proportion to the wheel's traction
   (tau its measured motor torque), as the simulated plant's regularized friction
   does (12 mm/s held still on 16 deg, which the plain odometry counts as standing).
   The linear velocity is then aided by the accelerometer (velocity_fusion_gain > 0,
   after the start-up window, while the tilt filter has converged): v <- v + dt (R (f
   - b_v) - g) + dt k (v_odo - v) while |v_odo - v| < velocity_fusion_gate, b_v (the
   accelerometer's residual bias) learnt from the same difference; a larger
   difference is a slipping or bouncing wheel and the odometry is not used for up to
   velocity_fusion_max_slip. Measured on a logged 7 deg climb (the bundle replayed):
   velocity error max 0.045 m/s and rms 4.3 mm/s, against 0.86 m/s and 17.8 mm/s
   from the odometry alone.
5. Base position: p += v dt; with a terrain map, while the wheels straddle an edge
   of it (the ramp's foot), the horizontal position is also pulled (terrain_position_
   gain) to where the map's plane under the wheels has the filter's tilt; where the
   map has one plane under the estimated wheels but the tilt is off it (the estimate
   short of an edge the wheels have reached), the nearest shift whose plane fits the
   tilt is searched for (terrain_position_search).
6. Thorax from the wire: q_thorax = q_hip, qd_thorax = qd_hip (the thorax encoder is
   read and checked, not used).
7. Terrain normals without a map: the support geometry (support.py, support_geometry
   True; docs/design.md section 5.1): the base's z axis under every wheel while all
   are on one plane; a wheel (or the other two) that has met another plane, found
   from the base's tilt about the line of the other two against the travel, gets
   that plane's fitted normal, the trailing wheels taking it at the fitted edge.
   support_geometry False ("base_plane"): every wheel gets the base's z axis of the
   estimated orientation, exact when the three wheels are on one plane. With a
   terrain map (Estimator(terrain=...), any object with normal(x, y), e.g. the
   simulated robot's model.terrain.Terrain): each wheel gets the map's normal at its
   estimated wheel-centre (x, y), as SimulatedRobot's true_terrain_normals does (for
   a plain wheel of the model's radius: at the ramp's foot it switches 0.4-1.5 mm
   earlier than the simulated rollers touch on 16 deg); the
   map is then wrong only by the odometry's position error (near the edge of the
   ramp a wheel switches a few cm early or late). While the wheels straddle the edge
   between the flat board and the ramp the base plane is an average plane: without a
   map each normal is wrong by up to the ramp angle (the wheel alone on its surface)
   while the transition lasts. Measured (tests/test_estimator_terrain.py, driving up
   the 16 deg ramp at 0.2 m/s): base plane 16.6 deg at worst during the 2 s of
   straddling, < 0.4 deg on one plane; map exact except 0.56 s in all with a wheel on
   the wrong side of the edge (the front wheel slipped against the ramp's foot, a 61
   mm odometry error).

Faults: a bad IMU sample is not used: the orientation is propagated with the angular
velocity of the constraint model (the wheels' yaw rate; roll and pitch rates are zero
on one plane) instead of the gyro, and the filter state (bias, low-pass) is left as it
was; if the wheels are bad too, the orientation is held. A bad encoder sample of a
joint is replaced by that joint's last good sample and, if a wheel is bad, the base
position is held (no integration) and the base linear velocity is the last good one.
Any exception inside a tick (e.g. a singular constraint matrix, a terrain map that
raises) is caught: the whole estimate is held and the fault counted. The
status reports valid (initialized and no fault this tick), the faults counted in ticks
by kind, the faults active this tick and the last fault's message and time. The
estimate recovers by itself when good data returns.

Run-time parameters (Drake numeric parameters of the context, see EstimatorGains and
Estimator.SetGains / GetGains): the filter gains kp, ki, kp_startup,
accel_compensation, accel_gate, accel_filter_tau; and the initial pose
(SetInitialPose), used at start-up.
"""


from dataclasses import replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from dreamer_drake.estimator.config import (  # noqa: F401 - the package's interface
    ANGULAR_VELOCITY_SOURCES, FAULT_KINDS, GRAVITY, EstimatorConfig, EstimatorGains,
    EstimatorStatus)
from dreamer_drake.estimator.core import BACKENDS, EstimatorCore  # noqa: F401
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE_SIZE


class Estimator(LeafSystem):
    """The estimator as a discrete LeafSystem (see the module docstring).

    model: the control model (ControlModel); its plant is used, never its context.
    config: EstimatorConfig. initial_pose: (x, y, yaw) of the base on the ground, or
    (x, y, z, yaw) of base_link's origin; z defaults to the terrain map's height at
    (x, y), else 0. terrain: optional terrain map (normal(x, y), height(x, y)).
    backend: "compiled" (default) or "reference" (EstimatorCore).
    """

    def __init__(self, model, config: EstimatorConfig | None = None, initial_pose=None,
                 terrain=None, backend: str = "compiled"):
        super().__init__()
        self.core = EstimatorCore(model, config, terrain, backend)
        self.config = self.core.config
        self.model = model
        L = self.core.layout
        self._bundle_in = self.DeclareVectorInputPort("sensor_bundle", SENSOR_BUNDLE_SIZE)
        self._gains_index = self.DeclareNumericParameter(
            BasicVector(self.config.gains.ToVector()))
        self._pose_index = self.DeclareNumericParameter(
            BasicVector(self._PoseVector(initial_pose, terrain)))
        self._state = self.DeclareDiscreteState(
            self.core.DefaultState(self._PoseVector(initial_pose, terrain)))
        self._status = self.DeclareAbstractState(AbstractValue.Make(
            EstimatorStatus()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.config.period, 0.0, self._Update)
        nx = model.nq + model.nv
        self.DeclareVectorOutputPort(
            "estimated_state", nx,
            lambda ctx, out: out.SetFromVector(ctx.get_discrete_state(self._state).value()[L.x]),
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "terrain_normals", 9,
            lambda ctx, out: out.SetFromVector(
                ctx.get_discrete_state(self._state).value()[L.normals]),
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclareStateOutputPort("estimator_status", self._status)

    @staticmethod
    def _PoseVector(initial_pose, terrain) -> np.ndarray:
        if initial_pose is None:
            initial_pose = (0.0, 0.0, 0.0)
        p = [float(v) for v in initial_pose]
        if len(p) == 3:
            x, y, yaw = p
            z = float(terrain.height(x, y)) if terrain is not None else 0.0
            return np.array([x, y, z, yaw])
        if len(p) == 4:
            return np.array(p)
        raise ValueError(f"initial_pose: (x, y, yaw) or (x, y, z, yaw), got {initial_pose}")

    # ---- run-time parameters -------------------------------------------------------
    def GetGains(self, context) -> EstimatorGains:
        return EstimatorGains.FromVector(
            context.get_numeric_parameter(self._gains_index).get_value())

    def SetGains(self, context, gains: EstimatorGains | None = None, **changes) -> None:
        """Sets the filter gains of `context` (this system's context): a whole
        EstimatorGains or single fields, e.g. SetGains(ctx, kp=1.0)."""
        gains = replace(gains or self.GetGains(context), **changes)
        gains.Validate()
        context.get_mutable_numeric_parameter(self._gains_index).SetFromVector(gains.ToVector())

    def SetInitialPose(self, context, x, y, yaw=0.0, z=None) -> None:
        """The pose used at initialization, and the state reset to await it (call before
        the simulation starts, or to re-initialize with the robot at rest)."""
        z = (float(self.core.terrain.height(x, y)) if self.core.terrain is not None else 0.0) \
            if z is None else float(z)
        pose = np.array([x, y, z, yaw], float)
        context.get_mutable_numeric_parameter(self._pose_index).SetFromVector(pose)
        context.get_mutable_discrete_state(self._state).SetFromVector(
            self.core.DefaultState(pose))
        context.get_mutable_abstract_state(self._status).set_value(
            EstimatorStatus())

    def GetInitialPose(self, context) -> np.ndarray:
        return context.get_numeric_parameter(self._pose_index).get_value().copy()

    # ---- the tick ------------------------------------------------------------------
    def _Update(self, context, state):
        s = context.get_discrete_state(self._state).value()
        status = context.get_abstract_state(self._status).get_value()
        gains = context.get_numeric_parameter(self._gains_index).get_value()
        pose = context.get_numeric_parameter(self._pose_index).get_value()
        s_new, status_new = self.core.Step(s, self._bundle_in.Eval(context), gains, pose,
                                           status, context.get_time())
        state.get_mutable_discrete_state(self._state).SetFromVector(s_new)
        state.get_mutable_abstract_state(self._status).set_value(status_new)
