"""Terrain and roller options: bad input is a clear error naming the option and its
allowed range; the 16 deg ramp's surface is where Terrain.height says."""

import math

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from dreamer_drake.model.omni_rollers import OmniRollerConfig
from dreamer_drake.model.simulated_plant import AddSimulatedDreamer, SimulatedPlantConfig
from dreamer_drake.model.terrain import (ARRIVING, LEAVING, NEITHER, Terrain, TerrainConfig,
                                         corner_motion)

WHEEL_RADIUS = 0.101


def build(config: SimulatedPlantConfig):
    builder = DiagramBuilder()
    sim = AddSimulatedDreamer(builder, config)
    return sim, builder.Build()


# (config, option name and allowed range that the message must contain)
BAD_TERRAIN = [
    (dict(slope_deg=-1.0), ["slope_deg", "-1", "[0, 20"]),
    (dict(slope_deg=20.5), ["slope_deg", "20.5", "[0, 20"]),
    (dict(slope_deg=45.0), ["slope_deg", "45", "[0, 20"]),
    (dict(kind="hill"), ["kind", "hill", "flat", "slope", "tilt"]),
    (dict(kind="Flat"), ["kind", "Flat", "flat", "slope", "tilt"]),
]


@pytest.mark.parametrize("kwargs, words", BAD_TERRAIN)
def test_bad_terrain_option_is_a_clear_error(kwargs, words):
    for make in (lambda: TerrainConfig(**kwargs).Validate(),
                 lambda: Terrain(TerrainConfig(**kwargs)),
                 lambda: build(SimulatedPlantConfig(terrain=TerrainConfig(**kwargs)))):
        with pytest.raises(ValueError) as info:
            make()
        for w in words:
            assert w in str(info.value), (w, str(info.value))


@pytest.mark.parametrize("slope", [0.0, 7.0, 16.0, 20.0])
def test_slope_range_limits_are_allowed(slope):
    TerrainConfig(kind="slope", slope_deg=slope).Validate()


@pytest.mark.parametrize("count", [0, 2, 65, 100])
def test_roller_count_out_of_range(count):
    for make in (lambda: OmniRollerConfig(count=count).Validate(WHEEL_RADIUS),
                 lambda: build(SimulatedPlantConfig(rollers=OmniRollerConfig(count=count)))):
        with pytest.raises(ValueError) as info:
            make()
        msg = str(info.value)
        assert "count" in msg and str(count) in msg and "[3, 64]" in msg, msg


def test_roller_count_not_an_integer():
    with pytest.raises(ValueError, match=r"count.*\[3, 64\]"):
        OmniRollerConfig(count=12.5).Validate(WHEEL_RADIUS)


@pytest.fixture(scope="module")
def ramp16():
    sim, diagram = build(SimulatedPlantConfig(terrain=TerrainConfig(kind="slope", slope_deg=16.0)))
    ctx = diagram.CreateDefaultContext()
    sg_ctx = sim.scene_graph.GetMyContextFromRoot(ctx)
    query = sim.scene_graph.get_query_output_port().Eval(sg_ctx)
    return sim, query


def nearest(query, p):
    """The nearest proximity geometry to p: (distance, gradient, name)."""
    inspector = query.inspector()
    results = query.ComputeSignedDistanceToPoint(np.asarray(p, float), threshold=1.0)
    best = min(results, key=lambda r: r.distance)
    return best.distance, np.asarray(best.grad_W).ravel(), inspector.GetName(best.id_G)


def test_ramp_surface_where_terrain_height_says(ramp16):
    sim, query = ramp16
    terrain = sim.terrain
    a = math.radians(16.0)
    cfg = terrain.config
    x_top = terrain.ramp_foot_x + cfg.ramp_length * math.cos(a)
    assert terrain.ramp_angle() == pytest.approx(a)
    d = 0.05  # probe height above the surface (m)
    for x in np.linspace(terrain.ramp_foot_x + 0.05, x_top - 0.05, 7):
        for y in (-0.5, 0.0, 0.5):
            h = terrain.height(x, y)
            assert h == pytest.approx((x - terrain.ramp_foot_x) * math.tan(a), abs=1e-12)
            dist, grad, name = nearest(query, [x, y, h + d])
            # A point d above an inclined plane is d cos(a) from it; exact geometry
            # (box distance), so to 1e-9 m.
            assert "ramp" in name, name
            assert dist == pytest.approx(d * math.cos(a), abs=1e-9), (x, y, dist)
            # The surface normal there is what Terrain.normal says.
            np.testing.assert_allclose(grad, terrain.normal(x, y), atol=1e-9)
            np.testing.assert_allclose(terrain.normal(x, y), [-math.sin(a), 0, math.cos(a)],
                                       atol=1e-12)
            # And the surface is not below the probe by more: a point on the surface
            # (height h) is at distance ~0 from the ramp.
            assert abs(nearest(query, [x, y, h + 1e-4])[0] - 1e-4 * math.cos(a)) < 1e-9


def test_flat_board_and_joint_without_step(ramp16):
    sim, query = ramp16
    terrain = sim.terrain
    d = 0.05
    # The flat part (away from the robot at the origin) is at z = 0.
    for x, y in [(0.5, 0.45), (0.7, -0.45), (0.85, 0.0), (-0.8, 0.45)]:
        assert terrain.height(x, y) == 0.0
        dist, grad, _ = nearest(query, [x, y, d])
        assert dist == pytest.approx(d, abs=1e-9)
        np.testing.assert_allclose(grad, [0, 0, 1], atol=1e-9)
    # At the foot of the ramp the floor and the ramp meet at z = 0: no step. Probing
    # 1 mm either side, the surface height changes by at most tan(16 deg) * 1 mm.
    foot = terrain.ramp_foot_x
    for x in (foot - 1e-3, foot + 1e-3):
        h = terrain.height(x, 0.0)
        assert 0.0 <= h <= math.tan(math.radians(16.0)) * 1e-3 + 1e-12
        dist, _, _ = nearest(query, [x, 0.0, h + d])
        assert d * math.cos(math.radians(16.0)) - 1e-6 <= dist <= d + 1e-9
    # Beside the ramp (|y| > width / 2) the ground is the floor.
    x_mid = foot + 0.5
    y_out = 0.5 * terrain.config.ramp_width + 0.1
    assert terrain.height(x_mid, y_out) == 0.0
    dist, _, name = nearest(query, [x_mid, y_out, d])
    assert dist == pytest.approx(d, abs=1e-9) and "floor" in name


@pytest.mark.parametrize("slope", [7.0, 16.0])
def test_true_normals_switch_where_the_rollers_first_touch_the_ramp(slope):
    """The simulated robot's true_terrain_normals (Terrain.wheel_normal with the
    rollers' geometry and each wheel's rolling direction) give a wheel the ramp's
    normal from where its rollers first touch the ramp: found here by bisection on
    SceneGraph's signed distances between that wheel's roller geometries and the ramp
    (the base level on the board, the wheels turned through one roller spacing, the
    closest angle kept), not from the formula. Within 0.3 mm for the front wheel
    (rolling sideways) and the rear ones (at 30 deg to the rise). The plain-disk
    formula (the estimator's map) is within 2 mm of it; a sphere `lead` ahead at height
    `radius`, the simpler formula, is ~1 cm early."""
    from dreamer_drake.model.robot_indices import WHEEL_JOINTS
    from dreamer_drake.robot.simulated_robot import SimulatedRobot
    from pydrake.math import RigidTransform
    robot = SimulatedRobot(SimulatedPlantConfig(
        terrain=TerrainConfig(kind="slope", slope_deg=slope)))
    sim, plant = robot.sim, robot.plant
    ctx = robot.CreateDefaultContext()
    pctx = plant.GetMyMutableContextFromRoot(ctx)
    sg_ctx = sim.scene_graph.GetMyContextFromRoot(ctx)
    inspector = sim.scene_graph.get_query_output_port().Eval(sg_ctx).inspector()
    ramp = [g for g in inspector.GetAllGeometryIds() if inspector.GetName(g) == "ramp"]
    assert len(ramp) == 1
    base = plant.GetBodyByName("base_link", sim.model_instance)
    wheels = [plant.GetJointByName(n, sim.model_instance) for n in WHEEL_JOINTS]
    foot, R = sim.terrain.ramp_foot_x, WHEEL_RADIUS

    def place(k, x, angle=0.0):
        """Base level, wheel k's centre at x and every wheel centre at height R."""
        plant.SetFreeBodyPose(pctx, base, RigidTransform([0.0, 0.0, 0.0]))
        c = plant.EvalBodyPoseInWorld(pctx, wheels[k].child_body()).translation()
        plant.SetFreeBodyPose(pctx, base, RigidTransform([x - c[0], 0.0, R - c[2]]))
        for j in wheels:
            j.set_angle(pctx, angle)

    def distance(k, x):
        best = np.inf
        for angle in np.linspace(0.0, 2 * math.pi / OmniRollerConfig().count, 13):
            place(k, x, angle)
            query = sim.scene_graph.get_query_output_port().Eval(sg_ctx)
            for p in query.ComputeSignedDistancePairwiseClosestPoints(0.05):
                ids = {p.id_A, p.id_B}
                if ramp[0] not in ids:
                    continue
                other, = ids - {ramp[0]}
                body = plant.GetBodyFromFrameId(inspector.GetFrameId(other))
                if any(body.index() == r.index() for r in sim.rollers[k]):
                    best = min(best, p.distance)
        return best

    normals_port = robot.GetOutputPort("true_terrain_normals")
    a = math.radians(slope)
    for k in range(3):
        lo, hi = foot - 0.05, foot
        for _ in range(24):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if distance(k, mid) <= 0.0 else (mid, hi)
        touch = 0.5 * (lo + hi)
        switched = []
        for dx in (-3e-4, 3e-4):
            place(k, touch + dx)
            n = normals_port.Eval(ctx)[3 * k:3 * k + 3]
            switched.append(bool(n[0] < 0))
        print(f"\n{slope} deg, wheel {k}: rollers first touch {1000 * (foot - touch):.2f} mm "
              f"before the foot; plain disk {1000 * R * math.tan(a / 2):.2f} mm")
        assert switched == [False, True], (k, touch)
        assert abs((foot - touch) - R * math.tan(a / 2)) < 2e-3
    # Off the ramp's width: the floor.
    assert sim.terrain.wheel_normal(foot + 0.1, 10.0, 0.09, 0.011)[2] == 1.0


def test_a_wheel_coming_down_leaves_the_ramp_within_the_corner_band():
    """At the ramp's foot a wheel past its first touch of the ramp keeps the ramp's
    normal unless it is leaving the ramp (coming down); leaving, within corner_band of
    the first touch it gets the board's (its way on); beyond the band, or with the band
    off, the ramp's. The band is within a few mm of the board: a plain disk's centre
    there is band tan(a) above where it touches the board (from the terrain heights).
    Which way (corner_motion): down faster than 1 cm/s leaving, up faster arriving, in
    between the last answer holds."""
    terrain = Terrain(TerrainConfig(kind="slope", slope_deg=16.0))
    a, R, band = math.radians(16.0), WHEEL_RADIUS, 0.015
    start = terrain.ramp_foot_x - R * math.tan(a / 2)  # a plain disk's first touch
    ramp = np.array([-math.sin(a), 0.0, math.cos(a)])
    board = np.array([0.0, 0.0, 1.0])

    def n(x, leaving, b=band):
        return terrain.wheel_normal(x, 0.0, R, leaving=leaving, corner_band=b)

    inside = start + 0.6 * band
    np.testing.assert_allclose(n(inside, True), board)
    np.testing.assert_allclose(n(inside, False), ramp)
    np.testing.assert_allclose(n(start + 1.2 * band, True), ramp)
    np.testing.assert_allclose(n(inside, True, b=0.0), ramp)
    np.testing.assert_allclose(n(start - 1e-4, False), board)
    assert terrain.in_corner_band(inside, 0.0, R, band)
    assert not terrain.in_corner_band(start + 1.2 * band, 0.0, R, band)
    assert terrain.in_corner_band(start - 1e-4, 0.0, R, band)  # the climbing side
    assert not terrain.in_corner_band(start - 1.2 * band, 0.0, R, band)
    # The disk centred at `inside` on the ramp: its height above the board's surface
    # minus R (its clearance), from the ramp's height under its contact point.
    x_contact = inside + R * math.sin(a)
    clearance = terrain.height(x_contact) + R * math.cos(a) - R
    assert clearance == pytest.approx(0.6 * band * math.tan(a), abs=2e-4)
    assert clearance < 0.005
    assert corner_motion(NEITHER, -0.05) == LEAVING and corner_motion(LEAVING, 0.0) == LEAVING
    assert corner_motion(LEAVING, -0.005) == LEAVING
    assert corner_motion(NEITHER, -0.005) == NEITHER
    assert corner_motion(LEAVING, 0.05) == ARRIVING and corner_motion(NEITHER, 0.0) == NEITHER
    assert corner_motion(ARRIVING, 0.005) == ARRIVING
    # A band wider than the first touch's distance to the foot (it covers the
    # estimate's drift along the ramp): leaving, a wheel centred over the ramp within
    # it gets the board's normal too, not the one under its centre.
    wide = 0.08
    over_ramp = terrain.ramp_foot_x + 0.03
    assert terrain.normal(over_ramp)[2] < 0.97  # under its centre: the ramp
    np.testing.assert_allclose(n(over_ramp, True, b=wide), board)
    np.testing.assert_allclose(n(over_ramp, False, b=wide), ramp)
    np.testing.assert_allclose(n(start + wide + 1e-4, True, b=wide), ramp)
    assert terrain.in_corner_band(over_ramp, 0.0, R, wide)


def test_a_sunk_wheel_touches_the_ramp_earlier():
    """A plain disk of radius R whose centre sits `sink` below R on the board (the
    compressed wheel) gets the ramp's normal from where its centre is R from the
    ramp's surface: that distance from the terrain heights (the closest of the ramp's
    surface points, sampled), R just past the returned first touch and over R just
    before it; sink / tan(a) before the rigid disk's first touch. The corner band
    moves with it."""
    terrain = Terrain(TerrainConfig(kind="slope", slope_deg=16.0))
    a, R, sink = math.radians(16.0), WHEEL_RADIUS, 0.0012
    foot = terrain.ramp_foot_x
    surface_x = np.linspace(foot, foot + 0.3, 30001)
    surface = np.column_stack([surface_x, [terrain.height(x) for x in surface_x]])

    def gap(x):  # distance from the sunk centre to the ramp's surface, minus R
        return float(np.min(np.hypot(*(surface - [x, R - sink]).T))) - R

    def ramp_normal(x, **kw):
        return terrain.wheel_normal(x, 0.0, R, sink=sink, **kw)[0] != 0.0

    rigid = foot - R * math.tan(a / 2)
    xs = np.linspace(rigid - 0.01, rigid + 0.002, 1201)
    first = next(x for x in xs if ramp_normal(x))
    assert first == pytest.approx(rigid - sink / math.tan(a), abs=2e-5)
    assert gap(first + 1e-4) < 0.0 < gap(first - 1e-4)
    assert not ramp_normal(first - 1e-4)
    assert terrain.in_corner_band(first + 0.005, 0.0, R, 0.015, sink=sink)
    assert not terrain.in_corner_band(first - 0.0151, 0.0, R, 0.015, sink=sink)
    assert not ramp_normal(first + 0.005, leaving=True, corner_band=0.015)


@pytest.mark.parametrize("A_deg, B_deg", [(9.0, None), (6.0, 9.0), (9.0, 0.0)])
def test_tilt_trajectory_swings_between_its_amplitudes_smoothly(A_deg, B_deg):
    """The platform's prescribed angle peaks at +A and -B once ramped in, starts from
    rest, and its rate is the angle's derivative (central differences), so the servo
    is never asked for a jump."""
    from dreamer_drake.model.simulated_plant import TiltTrajectory
    T, t0 = 8.0, 2.0
    traj = TiltTrajectory(math.radians(A_deg), T, t0,
                          None if B_deg is None else math.radians(B_deg))
    B = A_deg if B_deg is None else B_deg
    np.testing.assert_allclose(traj.state_at(t0), [0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(traj.state_at(t0 - 1.0), [0.0, 0.0], atol=0)
    times = np.linspace(t0 + T, t0 + 3 * T, 16001)  # after the ramp-in period
    angles = np.degrees([traj.angle(t) for t in times])
    assert angles.max() == pytest.approx(A_deg, abs=1e-5)
    assert angles.min() == pytest.approx(-B, abs=1e-5)
    h = 1e-6
    for t in np.linspace(t0 - 0.5, t0 + 3 * T, 97):  # through the ramp-in too
        fd = (traj.angle(t + h) - traj.angle(t - h)) / (2 * h)
        assert traj.state_at(t)[1] == pytest.approx(fd, abs=1e-7)


@pytest.mark.parametrize("value", [-1.0, 46.0])
def test_bad_negative_tilt_amplitude_is_a_clear_error(value):
    config = TerrainConfig(kind="tilt")
    config.tilt.negative_amplitude_deg = value
    with pytest.raises(ValueError, match=r"tilt\.negative_amplitude_deg: .*out of range"):
        config.Validate()


def test_a_sunk_wheel_coming_down_meets_the_board_further_up():
    """Coming down, a plain disk sunk `sink` into the ramp (its centre R - sink from the
    ramp's surface) meets the board where its centre is R from the board's surface
    (the closest of the board's surface points from the terrain heights, sampled):
    the corner band of a leaving wheel is measured from there, sink (1 + cos a) / sin
    a up the ramp from the climbing first touch, and the two coincide for a rigid
    disk."""
    terrain = Terrain(TerrainConfig(kind="slope", slope_deg=16.0))
    a, R, sink, band = math.radians(16.0), WHEEL_RADIUS, 0.0012, 0.005
    foot = terrain.ramp_foot_x
    board_x = np.linspace(foot - 0.2, foot, 20001)
    board = np.column_stack([board_x, [terrain.height(x) for x in board_x]])
    assert np.all(board[:, 1] == 0.0)
    ramp_point = np.array([foot + 0.1, terrain.height(foot + 0.1)])
    n = np.array([-math.sin(a), math.cos(a)])

    def centre(x):  # on the line R - sink above the ramp's surface, over x
        z = ramp_point[1] + (R - sink - (x - ramp_point[0]) * n[0]) / n[1]
        return np.array([x, z])

    def gap(x):  # distance from that centre to the board's surface, minus R
        return float(np.min(np.hypot(*(board - centre(x)).T))) - R

    xs = np.linspace(foot - 0.03, foot, 30001)
    meets = next(x for x in xs[::-1] if gap(x) <= 0.0)  # coming down: from above
    first = terrain._first_touch(R, 0.0, 1.0, sink)
    assert meets - first == pytest.approx(sink * (1 + math.cos(a)) / math.sin(a), abs=2e-5)
    assert terrain._leaving_touch(R, 0.0, 1.0, sink) == pytest.approx(meets, abs=2e-5)
    assert terrain._leaving_touch(R, 0.0, 1.0) == pytest.approx(terrain._first_touch(R, 0.0, 1.0))

    def normal(x, leaving, b=band):
        return terrain.wheel_normal(x, 0.0, R, leaving=leaving, corner_band=b, sink=sink)

    # Leaving: the board's within the band above where it meets the board, the ramp's
    # beyond; not leaving, or the band off: the ramp's from the first touch.
    assert normal(meets + band - 1e-4, True)[0] == 0.0
    assert normal(meets + band + 1e-4, True)[0] < 0.0
    assert normal(meets - 1e-4, False)[0] < 0.0
    assert normal(meets - 1e-4, True, b=0.0)[0] < 0.0
    assert terrain.in_corner_band(meets + band - 1e-4, 0.0, R, band, sink=sink)
    assert not terrain.in_corner_band(meets + band + 1e-4, 0.0, R, band, sink=sink)
    assert not terrain.in_corner_band(meets, 0.0, R, 0.0, sink=sink)


def test_a_wheel_climbing_gets_the_ramps_normal_within_the_band_before_its_first_touch():
    """Arriving (climbing), a wheel within corner_band before its first touch of the
    ramp gets the ramp's normal (its way on), beyond the band, or neither arriving nor
    leaving, or with the band off, the board's. Where that is: a plain disk centred
    there on the board is within band tan(a) of the ramp's surface (its distance to
    the closest of the ramp's surface points, from the terrain heights, minus R)."""
    terrain = Terrain(TerrainConfig(kind="slope", slope_deg=16.0))
    a, R, sink, band = math.radians(16.0), WHEEL_RADIUS, 0.0012, 0.005
    foot = terrain.ramp_foot_x
    first = terrain._first_touch(R, 0.0, 1.0, sink)

    def normal(x, arriving, b=band):
        return terrain.wheel_normal(x, 0.0, R, arriving=arriving, corner_band=b, sink=sink)

    inside = first - 0.6 * band
    assert normal(inside, True)[0] < 0.0
    for n in (normal(inside, False), normal(first - 1.2 * band, True), normal(inside, True, 0.0)):
        np.testing.assert_allclose(n, [0.0, 0.0, 1.0])
    assert normal(first + 1e-4, False)[0] < 0.0
    assert terrain.in_corner_band(inside, 0.0, R, band, sink=sink)
    assert not terrain.in_corner_band(first - 1.2 * band, 0.0, R, band, sink=sink)
    surface_x = np.linspace(foot, foot + 0.3, 30001)
    surface = np.column_stack([surface_x, [terrain.height(x) for x in surface_x]])
    gap = float(np.min(np.hypot(*(surface - [inside, R - sink]).T))) - R
    assert 0.0 < gap < 0.6 * band * math.tan(a) + 2e-5
