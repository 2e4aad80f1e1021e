"""The motors' limits, the unilateral wheel contacts and the joint limits together, as
inequalities: a lexicographic QP on the hierarchy's torque (our addition, off by
default).

Why: the joint-limit, contact-force and torque-limit levels (joint_limit_level.py,
contact_force_level.py, torque_limit_level.py) hold a bound as an equality in a level
above the skill's. Equalities do not mix with the motors' limits: at the hip's stop on
the 16 deg ramp the held rows alone needed more than the hip's 150 N m, and the torque
limiter, which gives them first priority, scaled every level of the skill to 0
(session 11, README.md). Here every bound is an inequality of one small program, the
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
QP (Drake's MathematicalProgram, Clarabel; stage 0 over tau and the slacks s, the
others over tau):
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
"""

from dataclasses import dataclass
import math

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram

from dreamer_drake.controller.contact_force_level import ContactForceLevelConfig
from dreamer_drake.controller.joint_limit_level import JointLimitLevel, JointLimitLevelConfig
from dreamer_drake.model.robot_indices import WHEEL_JOINTS


@dataclass
class InequalityQpConfig:
    # On or off (off by default; README.md has what it measured).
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

    def Validate(self, where="inequality_qp") -> None:
        # The same ranges as the contact-force and joint-limit levels' fields.
        ContactForceLevelConfig(min_normal_force=self.min_normal_force,
                                friction=self.friction).Validate(where)
        JointLimitLevelConfig(margin=self.joint_margin, omega=self.joint_omega).Validate(
            where + " (joint_margin, joint_omega)")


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


class InequalityQp:
    """The bounds at a tick and the stages' solve."""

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
        self._solver = ClarabelSolver()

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
            prog = MathematicalProgram()
            tau = prog.NewContinuousVariables(nu, "tau")
            s = prog.NewContinuousVariables(ns, "s")
            prog.AddBoundingBoxConstraint(-self.limits, self.limits, tau)
            prog.AddLinearConstraint(np.hstack([C, np.eye(ns)]), d, np.full(ns, np.inf),
                                     np.concatenate([tau, s]))
            prog.AddBoundingBoxConstraint(0.0, np.inf, s)
            prog.AddQuadraticCost(2.0 * np.diag(w * w), np.zeros(ns), s, is_convex=True)
            result = self._solver.Solve(prog)
            if not result.is_success():
                return None
            s_star = np.maximum(result.GetSolution(s), 0.0)
            tau_0 = result.GetSolution(tau)
        # The later stages over tau alone: each bound relaxed by its least violation,
        # C tau >= d - s*.
        prog = MathematicalProgram()
        tau = prog.NewContinuousVariables(nu, "tau")
        prog.AddBoundingBoxConstraint(-self.limits, self.limits, tau)
        if ns:
            prog.AddLinearConstraint(C, d - s_star - self.TOLERANCE * (1.0 + s_star),
                                     np.full(ns, np.inf), tau)
        stages = [tau_0]
        tau_k = tau_0
        failed = False
        for k, D in enumerate(level_maps):
            last = k == len(level_maps) - 1
            H = D.T @ D
            if last:
                H = H + self.EPS * max(np.trace(H), 1.0) * np.eye(nu)
            cost = prog.AddQuadraticCost(2.0 * H, -2.0 * H @ tau_h, tau, is_convex=True)
            result = self._solver.Solve(prog)
            if not result.is_success():
                # (Clarabel's InsufficientProgress, 0-3 times in a 55 s run of the 16
                # deg climb: 55000 ticks.) The stage above's torque meets the bounds
                # and the levels above: this level and the ones below keep what it
                # gives them.
                failed = True
                break
            tau_k = result.GetSolution(tau)
            stages.append(tau_k)
            if last:
                break
            prog.RemoveCost(cost)
            y = D @ tau_k
            band = self.BAND * (1.0 + np.abs(y).max())
            prog.AddLinearConstraint(D, y - band, y + band, tau)
        tau_k = np.clip(tau_k, -self.limits, self.limits)  # the solver's rounding
        g = C @ tau_k - d
        at = [labels[i] for i in np.flatnonzero(g <= self.ACTIVE * (1.0 + np.abs(d)))]
        contact = tuple(sorted({a.rstrip("+-") for a in at if not a.startswith("joint:")}))
        joints = tuple(sorted({int(a[6:-1]) for a in at if a.startswith("joint:")}))
        motors = tuple(int(i) for i in np.flatnonzero(
            np.abs(tau_k) >= self.limits * (1.0 - self.ACTIVE)))
        violation = float(np.max(w * np.maximum(-g, 0.0))) if ns else 0.0
        return QpOutcome(tau_k, stages, contact, joints, motors, violation, failed)
