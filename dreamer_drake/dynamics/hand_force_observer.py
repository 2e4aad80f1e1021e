"""External force at the hand, estimated from the model's dynamics (our addition).

Why: in kinesthetic guidance a person pulls the hand (the scenarios' person with up to
180 N), about 1 m above the wheels. The paper's controller does not know that force, so its constrained
dynamics predict the wrong contact forces and accelerations: measured on the 16 deg
climb with the front wheel on the ramp and the rear ones on the flat, the model put
+400 N (adhesion) on the front wheel where the plant had 340 N of compression, and
the levels then pushed the base with the hip instead of the wheels; the base stalled
at the ramp's foot. With the (true) force in the model its contact forces were all
compressive and its base acceleration within 0.6 m/s^2 of the plant's.

The estimate. With the contact forces unknown, the dynamics
    A vdot + b + g - U^T tau = -J_c^T lambda + J_h^T F
are read in the rows where no constraint force enters: the waist's and the arm's, and
the hip's plus the thorax's (the wire's force is equal and opposite on the two; the
wheels' contact forces act on the base and wheel rows only),
    S r = S J_h^T F,    r = A vdot + b + g - U^T tau,
and F is their least-squares solution (9 rows, 3 unknowns). The base and wheel rows are
left out also because the model is least exact there (the simulated rollers, the
contacts' compliance): with the constraints' null space N_c^T as S instead, the
estimate was 20-35 N off near the ramp's foot (measured; 2-8 N with S).

vdot is not measured: r is low-passed with a first-order filter of cutoff w, its
acceleration part as A w (v - v_f), the derivative of the low-passed velocity v_f (no
numerical differentiation), and b + g - U^T tau through the same filter; tau is the
torque the controller sent at the previous tick. Whatever the model gets wrong appears as a force at the hand too. Standing, it is
within 0.3 N on average (peaks of 6.6 N from the sensors' noise); a 31 N push on the
hand comes out 0.3 N off (tests/test_hand_force_observer.py). A joint against its hard
stop is the known limitation: the stop's torque is on its row and not in the model.
Measured on the 16 deg climb, with the hip, the elbow and two wrist joints at their
stops on the ramp, the estimate was 50-250 N off (mostly upwards). Leaving those rows
out (5 rows left) made the estimate ill-conditioned (100-250 N off sideways) and the
climb fell at the ramp's foot (21.5 s instead of 22.9 s): so all 9 rows are used.

Tasks on the hand (the hand-base and hand-position tasks) yield to the estimate (their
level does not cancel its effect: the person still displaces the hand against the
task's stiffness); every other level (CoM, base, posture) compensates it.
"""

import math
from dataclasses import dataclass

import numpy as np
from dreamer_drake.model.robot_indices import UPPER_BODY_JOINTS, WIRE


@dataclass
class HandForceObserverConfig:
    # On or off (off: the paper's controller, no external force in the model).
    enabled: bool = False
    # Cutoff of the observer's first-order filters (Hz): the estimate lags a step in
    # the force by 1 / (2 pi cutoff_hz) s; higher passes more sensor noise.
    cutoff_hz: float = 5.0
    # The largest estimate passed to the controller (N, its norm): a model error or a
    # fall must not make the controller cancel an unbounded force.
    max_force: float = 250.0

    def Validate(self, where="hand_force_observer") -> None:
        if not (math.isfinite(self.cutoff_hz) and 0.0 < self.cutoff_hz <= 100.0):
            raise ValueError(f"{where}.cutoff_hz: {self.cutoff_hz} is out of range (0, 100] Hz")
        if not (math.isfinite(self.max_force) and self.max_force > 0.0):
            raise ValueError(f"{where}.max_force: must be > 0 N, got {self.max_force}")


@dataclass
class HandForceObserverState:
    """The observer's filters (carried in the controller's memory from tick to tick)."""
    t: float = math.nan  # time of the last update
    v_f: np.ndarray | None = None  # low-passed velocity
    h_f: np.ndarray | None = None  # low-passed b + g - U^T tau


class HandForceObserver:
    # Below this smallest singular value of S J_h^T (m: the arm's lever arms) the arm
    # is too close to a singular posture for the estimate to be trusted.
    MIN_SINGULAR_VALUE = 1e-3
    # A gap in the ticks longer than this restarts the filters (s).
    MAX_GAP = 0.05

    def __init__(self, model, config: HandForceObserverConfig | None = None):
        self.config = config if config is not None else HandForceObserverConfig()
        self.config.Validate()
        self.model = model
        ix = model.indices
        rows = [ix.v_indices([n])[0] for n in UPPER_BODY_JOINTS if n not in WIRE]
        self.S = np.zeros((len(rows) + 1, model.nv))  # S (9, nv)
        self.S[np.arange(len(rows)), rows] = 1.0
        self.S[len(rows), ix.v_indices(WIRE)] = 1.0

    @property
    def enabled(self) -> bool:
        return self.config.enabled

    def Update(self, state: HandForceObserverState, dyn, v, tau_prev, t):
        """(F, tau_ext, new state): the force estimate (world, N) for the model's
        current state, its velocity v and the previous tick's torque, and its
        generalized force J_h^T F. dyn: the tick's ConstrainedDynamics (without any
        external force)."""
        h = dyn.b + dyn.g - dyn.U.T @ np.asarray(tau_prev, float)
        new = HandForceObserverState(t=t)
        gap = t - state.t
        if state.v_f is None or not (0.0 < gap <= self.MAX_GAP):
            # (Re)start: the filters at the current values, no estimate yet.
            new.v_f, new.h_f = v.copy(), h.copy()
            return np.zeros(3), np.zeros_like(v), new
        w = 2.0 * math.pi * self.config.cutoff_hz
        alpha = 1.0 - math.exp(-w * gap)  # exact discretisation of the first-order filter
        new.v_f = state.v_f + alpha * (v - state.v_f)
        new.h_f = state.h_f + alpha * (h - state.h_f)
        r = dyn.A @ (w * (v - new.v_f)) + new.h_f
        P = self.S
        J_h = self.model.HandJacobian()
        U, s, Vt = np.linalg.svd(P @ J_h.T, full_matrices=False)
        if not s[-1] >= self.MIN_SINGULAR_VALUE:
            return np.zeros(3), np.zeros_like(v), new
        F = Vt.T @ ((U.T @ (P @ r)) / s)
        n = float(np.linalg.norm(F))
        if not math.isfinite(n):
            return np.zeros(3), np.zeros_like(v), HandForceObserverState(t=t)
        if n > self.config.max_force:
            F = F * (self.config.max_force / n)
        return F, J_h.T @ F, new
