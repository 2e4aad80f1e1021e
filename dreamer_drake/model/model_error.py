"""Model error of the simulated plant: the robot the simulation builds differs from
dreamer.urdf (masses, centres of mass, wheel radius, motor torque constants) while the
controller keeps its nominal model (ControlModel reads dreamer.urdf itself). Every
field is zero by default: no error."""

from dataclasses import dataclass, field
from functools import lru_cache
import math
import xml.etree.ElementTree as ET

import numpy as np

from dreamer_drake.model.paths import dreamer_urdf_path
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS

# Bounds that keep a perturbed robot a robot: a link at most 10x its mass, never
# massless; a centre of mass within half a metre of the URDF's; the wheel radius within
# 2 cm of the URDF's (the rollers must still fit inside it, OmniRollerConfig.Validate).
MAX_MASS_ERROR = 9.0
MAX_COM_OFFSET_M = 0.5
MAX_WHEEL_RADIUS_ERROR_M = 0.02


@lru_cache(maxsize=1)
def urdf_link_names() -> tuple:
    """The link names of dreamer.urdf, in file order."""
    root = ET.parse(dreamer_urdf_path()).getroot()
    return tuple(link.get("name") for link in root.findall("link"))


@dataclass
class ModelErrorConfig:
    # Relative error of every link's mass in the simulated plant (0.05: 5 % heavier);
    # its rotational inertia scales with it (the same shape). A wheel link's error
    # applies to its hub; the simulated rollers keep their mass (rollers.total_mass).
    mass: float = 0.0
    # Per link (a dreamer.urdf link name): relative mass error, added to `mass`.
    link_mass: dict[str, float] = field(default_factory=dict)
    # Per link: offset of its centre of mass (m, [x, y, z] in the link frame); the
    # inertia about the centre of mass is kept.
    link_com_offset: dict[str, list[float]] = field(default_factory=dict)
    # Error of the three wheels' radius (m): the simulated rollers' centres move out
    # (or in) by it; the controller's kinematics keep dreamer.urdf's radius.
    wheel_radius: float = 0.0
    # Relative error of the torque every motor applies for its command, after the motor
    # limits (0.1: 10 % more; a torque-constant error). The measured torques of the
    # sensor bundle still report the command (a torque inferred from the current).
    motor_torque: float = 0.0
    # Per motor (an actuated joint name): relative torque error, added to motor_torque.
    joint_motor_torque: dict[str, float] = field(default_factory=dict)

    def Validate(self, where: str = "model_error") -> None:
        links = urdf_link_names()
        if not (math.isfinite(self.mass) and -1.0 < self.mass <= MAX_MASS_ERROR):
            raise ValueError(f"{where}.mass: {self.mass} is out of range (-1, {MAX_MASS_ERROR}]")
        for name, value in self.link_mass.items():
            if name not in links:
                raise ValueError(f"{where}.link_mass.{name}: no link '{name}' in dreamer.urdf; "
                                 f"the links are {list(links)}")
            total = self.mass + value
            if not (math.isfinite(value) and -1.0 < total <= MAX_MASS_ERROR):
                raise ValueError(f"{where}.link_mass.{name}: {value} (with mass {self.mass}) "
                                 f"is out of range: mass + link_mass in (-1, {MAX_MASS_ERROR}]")
        for name, value in self.link_com_offset.items():
            if name not in links:
                raise ValueError(f"{where}.link_com_offset.{name}: no link '{name}' in "
                                 f"dreamer.urdf; the links are {list(links)}")
            v = np.asarray(value, float)
            if v.shape != (3,) or not np.all(np.isfinite(v)) or \
                    np.linalg.norm(v) > MAX_COM_OFFSET_M:
                raise ValueError(f"{where}.link_com_offset.{name}: must be 3 finite numbers "
                                 f"(m) within {MAX_COM_OFFSET_M} m, got {value}")
        if not (math.isfinite(self.wheel_radius)
                and abs(self.wheel_radius) <= MAX_WHEEL_RADIUS_ERROR_M):
            raise ValueError(f"{where}.wheel_radius: {self.wheel_radius} m is out of range "
                             f"[-{MAX_WHEEL_RADIUS_ERROR_M}, {MAX_WHEEL_RADIUS_ERROR_M}] m")
        if not (math.isfinite(self.motor_torque) and -1.0 < self.motor_torque <= 1.0):
            raise ValueError(f"{where}.motor_torque: {self.motor_torque} is out of range (-1, 1]")
        for name, value in self.joint_motor_torque.items():
            if name not in ACTUATED_JOINTS:
                raise ValueError(f"{where}.joint_motor_torque.{name}: '{name}' is not an "
                                 f"actuated joint; allowed {list(ACTUATED_JOINTS)}")
            total = self.motor_torque + value
            if not (math.isfinite(value) and -1.0 < total <= 1.0):
                raise ValueError(f"{where}.joint_motor_torque.{name}: {value} (with "
                                 f"motor_torque {self.motor_torque}) is out of range: their "
                                 "sum in (-1, 1]")

    def mass_scale(self, link: str) -> float:
        return 1.0 + self.mass + self.link_mass.get(link, 0.0)

    def motor_torque_scales(self) -> np.ndarray:
        """Per motor (ACTUATED_JOINTS order), applied torque / commanded torque."""
        return np.array([1.0 + self.motor_torque + self.joint_motor_torque.get(n, 0.0)
                         for n in ACTUATED_JOINTS])

    def ApplyToUrdf(self, urdf_text: str) -> str:
        """The URDF text with each link's mass, inertia and centre of mass perturbed."""
        self.Validate()
        if self.mass == 0.0 and not any(self.link_mass.values()) and not self.link_com_offset:
            return urdf_text
        root = ET.fromstring(urdf_text)
        for link in root.findall("link"):
            name = link.get("name")
            inertial = link.find("inertial")
            if inertial is None:
                continue
            scale = self.mass_scale(name)
            if scale != 1.0:
                mass = inertial.find("mass")
                mass.set("value", repr(float(mass.get("value")) * scale))
                inertia = inertial.find("inertia")
                for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
                    if inertia.get(key) is not None:
                        inertia.set(key, repr(float(inertia.get(key)) * scale))
            offset = self.link_com_offset.get(name)
            if offset is not None:
                origin = inertial.find("origin")
                if origin is None:
                    origin = ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
                xyz = np.array([float(s) for s in origin.get("xyz", "0 0 0").split()])
                origin.set("xyz", " ".join(repr(float(c)) for c in xyz + np.asarray(offset, float)))
        return ET.tostring(root, encoding="unicode")
