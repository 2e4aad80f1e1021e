"""Open-loop harness for checking the estimator on the simulated robot: hold the upper
body with joint PD + gravity compensation and drive the wheels at prescribed speeds
(no whole-body controller in the loop), and the odometry run whose figures the
benchmark reports.

HoldAndDrive is the stand-in for the motors' local servo loops: it reads the true
joint state (as motor drives read their own encoders), never the base pose.
"""

from dataclasses import dataclass, field
import math

import numpy as np
from pydrake.math import RollPitchYaw
from pydrake.common.eigen_geometry import Quaternion
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import VectorLogSink

from dreamer_drake.constraints import MakeDreamerConstraints
from dreamer_drake.estimator.estimator import Estimator, EstimatorCore, EstimatorStatus
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import (
    ACTUATED_JOINTS, ENCODER_JOINTS, UPPER_BODY_JOINTS, WHEEL_JOINTS, WIRE)
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE as B, SENSOR_BUNDLE_SIZE
from dreamer_drake.robot.sensors import SensorConfig
from dreamer_drake.robot.simulated_robot import SimulatedRobot

# Upper-body posture held by the harness: arm hanging, elbow bent (right_j3 = 90 deg).
HOLD_POSTURE = {"right_j3": math.pi / 2}
# Posture for standing still on the 16 deg ramp facing uphill (+x): torso leaned
# forward and the arm raised forward put the CoM 7.8 cm downhill of the base centre,
# inside the support triangle's rear edge (12 cm). With HOLD_POSTURE the CoM is 19 cm
# downhill and the robot tips over backwards; facing downhill the rear wheels carry
# too little load to hold the robot by friction and it slides.
SLOPE_POSTURE = {"right_j3": 0.0, "hip_pitch": 0.8, "right_j0": 3.0}


def base_twist_to_wheel_speeds(model) -> np.ndarray:
    """W (3 x 3): wheel speeds (rad/s, WHEEL_JOINTS order) = W @ (wz, vx, vy), the base
    twist in the base frame, from the rolling rows of the constraint model (level base,
    flat ground)."""
    ctx = model.plant.CreateDefaultContext()
    model.plant.SetPositions(ctx, model.DefaultPositions(joints=HOLD_POSTURE))
    cs = MakeDreamerConstraints(model)
    J = cs.Calc(ctx, np.tile([0.0, 0.0, 1.0], 3)).J
    rows = [cs.names.index(f"{w}_rolling") for w in WHEEL_JOINTS]
    Jr = J[rows]
    bv = model.indices.base_v
    wv = model.indices.v_indices(WHEEL_JOINTS)
    # Jr[:, wheels] w + Jr[:, base] V = 0, V = (wx, wy, wz, vx, vy, vz) in world = base.
    V = np.zeros((6, 3))
    V[2, 0] = V[3, 1] = V[4, 2] = 1.0
    return -np.linalg.solve(Jr[:, wv], Jr[:, bv] @ V)


class HoldAndDrive(LeafSystem):
    """Motor torques (12, ACTUATED_JOINTS order) from the true state (control layout):
    upper body: gravity compensation + PD to `posture` ({joint: angle}, default
    HOLD_POSTURE; the others zero; gains from the mass
    matrix: natural frequency `omega_n`, critical damping); wheels: PD on the wheel
    angle and speed to the integral of wheel_speeds(t) (a callable t -> 3 speeds),
    which also holds the robot still on a slope when the speeds are zero.

    The PD is explicit (computed at the tick, held for the period): wheel_kd * period
    must stay well below a wheel's own axle inertia (0.004 kg m^2) times 2, or a wheel
    that unloads for an instant (a roller hand-over) chatters at the Nyquist rate."""

    def __init__(self, model, wheel_speeds=None, omega_n=20.0, wheel_kp=200.0,
                 wheel_kd=2.0, period=1e-3, posture=None):
        super().__init__()
        self.model = model
        self._ctx = model.plant.CreateDefaultContext()
        idx = model.indices
        self._nq = model.nq
        self._wheel_speeds = wheel_speeds or (lambda t: np.zeros(3))
        self._period = period
        q0 = model.DefaultPositions(joints=HOLD_POSTURE if posture is None else posture)
        model.plant.SetPositions(self._ctx, q0)
        M = model.plant.CalcMassMatrix(self._ctx)
        self._ub_q = idx.q_indices(UPPER_BODY_JOINTS)
        self._ub_v = idx.v_indices(UPPER_BODY_JOINTS)
        self._q_goal = q0[self._ub_q]
        hip, thorax = (idx.joints[n].v for n in WIRE)
        inertia = np.diag(M)[self._ub_v].copy()
        k_hip = UPPER_BODY_JOINTS.index(WIRE[0])
        inertia[k_hip] = M[hip, hip] + M[thorax, thorax] + 2 * M[hip, thorax]
        self._kp = omega_n ** 2 * inertia
        self._kd = 2 * omega_n * inertia
        self._hip, self._thorax = hip, thorax
        self._k_hip = k_hip
        self._w_q = idx.q_indices(WHEEL_JOINTS)
        self._w_v = idx.v_indices(WHEEL_JOINTS)
        self._wheel_kp, self._wheel_kd = wheel_kp, wheel_kd
        self._ub_motor = np.array([ACTUATED_JOINTS.index(n) for n in UPPER_BODY_JOINTS])
        self._w_motor = np.array([ACTUATED_JOINTS.index(n) for n in WHEEL_JOINTS])
        self._x_in = self.DeclareVectorInputPort("true_state", model.nq + model.nv)
        # State: wheel angle goals (3, set to the measured angles at the first tick),
        # started flag, then the held torque (12).
        self._s = self.DeclareDiscreteState(3 + 1 + len(ACTUATED_JOINTS))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._Update)
        self.DeclareVectorOutputPort(
            "motor_torques", len(ACTUATED_JOINTS),
            lambda ctx, out: out.SetFromVector(ctx.get_discrete_state(self._s).value()[4:]),
            prerequisites_of_calc={self.xd_ticket()})

    def _Update(self, context, discrete_state):
        s = context.get_discrete_state(self._s).value().copy()
        x = self._x_in.Eval(context)
        q, v = x[:self._nq], x[self._nq:]
        t = context.get_time()
        w_des = np.asarray(self._wheel_speeds(t), float)
        if s[3] < 0.5:
            s[:3] = q[self._w_q]
            s[3] = 1.0
        else:
            s[:3] += w_des * self._period
        plant = self.model.plant
        plant.SetPositions(self._ctx, q)
        g = plant.CalcGravityGeneralizedForces(self._ctx)  # = -(gravity torque)
        hold = -g[self._ub_v]
        hold[self._k_hip] = -(g[self._hip] + g[self._thorax])
        tau = np.zeros(len(ACTUATED_JOINTS))
        tau[self._ub_motor] = hold + self._kp * (self._q_goal - q[self._ub_q]) \
            - self._kd * v[self._ub_v]
        tau[self._w_motor] = self._wheel_kp * (s[:3] - q[self._w_q]) \
            + self._wheel_kd * (w_des - v[self._w_v])
        s[4:] = tau
        discrete_state.get_mutable_vector(self._s).SetFromVector(s)


def smoothstep(x):
    x = min(max(x, 0.0), 1.0)
    return x * x * (3 - 2 * x)


@dataclass
class DrivePath:
    """A body-frame twist schedule: segments of (duration s, wz rad/s, vx m/s, vy m/s),
    blended by smoothsteps of `blend` s; `rest` s at rest first (initialization)."""
    segments: list = field(default_factory=lambda: [
        (2.0, 0.0, 0.30, 0.0),     # straight ahead
        (2.6, 0.60, 0.30, 0.0),    # left turn while driving (~90 deg)
        (1.6, 0.0, 0.0, -0.30),    # sideways (holonomic)
        (2.0, -0.50, 0.25, 0.0),   # right turn
        (0.8, 0.0, 0.0, 0.0),      # stop
    ])
    blend: float = 0.5
    rest: float = 0.5

    def twist(self, t) -> np.ndarray:
        out = np.zeros(3)
        start = self.rest
        prev = np.zeros(3)
        for duration, wz, vx, vy in self.segments:
            target = np.array([wz, vx, vy])
            if t >= start:
                out = prev + (target - prev) * smoothstep((t - start) / self.blend)
            prev = target
            start += duration
        return out if t >= self.rest else np.zeros(3)

    @property
    def duration(self) -> float:
        return self.rest + sum(s[0] for s in self.segments)


def yaw_of(q_wxyz) -> float:
    return RollPitchYaw(Quaternion(np.asarray(q_wxyz) / np.linalg.norm(q_wxyz))).yaw_angle()


def run_odometry_drive(path: DrivePath | None = None, sensor_config=None,
                       estimator_config=None, log_period=0.01) -> dict:
    """Drives the simulated robot open loop along `path` on flat ground with the
    estimator fed by the sensor bundle; returns the figures and the logs."""
    path = path or DrivePath()
    model = ControlModel()
    W = base_twist_to_wheel_speeds(model)
    builder = DiagramBuilder()
    robot = builder.AddNamedSystem("robot", SimulatedRobot(sensor_config=sensor_config))
    hold = builder.AddNamedSystem("hold", HoldAndDrive(
        model, wheel_speeds=lambda t: W @ path.twist(t)))
    est = builder.AddNamedSystem("estimator", Estimator(model, config=estimator_config))
    builder.Connect(robot.GetOutputPort("true_state"), hold.get_input_port())
    builder.Connect(hold.get_output_port(), robot.GetInputPort("motor_torques"))
    builder.Connect(robot.GetOutputPort("sensor_bundle"), est.get_input_port())
    nx = model.nq + model.nv
    true_log = builder.AddNamedSystem("true_log", VectorLogSink(nx, log_period))
    est_log = builder.AddNamedSystem("est_log", VectorLogSink(nx, log_period))
    builder.Connect(robot.GetOutputPort("true_state"), true_log.get_input_port())
    builder.Connect(est.GetOutputPort("estimated_state"), est_log.get_input_port())
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    robot.SetStanding(robot.GetMyMutableContextFromRoot(ctx), joints=HOLD_POSTURE)
    sim = Simulator(diagram, ctx)
    sim.AdvanceTo(path.duration)
    xt = true_log.FindLog(ctx).data()
    xe = est_log.FindLog(ctx).data()
    idx = model.indices
    pos, quat = idx.base_q[4:7], idx.base_q[:4]
    p_true, p_est = xt[pos], xe[pos]
    step = np.linalg.norm(np.diff(p_true[:2], axis=1), axis=0)
    distance = float(np.sum(step))
    err = float(np.linalg.norm(p_est[:2, -1] - p_true[:2, -1]))
    yaw_true = yaw_of(xt[quat, -1])
    yaw_est = yaw_of(xe[quat, -1])
    yaw_err = math.degrees(math.atan2(math.sin(yaw_est - yaw_true), math.cos(yaw_est - yaw_true)))
    status = est.GetOutputPort("estimator_status").Eval(est.GetMyContextFromRoot(ctx))
    return {
        "distance_m": distance,
        "position_error_m": err,
        "odometry_position_error_pct": 100.0 * err / distance,
        "odometry_heading_error_deg": abs(yaw_err),
        "heading_turned_deg": math.degrees(yaw_true),
        "final_true_xy": p_true[:2, -1].tolist(),
        "final_est_xy": p_est[:2, -1].tolist(),
        "status": status,
        "true_log": xt, "est_log": xe, "times": true_log.FindLog(ctx).sample_times(),
    }


def odometry_figures() -> dict:
    """The odometry test's figures (default path, default sensor noise on):
    odometry_position_error_pct, odometry_heading_error_deg, plus the distance."""
    r = run_odometry_drive()
    return {k: r[k] for k in ("odometry_position_error_pct", "odometry_heading_error_deg",
                              "distance_m", "heading_turned_deg")}


# ---- synthetic sensor data, the estimator ticked directly (tests) -------------------
def synthetic_bundles(model, n=600, seed=3):
    """A robot standing still and level, default sensor noise and biases."""
    cfg = SensorConfig()
    rng = np.random.default_rng(seed)
    q = model.DefaultPositions(joints=HOLD_POSTURE)[model.indices.q_indices(ENCODER_JOINTS)]
    res = cfg.encoder_resolution
    out = np.zeros((n, SENSOR_BUNDLE_SIZE))
    out[:, B.encoder_positions] = np.round(q / res) * res
    out[:, B.encoder_velocities] = rng.normal(0, cfg.encoder_velocity_noise_std,
                                              (n, len(ENCODER_JOINTS)))
    out[:, B.gyro] = np.asarray(cfg.gyro_bias) + rng.normal(0, cfg.gyro_noise_std, (n, 3))
    out[:, B.accelerometer] = np.array([0.0, 0.0, 9.81]) + np.asarray(cfg.accel_bias) \
        + rng.normal(0, cfg.accel_noise_std, (n, 3))
    out[:, B.motor_enable] = 1.0
    return out


def run_core(model, bundles, config=None, terrain=None, before_tick=None,
             backend="compiled", initial_pose=(0.0, 0.0, 0.0, 0.0)):
    """Ticks EstimatorCore through `bundles` (calling before_tick(k) first, if given),
    from initial_pose (x, y, z, yaw); returns (core, states (n, size), statuses)."""
    core = EstimatorCore(model, config, terrain, backend)
    initial_pose = tuple(float(p) for p in initial_pose)
    s = core.DefaultState(initial_pose)
    status = EstimatorStatus()
    gains = core.config.gains
    states, statuses = [], []
    for k, bundle in enumerate(bundles):
        if before_tick:
            before_tick(k)
        s, status = core.Step(s, bundle, gains, initial_pose, status, k * core.dt)
        states.append(s.copy())
        statuses.append(status)
    return core, np.array(states), statuses


# ---- recorded sensor logs (tests/data) ----------------------------------------------
# Quantization step of each bundle block in a stored log (finer than the sensors' noise,
# the encoders' resolution / 64), and whether it is stored differenced along time (the
# smooth blocks; the noise-dominated ones compress better as they are).
LOG_STEPS = {"encoder_positions": (2 * math.pi / 2 ** 22, True),
             "encoder_velocities": (1e-3, False), "measured_torques": (1e-3, True),
             "gyro": (1e-5, False), "accelerometer": (1e-4, False),
             "motor_enable": (1.0, True)}


def save_sensor_logs(path, logs: dict) -> None:
    """Stores logs ({name: (n, 46) bundles}) compactly: each value quantized to its
    block's LOG_STEPS step as an int32, the smooth blocks differenced along time,
    compressed (np.savez_compressed). load_sensor_logs returns the quantized values."""
    steps, diffed = _log_steps()
    arrays = {}
    for name, x in logs.items():
        k = np.round(np.asarray(x, float) / steps).astype(np.int64)
        k[1:, diffed] = np.diff(k[:, diffed], axis=0)
        if np.abs(k).max() >= 2 ** 31:
            raise ValueError(f"sensor log {name}: a value is out of the stored range")
        arrays[name] = np.ascontiguousarray(k.T.astype(np.int32))
    np.savez_compressed(path, **arrays)


def load_sensor_logs(path) -> dict:
    """{name: (n, 46) bundles} of a file written by save_sensor_logs."""
    steps, diffed = _log_steps()
    out = {}
    with np.load(path) as f:
        for name in f.files:
            k = f[name].T.astype(np.int64)
            k[:, diffed] = np.cumsum(k[:, diffed], axis=0)
            out[name] = k * steps
    return out


def _log_steps():
    steps = np.empty(SENSOR_BUNDLE_SIZE)
    diffed = np.zeros(SENSOR_BUNDLE_SIZE, bool)
    for block, (step, diff) in LOG_STEPS.items():
        steps[getattr(B, block)] = step
        diffed[getattr(B, block)] = diff
    return steps, diffed
