"""Task goals: a constant, or a trajectory giving position, velocity and acceleration
over time (any pydrake Trajectory, e.g. PiecewisePolynomial)."""

import numpy as np


class Goal:
    """x_goal(t), xd_goal(t), xdd_goal(t) of a task."""

    def __init__(self, value, dim: int, where: str = "goal"):
        self.dim = dim
        self._trajectory = None
        if hasattr(value, "value") and hasattr(value, "EvalDerivative"):
            if value.rows() * value.cols() != dim:
                raise ValueError(f"{where}: trajectory has {value.rows()}x{value.cols()} "
                                 f"values, the task needs {dim}")
            self._trajectory = value
            self._constant = None
        else:
            x = np.asarray(value, dtype=float).reshape(-1)
            if x.shape != (dim,):
                raise ValueError(f"{where}: needs {dim} values, got {x.shape[0]}")
            if not np.all(np.isfinite(x)):
                raise ValueError(f"{where}: values must be finite, got {x}")
            self._constant = x

    @property
    def is_trajectory(self) -> bool:
        return self._trajectory is not None

    def position(self, t: float) -> np.ndarray:
        if self._trajectory is None:
            return self._constant
        return self._trajectory.value(t).reshape(-1)

    def velocity(self, t: float) -> np.ndarray:
        if self._trajectory is None:
            return np.zeros(self.dim)
        return self._trajectory.EvalDerivative(t, 1).reshape(-1)

    def acceleration(self, t: float) -> np.ndarray:
        if self._trajectory is None:
            return np.zeros(self.dim)
        return self._trajectory.EvalDerivative(t, 2).reshape(-1)
