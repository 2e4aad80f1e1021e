"""Terrain for the simulated plant: flat floor, the paper's boards (flat board + ramp),
or a tilting platform driven by a prescribed angle trajectory.

All terrains put the floor (or the platform's top) at z = 0 under the robot's start,
with the robot's x axis pointing towards the ramp.
"""

from dataclasses import dataclass, field
import math

import numpy as np
from pydrake.geometry import Box, ProximityProperties
from pydrake.geometry import AddContactMaterial
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import CoulombFriction
from pydrake.multibody.tree import PdControllerGains, RevoluteJoint, SpatialInertia

TERRAIN_KINDS = ("flat", "slope", "tilt")
MAX_SLOPE_DEG = 20.0
FLOOR_SIZE = 20.0  # m


@dataclass
class TiltPlatformConfig:
    # Direction of the tilt axis in the ground plane, deg from world x (0: the
    # platform pitches the robot forward/backward about world y ... see axis_yaw_deg).
    axis_yaw_deg: float = 90.0
    # Platform size (m): square side and thickness; mass (kg) (it is position-servoed).
    size: float = 2.5
    thickness: float = 0.1
    mass: float = 200.0
    # Prescribed angle trajectory: a smooth sinusoid amplitude_deg * sin(2 pi t / period)
    # after `start_s`, ramped in over one period to avoid a velocity jump.
    amplitude_deg: float = 0.0
    # The negative half-cycle's amplitude (deg, >= 0), if it differs: the angle then
    # swings between +amplitude_deg and -negative_amplitude_deg as a sinusoid about
    # their mean (smooth; the same ramp-in). None: symmetric.
    negative_amplitude_deg: float | None = None
    # The sinusoid's period (s) and the time it starts (s).
    period_s: float = 8.0
    start_s: float = 1.0
    # Servo gains of the platform joint (SAP's implicit PD), stiff enough that the
    # robot's weight does not move it measurably.
    kp: float = 5e6
    kd: float = 2e5


@dataclass
class TerrainConfig:
    # One of "flat", "slope", "tilt".
    kind: str = "flat"
    # Ramp angle (deg) of the "slope" terrain, from 0 to 20.
    slope_deg: float = 7.0
    # Coulomb friction coefficient of the terrain-wheel contact (sandpaper-like).
    friction: float = 0.8
    # The paper's boards: a flat board (length along x, width), then the ramp (length
    # along its slope, width). The robot starts at x = 0 on the flat board, whose far
    # edge (the foot of the ramp) is at x = flat_board_length / 2.
    flat_board_length: float = 1.8
    flat_board_width: float = 1.0
    ramp_length: float = 1.2
    ramp_width: float = 1.2
    # The "tilt" terrain's platform.
    tilt: TiltPlatformConfig = field(default_factory=TiltPlatformConfig)

    def Validate(self, where: str = "terrain") -> None:
        if self.kind not in TERRAIN_KINDS:
            raise ValueError(f"{where}.kind: unknown terrain '{self.kind}', "
                             f"allowed {list(TERRAIN_KINDS)}")
        if not (0.0 <= self.slope_deg <= MAX_SLOPE_DEG):
            raise ValueError(f"{where}.slope_deg: {self.slope_deg} is out of range "
                             f"[0, {MAX_SLOPE_DEG}] deg")
        if not (0.0 < self.friction <= 3.0):
            raise ValueError(f"{where}.friction: {self.friction} is out of range (0, 3]")
        for name in ("flat_board_length", "flat_board_width", "ramp_length", "ramp_width"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{where}.{name}: must be > 0, got {getattr(self, name)}")
        if not (0.0 <= abs(self.tilt.amplitude_deg) <= 45.0):
            raise ValueError(f"{where}.tilt.amplitude_deg: {self.tilt.amplitude_deg} is out "
                             "of range [-45, 45] deg")
        neg = self.tilt.negative_amplitude_deg
        if neg is not None and not (0.0 <= neg <= 45.0):
            raise ValueError(f"{where}.tilt.negative_amplitude_deg: {neg} is out of range "
                             "[0, 45] deg")
        if not self.tilt.period_s > 0:
            raise ValueError(f"{where}.tilt.period_s: must be > 0, got {self.tilt.period_s}")


def contact_properties(friction: float, stiffness: float, dissipation: float):
    props = ProximityProperties()
    AddContactMaterial(dissipation=dissipation, point_stiffness=stiffness,
                       friction=CoulombFriction(friction, friction), properties=props)
    return props


# Contact stiffness of the terrain (N/m) and Hunt-Crossley dissipation (s/m). The
# contact of a pair combines both sides' stiffness in series, so the terrain is stiffer
# than the rollers and the rollers set the compliance.
TERRAIN_STIFFNESS = 1e7
TERRAIN_DISSIPATION = 50.0


# Speed (m/s) of a wheel centre along x that says which way it goes at the ramp's
# foot (corner_motion).
CORNER_MIN_SPEED = 0.01

# Which way a wheel crosses the ramp's foot (corner_motion; Terrain.wheel_normal's
# `leaving` and `arriving`).
LEAVING, ARRIVING, NEITHER = 1, -1, 0


def corner_motion(was: int, travel_x: float) -> int:
    """Which way a wheel at the ramp's foot crosses it: LEAVING the ramp (coming down)
    or ARRIVING on it (climbing), from its centre's x velocity and the last answer:
    moving down faster than CORNER_MIN_SPEED it is leaving, moving up faster arriving,
    in between it keeps the last answer (a wheel that came down and stopped in the
    corner still goes on along the board; one that climbed into it and stopped, up
    the ramp). The caller keeps the last answer only while the wheel is in the corner
    band (Terrain.in_corner_band) and starts from NEITHER elsewhere, so that a wheel
    creeping into the band is neither."""
    if travel_x < -CORNER_MIN_SPEED:
        return LEAVING
    if travel_x > CORNER_MIN_SPEED:
        return ARRIVING
    return was


class Terrain:
    """Static description of the built terrain, for metrics and initial poses."""

    def __init__(self, config: TerrainConfig):
        config.Validate()
        self.config = config
        self.ramp_foot_x = 0.5 * config.flat_board_length
        self.tilt_joint = None
        self.tilt_instance = None

    def ramp_angle(self) -> float:
        return math.radians(self.config.slope_deg) if self.config.kind == "slope" else 0.0

    def height(self, x: float, y: float = 0.0) -> float:
        """Terrain height (static terrains) at a point of the ground plane."""
        a = self.ramp_angle()
        x_top = self.ramp_foot_x + self.config.ramp_length * math.cos(a)
        if a > 0 and self.ramp_foot_x <= x <= x_top and abs(y) <= 0.5 * self.config.ramp_width:
            return (x - self.ramp_foot_x) * math.tan(a)
        return 0.0

    def normal(self, x: float, y: float = 0.0) -> np.ndarray:
        a = self.ramp_angle()
        x_top = self.ramp_foot_x + self.config.ramp_length * math.cos(a)
        if a > 0 and self.ramp_foot_x <= x <= x_top and abs(y) <= 0.5 * self.config.ramp_width:
            return np.array([-math.sin(a), 0.0, math.cos(a)])
        return np.array([0.0, 0.0, 1.0])

    def wheel_normal(self, x: float, y: float, radius: float, lead: float = 0.0,
                     rolling_x: float = 1.0, leaving: bool = False,
                     corner_band: float = 0.0, sink: float = 0.0,
                     arriving: bool = False) -> np.ndarray:
        """The normal of the surface a wheel centred over (x, y) rolls on. Its contact
        surface: spheres of `radius` whose centres lie on a circle of radius `lead`
        about the wheel's centre, in the wheel's plane (the simulated rollers: 0.09 m
        spheres 11 mm off the axle; a plain wheel: its radius, lead 0); rolling_x: the
        x part of the wheel's horizontal rolling direction (the wheel's plane makes
        that angle with the ramp's rise). At the ramp's foot (a concave edge) the
        wheel, centred at height radius + lead on the board, first touches the ramp
        where the circle's reach towards the ramp (the ramp normal n projected on the
        wheel's plane, |.| = sqrt(sin^2 a rolling_x^2 + cos^2 a)) meets it:
            x >= foot + ((radius + lead) cos a - radius - lead |.|) / sin a,
        radius tan(a / 2) before the foot for a plain wheel; from there it can only
        move on by climbing, so its rolling constraint is the ramp's. With the normal
        under its centre (normal(x, y), switching at the foot) a controller plans
        that wheel to roll on along the board into the ramp (measured: a rear wheel
        stuck against the foot on a 10 deg climb). Checked against SceneGraph's
        distances between the simulated rollers and the ramp
        (tests/test_terrain_options.py; within 0.3 mm).

        A wheel `leaving` the ramp (coming down: the caller decides, e.g. the
        estimator from the wheel's velocity, corner_motion()) within corner_band (m)
        of where it meets the board (_leaving_touch) is taken to roll on the board: in
        the corner it touches both, and its way on is along the board. With
        the ramp's normal there a controller plans it to roll on down the ramp, into
        the board, and forbids the board's way out (the constraint is bilateral): the
        rear wheels stop in the corner on the way down. A band
        reaching past the foot gives the board's normal over the ramp too: the caller's
        position may be that far up the ramp from the wheel's (an estimate's drift).

        sink (m): how far the wheel, compressed under its load, sits lower on the board
        than a rigid one; it touches the ramp sink / tan(a) earlier (4.2 mm for 1.2 mm
        at 16 deg). Without it a climbing rear wheel already wedged in the corner
        (touching the board and the ramp) still gets the board's normal: the model
        plans it on along the board into the ramp and the base stalls. Coming down, the sink works
        the other way: the wheel sits sink into the ramp and meets the board
        sink (1 + cos a) / sin a further up than a climbing one meets the ramp (8.5 mm
        for 1.2 mm at 16 deg), so the band is measured from there (_leaving_touch);
        measured from the climbing first touch, a 5 mm band flips after the rear
        wheels have met the board and they stall in the corner.

        A wheel `arriving` (climbing) within corner_band before its first touch is
        taken to roll on the ramp, for the same reason the other way: with the board's
        normal in the corner a controller plans it on along the board into the ramp.
        The band covers the caller's position error (a few mm of the estimate's yaw
        error at the rear wheels; docs/experiments.md, "Slope climbing at 16 deg")."""
        a = self.ramp_angle()
        if a > 0 and abs(y) <= 0.5 * self.config.ramp_width:
            start = self._first_touch(radius, lead, rolling_x, sink)
            x_top = self.ramp_foot_x + self.config.ramp_length * math.cos(a)
            if arriving and corner_band > 0 and start - corner_band <= x < start:
                return np.array([-math.sin(a), 0.0, math.cos(a)])  # the ramp's
            if start <= x <= x_top:
                if (leaving and corner_band > 0 and
                        x < self._leaving_touch(radius, lead, rolling_x, sink) + corner_band):
                    return np.array([0.0, 0.0, 1.0])  # the board's
                return np.array([-math.sin(a), 0.0, math.cos(a)])
        return self.normal(x, y)

    def in_corner_band(self, x: float, y: float, radius: float, corner_band: float,
                       lead: float = 0.0, rolling_x: float = 1.0, sink: float = 0.0) -> bool:
        """Whether a wheel centred over (x, y) is in the corner band: from corner_band
        before its first touch of the ramp to corner_band past where, coming down, it
        meets the board (wheel_normal's arguments)."""
        a = self.ramp_angle()
        if a <= 0 or abs(y) > 0.5 * self.config.ramp_width or corner_band <= 0:
            return False
        start = self._first_touch(radius, lead, rolling_x, sink)
        return (start - corner_band <= x <
                self._leaving_touch(radius, lead, rolling_x, sink) + corner_band)

    def _first_touch(self, radius, lead, rolling_x, sink=0.0) -> float:
        """x of a wheel centre where it first touches the ramp (wheel_normal), the
        centre at height radius + lead - sink on the board."""
        a = self.ramp_angle()
        reach = math.hypot(math.sin(a) * rolling_x, math.cos(a))
        return self.ramp_foot_x + ((radius + lead - sink) * math.cos(a) - radius
                                   - lead * reach) / math.sin(a)

    def _leaving_touch(self, radius, lead, rolling_x, sink=0.0) -> float:
        """x of a wheel centre coming down the ramp where it meets the board: the
        centre radius + lead |.| - sink from the ramp's plane (sunk into it), radius +
        lead above the board; the rigid wheel's first touch moved sink / sin a up."""
        return self._first_touch(radius, lead, rolling_x) + sink / math.sin(self.ramp_angle())

    def distance_along_ramp(self, x: float) -> float:
        """Distance travelled up the ramp's surface for a point at ground-plane x."""
        a = self.ramp_angle()
        return max(0.0, x - self.ramp_foot_x) / math.cos(a) if a > 0 else 0.0


def AddTerrain(plant, config: TerrainConfig) -> Terrain:
    """Registers the terrain in `plant` (before Finalize) and returns its description."""
    terrain = Terrain(config)
    props = contact_properties(config.friction, TERRAIN_STIFFNESS, TERRAIN_DISSIPATION)
    world = plant.world_body()
    board_color = np.array([0.76, 0.66, 0.48, 1.0])  # plywood
    floor_color = np.array([0.55, 0.55, 0.55, 1.0])
    if config.kind in ("flat", "slope"):
        # A large box rather than a HalfSpace: same contact, and no deformable-contact
        # warning from SceneGraph.
        floor = Box(FLOOR_SIZE, FLOOR_SIZE, 1.0)
        X = RigidTransform([0, 0, -0.5])
        plant.RegisterCollisionGeometry(world, X, floor, "floor", props)
        plant.RegisterVisualGeometry(world, X, floor, "floor_visual", floor_color)
    if config.kind == "slope":
        # The flat board is flush with the floor (its top is the floor surface, so the
        # robot cannot drive off its edge); drawn for reference.
        plant.RegisterVisualGeometry(
            world, RigidTransform([0, 0, -0.004]),
            Box(config.flat_board_length, config.flat_board_width, 0.01), "flat_board",
            board_color)
        a = terrain.ramp_angle()
        if a > 0:
            # The ramp's top face starts exactly at the flat board's far edge, at z = 0,
            # so the two join without a step.
            h = 0.05
            d = np.array([math.cos(a), 0.0, math.sin(a)])
            n = np.array([-math.sin(a), 0.0, math.cos(a)])
            foot = np.array([terrain.ramp_foot_x, 0.0, 0.0])
            X = RigidTransform(RotationMatrix.MakeYRotation(-a),
                               foot + 0.5 * config.ramp_length * d - 0.5 * h * n)
            box = Box(config.ramp_length, config.ramp_width, h)
            plant.RegisterCollisionGeometry(world, X, box, "ramp", props)
            plant.RegisterVisualGeometry(world, X, box, "ramp_visual", board_color)
    if config.kind == "tilt":
        t = config.tilt
        instance = plant.AddModelInstance("tilt_platform")
        body = plant.AddRigidBody("platform", instance, SpatialInertia.SolidBoxWithMass(
            t.mass, t.size, t.size, t.thickness))
        X_BG = RigidTransform([0, 0, -0.5 * t.thickness])  # top face at the body origin
        box = Box(t.size, t.size, t.thickness)
        plant.RegisterCollisionGeometry(body, X_BG, box, "platform", props)
        plant.RegisterVisualGeometry(body, X_BG, box, "platform_visual", board_color)
        yaw = math.radians(t.axis_yaw_deg)
        joint = plant.AddJoint(RevoluteJoint(
            "platform_tilt", world.body_frame(), body.body_frame(),
            [math.cos(yaw), math.sin(yaw), 0.0]))
        actuator = plant.AddJointActuator("platform_tilt_servo", joint)
        actuator.set_controller_gains(PdControllerGains(p=t.kp, d=t.kd))
        terrain.tilt_joint = joint
        terrain.tilt_instance = instance
    return terrain
