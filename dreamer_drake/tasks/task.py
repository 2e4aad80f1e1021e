"""Base class of an operational task (paper section 4): kinematics x, ẋ, J, J̇v of the
control model at the current tick, and the feedback law u = ẍ_goal + Kp e + Kd ė with
optional velocity and acceleration saturation.

Run-time parameters (listed by `Parameters()`, set by `SetParameter(name, value)`):
  kp, kd            feedback gains (1/s^2, 1/s), scalars applied to every axis;
  goal              the goal: a constant (dim values) or a pydrake Trajectory;
  max_velocity      saturation of the PD's velocity demand (|Kp/Kd e| per axis), inf = off;
  max_acceleration  saturation of |u| (the norm), inf = off;
  svd_threshold     singular values of Lambda*^-1 below it are truncated (units of the
                    task's inverse inertia: 1/kg, 1/(kg m^2)); the level is then reported
                    infeasible in the direction lost.
"""

import abc
from dataclasses import dataclass, field
import math

import numpy as np

from dreamer_drake.tasks.goal import Goal


@dataclass
class TaskKinematics:
    x: np.ndarray  # task coordinates
    xd: np.ndarray  # their velocity, J v
    J: np.ndarray  # (dim, nv)
    Jdot_v: np.ndarray  # (dim,)


@dataclass
class TickData:
    """What tasks read at one controller tick (the control plant's context holds q, v)."""
    model: object  # ControlModel
    context: object
    t: float
    v: np.ndarray
    contacts: object  # ContactKinematics of the wheels at this state
    # The estimated external force at the hand (world, N; zero without the observer).
    hand_force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    # The tick's mass matrix M(q) and bias term C(q, v) v, where the controller has
    # them already (tasks may read momentum-based quantities off them; None: not given).
    mass_matrix: np.ndarray | None = None
    bias_term: np.ndarray | None = None
    # "compiled": a task may do its arithmetic on the compiled core; "reference": numpy.
    backend: str = "reference"


class Task(abc.ABC):
    dim: int = 0
    # Defaults of the run-time parameters, per concrete task.
    default_svd_threshold: float = 1e-4
    # Whether the level cancels the effect of the higher levels' torques on this task
    # (Algorithm 1's "- J_k UNbar phi* tau_prev"); False makes the level compliant to
    # them (see BaseTask).
    compensates_higher_levels: bool = True
    # Whether the level leaves the effect of the estimated external force on the task
    # uncancelled (hand tasks: the person displaces the hand against the task's
    # stiffness; dynamics/hand_force_observer.py). False: compensated like gravity.
    yields_to_external_force: bool = False
    # Run-time parameters of a concrete task besides the common ones (name: default).
    extra_parameters: dict = {}

    def __init__(self, name: str, *, kp: float, kd: float, goal=None,
                 max_velocity: float = math.inf, max_acceleration: float = math.inf,
                 svd_threshold: float | None = None):
        if not name or not isinstance(name, str):
            raise ValueError(f"task name must be a non-empty string, got {name!r}")
        self.name = name
        self._params = {}
        self.SetParameter("kp", kp)
        self.SetParameter("kd", kd)
        self.SetParameter("max_velocity", max_velocity)
        self.SetParameter("max_acceleration", max_acceleration)
        self.SetParameter("svd_threshold",
                          self.default_svd_threshold if svd_threshold is None else svd_threshold)
        for key, default in self.extra_parameters.items():
            self._params[key] = float(default)
        self._goal = None
        if goal is not None:
            self.SetGoal(goal)

    # ---- run-time parameters -------------------------------------------------------
    def Parameters(self) -> dict:
        out = dict(self._params)
        out["goal"] = self._goal
        return out

    def SetParameter(self, key: str, value) -> None:
        if key == "goal":
            self.SetGoal(value)
            return
        common = ("kp", "kd", "max_velocity", "max_acceleration", "svd_threshold")
        if key not in common and key not in self.extra_parameters:
            raise KeyError(f"task '{self.name}': unknown parameter '{key}'; parameters are "
                           f"{', '.join(common[:2] + ('goal',) + common[2:] + tuple(self.extra_parameters))}")
        value = float(value)
        if math.isnan(value) or value < 0 or (math.isinf(value) and key in ("kp", "kd", "svd_threshold")):
            raise ValueError(f"task '{self.name}': parameter {key} must be a finite number "
                             f">= 0 (inf allowed for saturations), got {value}")
        self._params[key] = value

    def SetGoal(self, goal) -> None:
        self._goal = goal if isinstance(goal, Goal) else Goal(goal, self.dim, f"task '{self.name}' goal")

    @property
    def goal(self) -> Goal | None:
        return self._goal

    @property
    def kp(self) -> float:
        return self._params["kp"]

    @property
    def kd(self) -> float:
        return self._params["kd"]

    @property
    def svd_threshold(self) -> float:
        return self._params["svd_threshold"]

    # ---- kinematics and feedback ---------------------------------------------------
    @abc.abstractmethod
    def Kinematics(self, tick: TickData) -> TaskKinematics:
        """x, ẋ, J and J̇v of the task at this tick."""

    def CompensationMask(self) -> np.ndarray:
        """Per task axis, the fraction (0..1) of the higher levels' feedback torques'
        effect that the level cancels (1: a rigid task, 0: compliant to them)."""
        return np.full(self.dim, 1.0 if self.compensates_higher_levels else 0.0)

    def GoalAt(self, tick: TickData) -> Goal:
        """The goal in force (a task may default it from the state, e.g. the CoM)."""
        if self._goal is None:
            raise ValueError(f"task '{self.name}' has no goal")
        return self._goal

    def Error(self, x: np.ndarray, x_goal: np.ndarray) -> np.ndarray:
        """e = x_goal - x (orientation tasks override)."""
        return x_goal - x

    def Command(self, tick: TickData, kin: TaskKinematics) -> tuple[np.ndarray, np.ndarray]:
        """(u, e): the commanded task acceleration and the position error."""
        goal = self.GoalAt(tick)
        e = self.Error(kin.x, goal.position(tick.t))
        return self.Feedback(e, goal.velocity(tick.t) - kin.xd, goal.acceleration(tick.t)), e

    def Feedback(self, e, e_dot, xdd_goal) -> np.ndarray:
        """u = ẍ_goal + Kd (sat_v(Kp/Kd e) + ė_goal-part) ..., i.e. a PD whose velocity
        demand Kp/Kd e is clipped per axis at max_velocity, and whose output is clipped
        in norm at max_acceleration. Without saturation it is u = ẍ_g + Kp e + Kd ė."""
        kp, kd = self.kp, self.kd
        vmax, amax = self._params["max_velocity"], self._params["max_acceleration"]
        if kd > 0 and math.isfinite(vmax):
            v_demand = np.clip((kp / kd) * e, -vmax, vmax)
            u = kd * (v_demand + e_dot)
        else:
            u = kp * e + kd * e_dot
        u = u + xdd_goal
        if math.isfinite(amax):
            norm = np.linalg.norm(u)
            if norm > amax:
                u = u * (amax / norm)
        return u
