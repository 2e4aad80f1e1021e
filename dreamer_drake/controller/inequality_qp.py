"""The motors' limits, the unilateral wheel contacts and the joint limits together, as
inequalities: a lexicographic QP on the hierarchy's torque (our addition, off by
default).

Why: the joint-limit, contact-force and torque-limit levels (joint_limit_level.py,
contact_force_level.py, torque_limit_level.py) hold a bound as an equality in a level
above the skill's. Equalities do not mix with the motors' limits: at the hip's stop on
the 16 deg ramp the held rows alone needed more than the hip's 150 N m, and the torque
limiter, which gives them first priority, scaled every level of the skill to 0.
Here every bound is an inequality of one small program, the
motors' limits are hard, and the levels keep, in their order, as much as the bounds
leave them.

The maps. With all constraints on, the motor torques tau (12) fix the motion and the
constraint forces (dynamics/constrained_dynamics.py):
    qdd(tau)      = UNbar phi* tau + qdd0                (affine)
    lambda_c(tau) = L tau + l0                           (constraint_force_map)
    xdd_k(tau)    = J_k qdd(tau) + J̇_k v = D_k tau + c_k,   D_k = J_k UNbar phi*.
The hierarchy (Algorithm 1, whole_body_control.py) gives tau_h; level k gets
xdd_k(tau_h) from it, with its compliance, its singular-value threshold and the
posture law already in.

The bounds, g(tau) >= 0, each affine in tau:
    |tau_i| <= tau_max,i                                   hard (the motors)
    N_i = -lambda_n,i >= min_normal_force                  soft (each wheel's load)
    |F_i| <= friction N_i,  F_i = -lambda_r,i               soft (the traction)
    qdd_min,j <= qdd_j <= qdd_max,j                        soft (joint_limit_level.Bounds)
Soft: a slack s >= 0 per row, g(tau) + s >= 0, so the program is always feasible (tau
= 0 meets the motors' limits) and a bound the motors cannot hold is violated as little
as they allow instead of taking every torque.

When tau_h meets every bound, it is sent unchanged. Otherwise the stages, each a convex
QP (stage 0 over tau and the slacks s, the others over tau):
    stage 0:  min |W s|^2                            the least violation of the bounds
                                                     (skipped when tau_h clipped to the
                                                     motors' limits meets them: s* = 0)
    stage k:  min |D_k (tau - tau_h)|^2              level k as near as the bounds
              s.t. C tau >= d - s_0*,                allow to what the hierarchy gave it
                   |D_j (tau - tau_j*)| <= delta_j (j < k: the levels above keep theirs)
the last stage with eps |tau - tau_h|^2 added, so the torque is unique. (A strict
lexicographic order of least squares with inequalities: Kanoun, Lamiraux and Wieber
2011 solve the same problem by a hierarchy of active sets; here one QP per level,
which at this size, 12 torques and ~25 rows, is cheaper to get right.)

The weights W make the stage-0 violations comparable: 1 / (10 N) on the wheels' rows,
1 / (1 rad/s^2) on the joints'.

The program (InequalityQp: the rows, the stages' QPs) is separate from the solver that
solves each stage's QP (`solver`): DAQP, a dual active-set solver for small dense QPs
(the default; its workspace and arrays are kept from tick to tick), or Clarabel through
Drake's MathematicalProgram (the reference, an interior-point method, ~10x slower at
this size). Both solve the same QPs. DAQP's own hierarchical mode is not used: it
weighs each row of a level by 1 / its norm (it normalises the rows), which is not
|D_k (tau - tau_h)|^2 for a level whose rows differ in size, and it returns only the
last stage's torque, where the controller needs each stage's.
"""

from dataclasses import dataclass
import math

import daqp
import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram

from dreamer_drake.controller.contact_force_level import ContactForceLevelConfig
from dreamer_drake.controller.joint_limit_level import JointLimitLevel, JointLimitLevelConfig
from dreamer_drake.model.robot_indices import WHEEL_JOINTS

SOLVERS = ("daqp", "clarabel")


@dataclass
class InequalityQpConfig:
    # On or off (off by default; docs/experiments.md, "Options no scenario turns on",
    # has what it measured).
    enabled: bool = False
    # Each wheel's least load (N); 0 keeps the wheels from pulling on the ground only.
    min_normal_force: float = 50.0
    # The friction coefficient bounding each wheel's traction along its rolling
    # direction (abs(F_i) <= friction x N_i); .inf: not bounded.
    friction: float = math.inf
    # The joint limits as acceleration bounds (joint_limit_level.py's critically
    # damped approach, `joint_margin` inside the limit at `joint_omega`).
    joint_limits: bool = True
    joint_margin: float = 0.03  # rad
    joint_omega: float = 20.0  # rad/s
    # The solver of the stages' QPs: "daqp" (dual active set) or "clarabel" (interior
    # point through MathematicalProgram, the reference). Same QPs, same optimum within
    # the solvers' tolerances (tests/test_inequality_qp_solvers.py).
    solver: str = "daqp"

    def Validate(self, where="inequality_qp") -> None:
        # The same ranges as the contact-force and joint-limit levels' fields.
        ContactForceLevelConfig(min_normal_force=self.min_normal_force,
                                friction=self.friction).Validate(where)
        JointLimitLevelConfig(margin=self.joint_margin, omega=self.joint_omega).Validate(
            where + " (joint_margin, joint_omega)")
        if self.solver not in SOLVERS:
            raise ValueError(f"{where}.solver: must be one of {', '.join(SOLVERS)}, "
                             f"got {self.solver!r}")


@dataclass
class QpOutcome:
    tau: np.ndarray  # the torque sent
    stage_torques: list  # tau_k* per stage (stage 0 first)
    contact_bounds: tuple  # the wheel bounds the torque is at ('wheel_1.normal', ...)
    joint_bounds: tuple  # indices (JointLimitLevel.names) of the joints at their bound
    motors_at_limit: tuple  # indices of the motors at their limit
    violation: float  # the largest weighted slack left (0: every bound met)
    # A level's stage failed: it and the levels below got the stage above's torque.
    failed: bool = False
    # s*, stage 0's slack of each soft row (zeros where stage 0 was skipped).
    slacks: np.ndarray | None = None


@dataclass
class StageQp:
    """One stage's program:  min 1/2 x' H x + f' x  s.t.  lb <= x <= ub,  bl <= A x <= bu
    (x: tau, or tau and the slacks at stage 0)."""
    H: np.ndarray
    f: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    A: np.ndarray
    bl: np.ndarray
    bu: np.ndarray


class DaqpStageSolver:
    """A stage's QP by DAQP (Arnstrom, Bemporad and Axehill 2022, a dual active-set
    method for small dense QPs). The bounds' arrays are kept from call to call.

    The stages' Hessians D_k' D_k are singular (a level has fewer rows than the 12
    torques, and stage 0 has no cost on tau): DAQP's proximal-point iterations are
    forced (eps_prox > 0), at PROX of the Hessian's mean diagonal. Its automatic
    choice cycled or reported the problem infeasible on 5 of 150 stage sequences of
    the 16 deg ramp's options, where the levels' bands are thin and their rows
    dependent; with PROX on none of them."""

    name = "daqp"
    PROX = 1e-4

    def __init__(self):
        self._bu = np.empty(0)
        self._bl = np.empty(0)

    def Solve(self, qp: StageQp) -> np.ndarray | None:
        n, m = len(qp.f), len(qp.bl)
        if self._bu.size < n + m:
            self._bu, self._bl = np.empty(2 * (n + m)), np.empty(2 * (n + m))
        bu, bl = self._bu[:n + m], self._bl[:n + m]
        bu[:n], bu[n:], bl[:n], bl[n:] = qp.ub, qp.bu, qp.lb, qp.bl
        A = qp.A if m else np.zeros((0, n))
        prox = self.PROX * max(float(np.trace(qp.H)) / n, 1e-12)
        x, _, flag, _ = daqp.solve(qp.H, qp.f, A, bu, bl, eps_prox=prox)
        return x.copy() if flag >= 1 else None


class ClarabelStageSolver:
    """A stage's QP by Clarabel (an interior-point method) through a MathematicalProgram
    built for it: the reference."""

    name = "clarabel"

    def __init__(self):
        self._solver = ClarabelSolver()

    def Solve(self, qp: StageQp) -> np.ndarray | None:
        prog = MathematicalProgram()
        x = prog.NewContinuousVariables(len(qp.f), "x")
        prog.AddBoundingBoxConstraint(qp.lb, qp.ub, x)
        if len(qp.bl):
            prog.AddLinearConstraint(qp.A, qp.bl, qp.bu, x)
        prog.AddQuadraticCost(qp.H, qp.f, x, is_convex=True)
        result = self._solver.Solve(prog)
        return result.GetSolution(x) if result.is_success() else None


def MakeStageSolver(name: str):
    return {"daqp": DaqpStageSolver, "clarabel": ClarabelStageSolver}[name]()


class _Rows:
    """The stages' rows bl <= A tau <= bu, appended stage by stage into arrays kept
    from tick to tick (grown when a tick needs more)."""

    def __init__(self, n: int):
        self.A, self.lo, self.hi = np.empty((64, n)), np.empty(64), np.empty(64)
        self.m = 0

    def Clear(self):
        self.m = 0

    def Add(self, A, lo, hi):
        end = self.m + len(lo)
        if end > len(self.lo):
            size = 2 * end
            A_, lo_, hi_ = np.empty((size, self.A.shape[1])), np.empty(size), np.empty(size)
            A_[:self.m], lo_[:self.m], hi_[:self.m] = self.View()
            self.A, self.lo, self.hi = A_, lo_, hi_
        self.A[self.m:end], self.lo[self.m:end], self.hi[self.m:end] = A, lo, hi
        self.m = end

    def View(self):
        return self.A[:self.m], self.lo[:self.m], self.hi[:self.m]


class InequalityQp:
    """The bounds at a tick and the stages' programs; `solver` solves each."""

    # A bound within this of being met is met (N, rad/s^2, N m); the band delta_j of a
    # level above, relative to its accelerations' size.
    TOLERANCE = 1e-6
    BAND = 1e-6
    # A bound the solution is within this (relative) of is reported as held: the
    # interior-point solve meets an active bound to ~1e-7 of its size.
    ACTIVE = 1e-4
    # Regularisation of the last stage (relative to its cost's scale).
    EPS = 1e-9
    # Stage-0 weights, 1 / the size of a comparable violation.
    WHEEL_WEIGHT = 1.0 / 10.0  # 1 / N
    JOINT_WEIGHT = 1.0  # 1 / (rad/s^2)

    def __init__(self, model, limits, config: InequalityQpConfig | None = None):
        self.config = config or InequalityQpConfig()
        self.config.Validate()
        self.limits = np.asarray(limits, float)
        self._joints = JointLimitLevel(model, JointLimitLevelConfig(
            enabled=True, margin=self.config.joint_margin, omega=self.config.joint_omega))
        self.solver = MakeStageSolver(self.config.solver)
        self._rows = _Rows(len(self.limits))

    @property
    def enabled(self) -> bool:
        return self.config.enabled

    @property
    def joint_names(self) -> tuple:
        return self._joints.names

    # -- the bounds -------------------------------------------------------------
    def SoftRows(self, dyn, names, q, v, A_q):
        """(C, d, w, labels): the soft bounds as C tau >= d, their stage-0 weights and
        labels ('wheel_0.normal', 'wheel_0.traction+', 'joint:3+', ...)."""
        cfg = self.config
        L, l0 = dyn.constraint_force_map
        C, d, w, labels = [], [], [], []
        for wheel, joint in enumerate(WHEEL_JOINTS):
            if f"{joint}_normal" not in names:
                continue
            n = names.index(f"{joint}_normal")
            # N = -(L_n tau + l0_n) >= min  <=>  -L_n tau >= min + l0_n
            C.append(-L[n])
            d.append(cfg.min_normal_force + l0[n])
            w.append(self.WHEEL_WEIGHT)
            labels.append(f"{joint}.normal")
            if math.isfinite(cfg.friction) and f"{joint}_rolling" in names:
                r = names.index(f"{joint}_rolling")
                # friction N -+ F >= 0, F = -(L_r tau + l0_r)
                for sign, tag in ((1.0, "+"), (-1.0, "-")):
                    C.append(-cfg.friction * L[n] + sign * L[r])
                    d.append(cfg.friction * l0[n] - sign * l0[r])
                    w.append(self.WHEEL_WEIGHT)
                    labels.append(f"{joint}.traction{tag}")
        if cfg.joint_limits:
            lo, hi = self._joints.Bounds(q, v)
            A_q = A_q[self._joints.v_idx]
            b_q = dyn.qdd0[self._joints.v_idx]
            for j in range(len(lo)):
                C.append(-A_q[j])  # qdd_j <= hi
                d.append(b_q[j] - hi[j])
                w.append(self.JOINT_WEIGHT)
                labels.append(f"joint:{j}+")
                C.append(A_q[j])  # qdd_j >= lo
                d.append(lo[j] - b_q[j])
                w.append(self.JOINT_WEIGHT)
                labels.append(f"joint:{j}-")
        nu = len(self.limits)
        C, d, w = np.array(C).reshape(-1, nu), np.array(d, float), np.array(w, float)
        # A row no torque within the motors' limits can violate (its least value over
        # the box, -|C| tau_max, meets it) is dropped: most of the joints' rows away
        # from their limits.
        live = -np.abs(C) @ self.limits < d + self.TOLERANCE
        return C[live], d[live], w[live], [lab for lab, keep in zip(labels, live) if keep]

    def Met(self, tau, C, d) -> bool:
        """tau within the motors' limits and every soft bound."""
        return bool(np.all(np.abs(tau) <= self.limits + self.TOLERANCE) and
                    np.all(C @ tau >= d - self.TOLERANCE))

    # -- the stages -------------------------------------------------------------
    def LeastViolation(self, tau_h, C, d, w) -> StageQp:
        """Stage 0 over x = (tau, s): min |W s|^2, |tau| <= tau_max, C tau + s >= d,
        s >= 0."""
        nu, ns = len(tau_h), len(d)
        return StageQp(H=np.diag(np.concatenate([np.zeros(nu), 2.0 * w * w])),
                       f=np.zeros(nu + ns),
                       lb=np.concatenate([-self.limits, np.zeros(ns)]),
                       ub=np.concatenate([self.limits, np.full(ns, np.inf)]),
                       A=np.hstack([C, np.eye(ns)]), bl=d, bu=np.full(ns, np.inf))

    def Solve(self, tau_h, level_maps, C, d, w, labels) -> QpOutcome | None:
        """The stages for the hierarchy's torque tau_h, the levels' maps D_k (priority
        order) and the soft bounds; None if stage 0's solve fails (the caller keeps
        tau_h and the torque limiter)."""
        nu, ns = len(tau_h), len(d)
        clipped = np.clip(tau_h, -self.limits, self.limits)
        if np.all(C @ clipped >= d - self.TOLERANCE):
            # Only the motors' limits are broken: no bound needs a slack.
            s_star, tau_0 = np.zeros(ns), clipped
        else:
            x = self.solver.Solve(self.LeastViolation(tau_h, C, d, w))
            if x is None:
                return None
            s_star, tau_0 = np.maximum(x[nu:], 0.0), x[:nu]
        # The later stages over tau alone: each bound relaxed by its least violation,
        # C tau >= d - s*, then the bands of the levels above.
        rows = self._rows
        rows.Clear()
        rows.Add(C, d - s_star - self.TOLERANCE * (1.0 + s_star), np.full(ns, np.inf))
        stages = [tau_0]
        tau_k = tau_0
        failed = False
        for k, D in enumerate(level_maps):
            last = k == len(level_maps) - 1
            H = D.T @ D
            if last:
                H = H + self.EPS * max(np.trace(H), 1.0) * np.eye(nu)
            x = self.solver.Solve(StageQp(2.0 * H, -2.0 * H @ tau_h, -self.limits,
                                          self.limits, *rows.View()))
            if x is None:
                # (Clarabel's InsufficientProgress, 0-3 times in a 55 s run of the 16
                # deg climb: 55000 ticks.) The stage above's torque meets the bounds
                # and the levels above: this level and the ones below keep what it
                # gives them.
                failed = True
                break
            tau_k = x
            stages.append(tau_k)
            if last:
                break
            y = D @ tau_k
            band = self.BAND * (1.0 + np.abs(y).max())
            rows.Add(D, y - band, y + band)
        tau_k = np.clip(tau_k, -self.limits, self.limits)  # the solver's rounding
        g = C @ tau_k - d
        at = [labels[i] for i in np.flatnonzero(g <= self.ACTIVE * (1.0 + np.abs(d)))]
        contact = tuple(sorted({a.rstrip("+-") for a in at if not a.startswith("joint:")}))
        joints = tuple(sorted({int(a[6:-1]) for a in at if a.startswith("joint:")}))
        motors = tuple(int(i) for i in np.flatnonzero(
            np.abs(tau_k) >= self.limits * (1.0 - self.ACTIVE)))
        violation = float(np.max(w * np.maximum(-g, 0.0))) if ns else 0.0
        return QpOutcome(tau_k, stages, contact, joints, motors, violation, failed, s_star)
