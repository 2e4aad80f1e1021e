"""The state estimator: sensor bundle in; the control model's state (q, v), the per-wheel
terrain normals and a status out (DESIGN.md section 5).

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
7. Terrain normals: "base_plane" (no terrain map): every wheel gets the base's z axis
   of the estimated orientation, exact when the three wheels are on one plane. With a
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

from dataclasses import dataclass, field, fields, replace
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem

from dreamer_drake.constraints import WheelContactPoint
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, ENCODER_JOINTS, WHEEL_JOINTS, WIRE
from dreamer_drake.model.terrain import ARRIVING, LEAVING, NEITHER, corner_motion
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE, SENSOR_BUNDLE_SIZE

GRAVITY = 9.81
ANGULAR_VELOCITY_SOURCES = ("gyro", "constraints")
FAULT_KINDS = ("imu_nonfinite", "imu_range", "imu_frozen", "encoder_nonfinite",
               "encoder_jump", "encoder_velocity", "internal")


@dataclass
class EstimatorGains:
    """Run-time parameters of the orientation filter (a Drake numeric parameter)."""
    # Proportional gain of the accelerometer correction (rad/s): roll/pitch error
    # time constant 1 / kp.
    kp: float = 2.0
    # Integral gain (rad/s^2): gyro bias estimation from the same error (roll/pitch
    # axes; the bias about gravity is not observable). With kp 2 the loop's roots are
    # -1.71 and -0.29 rad/s: a constant gyro bias (which at kp alone leaves a tilt
    # error of bias / kp, 0.05 deg for 0.1 deg/s) is learnt in ~3.4 s.
    ki: float = 0.5
    # The integral runs only while the tilt error |e| (rad) is under this: a large
    # error is a transient (a level start on a ramp), not a bias, and integrating it
    # would wind the bias up.
    integral_gate: float = 0.01
    # Proportional gain during the startup window (rad/s; with init_from_accelerometer):
    # the first sample's tilt is averaged with time constant 1 / kp_startup.
    kp_startup: float = 10.0
    # 1: subtract the base's linear acceleration (from the odometry) from the
    # accelerometer reading before taking it as gravity; 0: do not.
    accel_compensation: float = 1.0
    # Skip the correction when ||f| - |g + a|| exceeds this (m/s^2): shocks, bumps.
    accel_gate: float = 1.5
    # Time constant (s) of the first-order low-pass on the accelerometer reading and,
    # matched, on the odometry's acceleration: the base vibrates on the rollers.
    accel_filter_tau: float = 0.1

    def ToVector(self) -> np.ndarray:
        return np.array([getattr(self, f.name) for f in fields(self)], float)

    @staticmethod
    def FromVector(x) -> "EstimatorGains":
        return EstimatorGains(*[float(v) for v in x])

    def Validate(self, where="estimator.gains") -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{where}.{f.name}: must be finite and >= 0, got {value}")
        if not self.accel_filter_tau > 0:
            raise ValueError(f"{where}.accel_filter_tau: must be > 0 s")


@dataclass
class EstimatorConfig:
    # Tick period (s): the sensor rate.
    period: float = 0.001
    # Samples of the start-up window (IMU near |g| and wheels good): 0.2 s at 1 kHz.
    init_samples: int = 200
    # Roll and pitch at start from the first accelerometer sample, refined at
    # kp_startup over the window (False: start from the level guess and let the filter
    # converge at kp, time constant 1 / kp).
    init_from_accelerometer: bool = True
    # Gyro bias about gravity from the start-up window (gyro minus the wheels' angular
    # velocity; False: zero); the bias about the other two axes is estimated by the
    # filter's integral term.
    calibrate_gyro_bias: bool = True
    # Accelerometer bias from the start-up window, with a terrain map only: the robot
    # starts at rest on the map, so the base's tilt is the map's plane and the window's
    # mean specific force minus gravity in that frame is the bias (a level calibration;
    # 2-3 mg of bias tilt the estimate 0.1-0.2 deg, ~2 mm at the hand). The start's
    # roll and pitch are then the map's. Without a map, or where the map's plane under
    # the start is tilted more than calibration_max_tilt_deg: no calibration (on a
    # slope the wheels' unequal compression tilts the base off the plane: 0.2 deg at
    # 16 deg, measured, which would be taken for bias; on level ground 0.02 deg).
    calibrate_accel_bias: bool = True
    calibration_max_tilt_deg: float = 2.0
    # Gyro bias about gravity tracked while running: low-passed (time constant
    # yaw_bias_tau, s; 0: off; 3 s: the gyro's noise leaves 4e-5 rad/s) difference of the
    # gyro and the wheels' angular velocity (J_c v = 0) along gravity, updated only while
    # the wheels turn the base slower than yaw_bias_max_rate (rad/s) and move it slower
    # than yaw_bias_max_speed (m/s): near standstill, so neither the odometry's ~1 % scale
    # error on a turn nor the wheels' skid while driving enters (measured: learning while
    # climbing the 7 deg ramp drifted the heading 6 deg in 30 s). Keeps the heading from
    # drifting with the start-up calibration's residual.
    yaw_bias_tau: float = 3.0
    yaw_bias_max_rate: float = 0.05
    yaw_bias_max_speed: float = 0.02
    # Static compression of each wheel under the robot's weight (m): the base sits this
    # much lower than the rigid-wheel kinematics put it. Measured on the simulated
    # rollers (SAP contact, 10 spheres): 1.2 mm (base z at rest -1.17 to -1.26 mm); on
    # hardware, measure the base height on the floor. Applied to the start pose, and to
    # where a wheel first touches a ramp at its foot (Terrain.wheel_normal's sink).
    wheel_deflection: float = 0.0012
    # Terrain-aided position (with a terrain map; 0: off): while the wheels straddle an
    # edge of the map the base's tilt tells where they are; the horizontal position is
    # pulled towards where the map's plane under the wheels has the filter's tilt, at
    # this rate (1/s). terrain_position_step (m): finite-difference step;
    # terrain_position_min_slope (rad/m): below it the tilt does not locate the base
    # (all wheels on one plane) and nothing is corrected; terrain_position_max (m): the
    # largest correction taken at once (a tilt error far from the edge does not move
    # the base far). Measured (16 deg, driving up onto the ramp and back at 0.2 m/s,
    # open loop): the front wheel's slip at the foot left the odometry 71 mm off; with
    # gain 2 the error after the drive was 2 mm.
    terrain_position_gain: float = 2.0
    terrain_position_step: float = 0.005
    terrain_position_min_slope: float = 0.05
    terrain_position_max: float = 0.05
    # The same correction from further away (m; 0: off): where the map is one plane
    # under the estimated wheels but the filter's tilt is off that plane's by more than
    # terrain_position_search_gate (rad), the shifts along the map's x and y axes up to
    # this far are tried, and the one whose plane fits the tilt best (within half the
    # gate) is the correction. The local linearization alone cannot see an edge the
    # estimate has not reached yet: on the way down a 16 deg ramp the estimate was 5.7
    # cm up the ramp (the wheels creep, the odometry counts them rolling) while the
    # rear wheels were already on the board (session 17).
    terrain_position_search: float = 0.0
    terrain_position_search_gate: float = 0.02
    # At the ramp's foot, a wheel coming down within this (m) of where it meets the
    # board (8.5 mm up the ramp from where a climbing one meets the ramp, for the 1.2 mm
    # wheel_deflection at 16 deg) is given the board's normal, and a wheel climbing
    # within this before its first touch of the ramp the ramp's; each keeps it while
    # it stands in the band (Terrain.wheel_normal's corner_band, terrain.corner_motion;
    # 0: off, the ramp's from the first touch whichever way the wheel moves). It
    # covers the estimate's error at the wheels: a few mm with rolling_creep (session
    # 19). Wider than the first touch's distance from the foot (18 mm at 16 deg) it
    # also covers the estimate's drift along the ramp without it, which the map
    # cannot see until the wheels straddle the foot (measured: 5.7 cm up the ramp
    # after a 16 deg climb and most of the way down).
    corner_band: float = 0.0
    # The wheels' creep (m/s per N; 0: none): a rolling contact slips along the wheel's
    # rolling direction in proportion to its traction, which the odometry (rolling
    # without slip, J_c v = 0) counts as the robot standing still. The rolling rows are
    # then u^T v_m = -rolling_creep F, the traction F = tau / R from the wheel's
    # measured torque. The simulated plant's, measured (analysis.ramp_creep, which
    # prints it): held still 1.0e-4 at its 1 ms step (0.5e-4 at 0.5 ms), the same on 7
    # and 16 deg and on each wheel; driven along the ramp 0.7-1.0e-4 (SAP's
    # regularized friction: slip = regularization x impulse); uncompensated it slid
    # the held robot 12 mm/s down 16 deg unseen. On hardware, measure it the same way
    # (the robot held or driven on a ramp, its drift over the wheels').
    rolling_creep: float = 0.0
    # Base linear velocity aided by the accelerometer (1/s; 0: the odometry alone): the
    # velocity is integrated from the accelerometer (R f - g) and pulled towards the
    # odometry at this rate while they differ by less than velocity_fusion_gate; a
    # larger difference is a wheel slipping or bouncing (the odometry assumes rolling;
    # at the ramp's foot, coming down at 0.5 m/s, it jumped 0.4 m/s sideways for 0.1 s,
    # measured) and the odometry is not used.
    velocity_fusion_gain: float = 20.0
    # The accelerometer's residual bias (body frame) learnt from the same difference
    # (1/s^2), so that a bias b leaves no steady velocity error (b / gain without it)
    # and a position error of b / bias_gain (0.3 mm for 0.03 m/s^2); with gain 20 the
    # loop's poles are a double -10 rad/s.
    velocity_fusion_bias_gain: float = 100.0
    # Odometry-accelerometer difference (m/s) over which the odometry is rejected.
    velocity_fusion_gate: float = 0.05
    # Longest rejection (s): after it the odometry is taken as it is (a wheel slips for
    # tens of ms; a longer difference is the accelerometer's error).
    velocity_fusion_max_slip: float = 0.3
    # The fusion is off while the orientation filter's tilt error, low-passed over 0.5
    # s, is over this (rad): a tilt error d puts g d into the integrated acceleration
    # (a level start on a ramp).
    velocity_fusion_tilt_gate: float = 0.02
    # Base angular velocity: "gyro" (bias-corrected gyro) or "constraints" (J_c v = 0).
    angular_velocity_source: str = "gyro"
    # Default filter gains (run-time parameters of the context).
    gains: EstimatorGains = field(default_factory=EstimatorGains)
    # IMU checks: bitwise-repeated samples tolerated (ticks; 0: no frozen check; an
    # IMU slower than the tick rate repeats samples legitimately), |gyro| limit
    # (rad/s) and plausible range of |accel| (m/s^2).
    imu_frozen_ticks: int = 10
    gyro_max: float = 35.0
    accel_min: float = 2.0
    accel_max: float = 160.0
    # Encoder checks: margin on the model's joint velocity limits (motor limits; a
    # wheel at its 30 N m limit gains only 7.5 rad/s per ms) and an absolute floor
    # (rad) for the jump test (quantization, fast passive motion).
    encoder_margin: float = 3.0
    encoder_floor: float = 2e-3
    # A joint's measured speed is implausible only over the larger of margin * qd_max
    # + floor / dt and this (rad/s): the rated speeds are not the joints' physical
    # limit (the simulated motors have none; measured on the 7 deg climb, as a wheel
    # landed at the ramp's foot, the right shoulder met its stop and the wrist swung
    # at 30 rad/s, 43 x its rating: rejecting those samples left the arm's estimate
    # frozen for 0.5 s). A jump is then checked against the speed the encoder reports.
    encoder_max_speed: float = 50.0

    def Validate(self, where="estimator") -> None:
        if not self.period > 0:
            raise ValueError(f"{where}.period: must be > 0 s, got {self.period}")
        if not (isinstance(self.init_samples, int) and self.init_samples >= 1):
            raise ValueError(f"{where}.init_samples: must be an integer >= 1, got "
                             f"{self.init_samples}")
        if self.angular_velocity_source not in ANGULAR_VELOCITY_SOURCES:
            raise ValueError(f"{where}.angular_velocity_source: unknown "
                             f"'{self.angular_velocity_source}', allowed "
                             f"{list(ANGULAR_VELOCITY_SOURCES)}")
        if not (isinstance(self.imu_frozen_ticks, int) and self.imu_frozen_ticks >= 0):
            raise ValueError(f"{where}.imu_frozen_ticks: must be an integer >= 0")
        if not (0 < self.accel_min < self.accel_max):
            raise ValueError(f"{where}: need 0 < accel_min < accel_max")
        if not (self.gyro_max > 0 and self.encoder_margin >= 1 and self.encoder_floor >= 0
                and self.encoder_max_speed > 0):
            raise ValueError(f"{where}: need gyro_max > 0, encoder_margin >= 1, "
                             "encoder_floor >= 0, encoder_max_speed > 0")
        for name in ("yaw_bias_tau", "yaw_bias_max_rate", "yaw_bias_max_speed",
                     "wheel_deflection", "calibration_max_tilt_deg",
                     "velocity_fusion_gain", "velocity_fusion_bias_gain",
                     "velocity_fusion_gate",
                     "velocity_fusion_max_slip", "velocity_fusion_tilt_gate", "corner_band",
                     "terrain_position_search", "terrain_position_search_gate",
                     "rolling_creep"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{where}.{name}: must be finite and >= 0, got {value}")
        if self.wheel_deflection > 0.02:
            raise ValueError(f"{where}.wheel_deflection: {self.wheel_deflection} m is not a "
                             "wheel's compression (at most 0.02 m)")
        self.gains.Validate(f"{where}.gains")


@dataclass(frozen=True)
class EstimatorStatus:
    t: float = 0.0
    valid: bool = False  # initialized and no fault in this tick
    initialized: bool = False
    faults: dict = field(default_factory=dict)  # kind -> ticks flagged so far
    active: tuple = ()  # fault kinds of this tick
    last_fault: str = ""  # message of the last fault
    last_fault_time: float = float("nan")
    # The odometry is being rejected (a wheel slipping or bouncing; not a fault).
    slipping: bool = False

    def count(self, kind: str) -> int:
        return self.faults.get(kind, 0)

    # Never mutated (a new one is made per tick): the context's copies can share it.
    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self


class _Layout:
    """Slices of the estimator's discrete state vector."""

    def __init__(self, nq, nv, n_enc):
        sizes = [("q", nq), ("v", nv), ("normals", 9), ("bias", 3),
                 ("v_odo_prev", 3), ("slip_time", 1),
                 ("vel_acc_bias", 3), ("tilt_error_lp", 1),
                 ("acc_lp", 3), ("acc_f", 3), ("acc_bias", 3), ("enc_q", n_enc),
                 ("enc_v", n_enc), ("enc_since", n_enc),
                 ("imu_last", 6), ("imu_repeat", 1), ("init_count", 1), ("init_acc", 3),
                 ("init_gyro", 3), ("started", 1), ("initialized", 1),
                 ("corner_motion", 3)]
        start = 0
        for name, n in sizes:
            setattr(self, name, slice(start, start + n))
            start += n
        self.x = slice(0, nq + nv)
        self.size = start


def quat_multiply(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def quat_to_matrix(q):
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def quat_exp(w, dt):
    """Unit quaternion of the rotation w * dt (body frame)."""
    angle = math.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2) * dt
    if angle < 1e-12:
        return np.array([1.0, 0.5 * w[0] * dt, 0.5 * w[1] * dt, 0.5 * w[2] * dt])
    s = math.sin(0.5 * angle) / (angle / dt)
    return np.array([math.cos(0.5 * angle), s * w[0], s * w[1], s * w[2]])


def roll_pitch_from_specific_force(f) -> tuple[float, float]:
    """Roll and pitch (Drake's RollPitchYaw, R = Rz(yaw) Ry(pitch) Rx(roll)) of a body at
    rest whose accelerometer reads f (body frame): f / |f| = R^T e_z."""
    return (math.atan2(f[1], f[2]), math.atan2(-f[0], math.hypot(f[1], f[2])))


def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


class EstimatorCore:
    """The estimator's arithmetic, independent of the systems framework: Step() maps
    (state vector, sensor bundle, gains, initial pose) to the next state and status."""

    def __init__(self, model, config: EstimatorConfig | None = None, terrain=None):
        self.config = config or EstimatorConfig()
        self.config.Validate()
        self.model = model
        self.terrain = terrain
        idx = model.indices
        self.nq, self.nv = model.nq, model.nv
        self.layout = _Layout(self.nq, self.nv, len(ENCODER_JOINTS))
        self.dt = float(self.config.period)
        self._ctx = model.plant.CreateDefaultContext()
        self._base_q = idx.base_q
        self._quat = idx.base_q[:4]
        self._pos = idx.base_q[4:7]
        self._base_v = idx.base_v
        self._enc_q = idx.q_indices(ENCODER_JOINTS)
        self._enc_v = idx.v_indices(ENCODER_JOINTS)
        self._vlim = np.array([idx.joints[n].velocity_limit for n in ENCODER_JOINTS])
        self._wheels = np.array([ENCODER_JOINTS.index(n) for n in WHEEL_JOINTS])
        self._wheel_motors = np.array([ACTUATED_JOINTS.index(n) for n in WHEEL_JOINTS])
        self._wheel_radius = np.asarray(model.wheel_radius, float)
        self._hip = ENCODER_JOINTS.index(WIRE[0])
        self._thorax = ENCODER_JOINTS.index(WIRE[1])
        self._q_thorax = idx.joints[WIRE[1]].q
        self._q_hip = idx.joints[WIRE[0]].q
        self._v_thorax = idx.joints[WIRE[1]].v
        self._v_hip = idx.joints[WIRE[0]].v
        self._J_lin = self._base_v[3:6]
        self._J_ang = self._base_v[0:3]
        joint_cols = np.ones(self.nv, bool)
        joint_cols[self._base_v] = False
        self._joint_cols = np.flatnonzero(joint_cols)
        self._wheel_bodies = model.wheel_bodies
        self._wheel_points = [WheelContactPoint(model, i) for i in range(len(WHEEL_JOINTS))]
        # The terrain-aided position needs a map with heights.
        self._map_heights = terrain is not None and hasattr(terrain, "height")

    # ---- initial state -------------------------------------------------------------
    def DefaultState(self, initial_pose) -> np.ndarray:
        """The state before the first sample: level, at the initial pose, joints zero."""
        L = self.layout
        s = np.zeros(L.size)
        q = self.model.plant.GetDefaultPositions().copy()
        x, y, z, yaw = initial_pose
        q[self._quat] = [math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)]
        q[self._pos] = [x, y, z]
        s[L.q] = q
        s[L.normals] = np.tile([0.0, 0.0, 1.0], 3)
        s[L.enc_since] = 1e12  # no good sample yet: any first sample is accepted
        s[L.imu_last] = np.nan
        return s

    # ---- one tick ------------------------------------------------------------------
    def Step(self, s: np.ndarray, bundle: np.ndarray, gains: EstimatorGains,
             initial_pose, status: EstimatorStatus, t: float):
        """Returns (next state, status). Never raises."""
        active, messages = [], []
        try:
            s_new = self._Step(s.copy(), np.asarray(bundle, float), gains, initial_pose,
                               active, messages)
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

    def _CheckImu(self, s, gyro, acc, active, messages) -> bool:
        L, c = self.layout, self.config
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
            messages.append(f"imu_range: |gyro| {np.linalg.norm(gyro):.3g} rad/s, "
                            f"|accel| {a:.3g} m/s^2")
            return False
        if c.imu_frozen_ticks > 0 and s[L.imu_repeat][0] > c.imu_frozen_ticks:
            active.append("imu_frozen")
            messages.append(f"imu_frozen: the same sample for {int(s[L.imu_repeat][0]) + 1} "
                            "ticks")
            return False
        return True

    def _CheckEncoders(self, s, q_in, v_in, active, messages, check_jumps=True):
        """Accepts each joint's sample or keeps its last good one; returns (q, v, ok).
        Jumps are checked once initialized (before, no sample is trusted enough to be
        the reference: an interface that starts with zeros would lock the estimate)."""
        L, c, dt = self.layout, self.config, self.dt
        q_good, v_good, since = s[L.enc_q], s[L.enc_v], s[L.enc_since]
        finite = np.isfinite(q_in) & np.isfinite(v_in)
        with np.errstate(invalid="ignore"):
            v_max = np.maximum(c.encoder_margin * self._vlim + c.encoder_floor / dt,
                               c.encoder_max_speed)
            fast = finite & ~(np.abs(v_in) <= v_max)
            # The joint may have moved at its rated speed or at the speed reported (now
            # or at its last good sample), with the margin.
            speed = np.maximum(self._vlim, np.maximum(np.where(fast, 0.0, np.abs(v_in)),
                                                      np.abs(v_good)))
            jump_limit = c.encoder_margin * speed * dt * (1.0 + since) + c.encoder_floor
            jump = finite & ~(np.abs(q_in - q_good) <= jump_limit) if check_jumps \
                else np.zeros(len(q_in), bool)
            fast = fast & ~jump
        ok = finite & ~jump & ~fast
        for kind, bad in (("encoder_nonfinite", ~finite), ("encoder_jump", jump),
                          ("encoder_velocity", fast)):
            if np.any(bad):
                names = [ENCODER_JOINTS[i] for i in np.flatnonzero(bad)]
                active.append(kind)
                messages.append(f"{kind}: {', '.join(names)}")
        q = np.where(ok, q_in, q_good)
        v = np.where(ok, v_in, v_good)
        s[L.enc_q] = q
        s[L.enc_v] = v
        s[L.enc_since] = np.where(ok, 0.0, since + 1.0)
        return q, v, ok

    def _Step(self, s, bundle, gains, initial_pose, active, messages):
        L, c, dt, B = self.layout, self.config, self.dt, SENSOR_BUNDLE
        if bundle.shape != (SENSOR_BUNDLE_SIZE,):
            raise ValueError(f"sensor bundle has shape {bundle.shape}, expected "
                             f"({SENSOR_BUNDLE_SIZE},)")
        gyro, acc = bundle[B.gyro], bundle[B.accelerometer]
        imu_ok = self._CheckImu(s, gyro, acc, active, messages)
        acc = acc - s[L.acc_bias]  # zero until calibrated
        enc_q, enc_v, enc_ok = self._CheckEncoders(
            s, bundle[B.encoder_positions], bundle[B.encoder_velocities], active, messages,
            check_jumps=s[L.initialized][0] > 0.5)
        wheels_ok = bool(np.all(enc_ok[self._wheels]))
        creep = self._Creep(bundle[B.measured_torques])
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
                    and self.terrain is not None and self._MapIsLevel(x0, y0))
        gated = imu_ok and abs(float(np.linalg.norm(acc)) - GRAVITY) <= gains.accel_gate
        if s[L.started][0] < 0.5:
            if not gated:
                # Nothing to start from yet (no IMU sample near |g|: an interface
                # starting up, or the bounce of a robot just set down): the guess.
                q[self._quat] = [math.cos(0.5 * yaw0), 0.0, 0.0, math.sin(0.5 * yaw0)]
                q[self._pos] = [x0, y0, z0]
                v[self._base_v] = 0.0
                s[L.q], s[L.v] = q, v
                s[L.normals] = self._Normals(q)
                return s
            q[self._pos] = [x0, y0, z0 - c.wheel_deflection]
            if map_tilt:
                q[self._quat] = [math.cos(0.5 * yaw0), 0.0, 0.0, math.sin(0.5 * yaw0)]
                quat = RotationMatrix(self._MapOrientation(q, self._Normals(q))).ToQuaternion()
            else:
                roll, pitch = (roll_pitch_from_specific_force(acc)
                               if c.init_from_accelerometer else (0.0, 0.0))
                quat = RollPitchYaw(roll, pitch, yaw0).ToQuaternion()
            q[self._quat] = [quat.w(), quat.x(), quat.y(), quat.z()]
            s[L.acc_f] = acc
            s[L.started] = 1.0
            s[L.normals] = self._Normals(q)
        startup = s[L.initialized][0] < 0.5
        kp, ki = gains.kp, gains.ki
        if startup:
            ki = 0.0
            if map_tilt:
                kp = 0.0  # the accelerometer's bias is not known yet: gyro only
            elif c.init_from_accelerometer:
                kp = max(kp, gains.kp_startup)
        # Orientation (Mahony).
        tilt_error = 0.0  # |e| of this tick's correction (0: none made)
        quat = q[self._quat]
        R = quat_to_matrix(quat)
        if imu_ok:
            w = gyro - s[L.bias]
            # Low-pass of the accelerometer whose state turns with the body (from the
            # gyro), so it smooths vibration without lagging a rotation.
            alpha = dt / (gains.accel_filter_tau + dt)
            f = s[L.acc_f]
            f = f - dt * _cross(w, f)
            f = f + alpha * (acc - f)
            s[L.acc_f] = f
            a_ref = np.array([0.0, 0.0, GRAVITY]) + gains.accel_compensation * s[L.acc_lp]
            a_ref_norm = float(np.linalg.norm(a_ref))
            w_c = w.copy()
            if abs(float(np.linalg.norm(f)) - a_ref_norm) <= gains.accel_gate:
                # Linear in f (not f / |f|): zero-mean vibration averages out.
                e = _cross(f, R.T @ a_ref) / (a_ref_norm * a_ref_norm)
                w_c += kp * e
                tilt_error = float(np.linalg.norm(e))
                if tilt_error < gains.integral_gate:
                    s[L.bias] -= ki * e * dt
            quat = quat_multiply(quat, quat_exp(w_c, dt))
            quat /= np.linalg.norm(quat)
            q[self._quat] = quat
            R = quat_to_matrix(quat)
            omega_world = R @ w
        else:
            omega_world = None
        if startup and wheels_ok:
            # The gyro bias about gravity: the mean over the window of the gyro minus
            # the wheels' angular velocity (the constraint model), along gravity. The
            # accelerometer-observable part is left to the integral term: a robot
            # settling on its rollers rocks, and its rocking rate is not the bias.
            _, _, omega_c = self._Odometry(q, v, s[L.normals], None, "constraints", creep)
            if gated:
                s[L.init_count] += 1
                s[L.init_acc] += acc
                s[L.init_gyro] += gyro - R.T @ omega_c
            n = s[L.init_count][0]
            if n >= c.init_samples:
                g_dir = s[L.init_acc] / np.linalg.norm(s[L.init_acc])
                if map_tilt:
                    R = self._MapOrientation(q, s[L.normals])
                    quat = RotationMatrix(R).ToQuaternion()
                    q[self._quat] = [quat.w(), quat.x(), quat.y(), quat.z()]
                    g_ref = R.T @ np.array([0.0, 0.0, GRAVITY])
                    s[L.acc_bias] = s[L.init_acc] / n - g_ref
                    s[L.acc_f] = g_ref
                    g_dir = g_ref / GRAVITY
                mean = s[L.init_gyro] / n
                s[L.bias] = (mean @ g_dir) * g_dir if c.calibrate_gyro_bias else 0.0
                s[L.initialized] = 1.0
        # Base twist from the constraint model, position by integration.
        centres = None  # the wheel centres at the final q, where computed on the way
        if wheels_ok:
            source = c.angular_velocity_source if imu_ok else "constraints"
            v_lin, omega, omega_c = self._Odometry(q, v, s[L.normals], omega_world, source,
                                                   creep)
            if (imu_ok and not startup and c.yaw_bias_tau > 0
                    and float(np.linalg.norm(omega_c)) < c.yaw_bias_max_rate
                    and float(np.linalg.norm(v_lin)) < c.yaw_bias_max_speed):
                # Gyro bias along gravity (body frame) towards gyro - wheels' rate.
                up = R[2, :]
                r = (gyro - R.T @ omega_c - s[L.bias]) @ up
                s[L.bias] += (dt / c.yaw_bias_tau) * r * up
            if not imu_ok:
                # No usable IMU sample: dead-reckon the orientation with the wheels'
                # angular velocity (the yaw rate on a plane) rather than hold it.
                quat = quat_multiply(q[self._quat], quat_exp(R.T @ omega, dt))
                q[self._quat] = quat / np.linalg.norm(quat)
            if source == "constraints":
                omega_world = omega
            v[self._J_ang] = omega_world
            was_slipping = s[L.slip_time][0] > 0.0
            # The filter's tilt error low-passed over 0.5 s: a bump's spike does not
            # turn the fusion off, a start that is still converging does.
            s[L.tilt_error_lp] += (dt / 0.5) * (tilt_error - s[L.tilt_error_lp])
            if (imu_ok and not startup and c.velocity_fusion_gain > 0
                    and s[L.tilt_error_lp][0] < c.velocity_fusion_tilt_gate):
                v_hat, a_imu = self._FusedVelocity(s, v_lin, R, acc)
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
            if c.terrain_position_gain > 0 and imu_ok and not startup and self._map_heights:
                centres = self._WheelCentres(q)
                shift = dt * c.terrain_position_gain * self._TerrainPositionError(q, centres)
                q[self._pos[:2]] += shift
                centres[:, :2] += shift  # the base translated: its wheels with it
        elif omega_world is not None:
            v[self._J_ang] = omega_world  # linear part: the last good one, p held
        # (neither: orientation, position and twist all held)
        s[L.q], s[L.v] = q, v
        if self.config.corner_band > 0 and self.terrain is not None:
            if centres is None:
                centres = self._WheelCentres(q)
            s[L.corner_motion] = self._CornerMotion(q, centres, v, s[L.corner_motion])
        s[L.normals] = self._Normals(q, centres, s[L.corner_motion])
        return s

    def _FusedVelocity(self, s, v_odometry, R, acc):
        """(v, a): the base's linear velocity (world), the last one plus dt times the
        accelerometer's acceleration a = R (f - b) - g, pulled towards the odometry at
        velocity_fusion_gain by their difference r while |r| is under
        velocity_fusion_gate (over it the odometry is rejected: a slip), b learnt from
        r (velocity_fusion_bias_gain) meanwhile; the odometry taken as it is after
        velocity_fusion_max_slip over the gate. Updates the slip timer and b in s."""
        L, c, dt = self.layout, self.config, self.dt
        a = R @ (acc - s[L.vel_acc_bias]) - np.array([0.0, 0.0, GRAVITY])
        v_pred = s[L.v][self._J_lin] + dt * a  # the last tick's estimate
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

    def _WheelCentres(self, q) -> np.ndarray:
        """(3, 3): the wheel centres in world at positions q."""
        plant, ctx = self.model.plant, self._ctx
        plant.SetPositions(ctx, q)
        return np.array([plant.EvalBodyPoseInWorld(ctx, b).translation()
                         for b in self._wheel_bodies])

    def _MapPlaneNormal(self, centres_xy) -> np.ndarray:
        """Unit normal of the plane through the three wheel centres (x, y) as they sit
        on the map: the ground's height plus R / n_z (a wheel of radius R on a surface
        of normal n)."""
        P = np.empty((3, 3))
        for i, (x, y) in enumerate(centres_xy):
            nz = float(self.terrain.normal(x, y)[2])
            P[i] = [x, y, float(self.terrain.height(x, y)) + self._wheel_points[i].radius / nz]
        n = _cross(P[1] - P[0], P[2] - P[0])
        n = n / np.linalg.norm(n)
        return n if n[2] > 0 else -n

    def _TerrainPositionError(self, q, centres) -> np.ndarray:
        """Horizontal position correction (m) from the terrain map: while the wheels
        straddle an edge of the map (the foot of the ramp), the base's tilt depends on
        where the wheels are, so the filter's tilt (the base's z axis) locates the base
        along the map's gradient: the shift d that makes the plane through the map's
        points under the wheels match it, linearized by finite differences (least
        squares on the normal's two horizontal components; 0 where the tilt does not
        depend on the position: all wheels on one plane)."""
        xy = centres[:, :2]
        n0 = self._MapPlaneNormal(xy)
        h = self.config.terrain_position_step
        D = np.column_stack([(self._MapPlaneNormal(xy + h * e) - n0)[:2] / h
                             for e in (np.array([1.0, 0.0]), np.array([0.0, 1.0]))])
        z = quat_to_matrix(q[self._quat])[:, 2]
        if np.linalg.norm(D) < self.config.terrain_position_min_slope:
            return self._TerrainPositionSearch(xy, z, n0)
        r = (z - n0)[:2]
        return self._LimitedShift(np.linalg.lstsq(D, r, rcond=1e-3)[0])

    def _LimitedShift(self, d) -> np.ndarray:
        """d scaled down to terrain_position_max if longer (a tilt error far from the
        edge must not move the base far at once)."""
        limit = self.config.terrain_position_max
        norm = float(np.linalg.norm(d))
        return d * (limit / norm) if norm > limit else d

    def _TerrainPositionSearch(self, xy, z, n0) -> np.ndarray:
        """Horizontal position correction (m) where the map is one plane under the
        wheels xy (its normal n0) and the filter's z axis is not on it
        (EstimatorConfig.terrain_position_search): the shift along the map's x or y
        axis, within the search distance, whose plane under the wheels fits z best,
        if it fits within half the gate; else 0 (the tilt is then not the map's: the
        base rocking, a wheel off the ground)."""
        c = self.config
        gate = c.terrain_position_search_gate
        if c.terrain_position_search <= 0 or np.linalg.norm((z - n0)[:2]) <= gate:
            return np.zeros(2)
        step = 2.0 * c.terrain_position_step
        k = max(1, int(math.ceil(c.terrain_position_search / step)))
        best, best_fit = np.zeros(2), math.inf
        for axis in (np.array([1.0, 0.0]), np.array([0.0, 1.0])):
            for j in range(-k, k + 1):
                if j == 0:
                    continue
                d = (j * step) * axis
                fit = float(np.linalg.norm((z - self._MapPlaneNormal(xy + d))[:2]))
                # The nearer of two equal fits (a tilt seen at both ends of a ramp).
                if fit < best_fit - 1e-9 or (abs(fit - best_fit) <= 1e-9
                                             and abs(j) * step < np.linalg.norm(best)):
                    best, best_fit = d, fit
        return np.zeros(2) if best_fit > 0.5 * gate else self._LimitedShift(best)

    def WheelRows(self, q, normals) -> np.ndarray:
        """The 6 wheel rows of J_c (3 rolling, then 3 normal; the same rows as
        MakeDreamerConstraints, wire left out) at positions q, computed without the
        J̇v terms the controller needs and the estimator does not."""
        plant, ctx, W = self.model.plant, self._ctx, self.model.world_frame
        plant.SetPositions(ctx, q)
        rows = np.empty((6, self.nv))
        for i, wheel in enumerate(self._wheel_points):
            X_WF = plant.EvalBodyPoseInWorld(ctx, wheel.body)
            R_WF = X_WF.rotation().matrix()
            a = R_WF[:, 2]
            n = normals[3 * i:3 * i + 3]
            n = n / math.sqrt(n @ n)
            sn = n - (n @ a) * a
            c_hat = sn / math.sqrt(sn @ sn)
            u = _cross(a, n)
            u /= math.sqrt(u @ u)
            p_F = np.zeros((3, 2))
            p_F[:, 1] = R_WF.T @ (-wheel.radius * c_hat)
            J = plant.CalcJacobianTranslationalVelocity(
                ctx, JacobianWrtVariable.kV, wheel.frame, p_F, W, W)
            rows[i] = u @ J[3:6]
            rows[3 + i] = n @ J[0:3]
        return rows

    def _Creep(self, wheel_torques_all) -> np.ndarray:
        """The rolling rows' slip (3, m/s), -rolling_creep tau / R per wheel from the
        measured motor torques (ACTUATED_JOINTS order); zero where a torque is not
        finite (the odometry then assumes rolling, as with rolling_creep 0)."""
        k = self.config.rolling_creep
        if k == 0:
            return np.zeros(len(WHEEL_JOINTS))
        tau = np.asarray(wheel_torques_all, float)[self._wheel_motors]
        tau = np.where(np.isfinite(tau), tau, 0.0)
        return -k * tau / self._wheel_radius

    def _Odometry(self, q, v, normals, omega_world, source=None, creep=None):
        """Base (linear velocity, angular velocity) in world from J_c v = s (s: the
        rolling rows' slip, _Creep; zero: rolling without slip), and the angular
        velocity of the constraints alone; source "gyro": the angular velocity is
        omega_world, "constraints": the constraints' one."""
        source = source or self.config.angular_velocity_source
        J = self.WheelRows(q, normals)
        rhs = -J[:, self._joint_cols] @ v[self._joint_cols]
        if creep is not None:
            rhs[:3] += creep  # the rolling rows come first (WheelRows)
        J_b = J[:, self._base_v]
        twist = np.linalg.solve(J_b, rhs)
        if source == "gyro":
            # Least squares by the normal equations (A is 6 x 3 and well conditioned:
            # the wheels' rolling and normal directions span the three axes).
            A = J_b[:, 3:6]
            v_lin = np.linalg.solve(A.T @ A, A.T @ (rhs - J_b[:, 0:3] @ omega_world))
            return v_lin, omega_world, twist[0:3]
        return twist[3:6], twist[0:3], twist[0:3]

    def _MapIsLevel(self, x, y) -> bool:
        """Whether the map's plane at (x, y) is level enough for the calibration."""
        n = np.asarray(self.terrain.normal(x, y), float)
        tilt = math.degrees(math.acos(min(1.0, abs(n[2]) / np.linalg.norm(n))))
        return tilt <= self.config.calibration_max_tilt_deg

    def _MapOrientation(self, q, normals) -> np.ndarray:
        """The base orientation on the map's plane under the wheels (z along the mean
        of the wheels' normals) with the heading of q."""
        n = normals.reshape(3, 3).mean(axis=0)
        n /= np.linalg.norm(n)
        x = quat_to_matrix(q[self._quat])[:, 0]
        x = x - (x @ n) * n
        x /= np.linalg.norm(x)
        return np.column_stack([x, _cross(n, x), n])

    def _CornerMotion(self, q, centres, v, was) -> np.ndarray:
        """Per wheel, which way it crosses the ramp's foot (terrain.corner_motion from
        its centre's x velocity, the base's twist at the centre): LEAVING, ARRIVING or
        NEITHER."""
        omega, v_base = v[self._J_ang], v[self._J_lin]
        band = self.config.corner_band
        in_band = getattr(self.terrain, "in_corner_band", None)
        out = np.zeros(3)
        for i, (c, w) in enumerate(zip(centres, was)):
            # The last answer holds only inside the band (corner_motion).
            inside = in_band is not None and in_band(
                c[0], c[1], self._wheel_points[i].radius, band,
                sink=self.config.wheel_deflection)
            held = int(round(w)) if inside else NEITHER
            travel = float(v_base[0] + _cross(omega, c - q[self._pos])[0])
            out[i] = corner_motion(held, travel)
        return out

    def _Normals(self, q, centres=None, motion=(0.0, 0.0, 0.0)) -> np.ndarray:
        """Per-wheel terrain normals at positions q (centres: the wheel centres at q, if
        already computed; motion: per wheel, which way it crosses the ramp's foot,
        _CornerMotion, which EstimatorConfig.corner_band turns on)."""
        if self.terrain is None:
            return np.tile(quat_to_matrix(q[self._quat])[:, 2], 3)
        if centres is None:
            centres = self._WheelCentres(q)
        band = self.config.corner_band
        out = []
        wheel_normal = getattr(self.terrain, "wheel_normal", None)
        for i, p in enumerate(centres):
            crossing = int(round(motion[i]))
            # A map that knows wheels (model.terrain.Terrain) gives the surface the
            # wheel rolls on; else the normal under its centre.
            # The wheel sits wheel_deflection lower on the board than a rigid one, so
            # it touches the ramp at the foot that much earlier (Terrain.wheel_normal).
            n = np.asarray(wheel_normal(p[0], p[1], self._wheel_points[i].radius,
                                        leaving=crossing == LEAVING,
                                        arriving=crossing == ARRIVING,
                                        corner_band=band, sink=self.config.wheel_deflection)
                           if wheel_normal is not None else self.terrain.normal(p[0], p[1]),
                           float)
            out.append(n / np.linalg.norm(n))
        return np.concatenate(out)


class Estimator(LeafSystem):
    """The estimator as a discrete LeafSystem (see the module docstring).

    model: the control model (ControlModel); its plant is used, never its context.
    config: EstimatorConfig. initial_pose: (x, y, yaw) of the base on the ground, or
    (x, y, z, yaw) of base_link's origin; z defaults to the terrain map's height at
    (x, y), else 0. terrain: optional terrain map (normal(x, y), height(x, y)).
    """

    def __init__(self, model, config: EstimatorConfig | None = None, initial_pose=None,
                 terrain=None):
        super().__init__()
        self.core = EstimatorCore(model, config, terrain)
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
        gains = EstimatorGains.FromVector(
            context.get_numeric_parameter(self._gains_index).get_value())
        pose = context.get_numeric_parameter(self._pose_index).get_value()
        s_new, status_new = self.core.Step(s, self._bundle_in.Eval(context), gains, pose,
                                           status, context.get_time())
        state.get_mutable_discrete_state(self._state).SetFromVector(s_new)
        state.get_mutable_abstract_state(self._status).set_value(status_new)
