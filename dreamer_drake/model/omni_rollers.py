"""Passive rollers of the simulated omni wheels (simulation model only).

Each wheel carries `count` rollers evenly spaced around its rim. A roller is a sphere
of radius r whose centre lies at rho = R - r from the axle, on a revolute joint about
the rim tangent: the sphere spins freely about that axis, so the wheel slides freely
along its axle while it cannot slip in its rolling direction (the roller's spin axis
is tangent, so a contact force along the rolling direction is reacted by the hub).

Why spheres: point contact of a sphere with a box or half-space is exact and cheap in
Drake, and a sphere is invariant under its own spin, so the contact geometry does not
depend on roller angles. The envelope's outermost points lie on the wheel circle R; in
the gap between two rollers (half-angle pi/count) the contact drops by
    delta = rho (1 - cos(pi / count)),
e.g. 18 rollers of r = 0.021 m on R = 0.101 m: 1.2 mm (1.2 % of R) at the worst angle
(12 rollers: 2.7 mm).

The rollers' mass is carved out of the wheel link of dreamer.urdf (which lumps hub and
rollers for the controller's model), so the simulated wheel has the same total mass
and inertia.
"""

from dataclasses import dataclass
import math

import numpy as np
from pydrake.geometry import Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.tree import (
    FixedOffsetFrame, RevoluteJoint, RotationalInertia, SpatialInertia, UnitInertia)

from dreamer_drake.model.terrain import contact_properties


@dataclass
class OmniRollerConfig:
    # Rollers per wheel (the Gazebo Trikey model used 18). 18 keeps the rim envelope
    # within 1.2 mm of the circle. 12 (2.7 mm) runs ~1.5x faster but its roller-to-roller
    # bumps make the base jerk at 0.3 m/s: sideways and mixed twists then miss the
    # wheel kinematics by 7-9 % (tests/test_omni_wheels.py), against <= 2.3 % with 18.
    count: int = 18
    # Roller sphere radius (m); the centres sit at wheel radius minus this.
    radius: float = 0.021
    # Total roller mass per wheel (kg), carved out of the wheel link's mass.
    total_mass: float = 0.18
    # Point-contact stiffness (N/m) and Hunt-Crossley dissipation (s/m) of a roller.
    stiffness: float = 2e5
    dissipation: float = 20.0
    # Viscous damping of each roller's axle (N m s/rad).
    axle_damping: float = 1e-5

    def Validate(self, wheel_radius: float, where: str = "rollers") -> None:
        if not (isinstance(self.count, int) and 3 <= self.count <= 64):
            raise ValueError(f"{where}.count: {self.count} is out of range [3, 64]")
        if not (0.0 < self.radius < 0.5 * wheel_radius):
            raise ValueError(f"{where}.radius: {self.radius} m is out of range "
                             f"(0, {0.5 * wheel_radius}) m (half the wheel radius)")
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


def roller_ring_inertia(config: OmniRollerConfig, wheel_radius: float):
    """Mass and principal moments (x, y, z; z = axle) of all rollers of one wheel about
    the wheel centre."""
    rho = wheel_radius - config.radius
    sphere = 0.4 * config.radius ** 2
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
    inertia = SpatialInertia(m, np.zeros(3), UnitInertia.SolidSphere(config.radius))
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
        plant.RegisterVisualGeometry(body, RigidTransform(), Sphere(config.radius * 0.98),
                                     f"{name}_visual", np.array([0.25, 0.25, 0.28, 1.0]))
        bodies.append(body)
    return bodies
