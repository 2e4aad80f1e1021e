"""Hand orientation in world (3). Goal: a rotation (3x3 matrix, or a quaternion wxyz
given as 4 values). The error is the rotation vector of R_goal R_WH^T (world), the
velocity the hand's angular velocity in world: u = Kp e + Kd (0 - ω)."""

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.math import RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable

from dreamer_drake.tasks.goal import Goal
from dreamer_drake.tasks.task import Task, TaskKinematics


class HandOrientationTask(Task):
    dim = 3
    default_svd_threshold = 1e-2  # 1/(kg m^2)

    def __init__(self, name="hand_orientation", **kwargs):
        super().__init__(name, **kwargs)

    def SetGoal(self, goal):
        if isinstance(goal, Goal):
            raise ValueError(f"task '{self.name}': the orientation goal is a rotation "
                             "(3x3 matrix or quaternion wxyz), not a trajectory")
        g = np.asarray(goal, float)
        if g.shape == (4,):
            if not np.linalg.norm(g) > 1e-6:
                raise ValueError(f"task '{self.name}' goal: zero quaternion")
            R = RotationMatrix(Quaternion(g / np.linalg.norm(g)))
        elif g.shape == (3, 3):
            R = RotationMatrix.ProjectToRotationMatrix(g)
        else:
            raise ValueError(f"task '{self.name}' goal: a 3x3 rotation matrix or a "
                             f"quaternion wxyz, got shape {g.shape}")
        self._R_goal = R
        self._goal = Goal(np.zeros(3), 3)  # x is the error itself; goal velocity 0

    def Kinematics(self, tick):
        plant, ctx, W, H = tick.model.plant, tick.context, tick.model.world_frame, tick.model.hand_frame
        R_WH = plant.CalcRelativeRotationMatrix(ctx, W, H)
        kV = JacobianWrtVariable.kV
        J = plant.CalcJacobianSpatialVelocity(ctx, kV, H, np.zeros(3), W, W)[:3]
        bias = plant.CalcBiasSpatialAcceleration(ctx, kV, H, np.zeros(3), W, W).rotational()
        aa = AngleAxis((self._R_goal @ R_WH.inverse()).matrix())
        # x is minus the rotation vector from the hand to the goal, so e = 0 - x.
        return TaskKinematics(-aa.angle() * aa.axis(), J @ tick.v, J, bias)
