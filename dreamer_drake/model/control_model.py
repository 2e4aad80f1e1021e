"""The controller's model of Dreamer: a continuous 19-DoF MultibodyPlant with no rollers
(the model of the paper), its own context, and its indices."""

from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

from dreamer_drake.model.paths import dreamer_urdf_path
from dreamer_drake.model.robot_indices import (
    BASE_BODY, HAND_FRAME, WHEEL_JOINTS, RobotIndices)
from dreamer_drake.model.urdf_facts import read_wheels


class ControlModel:
    """Control plant + context + indices. The plant is continuous (time_step 0): the
    controller only evaluates kinematics and rigid-body dynamics on it."""

    def __init__(self, urdf_path: Path | None = None, urdf_text: str | None = None):
        """From dreamer.urdf (default), another URDF file, or URDF text (variants made
        from dreamer.urdf; the wheel figures are then read from dreamer.urdf)."""
        self.urdf_path = Path(urdf_path) if urdf_path else dreamer_urdf_path()
        self.plant = MultibodyPlant(time_step=0.0)
        parser = Parser(self.plant)
        if urdf_text is not None:
            (self.model_instance,) = parser.AddModelsFromString(urdf_text, "urdf")
        else:
            (self.model_instance,) = parser.AddModels(str(self.urdf_path))
        self.plant.Finalize()
        self.context = self.plant.CreateDefaultContext()
        self.indices = RobotIndices.FromPlant(self.plant, self.model_instance)
        self.U = self.indices.actuation_matrix()
        self.world_frame = self.plant.world_frame()
        self.base_body = self.plant.GetBodyByName(BASE_BODY, self.model_instance)
        self.hand_frame = self.plant.GetFrameByName(HAND_FRAME, self.model_instance)
        facts = read_wheels(self.urdf_path)
        self.wheel_bodies = [self.plant.GetJointByName(n, self.model_instance).child_body()
                             for n in WHEEL_JOINTS]
        self.wheel_radius = np.array([facts[n].radius for n in WHEEL_JOINTS])
        # The robot's mass (kg; the plant's only massive instance).
        self.total_mass = self.plant.CalcTotalMass(self.context, [self.model_instance])

    @property
    def nq(self) -> int:
        return self.plant.num_positions()

    @property
    def nv(self) -> int:
        return self.plant.num_velocities()

    def HandJacobian(self, context=None) -> np.ndarray:
        """J_h (3, nv): the hand point's (the `hand` frame's origin) translational
        velocity in world, J_h v, at the state in `context` (default: the model's)."""
        return self.plant.CalcJacobianTranslationalVelocity(
            context or self.context, JacobianWrtVariable.kV, self.hand_frame, np.zeros(3),
            self.world_frame, self.world_frame)

    def SetState(self, q: np.ndarray, v: np.ndarray, context=None) -> None:
        context = context or self.context
        self.plant.SetPositions(context, q)
        self.plant.SetVelocities(context, v)

    def DefaultPositions(self, base_pose: RigidTransform | None = None,
                         joints: dict | None = None) -> np.ndarray:
        """q with the base at base_pose (default: origin on the ground, level) and the
        named joint angles (others zero); the wire's q_thorax follows q_hip."""
        return standing_positions(self.plant, self.model_instance,
                                  self.indices, base_pose, joints)


def standing_positions(plant, model_instance, indices: RobotIndices,
                       base_pose: RigidTransform | None, joints: dict | None) -> np.ndarray:
    """Positions of one plant (control or simulated) for a pose given by name."""
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, plant.GetDefaultPositions())
    base = plant.GetBodyByName(BASE_BODY, model_instance)
    plant.SetFreeBodyPose(ctx, base, base_pose or RigidTransform())
    q = plant.GetPositions(ctx).copy()
    joints = dict(joints or {})
    if "hip_pitch" in joints and "thorax_pitch" not in joints:
        joints["thorax_pitch"] = joints["hip_pitch"]
    for name, value in joints.items():
        if name not in indices.joints:
            raise KeyError(f"unknown joint '{name}'; joints are {sorted(indices.joints)}")
        q[indices.joints[name].q] = value
    return q
