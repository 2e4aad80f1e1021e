"""The hip-thorax wire: q_hip = q_thorax, one row (+1 at hip, -1 at thorax)."""

import numpy as np

from dreamer_drake.constraints.constraint import Constraint, ConstraintRows
from dreamer_drake.model.robot_indices import WIRE


class WireConstraint(Constraint):
    num_rows = 1

    def __init__(self, model):
        self.name = "wire"
        hip, thorax = (model.indices.joints[n].v for n in WIRE)
        self._J = np.zeros((1, model.nv))
        self._J[0, hip] = 1.0
        self._J[0, thorax] = -1.0

    def Calc(self, kinematics):
        # Constant Jacobian: J̇ v = 0.
        return ConstraintRows(self._J.copy(), np.zeros(1))
