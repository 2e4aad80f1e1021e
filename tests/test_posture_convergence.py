"""Posture convergence (docs/design.md section 4): the paper's dynamically
weighted posture law reaches the minimum posture energy the higher tasks allow.

Configuration: the kinesthetic skill CoM > hand-base > base damping > posture with the
paper's posture goal (zero, elbow at 90 deg) and the hand-base goal 10 cm to the side
(+y in the base frame) of where that posture puts the hand, so the posture cannot reach
its goal: the minimum reachable posture energy E* = min |x_p - x_p,goal|^2 is found by
analysis.static_pose.solve_static_pose (an SLSQP program on the control model,
independent of the controller) subject to the CoM over the support centroid and the
hand-base goal: E* = 0.0982 rad^2.

Closed loop: on the control model itself, integrating its own constrained dynamics
qdd = result.PredictedAccelerations() with semi-implicit Euler at the controller's
1 ms tick (v += dt qdd, q += dt N(q) v, quaternion renormalized), from rest at the
nominal posture. This isolates the control law from the simulator's contact and roller
dynamics (which the closed-loop standing test covers). The energy after settling is
compared with E*.

The plain projection does NOT settle above the minimum here, contrary to the issue's
expectation, and no configuration can make it do so with this controller (measured
and derived, reported to the lead): the projection law's posture torque is
tau_p = N*_p^T S^T (-Kp e - Kv ė) plus the compensation of drift and of the higher
levels that every level gets, and the posture joints are motor joints, so the posture
Jacobian in motor space is J_p UNbar = S (U UNbar = phi* phi*^+ = I) and, with
N*_p phi* = phi* N*_p^T and N*_p^2 = N*_p,
    J*_p phi* S^T = S N*_p phi* S^T = J*_p phi* J*_p^T = M_p.
In the controllable directions the projection therefore gives
    U_r^T ẍ_p = -S_r (Kp U_r^T e + Kv U_r^T ė),   (S_r: the nonzero eigenvalues of M_p)
the weighted law's closed loop with its gains multiplied by the level's inverse
inertias. Its rest points are M_p e = 0, i.e. U_r^T e = 0: exactly the weighted law's
rest points, the first-order conditions of the NLP. "Kp e in the null space of N*^T"
(the DESIGN's stall mechanism) also implies M_p e = 0. A stall would need uncompensated
drift (gravity) in the posture's controllable directions, which this implementation
compensates. What the inverse-inertia scaling does cost: with the weighted law's
default gains (Kp = 30, Kv = 11) read as joint torque gains, the wrist's inverse
inertia (~500 / (kg m^2)) makes Kv S_r dt ~ 5 > 2 at the 1 ms tick, and the projection
chatters on the wrist at the torque limit (measured: energy ~0.164 = 1.67 E*, never
settling). With Kv = 2 it settles, at E* (measured ratio 1 + 1e-13).
test_projection_settles_at_the_minimum_too_when_stable records that measurement (the
issue expected a stall; we report it as not reproducible with this formulation).

Tolerances: the weighted law's energy within 1% of E* (the issue's figure; measured
1e-8 relative after 4 s); settled = every upper-body joint slower than 1e-4 rad/s
(the residual decays as exp(-t / 0.2 s) from ~1 rad/s); the identity above to 1e-9
relative (round-off of the operators, observed ~1e-15).
"""

import math

import numpy as np
import pytest

from dreamer_drake.analysis.static_pose import solve_static_pose
from dreamer_drake.constraints import MakeDreamerConstraints
from dreamer_drake.controller import ControllerMemory, WholeBodyControl, paper_skills
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, UPPER_BODY_JOINTS
from dreamer_drake.tasks import ComTask, HandBaseTask, TickData

DT = 1e-3  # s, the controller's tick
FLAT = np.tile([0.0, 0.0, 1.0], 3)
HAND_GOAL = np.array(paper_skills.NOMINAL_HAND_BASE) + np.array([0.0, 0.10, 0.0])
ENERGY_RTOL = 0.01
SETTLED_VELOCITY = 1e-4  # rad/s
STALL_MARGIN = 0.01  # "measurably higher": more than 1% above E*

pytestmark = pytest.mark.slow  # 14 s of closed loop at 1 ms (~20 s wall unloaded)


@pytest.fixture(scope="module")
def model():
    return ControlModel()


@pytest.fixture(scope="module")
def minimum(model):
    pose = solve_static_pose(model, paper_skills.nominal_posture(), hand_base_goal=HAND_GOAL)
    assert pose.success, pose.message
    return pose


def posture_energy(model, q):
    e = q[model.indices.q_indices(UPPER_BODY_JOINTS)] - paper_skills.nominal_posture()
    return float(e @ e)


def run_on_model(model, law, duration, kp=None, kd=None):
    """The closed loop of the module docstring; returns (q, v, energies every 0.1 s)."""
    control = WholeBodyControl(model)
    skill = paper_skills.kinesthetic_skill(hand_base_goal=HAND_GOAL, posture_law=law)
    if kp is not None:
        skill.SetParameter("posture.kp", kp)
    if kd is not None:
        skill.SetParameter("posture.kd", kd)
    plant = model.plant
    ctx = plant.CreateDefaultContext()
    iq = model.indices.base_q[:4]
    q = model.DefaultPositions(joints={"right_j3": math.pi / 2})
    v = np.zeros(model.nv)
    memory = ControllerMemory()
    energies = []
    for n in range(int(round(duration / DT))):
        r = control.Compute(q, v, FLAT, skill, n * DT, memory)
        assert r.status.valid, r.status.fault
        v = v + DT * r.PredictedAccelerations()
        plant.SetPositions(ctx, q)
        q = q + DT * plant.MapVelocityToQDot(ctx, v)
        q[iq] /= np.linalg.norm(q[iq])
        if n % 100 == 0:
            energies.append(posture_energy(model, q))
    return q, v, np.array(energies)


@pytest.fixture(scope="module")
def weighted_run(model):
    return run_on_model(model, "weighted", 4.0)


def test_minimum_is_a_genuine_conflict_and_agrees_with_the_controllers_tasks(model, minimum):
    """E* > 0 (the hand goal takes the posture away from its goal), and at the NLP's
    pose the controller's own task coordinates (ComTask relative to the support
    centroid, HandBaseTask) are at their goals: the two implementations agree."""
    assert minimum.energy > 0.05, minimum.energy
    ctx = model.plant.CreateDefaultContext()
    model.SetState(minimum.q, np.zeros(model.nv), ctx)
    contacts = MakeDreamerConstraints(model).Calc(ctx, FLAT).kinematics
    tick = TickData(model, ctx, 0.0, np.zeros(model.nv), contacts)
    com = ComTask(kp=1.0, kd=1.0).Kinematics(tick).x
    hand = HandBaseTask(kp=1.0, kd=1.0, goal=HAND_GOAL).Kinematics(tick).x
    np.testing.assert_allclose(com, 0.0, atol=1e-6)
    np.testing.assert_allclose(hand, HAND_GOAL, atol=1e-6)


def test_weighted_law_reaches_the_minimum_posture_energy(model, minimum, weighted_run):
    q, v, energies = weighted_run
    vi = model.indices.v_indices(UPPER_BODY_JOINTS)
    assert np.abs(v[vi]).max() < SETTLED_VELOCITY, v[vi]
    energy = posture_energy(model, q)
    print(f"weighted: E = {energy:.8f}, E* = {minimum.energy:.8f}, ratio {energy / minimum.energy:.10f}")
    assert abs(energy - minimum.energy) <= ENERGY_RTOL * minimum.energy, (energy, minimum.energy)
    # The same minimum, not another point of equal energy.
    qi = model.indices.q_indices(UPPER_BODY_JOINTS)
    np.testing.assert_allclose(q[qi], minimum.posture, atol=1e-3)
    # It got there from a posture energy of 0 by paying for the hand goal: the energy
    # rose, overshot and came back down to E*.
    assert energies[0] < 0.01 and energies.max() > (1 - ENERGY_RTOL) * minimum.energy


def test_weighted_law_without_derivative_terms_reaches_it_too(model, minimum):
    """docs/design.md section 4: dropping the U_r derivative terms ('weighted_static') has the same
    rest points; measured: the same E* (1e-8 after 4 s), settling a little slower."""
    q, v, _ = run_on_model(model, "weighted_static", 4.0)
    vi = model.indices.v_indices(UPPER_BODY_JOINTS)
    assert np.abs(v[vi]).max() < 10 * SETTLED_VELOCITY, v[vi]
    energy = posture_energy(model, q)
    print(f"weighted_static: E = {energy:.8f}, ratio {energy / minimum.energy:.10f}")
    assert abs(energy - minimum.energy) <= ENERGY_RTOL * minimum.energy


def test_projection_rest_points_equal_the_weighted_laws(model):
    """The identity of the module docstring, J*_p phi* S^T = M_p, at 20 random states,
    with the level recursion written out here from the result's operators."""
    rng = np.random.default_rng(3)
    control = WholeBodyControl(model, apply_torque_limits=False)
    S = np.zeros((len(UPPER_BODY_JOINTS), len(ACTUATED_JOINTS)))
    for i, j in enumerate(UPPER_BODY_JOINTS):
        S[i, ACTUATED_JOINTS.index(j)] = 1.0
    idx = model.indices
    for _ in range(20):
        joints = {j: rng.uniform(idx.joints[j].lower, idx.joints[j].upper) for j in UPPER_BODY_JOINTS}
        q = model.DefaultPositions(joints=joints)
        skill = paper_skills.kinesthetic_skill(posture_law="projection")
        r = control.Compute(q, np.zeros(model.nv), FLAT, skill)
        assert r.status.valid, r.status.fault
        dyn = r.dynamics
        phi, N = dyn.phi_star, np.eye(len(ACTUATED_JOINTS))
        for k, level in enumerate(skill.levels):
            Js = r.jacobians[k] @ dyn.UNbar @ N
            M = Js @ phi @ Js.T
            if k < len(skill.levels) - 1:
                w, V = np.linalg.eigh(M)
                keep = w > max(t.svd_threshold for t in level.tasks)
                Lam = (V[:, keep] / w[keep]) @ V[:, keep].T
                N = N - phi @ Js.T @ Lam @ Js
        np.testing.assert_allclose(r.jacobians[-1] @ dyn.UNbar, S, atol=1e-9)
        assert np.abs(Js @ phi @ S.T - M).max() <= 1e-9 * np.abs(M).max()


def test_projection_settles_at_the_minimum_too_when_stable(model, minimum):
    """What we measured instead of the issue's expected stall: with a Kv small enough
    for the 1 ms tick (2, a joint torque gain; see the module docstring), the plain
    projection settles at E* as well, as the identity above predicts."""
    q, v, _ = run_on_model(model, "projection", 6.0, kp=30.0, kd=2.0)
    vi = model.indices.v_indices(UPPER_BODY_JOINTS)
    assert np.abs(v[vi]).max() < SETTLED_VELOCITY, v[vi]
    energy = posture_energy(model, q)
    print(f"projection: E = {energy:.8f}, ratio {energy / minimum.energy:.12f}")
    assert abs(energy - minimum.energy) <= ENERGY_RTOL * minimum.energy
