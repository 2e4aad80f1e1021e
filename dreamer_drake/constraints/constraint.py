"""Base class of a constraint: Jacobian rows w.r.t. v and the J̇v term."""

import abc
from dataclasses import dataclass

import numpy as np


@dataclass
class ConstraintRows:
    J: np.ndarray  # (m, nv): the rows of J_c, so that the constraint is J v = 0
    Jdot_v: np.ndarray  # (m,): J̇ v, so that J v̇ + J̇ v = 0 keeps J v = 0


class Constraint(abc.ABC):
    """One constraint of the control model, evaluated on a ContactKinematics (the
    per-tick kinematics of the wheels, shared by all rows)."""

    name: str
    num_rows: int

    @abc.abstractmethod
    def Calc(self, kinematics) -> ConstraintRows:
        """The rows at the state and terrain normals `kinematics` was made for."""
