"""Figures read from dreamer.urdf that Drake's plant does not keep (it drops visual
geometry when there is no SceneGraph): the wheel radius and width, the wheel inertia."""

from dataclasses import dataclass
from pathlib import Path
import xml.etree.ElementTree as ET

import numpy as np

from dreamer_drake.model.robot_indices import WHEEL_JOINTS


@dataclass(frozen=True)
class WheelFacts:
    link: str
    radius: float  # m, of the wheel's first visual cylinder
    width: float  # m
    mass: float  # kg, the whole wheel (hub + rollers lumped)
    inertia_diag: np.ndarray  # kg m^2 about the wheel frame axes (z = axle)


def read_wheels(urdf_path: Path) -> dict:
    """joint name -> WheelFacts, for the three omni wheels."""
    root = ET.parse(urdf_path).getroot()
    links = {link.get("name"): link for link in root.findall("link")}
    joints = {j.get("name"): j for j in root.findall("joint")}
    out = {}
    for name in WHEEL_JOINTS:
        if name not in joints:
            raise ValueError(f"{urdf_path}: joint '{name}' missing")
        link_name = joints[name].find("child").get("link")
        link = links[link_name]
        cyl = link.find("visual/geometry/cylinder")
        if cyl is None:
            raise ValueError(f"{urdf_path}: link '{link_name}' needs a visual cylinder "
                             "giving the wheel radius")
        inertia = link.find("inertial/inertia")
        out[name] = WheelFacts(
            link_name, float(cyl.get("radius")), float(cyl.get("length")),
            float(link.find("inertial/mass").get("value")),
            np.array([float(inertia.get(k)) for k in ("ixx", "iyy", "izz")]))
    return out
