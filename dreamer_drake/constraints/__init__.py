"""Constraint rows J_c of the paper's section 3: the hip-thorax wire, wheel rolling and
wheel normal contact, stacked by a ConstraintSet."""

from dreamer_drake.constraints.constraint import Constraint, ConstraintRows
from dreamer_drake.constraints.wire import WireConstraint
from dreamer_drake.constraints.wheel_contact import WheelContactPoint
from dreamer_drake.constraints.wheel_rolling import WheelRollingConstraint
from dreamer_drake.constraints.wheel_normal import WheelNormalConstraint
from dreamer_drake.constraints.constraint_set import (
    ConstraintSet, ContactKinematics, MakeDreamerConstraints, StackedConstraints)
