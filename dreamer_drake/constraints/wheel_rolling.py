"""Wheel i rolls without slipping in its rolling direction: u_i^T v_m(c_i) = 0."""

import numpy as np

from dreamer_drake.constraints.constraint import Constraint, ConstraintRows
from dreamer_drake.model.robot_indices import WHEEL_JOINTS


class WheelRollingConstraint(Constraint):
    num_rows = 1

    def __init__(self, wheel: int):
        self.wheel = wheel
        self.name = f"{WHEEL_JOINTS[wheel]}_rolling"

    def Calc(self, kinematics):
        k = kinematics.wheel(self.wheel)
        return ConstraintRows((k.rolling_dir @ k.J_contact)[None, :],
                              np.array([k.rolling_Jdot_v]))
