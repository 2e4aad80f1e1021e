"""Terrain normals while the wheels straddle the edge between the flat board and the
16 deg ramp: the robot drives open loop from the flat board up onto the ramp, with two
estimators on the same sensor bundle, one with the terrain map (the simulated robot's
Terrain) and one without (base plane). The truth is SimulatedRobot's
true_terrain_normals (Terrain.wheel_normal at each true wheel centre: the ramp's from
where the rollers first touch it, r tan(angle / 2) + the rollers' 11 mm offset before
the foot; the estimator's map switches at R tan(angle / 2), its wheel's radius).

Stated behaviour, checked here (logged every 10 ms):
  * base plane, all wheels on one plane (flat board or ramp; after initialization,
    0.5 s away from straddling and from the commanded speed changing, once the base
    has stopped rocking): within 1 deg;
  * base plane while straddling: each normal is the base's z axis, an average of the
    two surfaces: wrong by up to the ramp angle (+1.5 deg of estimate error) for the
    wheel alone on its surface; the test also checks the error does reach 8 deg (the
    transition really was straddled);
  * map: exact (1e-9) wherever the estimated wheel centre is on the same side of the
    switch as the true one; wrong (by the full 16 deg) only while the wheel centre is
    within the odometry's position error (+1 cm) of the foot's switching zone (the
    two switch points).
  * terrain-aided position (a third estimator, terrain_position_gain 2; the map's
    estimator above has it off): the odometry's error after the drive (the front
    wheel slips against the foot) cut to under 60 %: the drive crosses the foot once,
    and the tilt locates the base only while straddling (driving up and back down
    across it, 71 mm -> 2 mm, measured).
  * the wheels' creep (a fifth estimator, the defaults and rolling_creep): the
    position error on the ramp and at the end cut to under a third of the defaults'
    (measured: 31.6 -> 2.3 mm at the end; the coefficient was measured on the robot
    held still, here it drives up onto the ramp and stops).
The figures (max and mean errors, time spent wrong) are printed.
"""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from dreamer_drake.estimator import Estimator, EstimatorConfig
from dreamer_drake.estimator.harness import (
    SLOPE_POSTURE, DrivePath, HoldAndDrive, base_twist_to_wheel_speeds)
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import WHEEL_JOINTS
from dreamer_drake.model.simulated_plant import SimulatedPlantConfig
from dreamer_drake.model.terrain import TerrainConfig
from dreamer_drake.robot.simulated_robot import SimulatedRobot

pytestmark = pytest.mark.slow

SLOPE_DEG = 16.0
X0 = 0.45  # start on the flat board; the ramp's foot is at x = 0.9
LOG = 0.01
TERRAIN_GAIN = 2.0  # 1/s, terrain_position_gain of the third estimator (the first has 0)
CREEP = 1.0e-4  # m/s per N, the simulated plant's creep at its 1 ms step (ramp_creep)


def angles_deg(a, b):
    """Per-wheel angle between normals (9, n) arrays -> (3, n)."""
    out = []
    for i in range(3):
        c = np.einsum("ij,ij->j", a[3 * i:3 * i + 3], b[3 * i:3 * i + 3])
        out.append(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
    return np.array(out)


@pytest.fixture(scope="module")
def straddle_run():
    model = ControlModel()
    W = base_twist_to_wheel_speeds(model)
    path = DrivePath(segments=[(4.0, 0.0, 0.2, 0.0), (2.0, 0.0, 0.0, 0.0)], rest=0.5)
    builder = DiagramBuilder()
    robot = builder.AddSystem(SimulatedRobot(SimulatedPlantConfig(
        terrain=TerrainConfig(kind="slope", slope_deg=SLOPE_DEG))))
    hold = builder.AddSystem(HoldAndDrive(model, wheel_speeds=lambda t: W @ path.twist(t),
                                          posture=SLOPE_POSTURE))
    builder.Connect(robot.GetOutputPort("true_state"), hold.get_input_port())
    builder.Connect(hold.get_output_port(), robot.GetInputPort("motor_torques"))
    # The map's normals with the plain odometry (no terrain-aided position, no
    # accelerometer-aided velocity: the map's part alone is checked here).
    with_map = builder.AddSystem(Estimator(model, EstimatorConfig(
        terrain_position_gain=0.0, velocity_fusion_gain=0.0), initial_pose=(X0, 0.0, 0.0),
        terrain=robot.sim.terrain))
    base_plane = builder.AddSystem(Estimator(model, initial_pose=(X0, 0.0, 0.0)))
    corrected = builder.AddSystem(Estimator(
        model, EstimatorConfig(terrain_position_gain=TERRAIN_GAIN, velocity_fusion_gain=0.0),
        initial_pose=(X0, 0.0, 0.0), terrain=robot.sim.terrain))
    # Everything on (the defaults).
    default = builder.AddSystem(Estimator(model, initial_pose=(X0, 0.0, 0.0),
                                          terrain=robot.sim.terrain))
    # The defaults and the wheels' creep (the simulated plant's coefficient, measured
    # with the robot held still on the ramp: analysis.ramp_creep).
    creep = builder.AddSystem(Estimator(model, EstimatorConfig(rolling_creep=CREEP),
                                        initial_pose=(X0, 0.0, 0.0),
                                        terrain=robot.sim.terrain))
    logs = {}
    for name, port, n in (("true_normals", robot.GetOutputPort("true_terrain_normals"), 9),
                          ("true", robot.GetOutputPort("true_state"), model.nq + model.nv),
                          ("plant", robot.GetOutputPort("plant_state"),
                           robot.plant.num_multibody_states()),
                          ("map", with_map.GetOutputPort("terrain_normals"), 9),
                          ("map_state", with_map.GetOutputPort("estimated_state"),
                           model.nq + model.nv),
                          ("plane", base_plane.GetOutputPort("terrain_normals"), 9),
                          ("corrected_state", corrected.GetOutputPort("estimated_state"),
                           model.nq + model.nv),
                          ("default_state", default.GetOutputPort("estimated_state"),
                           model.nq + model.nv),
                          ("creep_state", creep.GetOutputPort("estimated_state"),
                           model.nq + model.nv)):
        logs[name] = builder.AddSystem(VectorLogSink(n, LOG))
        builder.Connect(port, logs[name].get_input_port())
    for est in (with_map, base_plane, corrected, default, creep):
        builder.Connect(robot.GetOutputPort("sensor_bundle"), est.get_input_port())
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    robot.SetStanding(robot.GetMyMutableContextFromRoot(ctx), x=X0, joints=SLOPE_POSTURE)
    Simulator(diagram, ctx).AdvanceTo(path.duration)
    out = {k: v.FindLog(ctx).data() for k, v in logs.items()}
    out["t"] = logs["true"].FindLog(ctx).sample_times()
    # True wheel-centre x from the simulated plant.
    plant, inst = robot.plant, robot.sim.model_instance
    pctx = plant.CreateDefaultContext()
    wheels = [plant.GetJointByName(n, inst).child_body() for n in WHEEL_JOINTS]
    xs = []
    for k in range(out["plant"].shape[1]):
        plant.SetPositionsAndVelocities(pctx, out["plant"][:, k])
        xs.append([plant.EvalBodyPoseInWorld(pctx, w).translation()[0] for w in wheels])
    out["wheel_x"] = np.array(xs).T
    out["ramp_foot"] = robot.sim.terrain.ramp_foot_x
    out["model"] = model
    out["path"] = path
    return out


def test_the_drive_reached_the_ramp(straddle_run):
    r = straddle_run
    ramp = abs(r["true_normals"][0::3]) > 0.1  # x component of each wheel's normal
    assert ramp[:, -1].all(), "all wheels end on the ramp"
    assert not ramp[:, 0].any(), "all wheels start on the flat board"


def straddling(r):
    on_ramp = np.abs(r["true_normals"][0::3]) > 0.1
    return on_ramp.any(axis=0) & ~on_ramp.all(axis=0)


def test_base_plane_normals(straddle_run):
    r = straddle_run
    err = angles_deg(r["plane"], r["true_normals"])
    strad = straddling(r)
    t = r["t"]
    t_strad = t[strad]
    # Initialized (0.2 s) and set down; 0.5 s away from straddling (the base rocks
    # after the rear wheels climb onto the ramp) and from braking (the drive stops as
    # the rear wheels arrive; the accelerometer then sees the braking, ~1 deg of tilt).
    commanded = np.array([r["path"].twist(tk) for tk in t])
    braking = np.abs(np.gradient(commanded[:, 1], t)) > 1e-3
    near = lambda mask: np.min(np.abs(t[:, None] - t[mask][None, :]), axis=1) <= 0.5
    settled = ~strad & (t > 0.3) & ~near(strad) & ~near(braking)
    print(f"base plane: straddling for {strad.sum() * LOG:.2f} s, max error then "
          f"{err[:, strad].max():.2f} deg; on one plane (settled) max "
          f"{err[:, settled].max():.3f} deg, mean {err[:, settled].mean():.3f} deg")
    assert err[:, settled].max() < 1.0
    assert err[:, strad].max() < SLOPE_DEG + 1.5
    assert err[:, strad].max() > 8.0


def test_map_normals_are_exact_except_at_the_edge(straddle_run):
    r = straddle_run
    err = angles_deg(r["map"], r["true_normals"])
    idx = r["model"].indices
    p_err = np.abs(r["map_state"][idx.base_q[4]] - r["true"][idx.base_q[4]])
    wrong = err > 1e-6
    # The switching zone: from the sim's switch (the rollers' first touch) to the map's.
    a, R = math.radians(SLOPE_DEG), r["model"].wheel_radius[0]
    rollers = SimulatedPlantConfig().rollers
    zone = (r["ramp_foot"] - rollers.radius * math.tan(0.5 * a) - (R - rollers.radius),
            r["ramp_foot"] - R * math.tan(0.5 * a))
    dist_to_edge = np.maximum(0.0, np.maximum(zone[0] - r["wheel_x"], r["wheel_x"] - zone[1]))
    print(f"map: wrong for {wrong.any(axis=0).sum() * LOG:.2f} s in all (a wheel on the "
          f"other side of the edge; max base x error {p_err.max() * 1000:.1f} mm); where "
          f"right, max error {err[~wrong].max() if (~wrong).any() else 0.0:.2e} deg")
    assert np.all(err[~wrong] < 1e-6)
    # Wrong only near the edge, by less than the odometry's error there + 1 cm.
    for i, k in zip(*np.nonzero(wrong)):
        assert dist_to_edge[i, k] < p_err[k] + 0.01, (i, r["t"][k], dist_to_edge[i, k], p_err[k])
    # ... and better than the base plane overall.
    plane = angles_deg(r["plane"], r["true_normals"])
    assert err.mean() < 0.5 * plane.mean()


def test_terrain_aided_position_corrects_the_slip_at_the_foot(straddle_run):
    """The front wheel slips against the ramp's foot and the wheel odometry ends
    centimetres up the ramp from the truth; with terrain_position_gain the base's tilt
    while straddling the foot (the filter's, from the IMU) locates the base on the map
    and the error at the end of the drive is cut to under 60 % (one crossing)."""
    r = straddle_run
    i = r["model"].indices.base_q[4]
    plain = r["map_state"][i] - r["true"][i]
    corrected = r["corrected_state"][i] - r["true"][i]
    print(f"\nbase x error at the end: odometry {plain[-1] * 1e3:+.1f} mm, terrain-aided "
          f"{corrected[-1] * 1e3:+.1f} mm (max {np.abs(corrected).max() * 1e3:.1f} mm)")
    assert abs(plain[-1]) > 0.03  # the slip is there to correct
    assert abs(corrected[-1]) < 0.6 * abs(plain[-1])
    assert np.abs(corrected).max() <= np.abs(plain).max() + 1e-3
    # With the accelerometer-aided velocity too (the defaults) the slip's share of
    # the odometry is rejected as well.
    both = r["default_state"][i] - r["true"][i]
    print(f"defaults (terrain-aided and accelerometer-aided): {both[-1] * 1e3:+.1f} mm "
          f"(max {np.abs(both).max() * 1e3:.1f} mm)")
    assert abs(both[-1]) < 0.6 * abs(plain[-1])


def test_the_map_gives_a_wheel_leaving_the_ramp_the_boards_normal():
    """EstimatorConfig.corner_band: the base on the 16 deg ramp with its rear wheels'
    centres 6 mm past their first touch of the ramp (a plain disk's, the map's): backing
    down (base velocity -0.1 m/s along x) they are leaving it and get the board's
    normal, the front wheel (well up the ramp) the ramp's; come to rest there they keep
    the board's; driving up, or standing after a climb, all three the ramp's; with the
    band off (the default) the ramp's whichever way. And the other way: short of their
    first touch, climbing, the ramp's."""
    from dreamer_drake.estimator.estimator import EstimatorCore
    from dreamer_drake.model.robot_indices import WHEEL_JOINTS
    from dreamer_drake.model.terrain import Terrain, TerrainConfig
    from pydrake.math import RigidTransform, RollPitchYaw
    model = ControlModel()
    terrain = Terrain(TerrainConfig(kind="slope", slope_deg=16.0))
    a = math.radians(16.0)
    plant = model.plant
    ctx = plant.CreateDefaultContext()
    wheels = [plant.GetJointByName(n).child_body() for n in WHEEL_JOINTS]
    X = RigidTransform(RollPitchYaw(0.0, -a, 0.0), [0.0, 0.0, 0.0])
    plant.SetFreeBodyPose(ctx, model.base_body, X)
    rear_x = plant.EvalBodyPoseInWorld(ctx, wheels[1]).translation()[0]
    start = terrain.ramp_foot_x - 0.101 * math.tan(a / 2)
    plant.SetFreeBodyPose(ctx, model.base_body, RigidTransform(
        X.rotation(), [start + 0.006 - rear_x, 0.0, 0.0]))
    q = plant.GetPositions(ctx)
    ramp = np.array([-math.sin(a), 0.0, math.cos(a)])
    board = np.array([0.0, 0.0, 1.0])

    def normals(band, vxs):
        """The normals after ticks with these base x velocities, from not leaving."""
        core = EstimatorCore(model, EstimatorConfig(corner_band=band), terrain=terrain)
        centres = core.kinematics.Centres(q)
        leaving = np.zeros(3)
        for vx in vxs:
            v = np.zeros(model.nv)
            v[model.indices.base_v[3]] = vx
            leaving = core.CornerMotion(q, centres, v, leaving)
        return core.Normals(q, None, leaving).reshape(3, 3)

    for vxs in ((-0.1,), (-0.1, 0.0)):
        np.testing.assert_allclose(normals(0.015, vxs), [ramp, board, board], atol=1e-12)
    for band, vxs in ((0.015, (0.0,)), (0.015, (0.1,)), (0.015, (0.1, 0.0)),
                      (0.015, (-0.1, 0.1)), (0.0, (-0.1,))):
        np.testing.assert_allclose(normals(band, vxs), [ramp, ramp, ramp], atol=1e-12)
    # The rear wheels 3 mm short of their first touch (the map's, with the wheels'
    # sink), the base level (the front wheel's centre over the ramp): climbing they
    # are arriving and get the ramp's normal, and keep it stopped there; standing, or
    # backing away, or with the band off, the board's.
    plant.SetFreeBodyPose(ctx, model.base_body, RigidTransform())
    rear_x = plant.EvalBodyPoseInWorld(ctx, wheels[1]).translation()[0]
    first = terrain._first_touch(0.101, 0.0, 1.0, EstimatorConfig().wheel_deflection)
    plant.SetFreeBodyPose(ctx, model.base_body, RigidTransform([first - 0.003 - rear_x, 0, 0]))
    q = plant.GetPositions(ctx)
    for vxs in ((0.1,), (0.1, 0.0)):
        np.testing.assert_allclose(normals(0.015, vxs), [ramp, ramp, ramp], atol=1e-12)
    for band, vxs in ((0.015, (0.0,)), (0.015, (-0.1,)), (0.015, (0.1, -0.1)), (0.0, (0.1,))):
        np.testing.assert_allclose(normals(band, vxs), [ramp, board, board], atol=1e-12)


def test_the_tilt_locates_a_base_whose_estimate_has_not_reached_the_edge(straddle_run):
    """EstimatorConfig.terrain_position_search: the simulated robot's true pose with its
    front wheel 3 cm onto the ramp (rear wheels on the board) and an estimate 6 cm
    behind it, all three wheels on the board for the map. The local linearization sees
    one plane and corrects nothing; the search finds the shift whose plane under the
    wheels has the true tilt, towards the truth (limited to terrain_position_max).
    Where the tilt fits the map already (all wheels on the ramp) or fits no shift (a
    3 deg rock on the flat board, far from the edge) it corrects nothing either."""
    from dreamer_drake.estimator.estimator import EstimatorCore
    from dreamer_drake.model.terrain import Terrain
    r = straddle_run
    model = r["model"]
    terrain = Terrain(TerrainConfig(kind="slope", slope_deg=SLOPE_DEG))
    ix = model.indices.base_q
    on_ramp = np.abs(r["true_normals"][0::3]) > 0.1
    first = int(np.argmax(on_ramp[0]))  # the front wheel's first sample on the ramp
    k = first + int(np.argmax(r["wheel_x"][0, first:] > r["wheel_x"][0, first] + 0.03))
    assert on_ramp[0, k] and not on_ramp[1:, k].any(), "front on the ramp, rear on the board"
    q_true = r["true"][:model.nq, k]
    q_est = q_true.copy()
    q_est[ix[4]] -= 0.06

    def correction(q, search):
        core = EstimatorCore(model, EstimatorConfig(terrain_position_search=search),
                             terrain=terrain)
        return core.TerrainPositionError(q, core.kinematics.Centres(q))

    local = correction(q_est, 0.0)
    found = correction(q_est, 0.1)
    print(f"\n6 cm behind the truth: local {local * 1e3} mm, searched {found * 1e3} mm")
    np.testing.assert_allclose(local, 0.0, atol=1e-12)
    # terrain_position_max (5 cm) limits the step; the next ticks, straddling in the
    # estimate too, are the local linearization's.
    assert 0.045 <= found[0] <= 0.0500001 and abs(found[1]) < 1e-9
    # Pulled there, the local linearization takes over and lands within a cm.
    q_near = q_est.copy()
    q_near[ix[4]] += found[0]
    for _ in range(200):
        q_near[ix[4]] += 0.05 * correction(q_near, 0.1)[0]
    print(f"after the pull: {(q_near[ix[4]] - q_true[ix[4]]) * 1e3:+.1f} mm from the truth")
    assert abs(q_near[ix[4]] - q_true[ix[4]]) < 0.01
    # All wheels on the ramp at the end of the drive: the tilt fits, nothing to find.
    q_end = r["true"][:model.nq, -1].copy()
    np.testing.assert_allclose(correction(q_end, 0.1), 0.0, atol=1e-12)
    # A 3 deg pitch on the flat board at the start, 0.3 m from the edge: no shift fits.
    from pydrake.math import RollPitchYaw, RotationMatrix
    q_rock = r["true"][:model.nq, 0].copy()
    R = RotationMatrix(RollPitchYaw(0.0, math.radians(-3.0), 0.0)).ToQuaternion()
    q_rock[ix[:4]] = [R.w(), R.x(), R.y(), R.z()]
    np.testing.assert_allclose(correction(q_rock, 0.1), 0.0, atol=1e-12)


def test_the_wheels_creep_model_keeps_the_position_on_the_ramp(straddle_run):
    """With estimator.rolling_creep (the coefficient measured with the robot held
    still, analysis.ramp_creep) the rolling rows take the contacts' slip under their
    traction: driving up onto the 16 deg ramp and standing there, the base's x error
    at the end is under a third of the defaults' (which count the creep as standing
    still: 31.6 mm measured, against 2.3 mm), and its largest error on the ramp is no
    larger."""
    r = straddle_run
    i = r["model"].indices.base_q[4]
    default = r["default_state"][i] - r["true"][i]
    creep = r["creep_state"][i] - r["true"][i]
    on_ramp = r["wheel_x"].min(axis=0) > r["ramp_foot"]  # all three wheels past the foot
    print(f"\nbase x error at the end: defaults {default[-1] * 1e3:+.1f} mm, with the creep "
          f"{creep[-1] * 1e3:+.1f} mm; max on the ramp {np.abs(default[on_ramp]).max() * 1e3:.1f}"
          f" / {np.abs(creep[on_ramp]).max() * 1e3:.1f} mm")
    assert on_ramp.sum() > 50  # at least 0.5 s on the ramp, logged every 10 ms
    assert abs(default[-1]) > 0.015  # the creep is there to see
    assert abs(creep[-1]) < abs(default[-1]) / 3
    assert np.abs(creep[on_ramp]).max() <= np.abs(default[on_ramp]).max()
