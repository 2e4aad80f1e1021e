"""The estimator's configuration (EstimatorConfig, EstimatorGains: the run-time filter
gains) and its status (EstimatorStatus); the fault kinds."""

from dataclasses import dataclass, field, fields
import math

import numpy as np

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
    # Without a map, the same calibration on level ground (calibrate_accel_bias): the
    # robot is switched on at rest on a level floor (a start-up step on the user's own
    # floor, the stated assumption), its tilt then level. False: no calibration
    # without a map.
    level_start: bool = False
    # The support geometry without a map (support.py; docs/design.md, "Support
    # geometry without a map"): each wheel's normal from the base's tilt, the wheels'
    # kinematics and the base's travel. False (the default while its error on a
    # drive across a ramp's foot and back, tests/test_estimator_terrain.py's, is
    # 1.5-5.8 deg where the base's plane is within 1 deg): the base's plane under
    # every wheel.
    support_geometry: bool = False
    # The base within support_quiet_deg of the reference plane: all wheels on it (the
    # reference follows the base). Tilted over support_split_deg about the line
    # through two wheels, while the tilt is explained by the travel (a rise over
    # travel between support_min_slope_deg and support_max_slope_deg), the third
    # wheel (or the two) has met another plane; else the plane under all tilted (the
    # reference follows). support_min_rise (m): a wheel's rise over the others' plane
    # under it is the wheels' unequal compression, not a new plane (a 0.2 deg tilt of
    # the base on 16 deg, measured: 1.5 mm). support_travel (m): the travel over which
    # the rise's line is fitted (older samples forgotten), and past the edge after
    # which all wheels are on the new plane. support_band (m): the trailing wheels
    # take the new plane this far before they reach the edge (the fitted edge's error).
    # support_reference_tau (s): the one plane's reference follows the base's plane
    # with this time constant (the wheels' compression, a gentle change of slope; a
    # wheel climbing onto a ramp tilts the base faster).
    support_reference_tau: float = 3.0
    support_quiet_deg: float = 0.25
    support_split_deg: float = 0.4
    support_min_rise: float = 0.0015
    support_min_slope_deg: float = 3.0
    support_max_slope_deg: float = 35.0
    support_travel: float = 0.05
    support_band: float = 0.005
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
    # rear wheels were already on the board.
    terrain_position_search: float = 0.0
    terrain_position_search_gate: float = 0.02
    # At the ramp's foot, a wheel coming down within this (m) of where it meets the
    # board (8.5 mm up the ramp from where a climbing one meets the ramp, for the 1.2 mm
    # wheel_deflection at 16 deg) is given the board's normal, and a wheel climbing
    # within this before its first touch of the ramp the ramp's; each keeps it while
    # it stands in the band (Terrain.wheel_normal's corner_band, terrain.corner_motion;
    # 0: off, the ramp's from the first touch whichever way the wheel moves). It
    # covers the estimate's error at the wheels: a few mm with rolling_creep.
    # Wider than the first touch's distance from the foot (18 mm at 16 deg) it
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
                     "rolling_creep", "support_quiet_deg", "support_min_rise",
                     "support_min_slope_deg", "support_band"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{where}.{name}: must be finite and >= 0, got {value}")
        if self.wheel_deflection > 0.02:
            raise ValueError(f"{where}.wheel_deflection: {self.wheel_deflection} m is not a "
                             "wheel's compression (at most 0.02 m)")
        if not (self.support_quiet_deg < self.support_split_deg
                and self.support_min_slope_deg < self.support_max_slope_deg < 90.0
                and self.support_travel > 0 and self.support_reference_tau > 0):
            raise ValueError(f"{where}: need support_quiet_deg < support_split_deg, "
                             "support_min_slope_deg < support_max_slope_deg < 90, "
                             "support_travel > 0 and support_reference_tau > 0")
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
