"""Passive rollers of the simulated omni wheels (simulation model only).

Each wheel carries `count` rollers evenly spaced around its axle. A roller is a contact
sphere of radius r whose centre lies at rho = R - r from the axle, on a revolute joint
about the rim tangent at its angle: the sphere spins freely about that axis, so the
wheel slides freely along its axle while it cannot slip in its rolling direction (a
contact force along the rolling direction is reacted by the hub).

Why spheres: point contact of a sphere with a box or half-space is exact and cheap in
Drake, and a sphere is invariant under its own spin, so the contact geometry does not
depend on roller angles.

Why large spheres near the axle (r close to R): the wheel rests on the lowest roller,
whose centre is rho below the axle, so the axle height over the ground follows
    h(theta) = r + rho cos(theta - theta_k)
between rollers; rolling over a roller-to-roller bump takes a horizontal force of up
to N rho sin(pi / count) / R per wheel of load N (the "cogging" of a polygon). With
small rim rollers (18 of r = 0.021 m, rho = 0.080 m: 14 % of the load) the standing
robot took 46 N to start moving (measured, a slow push ramp on the base); with the
default r = 0.09 m (rho = 0.011 m, 10 rollers: 3.4 % at the worst angle, 0.7 mm rim
drop) it took ~8-10 N, in every direction. A real omni wheel's barrel rollers make a
near-perfect circle; a small rho is the sphere model of that. rho must stay large
enough that only the rollers nearest the ground touch it (their lateral sliding is a
spin about a nearly horizontal axis): `Validate` asks rho >= 4 mm.

The rollers' mass is carved out of the wheel link of dreamer.urdf (which lumps hub and
rollers for the controller's model), so the simulated wheel has the same total mass
and inertia. A roller's inertia is a solid sphere of `inertia_radius` (0.06 m, as
large as the hub's inertia leaves room for), not of a real 2 cm roller: SAP
regularizes friction per contact by the inverse effective mass at the contact, and a
roller's spin inertia seen at its contact (I / r^2) is tiny, so with 2 cm rollers the
friction went soft and the wheels crept (an open-loop climb of the 16 deg ramp:
odometry error 260 mm, against 62 mm with 0.06 m; tests/test_estimator_terrain.py).
The visuals are small spheres on the rim so that the wheel looks like an omni wheel.
"""

from dataclasses import dataclass
import math

import numpy as np
from pydrake.geometry import Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.tree import (
    FixedOffsetFrame, RevoluteJoint, RotationalInertia, SpatialInertia, UnitInertia)

from dreamer_drake.model.terrain import contact_properties


ROLLER_VISUAL_RADIUS = 0.021  # m, the drawn rollers on the rim (no physics)


@dataclass
class OmniRollerConfig:
    # Rollers per wheel. With the default radius, 10 keep the rim drop at 0.5 mm and
    # the bump force at 3.4 % of the wheel load; the base twist matches the wheel
    # kinematics within ~1 % (tests/test_omni_wheels.py).
    count: int = 10
    # Contact sphere radius (m); the centres sit at wheel radius minus this (see the
    # module docstring for why it is large).
    radius: float = 0.09
    # A roller's inertia is a solid sphere of this radius (m), at most `radius`; see
    # the module docstring for why it is large.
    inertia_radius: float = 0.06
    # Total roller mass per wheel (kg), carved out of the wheel link's mass.
    total_mass: float = 0.18
    # Point-contact stiffness (N/m) and Hunt-Crossley dissipation (s/m) of a roller.
    stiffness: float = 2e5
    dissipation: float = 20.0
    # Viscous damping of each roller's axle (N m s/rad).
    axle_damping: float = 1e-5

    # Smallest distance of a roller centre from the axle (m): below it the rollers
    # beside the lowest one would touch the ground too (see the module docstring).
    MIN_CENTRE_OFFSET = 0.004

    def Validate(self, wheel_radius: float, where: str = "rollers") -> None:
        if not (isinstance(self.count, int) and 3 <= self.count <= 64):
            raise ValueError(f"{where}.count: {self.count} is out of range [3, 64]")
        top = wheel_radius - self.MIN_CENTRE_OFFSET
        if not (0.0 < self.radius <= top):
            raise ValueError(f"{where}.radius: {self.radius} m is out of range "
                             f"(0, {top:.4f}] m (wheel radius minus "
                             f"{self.MIN_CENTRE_OFFSET} m)")
        if not (0.0 < self.inertia_radius <= self.radius):
            raise ValueError(f"{where}.inertia_radius: {self.inertia_radius} m is out of "
                             f"range (0, {self.radius}] m (the contact sphere's radius)")
        if not self.total_mass > 0:
            raise ValueError(f"{where}.total_mass: must be > 0, got {self.total_mass}")
        gap = 2 * (wheel_radius - self.radius) * math.sin(math.pi / self.count)
        if gap > 2 * self.radius * 1.05:
            raise ValueError(f"{where}: {self.count} rollers of radius {self.radius} m leave "
                             f"gaps on the rim (centre spacing {gap:.4f} m > diameter); "
                             "use more or larger rollers")

    def rim_drop(self, wheel_radius: float) -> float:
        """Largest drop of the contact envelope below the wheel circle (m)."""
        return (wheel_radius - self.radius) * (1 - math.cos(math.pi / self.count))

    def bump_force_ratio(self, wheel_radius: float) -> float:
        """Largest horizontal force over wheel load needed to roll over a bump."""
        return (wheel_radius - self.radius) * math.sin(math.pi / self.count) / wheel_radius


def roller_ring_inertia(config: OmniRollerConfig, wheel_radius: float):
    """Mass and principal moments (x, y, z; z = axle) of all rollers of one wheel about
    the wheel centre."""
    rho = wheel_radius - config.radius
    sphere = 0.4 * config.inertia_radius ** 2
    m = config.total_mass
    return m, m * np.array([sphere + 0.5 * rho ** 2, sphere + 0.5 * rho ** 2, sphere + rho ** 2])


def hub_inertia(wheel_mass, wheel_inertia_diag, config: OmniRollerConfig, wheel_radius,
                where="rollers"):
    """The hub left when the rollers are carved out of the lumped wheel."""
    m_r, I_r = roller_ring_inertia(config, wheel_radius)
    m_h = wheel_mass - m_r
    I_h = np.asarray(wheel_inertia_diag) - I_r
    ok = m_h > 0 and np.all(I_h > 0) and I_h[0] + I_h[1] >= I_h[2] \
        and I_h[0] + I_h[2] >= I_h[1] and I_h[1] + I_h[2] >= I_h[0]
    if not ok:
        raise ValueError(f"{where}: rollers (mass {m_r} kg, inertia {I_r}) do not fit in the "
                         f"wheel link (mass {wheel_mass} kg, inertia {wheel_inertia_diag})")
    return m_h, I_h


def AddOmniRollers(plant, wheel_body, wheel_radius: float, config: OmniRollerConfig,
                   friction: float) -> list:
    """Adds the rollers of one wheel (before Finalize); returns their bodies."""
    props = contact_properties(friction, config.stiffness, config.dissipation)
    rho = wheel_radius - config.radius
    m = config.total_mass / config.count
    inertia = SpatialInertia(m, np.zeros(3), UnitInertia.SolidSphere(config.inertia_radius))
    rim = wheel_radius - ROLLER_VISUAL_RADIUS
    instance = wheel_body.model_instance()
    bodies = []
    for k in range(config.count):
        phi = 2 * math.pi * k / config.count
        centre = rho * np.array([math.cos(phi), math.sin(phi), 0.0])
        tangent = np.array([-math.sin(phi), math.cos(phi), 0.0])
        name = f"{wheel_body.name()}_roller_{k}"
        body = plant.AddRigidBody(name, instance, inertia)
        mount = plant.AddFrame(FixedOffsetFrame(
            f"{name}_mount", wheel_body.body_frame(), RigidTransform(centre)))
        plant.AddJoint(RevoluteJoint(f"{name}_axle", mount, body.body_frame(), tangent,
                                     config.axle_damping))
        plant.RegisterCollisionGeometry(body, RigidTransform(), Sphere(config.radius),
                                        f"{name}_collision", props)
        # On the hub, not the roller, so that it does not orbit the roller's spin axis.
        plant.RegisterVisualGeometry(
            wheel_body, RigidTransform(rim * np.array([math.cos(phi), math.sin(phi), 0.0])),
            Sphere(ROLLER_VISUAL_RADIUS), f"{name}_visual", np.array([0.25, 0.25, 0.28, 1.0]))
        bodies.append(body)
    return bodies
