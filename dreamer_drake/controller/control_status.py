"""What a controller tick produces and carries: the control status (telemetry), the
result of a tick, and the memory from tick to tick."""

from dataclasses import dataclass, field

import numpy as np

from dreamer_drake.dynamics.hand_force_observer import HandForceObserverState

# A level is feasible when nothing was truncated and the model predicts it gets the
# commanded acceleration: |xdd_pred - u| <= FEASIBLE_RTOL (|u| + 1e-3).
FEASIBLE_RTOL = 1e-3


@dataclass
class LevelStatus:
    name: str
    dim: int
    error_norm: float  # |e| of the level's tasks (stacked)
    rank: int  # singular values of Lambda*^-1 at or over the threshold (dim: none under)
    sigma_min: float  # smallest singular value of Lambda*^-1 = J* phi* J*^T
    feasible: bool
    torque_scale: float = 1.0  # alpha_k of the torque limiter (1: not limited)


@dataclass
class ControlStatus:
    t: float = 0.0
    valid: bool = True  # False: the input was unusable and the safe torque was sent
    fault: str = ""
    levels: list = field(default_factory=list)
    saturated: bool = False  # the torque limiter acted
    # Motors the joint-limit guard acted on this tick (ACTUATED_JOINTS names).
    joint_limit_guard: tuple = ()
    # Joints whose acceleration the joint-limit level saturated this tick (names).
    joint_limits_saturated: tuple = ()
    # The wheel force bounds the contact-force level held this tick, e.g.
    # 'wheel_1.normal' (the least load), 'wheel_2.traction' (the friction
    # cone).
    contact_bounds_held: tuple = ()
    # Motors the torque-limit level held at their limit this tick (ACTUATED_JOINTS).
    torque_limits_held: tuple = ()
    passes: int = 1  # hierarchy passes this tick (the active set of _ActiveSet)
    # The inequality QP's stages solved this tick (inequality_qp.py; 0: the hierarchy's
    # torque met every bound, or the QP is off), its largest weighted violation of a
    # bound left (0: all met) and whether a stage's solve failed (stage 0: the
    # hierarchy's torque and the torque limiter were sent; a level's: that level and
    # the ones below got the stage above's torque).
    qp_stages: int = 0
    qp_violation: float = 0.0
    qp_failed: bool = False
    clipped: bool = False  # even the first level alone exceeded the limits
    # Per wheel, the slip the state implies (rad/s of wheel speed; traction_control.py).
    wheel_slip: tuple = ()
    # Per wheel, the load the model predicts for the torque sent (N, -lambda_n of its
    # normal row; NaN for a wheel without one): compare the plant's contact force.
    # (12 us a tick where the inequality QP has not already built the map: ~1 %.)
    wheel_loads: tuple = ()
    # The external force estimated at the hand (world, N; hand_force_observer.py),
    # empty while the observer is off.
    hand_force: tuple = ()

    def __deepcopy__(self, memo):
        # A status is made fresh every tick and never changed after it is published,
        # so the copies Drake makes of abstract state values can share it (a deep copy
        # costs ~40 us a tick).
        return self

    def level(self, name: str) -> LevelStatus:
        for s in self.levels:
            if s.name == name:
                return s
        raise KeyError(f"no level '{name}' in the status; levels are {[s.name for s in self.levels]}")


@dataclass
class ControlResult:
    tau: np.ndarray  # (12,) motor torques, ACTUATED_JOINTS order
    status: ControlStatus
    dynamics: object = None  # ConstrainedDynamics of the tick (None on a fault)
    level_torques: list = field(default_factory=list)
    commands: list = field(default_factory=list)  # u_k per level
    jacobians: list = field(default_factory=list)  # J_k per level
    # Per level, its tasks' TaskKinematics (a function of the state only: the active
    # set's later passes reuse them).
    kinematics: list = field(default_factory=list)
    drifts: list = field(default_factory=list)  # J̇_k v per level
    # The torque of the saturated joints' level (joint_limit_level.py), None: no joint
    # saturated. Part of tau; first in priority for the torque limiter.
    saturation_torque: np.ndarray | None = None

    def PredictedAccelerations(self) -> np.ndarray:
        """The control model's constrained accelerations under tau."""
        return self.dynamics.Accelerations(self.tau)


@dataclass
class ControllerMemory:
    """What the controller carries from tick to tick: the posture law's P history,
    the hand force observer's filters and the torque sent last."""
    projectors: dict = field(default_factory=dict)
    hand_force: HandForceObserverState = field(default_factory=HandForceObserverState)
    last_tau: np.ndarray | None = None

    def Advanced(self) -> "ControllerMemory":
        """A copy the next tick may change: its own projectors dict; the values in it,
        the observer's state and last_tau are replaced by a tick, never changed in
        place."""
        return ControllerMemory(dict(self.projectors), self.hand_force, self.last_tau)

    def __deepcopy__(self, memo):
        # Once in a context a memory is never changed in place (the controller's update
        # works on Advanced()), so Drake's copies of abstract state can share it.
        return self
