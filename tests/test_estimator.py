"""The estimator (dreamer_drake/estimator) on the simulated robot, fed only the sensor
bundle (default sensor noise and biases on): at rest on flat ground and on the 16 deg
ramp, the odometry over a 2 m drive with turns, and its pieces checked exactly.

Tolerances
  roll/pitch at rest: 0.5 deg after 2 s (the issue's figure), from the default start
    (tilt from the accelerometer) and from a level start guess (filter convergence).
    The accelerometer bias of the default SensorConfig alone tilts the estimate by
    ~0.1 deg, so the test measures a real estimator, not a perfect sensor.
  terrain normals with all wheels on one plane: 1 deg.
  odometry: final position error under 2 % of the distance travelled and heading
    error under 2 deg (the issue's figures); the figures are printed.
  exact pieces (rows, twist): 1e-9 relative.
"""

import math

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from dreamer_drake.constraints import MakeDreamerConstraints
from dreamer_drake.estimator import (
    Estimator, EstimatorConfig, EstimatorCore, EstimatorGains, EstimatorStatus)
from dreamer_drake.estimator.harness import (
    HOLD_POSTURE, SLOPE_POSTURE, HoldAndDrive, run_odometry_drive)
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, ENCODER_JOINTS, WHEEL_JOINTS, WIRE
from dreamer_drake.model.simulated_plant import SimulatedPlantConfig
from dreamer_drake.model.terrain import TerrainConfig
from dreamer_drake.robot.sensors import SensorConfig
from dreamer_drake.robot.simulated_robot import SimulatedRobot

TILT_TOL_DEG = 0.5
NORMAL_TOL_DEG = 1.0


@pytest.fixture(scope="module")
def model():
    return ControlModel()


def rpy(q_wxyz) -> np.ndarray:
    q = np.asarray(q_wxyz, float)
    return RollPitchYaw(Quaternion(q / np.linalg.norm(q))).vector()


def angle_deg(a, b) -> float:
    return math.degrees(math.acos(min(1.0, float(a @ b) / np.linalg.norm(a) / np.linalg.norm(b))))


def run_at_rest(model, kind, x, y, yaw, posture, duration=2.0, gains_kp=None):
    """Holds the robot still for `duration` s with three estimators on the same bundle:
    default, level start (init_from_accelerometer False), and level start with kp set
    at run time to `gains_kp` (if given). Returns a dict of final values."""
    builder = DiagramBuilder()
    config = SimulatedPlantConfig(terrain=TerrainConfig(kind=kind, slope_deg=16.0))
    robot = builder.AddSystem(SimulatedRobot(config))
    hold = builder.AddSystem(HoldAndDrive(model, posture=posture))
    builder.Connect(robot.GetOutputPort("true_state"), hold.get_input_port())
    builder.Connect(hold.get_output_port(), robot.GetInputPort("motor_torques"))
    terrain = robot.sim.terrain
    pose = (x, y, yaw)
    # The level starts are without the map's level calibration (which would start
    # them on the map's plane): they check the filter's convergence.
    level = EstimatorConfig(init_from_accelerometer=False, calibrate_accel_bias=False)
    estimators = {
        "default": Estimator(model, initial_pose=pose, terrain=terrain),
        "level_start": Estimator(model, level, initial_pose=pose, terrain=terrain),
        "uncalibrated": Estimator(model, EstimatorConfig(calibrate_accel_bias=False),
                                  initial_pose=pose, terrain=terrain),
    }
    if gains_kp is not None:
        estimators["level_start_kp"] = Estimator(model, level, initial_pose=pose,
                                                 terrain=terrain)
    for est in estimators.values():
        builder.AddSystem(est)
        builder.Connect(robot.GetOutputPort("sensor_bundle"), est.get_input_port())
    base_plane = builder.AddSystem(Estimator(model, initial_pose=pose, terrain=None))
    builder.Connect(robot.GetOutputPort("sensor_bundle"), base_plane.get_input_port())
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    robot.SetStanding(robot.GetMyMutableContextFromRoot(ctx), x=x, y=y, yaw=yaw,
                      joints=posture)
    if gains_kp is not None:
        est = estimators["level_start_kp"]
        est.SetGains(est.GetMyMutableContextFromRoot(ctx), kp=gains_kp)
    Simulator(diagram, ctx).AdvanceTo(duration)
    rctx = robot.GetMyContextFromRoot(ctx)
    out = {"true": robot.GetOutputPort("true_state").Eval(rctx).copy(),
           "true_normals": robot.GetOutputPort("true_terrain_normals").Eval(rctx).copy()}
    for name, est in list(estimators.items()) + [("base_plane", base_plane)]:
        ectx = est.GetMyContextFromRoot(ctx)
        out[name] = est.GetOutputPort("estimated_state").Eval(ectx).copy()
        out[name + "_normals"] = est.GetOutputPort("terrain_normals").Eval(ectx).copy()
        out[name + "_status"] = est.GetOutputPort("estimator_status").Eval(ectx)
        out[name + "_accel_bias"] = ectx.get_discrete_state(0).value()[
            est.core.layout.acc_bias].copy()
    return out


@pytest.fixture(scope="module")
def rest_flat(model):
    # Off the origin and turned, so the initial pose is really used.
    return run_at_rest(model, "flat", 0.3, -0.2, 1.0, HOLD_POSTURE)


@pytest.fixture(scope="module")
def rest_ramp(model):
    # On the ramp part (wheels between x = 1.16 and 1.64 m; the ramp spans 0.9 ... 2.05).
    return run_at_rest(model, "slope", 1.4, 0.0, 0.0, SLOPE_POSTURE, gains_kp=0.0)


@pytest.mark.parametrize("case", ["rest_flat", "rest_ramp"])
def test_roll_pitch_at_rest_within_half_a_degree(case, request, model):
    r = request.getfixturevalue(case)
    true = np.degrees(rpy(r["true"][:4]))
    for name in ("default", "level_start"):
        est = np.degrees(rpy(r[name][:4]))
        err = est[:2] - true[:2]
        print(f"{case} {name}: true roll/pitch {true[0]:.3f}/{true[1]:.3f} deg, "
              f"error {err[0]:+.3f}/{err[1]:+.3f} deg")
        assert np.all(np.abs(err) < TILT_TOL_DEG), (name, err)
        assert r[name + "_status"].valid and r[name + "_status"].initialized
        assert r[name + "_status"].faults == {}
    if case == "rest_ramp":
        assert true[1] == pytest.approx(-16.0, abs=1.0)  # it is on the ramp


@pytest.mark.parametrize("case", ["rest_flat", "rest_ramp"])
def test_level_calibration_on_the_map(case, request):
    """Starting at rest on level ground of the terrain map, the default estimator takes
    the map's plane as the tilt reference and measures the accelerometer bias against
    it: the bias it found is the simulated sensor's (SensorConfig.accel_bias, 2-3 mg,
    which tilts an uncalibrated estimate by ~0.1 deg) within 0.6 mg in the plane (the
    wheels' unequal compression tilts the real base 0.02 deg off the plane, 0.3 mg,
    taken for bias); the uncalibrated estimator keeps the bias's tilt. On the 16 deg
    ramp (beyond calibration_max_tilt_deg) there is no calibration. The base height
    includes the wheels' compression (EstimatorConfig.wheel_deflection)."""
    r = request.getfixturevalue(case)
    true = np.degrees(rpy(r["true"][:4]))
    err = np.abs(np.degrees(rpy(r["uncalibrated"][:4]))[:2] - true[:2])
    found, actual = r["default_accel_bias"], np.array(SensorConfig().accel_bias)
    print(f"{case}: accelerometer bias found {found}, actual {actual}; uncalibrated "
          f"roll/pitch error {err} deg; base z error "
          f"{1e3 * (r['default'][6] - r['true'][6]):+.2f} mm")
    assert np.all(r["uncalibrated_accel_bias"] == 0.0)
    if case == "rest_ramp":
        assert np.all(found == 0.0)
        return
    assert np.abs(found - actual)[:2].max() < 0.006
    assert err.max() > 0.06
    for name in ("default", "uncalibrated"):
        assert abs(r[name][6] - r["true"][6]) < 3e-4  # the deflection is 1.2 mm


def test_kp_is_a_live_parameter_and_does_the_converging(rest_ramp):
    """On the ramp, a level-start estimator whose kp was set to 0 in its context (a
    run-time parameter) keeps the level guess (pitch error ~16 deg after 2 s), while
    the same estimator with the default kp ended within 0.5 deg (previous test)."""
    r = rest_ramp
    true_pitch = np.degrees(rpy(r["true"][:4])[1])
    stuck = np.degrees(rpy(r["level_start_kp"][:4])[1])
    assert abs(stuck - true_pitch) > 15.0, (stuck, true_pitch)
    assert abs(np.degrees(rpy(r["level_start"][:4])[1]) - true_pitch) < TILT_TOL_DEG


def test_initial_pose_heading_and_joints(rest_flat, model):
    r = rest_flat
    idx = model.indices
    true, est = r["true"], r["default"]
    yaw_err = math.degrees(rpy(est[:4])[2] - rpy(true[:4])[2])
    assert abs(yaw_err) < 0.2, yaw_err
    pos = idx.base_q[4:7]
    assert np.allclose(est[pos], true[pos], atol=0.005), (est[pos], true[pos])
    # Joints from the encoders (quantization 1e-4 rad), thorax from the wire.
    qj = idx.q_indices(ENCODER_JOINTS)
    assert np.allclose(est[qj], true[qj], atol=2e-4)
    hip, thorax = (idx.joints[n].q for n in WIRE)
    assert est[thorax] == est[hip]
    # At rest: base twist near zero (gyro noise 3e-3 rad/s, wheel-speed noise).
    bv = model.nq + idx.base_v
    assert np.abs(est[bv]).max() < 0.02


@pytest.mark.parametrize("case", ["rest_flat", "rest_ramp"])
def test_terrain_normals_on_one_plane(case, request):
    r = request.getfixturevalue(case)
    for name in ("default", "base_plane"):
        n, nt = r[name + "_normals"], r["true_normals"]
        errs = [angle_deg(n[3 * i:3 * i + 3], nt[3 * i:3 * i + 3]) for i in range(3)]
        print(f"{case} {name}: normal errors {np.round(errs, 3)} deg")
        assert max(errs) < NORMAL_TOL_DEG, (name, errs)
        assert np.allclose([np.linalg.norm(n[3 * i:3 * i + 3]) for i in range(3)], 1.0)


@pytest.mark.slow
def test_odometry_2m_drive_with_turns():
    r = run_odometry_drive()
    print(f"odometry: distance {r['distance_m']:.3f} m, turned {r['heading_turned_deg']:.1f} "
          f"deg net, final position error {r['position_error_m'] * 1000:.1f} mm = "
          f"{r['odometry_position_error_pct']:.2f} % of the distance, heading error "
          f"{r['odometry_heading_error_deg']:.3f} deg; status {r['status']}")
    assert r["distance_m"] > 2.0
    assert r["odometry_position_error_pct"] < 2.0
    assert r["odometry_heading_error_deg"] < 2.0
    # The path does turn: the heading went through > 90 deg (not a straight line).
    yaw = np.unwrap([rpy(q)[2] for q in r["true_log"][:4].T])
    assert np.degrees(yaw.max() - yaw.min()) > 80.0
    assert r["status"].valid


def random_state(model, rng):
    """A random pose and velocity, the thorax's speed the hip's (the wire)."""
    q = model.DefaultPositions(
        RigidTransform(RollPitchYaw(rng.uniform(-0.3, 0.3, 3)), rng.uniform(-1, 1, 3)),
        joints={n: rng.uniform(-0.3, 0.3) for n in ENCODER_JOINTS if n != "thorax_pitch"})
    v = rng.uniform(-1.0, 1.0, model.nv)
    hip, thorax = (model.indices.joints[j].v for j in WIRE)
    v[thorax] = v[hip]
    return q, v


def tilted_normals(rng):
    out = []
    for _ in range(3):
        a, t = rng.uniform(0, 2 * math.pi), rng.uniform(0.0, 0.3)
        out.append([math.sin(t) * math.cos(a), math.sin(t) * math.sin(a), math.cos(t)])
    return np.concatenate(out)


def test_wheel_rows_are_the_constraint_models(model):
    """EstimatorCore.WheelRows (the rows without the J̇v terms) equals the 6 wheel rows
    of MakeDreamerConstraints at random states and per-wheel normals."""
    core = EstimatorCore(model)
    cs = MakeDreamerConstraints(model)
    ctx = model.plant.CreateDefaultContext()
    rng = np.random.default_rng(4)
    order = [f"{w}_rolling" for w in ("wheel_0", "wheel_1", "wheel_2")] + \
        [f"{w}_normal" for w in ("wheel_0", "wheel_1", "wheel_2")]
    for _ in range(5):
        q, v = random_state(model, rng)
        n = tilted_normals(rng)
        model.SetState(q, v, ctx)
        stacked = cs.Calc(ctx, n)
        J = stacked.J[[stacked.names.index(o) for o in order]]
        assert np.allclose(core.WheelRows(q, n), J, rtol=0, atol=1e-12 * np.abs(J).max())


@pytest.mark.parametrize("source", ["gyro", "constraints"])
def test_odometry_twist_solves_the_constraints(model, source):
    """Given the joint speeds (and for "gyro" the true angular velocity), the base
    twist is the one with J_c v = 0."""
    core = EstimatorCore(model, EstimatorConfig(angular_velocity_source=source))
    cs = MakeDreamerConstraints(model)
    ctx = model.plant.CreateDefaultContext()
    bv = model.indices.base_v
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, v = random_state(model, rng)
        n = tilted_normals(rng)
        model.SetState(q, v, ctx)
        J = cs.Calc(ctx, n).J
        joints = np.setdiff1d(np.arange(model.nv), bv)
        v[bv] = np.linalg.lstsq(J[:, bv], -J[:, joints] @ v[joints], rcond=None)[0]
        assert np.abs(J @ v).max() < 1e-9
        v_lin, omega, _ = core.Odometry(q, v, n, v[bv[:3]])
        assert np.allclose(v_lin, v[bv[3:]], atol=1e-9)
        assert np.allclose(omega, v[bv[:3]], atol=1e-9)


def test_odometry_with_the_wheels_creep_solves_for_the_slip(model):
    """With rolling_creep k each wheel's rolling row is u^T v_m = -k tau / R (tau its
    measured torque): the base twist found makes the constraint model's rolling rows
    equal that slip and its normal rows zero. A torque that is not finite gives that
    wheel no slip (and no NaN)."""
    k = 1.0e-4
    core = EstimatorCore(model, EstimatorConfig(rolling_creep=k,
                                                angular_velocity_source="constraints"))
    cs = MakeDreamerConstraints(model)
    ctx = model.plant.CreateDefaultContext()
    bv = model.indices.base_v
    rolling = [cs.names.index(f"{w}_rolling") for w in WHEEL_JOINTS]
    normal = [cs.names.index(f"{w}_normal") for w in WHEEL_JOINTS]
    motors = [ACTUATED_JOINTS.index(w) for w in WHEEL_JOINTS]
    rng = np.random.default_rng(8)
    for trial in range(4):
        q, v = random_state(model, rng)
        n = tilted_normals(rng)
        tau = rng.uniform(-20.0, 20.0, len(ACTUATED_JOINTS))
        if trial == 3:
            tau[motors[1]] = np.nan
        slip = core.Creep(tau)
        assert np.all(np.isfinite(slip))
        expected = -k * np.nan_to_num(tau[motors], nan=0.0) / np.asarray(model.wheel_radius)
        assert np.allclose(slip, expected, rtol=1e-12, atol=0.0)
        v_lin, omega, _ = core.Odometry(q, v, n, None, None, slip)
        v[bv[:3]], v[bv[3:]] = omega, v_lin
        model.SetState(q, v, ctx)
        Jv = cs.Calc(ctx, n).J @ v
        assert np.allclose(Jv[rolling], slip, atol=1e-9)
        assert np.abs(Jv[normal]).max() < 1e-9


def test_ports_and_parameters(model):
    est = Estimator(model, initial_pose=(0.5, -0.1, 0.3))
    assert est.GetInputPort("sensor_bundle").size() == 46
    assert est.GetOutputPort("estimated_state").size() == model.nq + model.nv == 39
    assert est.GetOutputPort("terrain_normals").size() == 9
    ctx = est.CreateDefaultContext()
    status = est.GetOutputPort("estimator_status").Eval(ctx)
    assert isinstance(status, EstimatorStatus) and not status.valid
    assert np.allclose(est.GetInitialPose(ctx), [0.5, -0.1, 0.0, 0.3])
    x = est.GetOutputPort("estimated_state").Eval(ctx)
    assert np.allclose(x[model.indices.base_q[4:7]], [0.5, -0.1, 0.0])
    assert est.GetGains(ctx) == EstimatorGains()
    est.SetGains(ctx, kp=1.5, ki=0.0)
    assert est.GetGains(ctx).kp == 1.5 and est.GetGains(ctx).ki == 0.0
    with pytest.raises(ValueError, match="kp"):
        est.SetGains(ctx, kp=-1.0)
    est.SetInitialPose(ctx, 1.0, 2.0, yaw=-0.5)
    assert np.allclose(est.GetInitialPose(ctx), [1.0, 2.0, 0.0, -0.5])
    with pytest.raises(ValueError, match="angular_velocity_source"):
        Estimator(model, EstimatorConfig(angular_velocity_source="wheels"))
    with pytest.raises(ValueError, match="initial_pose"):
        Estimator(model, initial_pose=(1.0, 2.0))


def test_benchmark_function_keys():
    from dreamer_drake.benchmarks.estimator import benchmark_estimator
    r = benchmark_estimator(300)
    assert r["estimator_ticks"] == 300
    assert 0 < r["estimator_tick_median_us"] <= r["estimator_tick_p99_us"]


def test_config_loads_from_yaml():
    from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
    cfg = yaml_load_typed(schema=EstimatorConfig, data=(
        "{init_samples: 100, gains: {kp: 1.5}, angular_velocity_source: constraints}"))
    assert cfg.init_samples == 100 and cfg.gains.kp == 1.5
    assert cfg.gains.ki == EstimatorGains().ki
    cfg.Validate()
    assert yaml_load_typed(schema=EstimatorConfig, data=yaml_dump_typed(cfg)) == cfg


def test_in_the_controller_system(model):
    """The controller system builds its estimator with (model, config, initial_pose)."""
    from dreamer_drake.system.controller_system import ControllerSystem
    from dreamer_drake.controller.paper_skills import builtin_skills
    cs = ControllerSystem(model, builtin_skills(), state_source="estimator",
                          initial_pose=(0.1, 0.2, 0.3))
    ctx = cs.CreateDefaultContext()
    assert cs.GetInputPort("sensor_bundle").size() == 46
    x = cs.GetOutputPort("estimated_state").Eval(ctx)
    assert np.allclose(x[model.indices.base_q[4:7]], [0.1, 0.2, 0.0])
    assert math.degrees(rpy(x[:4])[2]) == pytest.approx(math.degrees(0.3))


@pytest.mark.slow  # 10 s of the plant and the estimator
def test_heading_bias_tracked_at_standstill(model):
    """Standing still for 10 s (sensor noise and the gyro's 0.0015 rad/s bias about z
    on): the start-up window's calibration leaves a residual bias (its 0.2 s mean of
    the gyro noise) that drifts the heading linearly; tracking the bias against the
    wheels' angular velocity at standstill (yaw_bias_tau 3 s, the default) removes it.
    Both estimators read the same bundle; the heading errors are printed."""
    builder = DiagramBuilder()
    robot = builder.AddSystem(SimulatedRobot(SimulatedPlantConfig()))
    hold = builder.AddSystem(HoldAndDrive(model))
    builder.Connect(robot.GetOutputPort("true_state"), hold.get_input_port())
    builder.Connect(hold.get_output_port(), robot.GetInputPort("motor_torques"))
    ests = {"tracked": Estimator(model, initial_pose=(0.0, 0.0, 0.0)),
            "untracked": Estimator(model, EstimatorConfig(yaw_bias_tau=0.0),
                                   initial_pose=(0.0, 0.0, 0.0))}
    for est in ests.values():
        builder.AddSystem(est)
        builder.Connect(robot.GetOutputPort("sensor_bundle"), est.get_input_port())
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    robot.SetStanding(robot.GetMyMutableContextFromRoot(ctx), joints=HOLD_POSTURE)
    Simulator(diagram, ctx).AdvanceTo(10.0)
    true_yaw = rpy(robot.GetOutputPort("true_state").Eval(robot.GetMyContextFromRoot(ctx))[:4])[2]
    err = {name: abs(math.degrees(math.remainder(rpy(est.GetOutputPort("estimated_state").Eval(
        est.GetMyContextFromRoot(ctx))[:4])[2] - true_yaw, 2 * math.pi)))
        for name, est in ests.items()}
    print(f"\nheading error after 10 s at rest: tracked {err['tracked']:.4f} deg, untracked "
          f"{err['untracked']:.4f} deg")
    assert err["untracked"] > 0.02  # the residual is there to remove
    assert err["tracked"] < 0.5 * err["untracked"]
