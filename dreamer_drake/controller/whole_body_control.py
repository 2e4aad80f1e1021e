"""Algorithm 1 of Sentis, Petersen and Philippsen (2013): prioritized whole-body
compliant control under the wheel and wire constraints (docs/design.md section 4).

Per tick, with the constrained-dynamics operators (dynamics/constrained_dynamics.py):
for each level k (task Jacobian J_k, drift a_k = J_k qdd0 + J̇_k v):
    G_k = J_k UNbar,             xdd_k = G_k phi* tau + a_k
    J*_k = G_k N*_k,             N*_0 = I (12 x 12)
    Lambda*_k = (J*_k phi* J*_k^T)^+      (eigenvalues s under the level's threshold s0
                                            inverted as s / s0^2, see _Compute)
    tau_k = J*_k^T Lambda*_k (u_k - a_k - G_k phi* tau_{<k})
    N*_{k+1} = N*_k - Jbar*_k J*_k,      Jbar*_k = phi* J*_k^T Lambda*_k
tau = sum_k tau_k compensates gravity, Coriolis and the constraint terms in every
task direction, and the torques of the levels above.

Above the skill's levels, inside the hierarchy and off by default: the joint-limit
level (joint_limit_level.py), the contact-force level (contact_force_level.py) and the
torque-limit level (torque_limit_level.py), bounds held by a per-tick active set
(_ActiveSet). Or all of them as inequalities of a lexicographic QP on the hierarchy's
torque (inequality_qp.py, off by default).

On top of the hierarchy, outside it: the joint-limit guard (joint_limit_guard.py, off
by default) and the traction control (traction_control.py, slip_damping), first in
priority for the torque limiter (torque_limits.py).

This module is pure computation (no Drake system); controller/whole_body_controller.py
wraps it in a LeafSystem.
"""

import copy
import math
import time

import numpy as np

from dreamer_drake.constraints import MakeDreamerConstraints
from dreamer_drake.controller.control_status import (  # noqa: F401 (re-exported)
    FEASIBLE_RTOL, ControlResult, ControlStatus, ControllerMemory, LevelStatus)
from dreamer_drake.controller.contact_force_level import (
    ContactForceLevel, ContactForceLevelConfig)
from dreamer_drake.controller.inequality_qp import InequalityQp, InequalityQpConfig
from dreamer_drake.controller.joint_limit_guard import JointLimitGuard, JointLimitGuardConfig
from dreamer_drake.controller.joint_limit_level import JointLimitLevel, JointLimitLevelConfig
from dreamer_drake.controller.posture_law import (
    ProjectorHistory, weighted_posture_command)
from dreamer_drake.controller.torque_limit_level import (
    TorqueLimitLevel, TorqueLimitLevelConfig)
from dreamer_drake.controller.torque_limits import limit_by_priority
from dreamer_drake.controller.traction_control import SLIP_DEADBAND, TractionControl
from dreamer_drake.dynamics import CalcConstrainedDynamics
from dreamer_drake.controller.compiled_hierarchy import compiled_hierarchy, posture_selection
from dreamer_drake.dynamics.constrained_dynamics import BACKENDS, pinv_psd
from dreamer_drake import _core
from dreamer_drake.dynamics.hand_force_observer import (
    HandForceObserver, HandForceObserverConfig)
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, WHEEL_JOINTS
from dreamer_drake.tasks import PostureTask, TickData

# Damping (N m s/rad) of the traction control on a wheel's slip.
DEFAULT_SLIP_DAMPING = 0.5

class WholeBodyControl:
    """Computes the 12 motor torques for a state, terrain normals and a skill."""

    # Time constant (s) of the filters estimating the posture projector's P' and P''
    # (posture_law.ProjectorHistory). With 0.01 the estimates' noise drove the weighted
    # law unstable while the hand reached for the table points of
    # upper_body_compliance.yaml (the waist saturating from 2 s, a fall at 4.4 s); with
    # 0.05 the same run holds.
    DEFAULT_PROJECTOR_FILTER_TAU = 0.05

    def __init__(self, model, *, wheel_damping: float = 2.0,
                 projector_filter_tau: float = DEFAULT_PROJECTOR_FILTER_TAU,
                 apply_torque_limits: bool = True,
                 joint_limit_guard: JointLimitGuardConfig | None = None,
                 slip_damping: float = DEFAULT_SLIP_DAMPING,
                 joint_limits: JointLimitLevelConfig | None = None,
                 contact_forces: ContactForceLevelConfig | None = None,
                 torque_limits: TorqueLimitLevelConfig | None = None,
                 inequality_qp: InequalityQpConfig | None = None,
                 hand_force_observer: HandForceObserverConfig | None = None,
                 backend: str = "compiled"):
        if backend not in BACKENDS:
            raise ValueError(f"controller backend '{backend}' unknown, allowed {list(BACKENDS)}")
        self.backend = backend
        self.model = model
        self.hand_force = HandForceObserver(model, hand_force_observer)
        self.joint_limit_level = JointLimitLevel(model, joint_limits)
        self.contact_force_level = ContactForceLevel(contact_forces)
        self.limits = model.indices.effort_limits.copy()
        self.torque_limit_level = TorqueLimitLevel(self.limits, torque_limits)
        self.inequality_qp = InequalityQp(model, self.limits, inequality_qp)
        self.joint_limit_guard = JointLimitGuard(model, joint_limit_guard)
        self.traction = TractionControl(model)
        self.slip_damping = slip_damping  # N m s/rad on a wheel's slip (traction_control.py)
        self.constraints = MakeDreamerConstraints(model, backend)
        self.wheel_damping = wheel_damping  # N m s/rad, used by the safe output
        self.projector_filter_tau = projector_filter_tau
        self.apply_torque_limits = apply_torque_limits
        self._wheel_v = model.indices.v_indices(WHEEL_JOINTS)
        # Set to a dict to collect per-stage times (s) of the last tick (benchmark).
        self.timing = None
        n = len(ACTUATED_JOINTS)
        self._nu = n

    # ---------------------------------------------------------------------------
    def SafeTorque(self, v) -> np.ndarray:
        """Zero torque on every motor, viscous damping on the wheels (so a moving base
        slows down instead of coasting); the upper body goes limp: gravity compensation
        would need a state we do not trust."""
        tau = np.zeros(self._nu)
        v = np.asarray(v, float).reshape(-1)
        if v.shape == (self.model.nv,):
            w = v[self._wheel_v]
            tau[:3] = np.where(np.isfinite(w), -self.wheel_damping * w, 0.0)
        return np.clip(tau, -self.limits, self.limits)

    def _fault(self, t, v, message) -> ControlResult:
        return ControlResult(self.SafeTorque(v), ControlStatus(t=t, valid=False, fault=message))

    def Compute(self, q, v, terrain_normals, skill, t: float = 0.0,
                memory: ControllerMemory | None = None) -> ControlResult:
        """Never raises on bad input: a non-finite or malformed input gives the safe
        torque and a status with valid=False and the reason."""
        q = np.asarray(q, float).reshape(-1)
        v = np.asarray(v, float).reshape(-1)
        normals = np.asarray(terrain_normals, float).reshape(-1)
        m = self.model
        if q.shape != (m.nq,) or v.shape != (m.nv,):
            return self._fault(t, v, f"state has {q.size}+{v.size} values, needs {m.nq}+{m.nv}")
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            return self._fault(t, v, "non-finite state")
        if normals.shape != (9,) or not np.all(np.isfinite(normals)):
            return self._fault(t, v, "terrain normals must be 9 finite values")
        normals = normals.reshape(3, 3)
        nn = np.linalg.norm(normals, axis=1)
        if np.any(nn < 0.5):
            return self._fault(t, v, "a terrain normal has (near) zero length")
        quat = q[m.indices.base_q[:4]]
        qn = np.linalg.norm(quat)
        if not qn > 0.5:
            return self._fault(t, v, f"base quaternion has norm {qn:.3g}")
        q = q.copy()
        q[m.indices.base_q[:4]] = quat / qn
        if skill is None or not getattr(skill, "levels", None):
            return self._Sent(memory, self._fault(t, v, "no skill (empty task hierarchy)"))
        try:
            result = self._Compute(q, v, normals / nn[:, None], skill, t,
                                   memory if memory is not None else ControllerMemory())
        except Exception as e:  # a controller must not throw into the simulator
            return self._Sent(memory, self._fault(t, v, f"{type(e).__name__}: {e}"))
        if not np.all(np.isfinite(result.tau)):
            return self._Sent(memory, self._fault(t, v, "non-finite torque computed"))
        return self._Sent(memory, result)

    @staticmethod
    def _Sent(memory, result) -> ControlResult:
        # The hand force observer's next tick needs the torque actually sent.
        if memory is not None:
            memory.last_tau = result.tau.copy()
        return result

    # ---------------------------------------------------------------------------
    def _Compute(self, q, v, normals, skill, t, memory) -> ControlResult:
        m = self.model
        timing = self.timing
        if timing is not None:
            t0 = time.perf_counter()
        m.SetState(q, v)
        for name in self.constraints.names:
            self.constraints.SetActive(name, name not in skill.inactive_constraints)
        rows = self.constraints.Calc(m.context, normals)
        if timing is not None:
            t1 = time.perf_counter()
            timing["model_and_constraints"] = t1 - t0
        dyn = CalcConstrainedDynamics(m.plant, m.context, m.U, rows.J, rows.Jdot_v,
                                      self.backend)
        A, b = dyn.A, dyn.b  # before an external force enters b
        if timing is not None:
            t2 = time.perf_counter()
            timing["constrained_dynamics"] = t2 - t1
        hand_force = None
        if self.hand_force.enabled:
            tau_prev = memory.last_tau if memory.last_tau is not None else np.zeros(self._nu)
            estimate, memory.hand_force = self.hand_force.Update(
                memory.hand_force, dyn, q, v, tau_prev, t)
            hand_force = estimate.F
            if self.hand_force.config.stop_torques_in_model:
                # Known to every level (the hand tasks' drift too): applied first, so
                # the drift the hand tasks leave out is the hand force's only.
                dyn = dyn.WithExternalForce(estimate.tau_stops)
            dyn = dyn.WithExternalForce(estimate.tau_hand)
        tick = TickData(m, m.context, t, v, rows.kinematics,
                        np.zeros(3) if hand_force is None else hand_force,
                        *((A, b) if self.backend == "compiled" else (None, None)),
                        self.backend)
        result = self._Hierarchy(tick, dyn, skill, memory, None)
        if timing is not None:
            timing["hierarchy"] = time.perf_counter() - t2
        if self.joint_limit_level.enabled or self.contact_force_level.enabled or \
                self.torque_limit_level.enabled:
            result = self._ActiveSet(q, v, tick, dyn, rows, skill, memory, result)
        if self.inequality_qp.enabled and self.apply_torque_limits:
            result = self._InequalityQp(q, v, dyn, rows, result)
        if timing is not None:
            t2 = time.perf_counter()
        if hand_force is not None:
            result.status.hand_force = tuple(float(f) for f in hand_force)
        if self.backend == "compiled":
            self._FinishCompiled(q, v, dyn, rows, skill, result)
            if timing is not None:
                timing["torque_limits"] = time.perf_counter() - t2
            return result
        tau = result.tau
        # The joint-limit guard and the traction control on top, first in priority for
        # the torque limiter.
        guard = self.joint_limit_guard.Torque(q, v, dyn.A)
        slip = self.traction.Slip(rows, v)
        result.status.wheel_slip = tuple(slip)
        guard = guard + self.traction.Torque(slip, self.slip_damping)
        guarded = np.flatnonzero(guard)
        if guarded.size:
            result.status.joint_limit_guard = tuple(
                ACTUATED_JOINTS[k] for k in guarded if ACTUATED_JOINTS[k] not in WHEEL_JOINTS)
            tau = tau + guard
        if self.apply_torque_limits:
            first = ([guard] if guarded.size else []) + \
                ([result.saturation_torque] if result.saturation_torque is not None else [])
            limit = _core.limit_by_priority if self.backend == "compiled" \
                else limit_by_priority
            tau, alphas, clipped = limit(first + result.level_torques, self.limits)
            alphas = alphas[len(first):]
            for st, alpha in zip(result.status.levels, alphas):
                st.torque_scale = float(alpha)
                if alpha < 1.0:
                    st.feasible = False
            result.status.saturated = bool(np.any(alphas < 1.0))
            result.status.clipped = clipped
        if not skill.base_enabled:
            tau = tau.copy()
            tau[:3] = -self.wheel_damping * v[self._wheel_v]
        if not skill.upper_body_enabled:
            tau = tau.copy()
            tau[3:] = 0.0
        result.tau = np.clip(tau, -self.limits, self.limits) if self.apply_torque_limits else tau
        lam = dyn.ConstraintForces(result.tau)
        result.status.wheel_loads = tuple(
            -float(lam[rows.names.index(f"{w}_normal")]) if f"{w}_normal" in rows.names
            else math.nan for w in WHEEL_JOINTS)
        if timing is not None:
            timing["torque_limits"] = time.perf_counter() - t2
        return result

    def _FinishConfig(self):
        """The compiled core's copy of the guard's and the traction control's settings
        (made again when one of them changes)."""
        g, tr, c = self.joint_limit_guard, self.traction, self.joint_limit_guard.config
        key = (c.enabled, c.margin, c.omega, c.velocity_fraction, c.velocity_gain)
        if getattr(self, "_finish_key", None) != key:
            self._finish_config = _core.tick_finish_config(
                self.limits, list(map(int, tr._wheel_v)), list(map(int, tr._motor)),
                SLIP_DEADBAND, *key, list(map(int, g._u)), list(map(int, g._q)),
                list(map(int, g._v)), g._lower, g._upper, g._vmax)
            self._finish_key = key
        return self._finish_config

    def _FinishCompiled(self, q, v, dyn, rows, skill, result):
        """The steps after the hierarchy on the compiled core (cpp/tick_finish.cpp): the
        same as the reference's, in one call."""
        index = {name: k for k, name in enumerate(rows.names)}
        L, l0 = dyn.constraint_force_map
        tau, alphas, clipped, saturated, guarded, slip, loads = _core.finish_tick(
            self._FinishConfig(), q, v, dyn.A, rows.J,
            [index.get(f"{w}_rolling", -1) for w in WHEEL_JOINTS],
            [index.get(f"{w}_normal", -1) for w in WHEEL_JOINTS], L, l0,
            result.level_torques, result.saturation_torque, result.tau, self.slip_damping,
            self.wheel_damping, self.apply_torque_limits, skill.base_enabled,
            skill.upper_body_enabled)
        status = result.status
        status.wheel_slip = tuple(slip.tolist())
        if guarded:
            status.joint_limit_guard = tuple(
                ACTUATED_JOINTS[k] for k in guarded if ACTUATED_JOINTS[k] not in WHEEL_JOINTS)
        if self.apply_torque_limits:
            for st, alpha in zip(status.levels, alphas.tolist()):
                st.torque_scale = alpha
                if alpha < 1.0:
                    st.feasible = False
            status.saturated = saturated
            status.clipped = clipped
        status.wheel_loads = tuple(loads.tolist())
        result.tau = tau

    def _Hierarchy(self, tick, dyn, skill, memory, saturated, kinematics=None,
                   held_motors=None) -> ControlResult:
        """One pass of Algorithm 1 on the configured backend (see _HierarchyReference)."""
        if self.backend == "compiled":
            return compiled_hierarchy(self, tick, dyn, skill, memory, saturated,
                                      kinematics, held_motors)
        return self._HierarchyReference(tick, dyn, skill, memory, saturated, kinematics,
                                        held_motors)

    def _HierarchyReference(self, tick, dyn, skill, memory, saturated, kinematics=None,
                            held_motors=None) -> ControlResult:
        """One pass of Algorithm 1 over the skill's levels, below the saturated rows'
        level when `saturated` (G, r) is given: rows G phi* tau = r in the levels'
        torque-space form (xdd = G phi* tau + a): the joints held at their acceleration
        bound (joint_limit_level.py), the wheel forces at theirs (contact_force_level.py).
        kinematics: the tasks' kinematics of an earlier pass of this tick
        (ControlResult.kinematics), else they are evaluated."""
        timing = self.timing
        if timing is not None:
            t2 = time.perf_counter()
            timing["levels"] = []
        phi, UNbar = dyn.phi_star, dyn.UNbar
        N_star = np.eye(self._nu)
        tau = np.zeros(self._nu)
        # The part of tau that only cancels drift (every level's tau_k at u_k = 0):
        # what a compliant level compensates of the levels above.
        tau_bias = np.zeros(self._nu)
        result = ControlResult(tau, ControlStatus(t=tick.t), dyn)
        if saturated is not None:
            # The saturated rows prescribed (G phi* tau = r), drift and all compensated;
            # the levels below treat the whole of it as bias (it is not a feedback a
            # compliant level should yield to).
            G, r = saturated
            Lambda, _ = pinv_psd(G @ phi @ G.T)
            tau = G.T @ (Lambda @ r)
            tau_bias = tau.copy()
            result.saturation_torque = tau
            N_star = N_star - (phi @ G.T @ Lambda) @ G
        for k_level, level in enumerate(skill.levels):
            kins = kinematics[k_level] if kinematics is not None else \
                [task.Kinematics(tick) for task in level.tasks]
            result.kinematics.append(kins)
            tau_hold = None
            if held_motors and k_level in held_motors:
                # The motors this level drove past their limit, held there for it and
                # the levels below (torque_limit_level.py): a level of its own.
                G_m, r_m = TorqueLimitLevel.Rows(dyn, held_motors[k_level])
                J_m = G_m @ N_star
                Lambda_m, _ = pinv_psd(J_m @ phi @ J_m.T)
                tau_hold = J_m.T @ (Lambda_m @ (r_m - G_m @ (phi @ tau)))
                tau = tau + tau_hold
                tau_bias = tau_bias + tau_hold
                N_star = N_star - (phi @ J_m.T @ Lambda_m) @ J_m
            J = np.vstack([k.J for k in kins])
            Jdot_v = np.concatenate([k.Jdot_v for k in kins])
            a = J @ dyn.qdd0 + Jdot_v
            if dyn.qdd_ext is not None:
                # Tasks that yield to the estimated external force (the hand's) do not
                # cancel its effect: it is left out of their drift.
                yields = np.concatenate([np.full(task.dim, float(task.yields_to_external_force))
                                         for task in level.tasks])
                if np.any(yields):
                    a = a - yields * (J @ dyn.qdd_ext)
            G = J @ UNbar
            J_star = G @ N_star
            M_inv = J_star @ phi @ J_star.T  # Lambda*^-1
            # Lambda*^-1 is symmetric PSD: its SVD is its eigen-decomposition (eigh is
            # ~2x cheaper than svd here); sorted descending like singular values.
            s, Uw = np.linalg.eigh(0.5 * (M_inv + M_inv.T))
            s, Uw = s[::-1], Uw[:, ::-1]
            thresholds = np.concatenate([np.full(task.dim, task.svd_threshold)
                                         for task in level.tasks])
            # One threshold per level: the largest of its tasks' (a stacked level
            # is as well-conditioned as its worst task needs).
            # Singular values under the level's threshold s0 are inverted as s / s0^2
            # instead of 1 / s (or dropped): exact where s >= s0, continuous through
            # s0 and bounded by 1 / s0, so a direction passing near a singularity
            # neither blows up the level's torque (1 / s) nor switches it off in one
            # tick (truncation). Measured on the table-touching scenario: the base
            # level's s_min dipped to 2.3e-4 for 20 ms and its 1 / s torques, with the
            # posture level's response, spiked the waist to 241 N m.
            s0 = thresholds.max()
            keep = s >= s0
            inv = np.where(keep, 1.0 / np.maximum(s, s0), np.maximum(s, 0.0) / s0 ** 2)
            Lambda = (Uw * inv) @ Uw.T
            posture = (len(level.tasks) == 1 and isinstance(level.tasks[0], PostureTask))
            # What the task gets at zero level torque (drift + the levels above). A
            # compliant level compensates the drift and the levels above's drift
            # compensation, but not their feedback: the reaction of the upper body's
            # feedback (a person pulling the hand against its task) moves it.
            bias_correction = a + G @ (phi @ tau_bias)
            mask = np.concatenate([task.CompensationMask() for task in level.tasks])
            if np.all(mask == 1.0):
                correction = a + G @ (phi @ tau)
            elif np.any(mask > 0.0):
                # Partly compliant (e.g. a base stiff in yaw only): per axis, that
                # fraction of the levels above's feedback effect is cancelled too.
                correction = bias_correction + mask * (G @ (phi @ (tau - tau_bias)))
            else:
                correction = bias_correction
            tau_bias = tau_bias - J_star.T @ (Lambda @ bias_correction)
            if posture:
                u, e, tau_k = self._PostureTorque(level.tasks[0], kins[0], tick, skill,
                                                  memory, Uw[:, s > level.tasks[0].svd_threshold],
                                                  J_star, Lambda, correction, N_star)
            else:
                cmds = [task.Command(tick, k) for task, k in zip(level.tasks, kins)]
                u = np.concatenate([c[0] for c in cmds])
                e = np.concatenate([c[1] for c in cmds])
                tau_k = J_star.T @ (Lambda @ (u - correction))
            tau = tau + tau_k
            xdd = G @ (phi @ tau) + a
            rank = int(np.count_nonzero(keep))
            feasible = rank == J.shape[0] and \
                np.linalg.norm(xdd - u) <= FEASIBLE_RTOL * (np.linalg.norm(u) + 1e-3)
            result.status.levels.append(LevelStatus(
                level.name, J.shape[0], float(np.linalg.norm(e)), rank, float(s[-1]),
                bool(feasible)))
            result.level_torques.append(tau_k if tau_hold is None else tau_hold + tau_k)
            result.commands.append(u)
            result.jacobians.append(J)
            result.drifts.append(Jdot_v)
            J_bar = phi @ J_star.T @ Lambda
            N_star = N_star - J_bar @ J_star
            if timing is not None:
                t3 = time.perf_counter()
                timing["levels"].append(t3 - t2)
                t2 = t3
        result.tau = tau
        return result

    def _ActiveSet(self, q, v, tick, dyn, rows, skill, memory, result):
        """Saturation in the null space: re-run the hierarchy with the joints it drives
        past their acceleration bound (joint_limit_level.py) and the wheel forces it puts
        past their bounds (least load, friction cone: contact_force_level.py) and the
        motors it drives past their torque limits (torque_limit_level.py) prescribed at
        the bound, until none is past it. The active set starts empty every tick."""
        jl, cf, tl = self.joint_limit_level, self.contact_force_level, self.torque_limit_level
        bounds = jl.Bounds(q, v) if jl.enabled else None
        max_passes = max(level.config.max_passes if level.enabled else 1
                         for level in (jl, cf, tl))
        joints, contacts, motors = {}, {}, {}
        # The posture law's filters advance once per tick: every pass starts from the
        # memory as the tick found it (Update replaces its arrays, a shallow copy keeps
        # them).
        start = {k: copy.copy(h) for k, h in memory.projectors.items()}
        contacts_open = cf.enabled
        passes = 1
        for n in range(1, max_passes):
            new_joints = jl.Violations(dyn.Accelerations(result.tau), bounds, joints) \
                if jl.enabled and n < jl.config.max_passes else {}
            new_contacts = cf.Violations(dyn.ConstraintForces(result.tau), rows.names,
                                        contacts) \
                if contacts_open and n < cf.config.max_passes else {}
            new_motors = tl.Violations(result.saturation_torque, result.level_torques, motors) \
                if tl.enabled and self.apply_torque_limits and n < tl.config.max_passes else {}
            if not new_joints and not new_contacts and not new_motors:
                break
            joints.update(new_joints)
            motors.update(new_motors)
            trial = {**contacts, **new_contacts}
            kinematics = result.kinematics
            result = self._HeldPass(tick, dyn, skill, memory, start, joints, trial, motors,
                                    kinematics)
            passes += 1
            limited = cf.config.within_torque_limits and self.apply_torque_limits
            if new_contacts and limited and \
                    np.any(np.abs(result.saturation_torque) > self.limits + tl.TOLERANCE):
                # The motors cannot hold these bounds: keep the ones held so far (the
                # pass is re-run so that the posture law's memory is that pass's).
                contacts_open = False
                result = self._HeldPass(tick, dyn, skill, memory, start, joints, contacts,
                                        motors, kinematics)
                passes += 1
            else:
                contacts = trial
            result.status.passes = passes
        result.status.joint_limits_saturated = tuple(jl.names[k] for k in sorted(joints))
        result.status.contact_bounds_held = cf.Names(contacts)
        result.status.torque_limits_held = tl.Names(motors)
        return result

    def _InequalityQp(self, q, v, dyn, rows, result):
        """The bounds as inequalities (inequality_qp.py): where the hierarchy's torque
        breaks one, the stages' torque, level by level as near as the bounds allow to
        what the hierarchy gave the level. The stages' increments become the levels'
        torques (stage 0 first), so the torque limiter finds them within the limits."""
        qp = self.inequality_qp
        A = dyn.UNbar @ dyn.phi_star
        C, d, w, labels = qp.SoftRows(dyn, rows.names, q, v, A)
        if qp.Met(result.tau, C, d):
            return result
        maps = [J @ A for J in result.jacobians]
        out = qp.Solve(result.tau, maps, C, d, w, labels)
        status = result.status
        if out is None:
            status.qp_failed = True
            return result
        stages = out.stage_torques[:-1] + [out.tau]
        stages += [out.tau] * (1 + len(maps) - len(stages))  # a failed stage: no more
        status.qp_failed = out.failed
        tau_h = result.tau
        for st, D in zip(status.levels, maps):
            if np.linalg.norm(D @ (out.tau - tau_h)) > FEASIBLE_RTOL * (
                    np.linalg.norm(D @ tau_h) + 1e-3):
                st.feasible = False
        result.saturation_torque = stages[0]
        result.level_torques = [b - a for a, b in zip(stages[:-1], stages[1:])]
        result.tau = out.tau
        status.qp_stages = len(out.stage_torques)
        status.qp_violation = out.violation
        status.contact_bounds_held = out.contact_bounds
        status.joint_limits_saturated = tuple(qp.joint_names[j] for j in out.joint_bounds)
        status.torque_limits_held = tuple(ACTUATED_JOINTS[i] for i in out.motors_at_limit)
        return result

    def _HeldPass(self, tick, dyn, skill, memory, start, joints, contacts, motors,
                  kinematics):
        """One hierarchy pass below the held joints' and contact bounds' rows, with the
        held motors' rows inserted above the levels that drove them past their limit."""
        jl, cf = self.joint_limit_level, self.contact_force_level
        G, r = [], []
        if joints:
            J, qdd = jl.Rows(self.model.nv, joints)
            G.append(J @ dyn.UNbar)
            r.append(qdd - J @ dyn.qdd0)
        if contacts:
            G_c, r_c = cf.Rows(dyn, contacts)
            G.append(G_c)
            r.append(r_c)
        memory.projectors = {k: copy.copy(h) for k, h in start.items()}
        saturated = (np.vstack(G), np.concatenate(r)) if G else None
        return self._Hierarchy(tick, dyn, skill, memory, saturated, kinematics,
                               TorqueLimitLevel.ByLevel(motors))

    def _PostureTorque(self, task, kin, tick, skill, memory, U_r, J_star, Lambda,
                       correction, N_star):
        goal = task.GoalAt(tick)
        eps = kin.x - goal.position(tick.t)
        eps_dot = kin.xd - goal.velocity(tick.t)
        xdd_goal = goal.acceleration(tick.t)
        kp, kv = task.kp, task.kd
        if skill.posture_law == "projection":
            S = posture_selection(task, self._nu)
            tau_pd = N_star.T @ (S.T @ (-kp * eps - kv * eps_dot))
            tau_k = J_star.T @ (Lambda @ (xdd_goal - correction)) + tau_pd
            return -kp * eps - kv * eps_dot + xdd_goal, -eps, tau_k
        P, rank = U_r @ U_r.T, U_r.shape[1]
        with_derivatives = skill.posture_law == "weighted"
        if with_derivatives:
            # A new history, not the old one changed: memories share their values.
            history = memory.projectors.get(task.name)
            history = copy.copy(history) if isinstance(history, ProjectorHistory) \
                else ProjectorHistory()
            P_dot, P_ddot = history.Update(tick.t, P, rank, self.projector_filter_tau)
            memory.projectors[task.name] = history
        else:
            P_dot = P_ddot = None
        u = weighted_posture_command(P, P_dot, P_ddot, eps, eps_dot, xdd_goal, kp, kv,
                                     with_derivatives)
        return u, -eps, J_star.T @ (Lambda @ (u - correction))
