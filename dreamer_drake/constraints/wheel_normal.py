"""Wheel i keeps contact: its centre does not move along the terrain normal, n_i^T v_C = 0."""

import numpy as np

from dreamer_drake.constraints.constraint import Constraint, ConstraintRows
from dreamer_drake.model.robot_indices import WHEEL_JOINTS


class WheelNormalConstraint(Constraint):
    num_rows = 1

    def __init__(self, wheel: int):
        self.wheel = wheel
        self.name = f"{WHEEL_JOINTS[wheel]}_normal"

    def Calc(self, kinematics):
        k = kinematics.wheel(self.wheel)
        return ConstraintRows((k.normal @ k.J_centre)[None, :],
                              np.array([k.normal_Jdot_v]))
