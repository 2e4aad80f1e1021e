"""Joint posture (default: the paper's upper body, waist, hip and the 7 arm joints: 9).
x = the joint angles; J selects their velocities; J̇v = 0. How its level's torque is
formed (the paper's dynamically weighted law or the plain projection) is the
controller's `posture_law`, see controller/posture_law.py."""

import numpy as np

from dreamer_drake.model.robot_indices import UPPER_BODY_JOINTS
from dreamer_drake.tasks.task import Task, TaskKinematics


class PostureTask(Task):
    default_svd_threshold = 1e-4  # 1/(kg m^2)

    def __init__(self, name="posture", joints=UPPER_BODY_JOINTS, **kwargs):
        self.joints = tuple(joints)
        self.dim = len(self.joints)
        self._q_idx = None
        super().__init__(name, **kwargs)

    def _bind(self, model):
        if self._q_idx is None:
            unknown = [j for j in self.joints if j not in model.indices.joints]
            if unknown:
                raise KeyError(f"task '{self.name}': unknown joints {unknown}")
            self._q_idx = model.indices.q_indices(self.joints)
            self._v_idx = model.indices.v_indices(self.joints)
            self._J = np.zeros((self.dim, model.nv))
            self._J[np.arange(self.dim), self._v_idx] = 1.0

    def Kinematics(self, tick):
        self._bind(tick.model)
        q = tick.model.plant.GetPositions(tick.context)
        return TaskKinematics(q[self._q_idx], tick.v[self._v_idx], self._J, np.zeros(self.dim))
