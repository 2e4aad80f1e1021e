"""External force at the hand, estimated from the model's dynamics (our addition).

Why: in kinesthetic guidance a person pulls the hand (the scenarios' person with up to
180 N), about 1 m above the wheels. The paper's controller does not know that force, so
its constrained dynamics predict the wrong contact forces and accelerations: measured on
the 16 deg climb with the front wheel on the ramp and the rear ones on the flat, the
model put +400 N (adhesion) on the front wheel where the plant had 340 N of compression,
and the levels then pushed the base with the hip instead of the wheels; the base stalled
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
torque the controller sent at the previous tick. Whatever the model gets wrong appears
as a force at the hand too. Standing, it is within 0.3 N on average (peaks of 6.6 N from
the sensors' noise); a 31 N push on the hand comes out 0.3 N off
(tests/test_hand_force_observer.py). A joint against its hard stop needs more: the
stop's torque is on its row and not in the model. Measured on the 16 deg
climb, with the hip, the elbow and two wrist joints at their stops on the ramp, the
plain least squares was 50-250 N off (mostly upwards: 240 N up and 120 N back where the
person pulled 70 N forward and 70 N down), and the controller, cancelling that force,
fell. Leaving those rows out altogether was ill-conditioned (100-250 N off sideways). So
a joint within `stop_margin` of a position limit gets an unknown stop torque s_i on its
row, of the stop's sign only (a stop pushes, it does not pull), and F and s >= 0 are
solved together:
    min |S J_h^T F + S E s - S r|,   s >= 0,
E's columns the stops' unit torques: a row at a stop counts only while its residual has
the sign a stop cannot give. On a recorded 16 deg climb (the rows, the joint positions
and the person's true force logged from 16 to 22 s) the estimate's error went from 145
N mean (376 N at the 90th percentile) to 16 N (32 N). The stop torques go into the
model as well (`stop_torques_in_model`): every level knows the stop pushes back.

Tasks on the hand (the hand-base and hand-position tasks) yield to the estimate (their
level does not cancel its effect: the person still displaces the hand against the
task's stiffness); every other level (CoM, base, posture) compensates it.
"""

import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize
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
    # A joint this close to a position limit (rad) may be against its hard stop: its
    # row gets an unknown stop torque of the stop's sign (module docstring); 0: never.
    stop_margin: float = 0.02
    # The largest stop torque the estimate keeps (N m).
    max_stop_torque: float = 300.0
    # Put the estimated stop torques into the controller's model too (every level
    # sees them), not only take them out of the force's rows.
    stop_torques_in_model: bool = True

    def Validate(self, where="hand_force_observer") -> None:
        if not (math.isfinite(self.cutoff_hz) and 0.0 < self.cutoff_hz <= 100.0):
            raise ValueError(f"{where}.cutoff_hz: {self.cutoff_hz} is out of range (0, 100] Hz")
        if not (math.isfinite(self.max_force) and self.max_force > 0.0):
            raise ValueError(f"{where}.max_force: must be > 0 N, got {self.max_force}")
        if not (math.isfinite(self.stop_margin) and 0.0 <= self.stop_margin <= 0.5):
            raise ValueError(f"{where}.stop_margin: {self.stop_margin} is out of range "
                             "[0, 0.5] rad")
        if not (math.isfinite(self.max_stop_torque) and self.max_stop_torque > 0.0):
            raise ValueError(f"{where}.max_stop_torque: must be > 0 N m, got "
                             f"{self.max_stop_torque}")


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
        self._hip_v = ix.joints[WIRE[0]].v
        # Each joint's row in S, its q and v indices and limits (the stop torques).
        self._stops = [(k, ix.joints[n].q, ix.joints[n].v, ix.joints[n].lower,
                        ix.joints[n].upper)
                       for k, n in enumerate(n for n in UPPER_BODY_JOINTS if n not in WIRE)]
        self._stops += [(len(rows), ix.joints[n].q, ix.joints[n].v, ix.joints[n].lower,
                         ix.joints[n].upper) for n in WIRE]

    @property
    def enabled(self) -> bool:
        return self.config.enabled

    def StopColumns(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(E, G): E (9, k) the unit torques, in S's rows, of the k stops q is within
        stop_margin of (+1 at a lower limit, -1 at an upper); G (nv, k) the same as
        generalized forces (a stop of the hip or the thorax on the hip's velocity)."""
        m = self.config.stop_margin
        E, G = [], []
        for row, iq, iv, lower, upper in self._stops:
            for sign, near in ((1.0, q[iq] < lower + m), (-1.0, q[iq] > upper - m)):
                if m > 0 and near:
                    e, g = np.zeros(self.S.shape[0]), np.zeros(self.S.shape[1])
                    e[row] = sign
                    g[iv if row < self.S.shape[0] - 1 else self._hip_v] = sign
                    E.append(e)
                    G.append(g)
        k = len(E)
        return ((np.array(E).T, np.array(G).T) if k else
                (np.zeros((self.S.shape[0], 0)), np.zeros((self.S.shape[1], 0))))

    @staticmethod
    def Solve(U, sv, Vt, b, E) -> tuple[np.ndarray, np.ndarray]:
        """(F, s) of min |M F + E s - b| over s >= 0, M = U diag(sv) Vt of full column
        rank (E may have no columns). F is eliminated, F(s) = M^+ (b - E s), which
        leaves the non-negative least squares |P (E s - b)| for s, P = I - U U^T the
        projector onto what F cannot explain."""
        s = np.zeros(E.shape[1])
        if E.shape[1]:
            P = np.eye(U.shape[0]) - U @ U.T
            s, _ = scipy.optimize.nnls(P @ E, P @ b)
            b = b - E @ s
        return Vt.T @ ((U.T @ b) / sv), s

    def Update(self, state: HandForceObserverState, dyn, q, v, tau_prev, t):
        """The estimate for the model's current state q, v and the previous tick's
        torque, and the observer's new state. dyn: the tick's ConstrainedDynamics
        (without any external force)."""
        h = dyn.b + dyn.g - dyn.U.T @ np.asarray(tau_prev, float)
        new = HandForceObserverState(t=t)
        none = HandForceEstimate(np.zeros(3), np.zeros_like(v), np.zeros_like(v))
        gap = t - state.t
        if state.v_f is None or not (0.0 < gap <= self.MAX_GAP):
            # (Re)start: the filters at the current values, no estimate yet.
            new.v_f, new.h_f = v.copy(), h.copy()
            return none, new
        w = 2.0 * math.pi * self.config.cutoff_hz
        alpha = 1.0 - math.exp(-w * gap)  # exact discretisation of the first-order filter
        new.v_f = state.v_f + alpha * (v - state.v_f)
        new.h_f = state.h_f + alpha * (h - state.h_f)
        r = dyn.A @ (w * (v - new.v_f)) + new.h_f
        J_h = self.model.HandJacobian()
        M = self.S @ J_h.T
        U, sv, Vt = np.linalg.svd(M, full_matrices=False)  # one SVD: the check and M^+
        if not sv[-1] >= self.MIN_SINGULAR_VALUE:
            return none, new
        E, G = self.StopColumns(q)
        F, s = self.Solve(U, sv, Vt, self.S @ r, E)
        n = float(np.linalg.norm(F))
        if not (math.isfinite(n) and np.all(np.isfinite(s))):
            return none, HandForceObserverState(t=t)
        if n > self.config.max_force:
            F = F * (self.config.max_force / n)
        s = np.minimum(s, self.config.max_stop_torque)
        return HandForceEstimate(F, J_h.T @ F, G @ s), new


@dataclass
class HandForceEstimate:
    F: np.ndarray  # the force at the hand (world, N)
    tau_hand: np.ndarray  # its generalized force J_h^T F (nv)
    tau_stops: np.ndarray  # the hard stops' estimated torques (nv; zero off the stops)
