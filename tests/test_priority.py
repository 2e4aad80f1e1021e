"""Strict priority and linearization of the prioritized whole-body controller
(docs/design.md section 4), on the control model's own constrained
dynamics.

States: the upper-body joints uniform within their limits (thorax = hip, the wire),
the base level at the origin with a random yaw, joint velocities uniform within the
joints' velocity limits (wheels +-2 rad/s), a random base twist, all projected onto
the null space of the 7 constraint rows (J_c v = 0), so that the state is one the
robot can be in. Flat terrain. The skill is the paper's CoM > hand-base > posture
(paper_skills gains: CoM with its velocity and acceleration saturation), with
apply_torque_limits=False so that no limiter couples the levels (the limiter is tested
on its own below) and the joint-limit guard off (random states put joints in its
zones; its torque is outside the hierarchy, tests/test_joint_limit_guard.py).

"Predicted" accelerations are result.PredictedAccelerations() (the control model's
constrained accelerations under the output torque). They are also checked against an
independent solution of the constrained equations of motion (the KKT system built
from Drake's mass matrix, bias and gravity terms and the constraint rows), so the
priority statements do not rest on the controller's own operators alone.

Tolerances:
  * strict priority, 1e-8 relative: a lower level's torque is in the dynamically
    consistent null space of the higher ones, so the higher accelerations change only
    by round-off (observed ~1e-13 relative); the scale is the higher level's
    acceleration (at least 1e-3 m/s^2, so two near-zero accelerations are compared on
    a physical scale, not by their ratio).
  * linearization, 1e-6 relative to |u_k| (at least 1e-3 m/s^2): the level gets u_k up
    to round-off of Lambda* (condition numbers up to ~1e4 at random poses).
  * constraints, 1e-8 of the magnitude of the terms that must cancel
    (|J_c| |qdd| + |J̇_c v|).
"""

import copy
import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from dreamer_drake.constraints import MakeDreamerConstraints
from dreamer_drake.controller import (
    ControllerMemory, Level, Skill, WholeBodyControl, WholeBodyController)
from dreamer_drake.controller import paper_skills
from dreamer_drake.controller.joint_limit_guard import JointLimitGuardConfig
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, UPPER_BODY_JOINTS, WHEEL_JOINTS
from dreamer_drake.tasks import ComTask, HandBaseTask, HandPositionTask, JointTask, PostureTask

N_STATES = 50
FLAT = np.tile([0.0, 0.0, 1.0], 3)
PRIORITY_RTOL = 1e-8
LINEAR_RTOL = 1e-6
CONSTRAINT_RTOL = 1e-8
ACC_FLOOR = 1e-3  # m/s^2 (or rad/s^2): the scale below which accelerations count as ~0
LAWS = ("weighted", "weighted_static", "projection")
HAND_GOAL = np.array(paper_skills.NOMINAL_HAND_BASE)
HAND_GOAL_2 = HAND_GOAL + np.array([0.10, -0.05, 0.08])


@pytest.fixture(scope="module")
def model():
    return ControlModel()


@pytest.fixture(scope="module")
def control(model):
    return WholeBodyControl(model, apply_torque_limits=False,
                            joint_limit_guard=JointLimitGuardConfig(enabled=False))


@pytest.fixture(scope="module")
def states(model):
    return random_states(model, np.random.default_rng(2024), N_STATES)


def random_states(model, rng, n, *, around=None, spread=None, vscale=1.0):
    """n states (q, v) as in the module docstring; `around`/`spread`: posture joints
    uniform in around +- spread instead (clipped to the limits)."""
    plant, idx = model.plant, model.indices
    cset = MakeDreamerConstraints(model)
    ctx = plant.CreateDefaultContext()
    out = []
    for _ in range(n):
        q = model.DefaultPositions()
        for i, name in enumerate(UPPER_BODY_JOINTS):
            j = idx.joints[name]
            if around is None:
                q[j.q] = rng.uniform(j.lower, j.upper)
            else:
                q[j.q] = np.clip(around[i] + rng.uniform(-spread, spread), j.lower, j.upper)
        q[idx.joints["thorax_pitch"].q] = q[idx.joints["hip_pitch"].q]
        plant.SetPositions(ctx, q)
        plant.SetFreeBodyPose(ctx, model.base_body, RigidTransform(
            RollPitchYaw(0.0, 0.0, rng.uniform(-math.pi, math.pi)), np.zeros(3)))
        q = plant.GetPositions(ctx).copy()
        v = np.zeros(model.nv)
        for name, j in idx.joints.items():
            lim = 2.0 if name in WHEEL_JOINTS else j.velocity_limit
            v[j.v] = vscale * rng.uniform(-lim, lim)
        v[idx.base_v] = vscale * rng.uniform(-0.3, 0.3, 6)
        plant.SetVelocities(ctx, v)
        Jc = cset.Calc(ctx, FLAT).J
        v = v - np.linalg.pinv(Jc) @ (Jc @ v)
        out.append((q, v))
    return out


def kinesthetic(hand_goal=HAND_GOAL, posture_goal=None, law="weighted", **hand_kw):
    """CoM > hand-base > posture, the paper's gains."""
    hand = dict(kp=100.0, kd=20.0, goal=hand_goal)
    hand.update(hand_kw)
    return Skill("priority", [
        Level([paper_skills.com_task()]),
        Level([HandBaseTask(**hand)]),
        Level([paper_skills.posture_task(goal=posture_goal)])], posture_law=law)


def primed_memory(control, q, v, skill, dt=1e-3):
    """A memory holding the posture law's projector from a tick dt earlier (at the
    state dt back along v), so the weighted law's derivative terms are not zero."""
    plant = control.model.plant
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    q_prev = q - dt * plant.MapVelocityToQDot(ctx, v)
    iq = control.model.indices.base_q[:4]
    q_prev[iq] /= np.linalg.norm(q_prev[iq])
    memory = ControllerMemory()
    control.Compute(q_prev, v, FLAT, skill, 1.0 - dt, memory)
    control.Compute(q, v, FLAT, skill, 1.0 - dt / 2, memory)
    return memory


def compute(control, q, v, skill, memory=None):
    """One tick at t = 1 s, on a copy of `memory` (Compute updates it)."""
    r = control.Compute(q, v, FLAT, skill, 1.0, copy.deepcopy(memory) if memory else None)
    assert r.status.valid, r.status.fault
    return r


def kkt_accelerations(model, q, v, tau):
    """qdd of [A J_c^T; J_c 0] [qdd; lambda] = [U^T tau - C v + tau_g; -J̇_c v], from
    Drake's terms and the constraint rows, independent of the controller's operators."""
    plant = model.plant
    ctx = plant.CreateDefaultContext()
    model.SetState(q, v, ctx)
    rows = MakeDreamerConstraints(model).Calc(ctx, FLAT)
    A = plant.CalcMassMatrix(ctx)
    rhs = model.U.T @ tau - plant.CalcBiasTerm(ctx) + plant.CalcGravityGeneralizedForces(ctx)
    m = rows.J.shape[0]
    K = np.block([[A, rows.J.T], [rows.J, np.zeros((m, m))]])
    sol = np.linalg.solve(K, np.concatenate([rhs, -rows.Jdot_v]))
    return sol[:model.nv], rows


def task_acc(result, k, qdd=None):
    qdd = result.PredictedAccelerations() if qdd is None else qdd
    return result.jacobians[k] @ qdd + result.drifts[k]


def rel(a, b, floor=ACC_FLOOR):
    return np.linalg.norm(a - b) / max(np.linalg.norm(a), np.linalg.norm(b), floor)


# ---------------------------------------------------------------------------------

def test_apply_torque_limits_false_returns_the_unlimited_hierarchy_torque(control, states):
    """With the limiter off the output is the sum of the level torques (no clipping
    anywhere), otherwise none of the statements below could hold at states where the
    hierarchy needs more than the motors give (most random states do)."""
    n_over = 0
    for q, v in states:
        r = compute(control, q, v, kinesthetic())
        total = np.sum(r.level_torques, axis=0)
        n_over += bool(np.any(np.abs(total) > control.limits))
        np.testing.assert_allclose(r.tau, total, rtol=0, atol=1e-9 * max(1.0, np.abs(total).max()))
        assert not r.status.saturated
    assert n_over > 0  # the check is not vacuous at these states


def test_predicted_accelerations_solve_the_constrained_dynamics(model, control, states):
    for q, v in states[:10]:
        r = compute(control, q, v, kinesthetic())
        qdd = r.PredictedAccelerations()
        qdd_kkt, rows = kkt_accelerations(model, q, v, r.tau)
        assert np.linalg.norm(qdd - qdd_kkt) <= 1e-8 * max(1.0, np.linalg.norm(qdd_kkt))


@pytest.mark.parametrize("law", LAWS)
def test_lower_goals_do_not_change_higher_accelerations(model, control, states, law):
    """Changing the hand or posture goal leaves the CoM acceleration unchanged;
    changing the posture goal leaves the hand-base acceleration unchanged."""
    rng = np.random.default_rng(5)
    worst = {"com|hand": 0.0, "com|posture": 0.0, "hand|posture": 0.0}
    changed = []
    for q, v in states:
        base = kinesthetic(law=law)
        memory = primed_memory(control, q, v, base) if law == "weighted" else None
        posture_goal = np.array([rng.uniform(model.indices.joints[j].lower,
                                             model.indices.joints[j].upper)
                                 for j in UPPER_BODY_JOINTS])
        r0 = compute(control, q, v, base, memory)
        r_hand = compute(control, q, v, kinesthetic(HAND_GOAL_2, law=law), memory)
        r_post = compute(control, q, v, kinesthetic(posture_goal=posture_goal, law=law), memory)
        for r in (r0, r_hand, r_post):
            np.testing.assert_allclose(r.PredictedAccelerations(),
                                       kkt_accelerations(model, q, v, r.tau)[0],
                                       rtol=0, atol=1e-8 * max(1.0, np.abs(r.tau).max()))
        com0 = task_acc(r0, 0)
        worst["com|hand"] = max(worst["com|hand"], rel(com0, task_acc(r_hand, 0)))
        worst["com|posture"] = max(worst["com|posture"], rel(com0, task_acc(r_post, 0)))
        worst["hand|posture"] = max(worst["hand|posture"], rel(task_acc(r0, 1), task_acc(r_post, 1)))
        # The goals did change what the lower levels get (the test is not vacuous).
        changed.append(rel(task_acc(r0, 1), task_acc(r_hand, 1)))
    assert max(worst.values()) < PRIORITY_RTOL, worst
    assert min(changed) > 1e-3


@pytest.mark.parametrize("law", LAWS)
def test_free_levels_get_their_command_and_constraints_hold(model, control, states, law):
    """CoM and hand-base do not conflict at these states (12 motors, 2 + 3 task rows):
    each gets exactly u_k; the predicted qdd keeps J_c qdd + J̇_c v = 0."""
    for q, v in states:
        base = kinesthetic(law=law)
        memory = primed_memory(control, q, v, base) if law == "weighted" else None
        r = compute(control, q, v, base, memory)
        qdd = r.PredictedAccelerations()
        for k in (0, 1):
            st = r.status.levels[k]
            assert st.rank == st.dim and st.feasible, st
            u = r.commands[k]
            assert np.linalg.norm(task_acc(r, k, qdd) - u) <= \
                LINEAR_RTOL * max(np.linalg.norm(u), ACC_FLOOR), (st.name, task_acc(r, k, qdd), u)
        dyn = r.dynamics
        assert dyn.J_c.shape == (7, model.nv)
        residual = dyn.J_c @ qdd + dyn.Jdot_c_v
        scale = np.linalg.norm(dyn.J_c, 2) * np.linalg.norm(qdd) + np.linalg.norm(dyn.Jdot_c_v)
        assert np.linalg.norm(residual) <= CONSTRAINT_RTOL * scale
        # The posture level (9 rows, 12 - 5 = 7 motor directions left, some of them
        # base motions it cannot see) is in conflict and says so.
        assert r.status.levels[2].rank < 9 and not r.status.levels[2].feasible


def test_weighted_posture_level_gets_its_command_in_its_controllable_directions(
        model, control, states):
    """The paper's law (here without the derivative terms, which do not change this)
    commands u_p in the span of the controllable directions U_r, and the level achieves
    U_r^T xdd_p = U_r^T u_p (docs/design.md section 4). U_r is recomputed here from the
    result's operators with the recursion written out independently."""
    for q, v in states[:20]:
        r = compute(control, q, v, kinesthetic(law="weighted_static"))
        dyn = r.dynamics
        phi, UNbar = dyn.phi_star, dyn.UNbar
        N = np.eye(len(ACTUATED_JOINTS))
        for k in range(3):  # the recursion of docs/design.md section 4, independently written
            G = r.jacobians[k] @ UNbar
            Js = G @ N
            M = Js @ phi @ Js.T
            if k < 2:
                N = N - phi @ Js.T @ np.linalg.inv(M) @ Js
        w, V = np.linalg.eigh(M)
        Ur = V[:, w > paper_skills.posture_task().svd_threshold]
        u = r.commands[2]
        np.testing.assert_allclose(Ur @ (Ur.T @ u), u, atol=1e-9 * max(1.0, np.linalg.norm(u)))
        xdd_p = task_acc(r, 2)
        assert np.linalg.norm(Ur.T @ (xdd_p - u)) <= LINEAR_RTOL * max(np.linalg.norm(u), ACC_FLOOR)


# ---- conflicts -------------------------------------------------------------------

def test_stacked_conflict_with_the_com_does_not_disturb_it(control, states):
    """Level 1 stacks a second CoM task asking the CoM to go 5 cm elsewhere with the
    hand-base task. The CoM's two directions are taken by level 0: level 1 keeps rank
    3 (the hand), reports itself infeasible, the CoM acceleration is unchanged and the
    hand still gets its command."""
    for q, v in states[:20]:
        plain = compute(control, q, v, kinesthetic())
        conflict = Skill("conflict", [
            Level([paper_skills.com_task()]),
            Level([ComTask("com_elsewhere", kp=25.0, kd=10.0, goal=[0.05, 0.0]),
                   HandBaseTask(kp=100.0, kd=20.0, goal=HAND_GOAL)]),
            Level([paper_skills.posture_task()])])
        r = compute(control, q, v, conflict)
        assert rel(task_acc(plain, 0), task_acc(r, 0)) < PRIORITY_RTOL
        st = r.status.levels[1]
        assert st.name == "com_elsewhere+hand_base" and st.dim == 5
        assert st.rank == 3 and not st.feasible and st.sigma_min < 1e-10
        assert r.status.levels[0].feasible
        hand = task_acc(r, 1)[2:]
        u_hand = r.commands[1][2:]
        assert np.linalg.norm(hand - u_hand) <= LINEAR_RTOL * max(np.linalg.norm(u_hand), ACC_FLOOR)
        # The conflicting CoM rows get what level 0 gives, not their own command.
        np.testing.assert_allclose(task_acc(r, 1)[:2], task_acc(r, 0), atol=1e-9)
        assert np.linalg.norm(r.commands[1][:2] - task_acc(r, 0)) > 1e-2


def test_fully_conflicting_level_gets_nothing_and_reports_it(control, states):
    q, v = states[0]
    plain = compute(control, q, v, kinesthetic())
    skill = Skill("conflict", [
        Level([paper_skills.com_task()]),
        Level([ComTask("com_elsewhere", kp=25.0, kd=10.0, goal=[0.05, 0.0])]),
        Level([HandBaseTask(kp=100.0, kd=20.0, goal=HAND_GOAL)]),
        Level([paper_skills.posture_task()])])
    r = compute(control, q, v, skill)
    st = r.status.level("com_elsewhere")
    assert st.rank == 0 and not st.feasible
    assert np.abs(r.level_torques[1]).max() < 1e-9 * np.abs(r.level_torques[0]).max()
    assert rel(task_acc(plain, 0), task_acc(r, 0)) < PRIORITY_RTOL
    assert rel(task_acc(plain, 1), task_acc(r, 2)) < PRIORITY_RTOL  # hand: as without it
    assert r.status.level("hand_base").feasible


def test_hand_goal_out_of_reach_in_world_is_infeasible_and_harmless(model, control, states):
    """Below CoM > hand-base, a world hand-position task asking the hand to go 0.5 m
    up: with the base on the ground and the hand held relative to the base, the world
    hand height is fixed by the levels above (out of reach), only x, y remain (rolling
    the base). The level keeps rank 2, reports infeasible, gets its x, y command, and
    the levels above are unchanged."""
    for q, v in states[:20]:
        ctx = model.plant.CreateDefaultContext()
        model.SetState(q, v, ctx)
        p_hand = model.plant.CalcPointsPositions(ctx, model.hand_frame, np.zeros(3),
                                                 model.world_frame).reshape(3)
        plain = compute(control, q, v, kinesthetic())
        reach = Skill("reach", [
            Level([paper_skills.com_task()]),
            Level([HandBaseTask(kp=100.0, kd=20.0, goal=HAND_GOAL)]),
            Level([HandPositionTask(kp=100.0, kd=20.0, goal=p_hand + [0.1, -0.1, 0.5])]),
            Level([paper_skills.posture_task()])])
        r = compute(control, q, v, reach)
        for k in (0, 1):
            assert rel(task_acc(plain, k), task_acc(r, k)) < PRIORITY_RTOL, k
            assert r.status.levels[k].feasible
        st = r.status.level("hand")
        assert st.rank == 2 and not st.feasible, st
        u = r.commands[2]
        assert np.linalg.norm(task_acc(r, 2)[:2] - u[:2]) <= \
            LINEAR_RTOL * max(np.linalg.norm(u[:2]), ACC_FLOOR)
        assert abs(task_acc(r, 2)[2] - u[2]) > 1.0  # the z command is not met


# ---- torque limits ---------------------------------------------------------------

@pytest.fixture(scope="module")
def limited(model):
    return WholeBodyControl(model, apply_torque_limits=True,
                            joint_limit_guard=JointLimitGuardConfig(enabled=False))


@pytest.fixture(scope="module")
def gentle_states(model):
    """Near the nominal posture (+-0.3 rad), slow: the CoM and hand levels fit within
    the motor limits with room for the posture level."""
    return random_states(model, np.random.default_rng(77), 15,
                         around=paper_skills.nominal_posture(), spread=0.3, vscale=0.2)


def test_huge_posture_gains_are_limited_without_touching_the_higher_levels(
        control, limited, gentle_states):
    lim = limited.limits
    checked = 0
    for q, v in gentle_states:
        skill = kinesthetic()
        skill.SetParameter("posture.kp", 1e5)
        skill.SetParameter("posture.kd", 1e3)
        free = compute(control, q, v, skill)
        prefix = free.level_torques[0] + free.level_torques[1]
        if np.any(np.abs(prefix) > lim):
            continue  # the precondition "the higher levels fit" does not hold here
        checked += 1
        r = compute(limited, q, v, skill)
        assert np.all(np.abs(r.tau) <= lim * (1 + 1e-12)), r.tau / lim
        assert r.status.saturated and not r.status.clipped
        scales = [s.torque_scale for s in r.status.levels]
        assert scales[0] == 1.0 and scales[1] == 1.0 and scales[2] < 1.0, scales
        assert not r.status.levels[2].feasible
        # The reference: the same hierarchy with its normal gains, unlimited (the
        # huge-gain unlimited run carries ~1e5 N m torques, whose round-off would be
        # compared instead of the priority).
        normal = compute(control, q, v, kinesthetic())
        for k in (0, 1):
            assert rel(task_acc(normal, k), task_acc(r, k)) < PRIORITY_RTOL, k
            assert r.status.levels[k].feasible
    assert checked >= 10, checked


def test_huge_hand_gains_keep_the_com(control, limited, gentle_states):
    """The first level fits alone: its acceleration is kept exactly, the hand level is
    scaled down (and everything below it dropped), the output is within the limits."""
    lim = limited.limits
    checked = 0
    for q, v in gentle_states:
        skill = kinesthetic(kp=1e6, kd=2e3)
        free = compute(control, q, v, skill)
        if np.any(np.abs(free.level_torques[0]) > lim) or \
                np.all(np.abs(free.level_torques[0] + free.level_torques[1]) <= lim):
            continue
        checked += 1
        r = compute(limited, q, v, skill)
        assert np.all(np.abs(r.tau) <= lim * (1 + 1e-12))
        assert r.status.saturated and not r.status.clipped
        scales = [s.torque_scale for s in r.status.levels]
        assert scales[0] == 1.0 and scales[1] < 1.0 and scales[2] == 0.0, scales
        normal = compute(control, q, v, kinesthetic())  # see the test above
        assert rel(task_acc(normal, 0), task_acc(r, 0)) < PRIORITY_RTOL
        assert np.linalg.norm(task_acc(r, 0) - r.commands[0]) <= \
            LINEAR_RTOL * max(np.linalg.norm(r.commands[0]), ACC_FLOOR)
        assert r.status.levels[0].feasible and not r.status.levels[1].feasible
    assert checked >= 10, checked


def test_first_level_beyond_the_limits_is_clipped_and_flagged(model, limited, gentle_states):
    q, v = gentle_states[0]
    skill = Skill("strong_com", [Level([ComTask(kp=1e7, kd=1e4, goal=[0.2, 0.0])]),
                                 Level([paper_skills.posture_task()])])
    r = compute(limited, q, v, skill)
    assert np.all(np.abs(r.tau) <= limited.limits * (1 + 1e-12))
    assert np.any(np.abs(r.tau) >= limited.limits * (1 - 1e-12))
    assert r.status.saturated and r.status.clipped
    assert not r.status.levels[0].feasible and r.status.levels[1].torque_scale == 0.0


# ---- bad input -------------------------------------------------------------------

def safe_torque_expected(control, v):
    tau = np.zeros(len(ACTUATED_JOINTS))
    w = np.asarray(v, float)[control.model.indices.v_indices(WHEEL_JOINTS)]
    tau[:3] = np.where(np.isfinite(w), -control.wheel_damping * w, 0.0)
    return np.clip(tau, -control.limits, control.limits)


def bad_inputs(model, q, v):
    iq = model.indices.base_q[:4]
    cases = {}
    qn = q.copy(); qn[model.indices.joints["right_j2"].q] = np.nan
    cases["nan_q"] = (qn, v, FLAT, kinesthetic(), "non-finite")
    vi = v.copy(); vi[model.indices.joints["hip_pitch"].v] = np.inf
    cases["inf_v"] = (q, vi, FLAT, kinesthetic(), "non-finite")
    vw = v.copy(); vw[model.indices.joints["wheel_1"].v] = np.nan
    cases["nan_wheel_v"] = (q, vw, FLAT, kinesthetic(), "non-finite")
    qz = q.copy(); qz[iq] = 0.0
    cases["zero_quaternion"] = (qz, v, FLAT, kinesthetic(), "quaternion")
    nz = FLAT.copy(); nz[3:6] = 0.0
    cases["zero_normal"] = (q, v, nz, kinesthetic(), "normal")
    cases["nan_normal"] = (q, v, np.r_[FLAT[:8], np.nan], kinesthetic(), "normal")
    cases["short_state"] = (q[:-1], v, FLAT, kinesthetic(), "state")
    cases["empty_skill"] = (q, v, FLAT, Skill("none"), "skill")
    cases["no_skill"] = (q, v, FLAT, None, "skill")
    cases["unknown_joint"] = (q, v, FLAT, Skill("bad", [Level([paper_skills.com_task()]), Level(
        [JointTask("elbo", "right_elbow", kp=1.0, kd=1.0, goal=[0.0])])]), "right_elbow")
    cases["task_without_goal"] = (q, v, FLAT, Skill("nogoal", [Level(
        [HandBaseTask(kp=1.0, kd=1.0)])]), "goal")
    return cases


@pytest.mark.parametrize("case", ["nan_q", "inf_v", "nan_wheel_v", "zero_quaternion",
                                  "zero_normal", "nan_normal", "short_state", "empty_skill",
                                  "no_skill", "unknown_joint", "task_without_goal"])
def test_bad_input_gives_the_safe_torque_and_a_status(model, limited, states, case):
    q, v = states[3]
    q_in, v_in, normals, skill, keyword = bad_inputs(model, q, v)[case]
    r = limited.Compute(q_in, v_in, normals, skill, 0.5, ControllerMemory())
    assert np.all(np.isfinite(r.tau)) and r.tau.shape == (12,)
    assert not r.status.valid
    assert keyword.lower() in r.status.fault.lower(), r.status.fault
    if v_in.shape == (model.nv,):
        np.testing.assert_array_equal(r.tau, safe_torque_expected(limited, v_in))
    else:
        np.testing.assert_array_equal(r.tau, np.zeros(12))
    np.testing.assert_array_equal(r.tau[3:], 0.0)  # the upper body goes limp
    # The wheels of this state turn, so the damping is visible (not a zero vector).
    assert np.count_nonzero(r.tau[:3]) >= (2 if case == "nan_wheel_v" else 3)


def test_unnormalized_quaternion_is_accepted(model, limited, states):
    """A quaternion of norm 2 (not zero) is renormalized, not a fault."""
    q, v = states[4]
    q2 = q.copy()
    q2[model.indices.base_q[:4]] *= 2.0
    a = limited.Compute(q, v, FLAT, kinesthetic(), 0.0)
    b = limited.Compute(q2, v, FLAT, kinesthetic(), 0.0)
    assert a.status.valid and b.status.valid
    np.testing.assert_allclose(a.tau, b.tau, rtol=1e-9, atol=1e-9)


def test_bad_state_in_the_leaf_system_does_not_raise_in_the_simulator(model):
    """The LeafSystem with a NaN estimated state, in a Simulator: no exception, the
    safe torque on the output port, the status says why."""
    builder = DiagramBuilder()
    ctrl = builder.AddSystem(WholeBodyController(model))
    x = np.r_[model.DefaultPositions(joints={"right_j3": math.pi / 2}), np.zeros(model.nv)]
    x[model.indices.joints["waist_yaw"].q] = np.nan
    x[model.nq + model.indices.joints["wheel_0"].v] = 0.5
    src = builder.AddSystem(ConstantVectorSource(x))
    normals = builder.AddSystem(ConstantVectorSource(FLAT))
    builder.Connect(src.get_output_port(), ctrl.GetInputPort("estimated_state"))
    builder.Connect(normals.get_output_port(), ctrl.GetInputPort("terrain_normals"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    cctx = ctrl.GetMyContextFromRoot(context)
    ctrl.GetInputPort("skill").FixValue(cctx, paper_skills.kinesthetic_skill())
    sim = Simulator(diagram, context)
    sim.AdvanceTo(0.01)
    tau = ctrl.GetOutputPort("motor_torques").Eval(cctx)
    status = ctrl.GetOutputPort("task_status").Eval(cctx)
    assert not status.valid and "non-finite" in status.fault
    expected = np.zeros(12)
    expected[0] = -ctrl.control.wheel_damping * 0.5
    np.testing.assert_array_equal(tau, expected)


@pytest.mark.parametrize("param, held_axes", [("yaw_compensation", [2]),
                                               ("xy_compensation", [0, 1])])
def test_compliant_base_compensation(model, control, states, param, held_axes):
    """A compliant base level (BaseTask compliant=True) does not cancel the levels
    above's feedback: under CoM > hand-base > base, its predicted accelerations differ
    from its command by what the hand's feedback does to the base. With
    yaw_compensation = 1 its yaw gets exactly its command (that reaction is cancelled
    in yaw, by the wheels) while x and y stay as compliant as before; xy_compensation
    = 1 the same for x and y with the yaw compliant; the levels above are untouched
    (strict priority)."""
    from dreamer_drake.tasks import BaseTask
    free_axes = [k for k in range(3) if k not in held_axes]
    checked = 0
    for q, v in states[:20]:
        out = {}
        for c in (0.0, 1.0):
            base = BaseTask(kp=0.0, kd=4.0)
            base.SetParameter(param, c)
            skill = Skill("kin", [Level([paper_skills.com_task()]),
                                  Level([HandBaseTask(kp=100.0, kd=20.0, goal=HAND_GOAL_2)]),
                                  Level([base])])
            r = compute(control, q, v, skill)
            if r.status.levels[2].rank < 3:
                break
            out[c] = (task_acc(r, 2) - r.commands[2], r)
        if len(out) < 2:
            continue
        (free, r0), (held, r1) = out[0.0], out[1.0]
        scale = max(np.linalg.norm(r1.commands[2]), ACC_FLOOR)
        assert np.all(np.abs(held[held_axes]) <= LINEAR_RTOL * scale), held  # its command
        # compliant: the hand's reaction moves the base
        assert np.max(np.abs(free[held_axes])) > 1e-3, free
        assert np.allclose(held[free_axes], free[free_axes], rtol=1e-6, atol=1e-9)
        for k in (0, 1):
            assert rel(task_acc(r0, k), task_acc(r1, k)) <= PRIORITY_RTOL
        checked += 1
    assert checked >= 10
    with pytest.raises(ValueError, match=param):
        BaseTask(kp=0.0, kd=1.0).SetParameter(param, 1.5)
