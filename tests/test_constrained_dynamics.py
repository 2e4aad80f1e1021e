"""Constrained dynamics (docs/design.md section 4) on the control model, and a cross-check
against Drake's own contact solution on the simulated plant (rollers, SAP, 1 ms)."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from dreamer_drake.constraints import MakeDreamerConstraints
from dreamer_drake.dynamics import CalcConstrainedDynamics
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import (
    ENCODER_JOINTS, UPPER_BODY_JOINTS, WHEEL_JOINTS)
from dreamer_drake.model.simulated_plant import AddSimulatedDreamer

FLAT = np.tile([0.0, 0.0, 1.0], (3, 1))
SLOPE = math.radians(16.0)


def tilted(azimuth, angle=SLOPE):
    return np.array([math.sin(angle) * math.cos(azimuth),
                     math.sin(angle) * math.sin(azimuth), math.cos(angle)])


TERRAINS = {
    "flat": FLAT,
    "slope16": np.tile(tilted(math.pi), (3, 1)),
    "per_wheel": np.array([tilted(0.3), tilted(2.5), tilted(-1.9, math.radians(8.0))]),
}


@pytest.fixture(scope="module")
def model():
    return ControlModel()


def random_state(model, rng, tilt=0.25):
    plant = model.plant
    q = model.DefaultPositions()
    for j in model.indices.joints.values():
        lo, hi = (j.lower, j.upper) if np.isfinite(j.lower) else (-math.pi, math.pi)
        q[j.q] = rng.uniform(lo, hi)
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    rpy = RollPitchYaw(rng.uniform(-tilt, tilt), rng.uniform(-tilt, tilt),
                       rng.uniform(-math.pi, math.pi))
    plant.SetFreeBodyPose(ctx, model.base_body, RigidTransform(rpy, rng.uniform(-1, 1, 3)))
    return plant.GetPositions(ctx), rng.uniform(-1, 1, model.nv)


def operators(model, q, v, normals, cset, rows=None):
    ctx = model.plant.CreateDefaultContext()
    model.plant.SetPositions(ctx, q)
    model.plant.SetVelocities(ctx, v)
    st = cset.Calc(ctx, normals)
    J, Jdv = st.J, st.Jdot_v
    if rows is not None:
        J, Jdv = J[rows], Jdv[rows]
    return CalcConstrainedDynamics(model.plant, ctx, model.U, J, Jdv), J, Jdv


def random_torques(model, rng):
    # Anywhere inside the motors' effort limits: accelerations up to ~1e4 rad/s^2 on
    # the light wrist, the hardest case for round-off.
    return rng.uniform(-1, 1, 12) * model.indices.effort_limits


# Residual tolerances. The operators are built from a Cholesky inverse of A
# (condition number ~1e5) and an eigen-pseudo-inverse of J A^-1 J^T; the residuals
# measured are ~3e-13 in J qdd + J̇v (with |qdd| up to 6e3) and ~1e-11 N m in the
# equation of motion (forces up to 1e3 N). 1e-8 (the figure) leaves >1e4 margin
# for round-off, while any algebraic error (a missing term) is O(1) or larger.
TOL_ACC = 1e-8  # m/s^2 or rad/s^2
TOL_FORCE = 1e-8  # relative to the largest generalized force in the balance


def check_consistent(model, dyn, J, Jdv, tau):
    qdd = dyn.Accelerations(tau)
    lam = dyn.ConstraintForces(tau)
    assert np.all(np.isfinite(qdd)) and np.all(np.isfinite(lam))
    # Constraint: J qdd + J̇ v = 0.
    assert np.max(np.abs(J @ qdd + Jdv), initial=0.0) <= TOL_ACC
    # Equation of motion: A qdd + b + g + J^T lambda = U^T tau.
    terms = [dyn.A @ qdd, dyn.b, dyn.g, J.T @ lam, model.U.T @ tau]
    scale = max(np.max(np.abs(t)) for t in terms)
    residual = terms[0] + terms[1] + terms[2] + terms[3] - terms[4]
    assert np.max(np.abs(residual)) <= TOL_FORCE * scale, np.max(np.abs(residual)) / scale
    return qdd, lam


@pytest.mark.parametrize("terrain", list(TERRAINS))
def test_accelerations_satisfy_constraints_and_dynamics(model, terrain):
    cset = MakeDreamerConstraints(model)
    rng = np.random.default_rng(20)
    for _ in range(6):
        q, v = random_state(model, rng)
        dyn, J, Jdv = operators(model, q, v, TERRAINS[terrain], cset)
        assert J.shape == (7, 19) and dyn.constraint_rank == 7 and dyn.phi_star_rank == 12
        for _ in range(3):
            tau = random_torques(model, rng)
            qdd, lam = check_consistent(model, dyn, J, Jdv, tau)
            # Independent solution of the same problem: the KKT system
            # [A J^T; J 0] [qdd; lambda] = [U^T tau - b - g; -J̇v] (full-rank J).
            n, k = model.nv, J.shape[0]
            K = np.block([[dyn.A, J.T], [J, np.zeros((k, k))]])
            rhs = np.concatenate([model.U.T @ tau - dyn.b - dyn.g, -Jdv])
            sol = np.linalg.solve(K, rhs)
            # Both solve the same well-posed system: agreement to round-off of the
            # KKT condition number (~1e7), 1e-7 relative.
            np.testing.assert_allclose(qdd, sol[:n], rtol=0,
                                       atol=1e-7 * max(1.0, np.max(np.abs(sol[:n]))))
            np.testing.assert_allclose(lam, sol[n:], rtol=0,
                                       atol=1e-7 * max(1.0, np.max(np.abs(sol[n:]))))


def test_operator_identities(model):
    cset = MakeDreamerConstraints(model)
    rng = np.random.default_rng(21)
    q, v = random_state(model, rng)
    dyn, J, _ = operators(model, q, v, TERRAINS["per_wheel"], cset)
    scale = np.max(np.abs(dyn.N_c))
    # N_c is a projector that annihilates J (J N_c = 0) and is A^-1-consistent.
    np.testing.assert_allclose(dyn.N_c @ dyn.N_c, dyn.N_c, atol=1e-9 * scale)
    np.testing.assert_allclose(J @ dyn.N_c, 0, atol=1e-9 * np.max(np.abs(J)))
    np.testing.assert_allclose(dyn.N_c @ dyn.A_inv, dyn.A_inv @ dyn.N_c.T,
                               atol=1e-9 * np.max(np.abs(dyn.A_inv)))
    # phi* symmetric PSD, UNbar phi* = A^-1 N_c^T U^T.
    assert np.min(np.linalg.eigvalsh(dyn.phi_star)) > -1e-12 * np.max(np.abs(dyn.phi_star))
    np.testing.assert_allclose(dyn.UNbar @ dyn.phi_star, dyn.A_inv @ dyn.N_c.T @ model.U.T,
                               atol=1e-9 * np.max(np.abs(dyn.UNbar @ dyn.phi_star)))
    # Drift: qdd0 is the acceleration at tau = 0.
    np.testing.assert_allclose(dyn.Accelerations(np.zeros(12)), dyn.qdd0, atol=0)


def test_one_wheel_switched_off(model):
    """Wheel 1 loses contact: J_c has 5 rows; everything stays finite and consistent
    and the free wheel's rows are no longer enforced."""
    cset = MakeDreamerConstraints(model)
    cset.SetActive("wheel_1_rolling", False)
    cset.SetActive("wheel_1_normal", False)
    full = MakeDreamerConstraints(model)
    rng = np.random.default_rng(22)
    for terrain in TERRAINS.values():
        q, v = random_state(model, rng)
        dyn, J, Jdv = operators(model, q, v, terrain, cset)
        assert J.shape == (5, 19) and dyn.constraint_rank == 5
        assert dyn.phi_star_rank == 12  # still 12 motors' worth of control
        _, J7, Jdv7 = operators(model, q, v, terrain, full)
        dropped = [full.names.index("wheel_1_rolling"), full.names.index("wheel_1_normal")]
        for _ in range(3):
            tau = random_torques(model, rng)
            qdd, _ = check_consistent(model, dyn, J, Jdv, tau)
            # The switched-off rows are now free: generically violated at O(1).
            assert np.max(np.abs(J7[dropped] @ qdd + Jdv7[dropped])) > 1e-3


def test_rank_deficient_duplicated_rows(model):
    """Duplicated rows (J_c of rank 7 with 9 rows): same accelerations and the same
    constraint force J^T lambda as the 7 independent rows."""
    cset = MakeDreamerConstraints(model)
    rng = np.random.default_rng(23)
    for terrain in TERRAINS.values():
        q, v = random_state(model, rng)
        rows = [0, 1, 2, 3, 4, 5, 6, 2, 5]  # wheel_1_rolling and wheel_1_normal twice
        dyn9, J9, Jdv9 = operators(model, q, v, terrain, cset, rows)
        dyn7, J7, Jdv7 = operators(model, q, v, terrain, cset)
        assert J9.shape == (9, 19) and dyn9.constraint_rank == 7
        for _ in range(3):
            tau = random_torques(model, rng)
            qdd9, lam9 = check_consistent(model, dyn9, J9, Jdv9, tau)
            qdd7, lam7 = check_consistent(model, dyn7, J7, Jdv7, tau)
            scale = max(1.0, np.max(np.abs(qdd7)))
            # The pseudo-inverse drops one eigenvalue pair of J A^-1 J^T; what is left
            # is the same well-conditioned problem: 1e-8 relative.
            np.testing.assert_allclose(qdd9, qdd7, atol=1e-8 * scale)
            f7 = J7.T @ lam7
            np.testing.assert_allclose(J9.T @ lam9, f7, atol=1e-8 * np.max(np.abs(f7)))
            # Minimum-norm multipliers split the load equally between duplicates.
            assert lam9[2] == pytest.approx(lam9[7], rel=1e-6, abs=1e-9)


def test_dependent_wheel_rows(model):
    """A wheel with its rows duplicated with a different scale (e.g. two estimators
    reporting one contact), plus one wheel off: rank 4 out of 6 rows, still consistent."""
    cset = MakeDreamerConstraints(model)
    rng = np.random.default_rng(24)
    q, v = random_state(model, rng)
    dyn7, J7, Jdv7 = operators(model, q, v, FLAT, cset)
    keep = [0, 1, 3, 4, 6]  # wheel 1 off
    J = np.vstack([J7[keep], 2.0 * J7[[1]]])
    Jdv = np.concatenate([Jdv7[keep], 2.0 * Jdv7[[1]]])
    ctx = model.plant.CreateDefaultContext()
    model.plant.SetPositions(ctx, q)
    model.plant.SetVelocities(ctx, v)
    dyn = CalcConstrainedDynamics(model.plant, ctx, model.U, J, Jdv)
    assert dyn.constraint_rank == 5
    check_consistent(model, dyn, J, Jdv, random_torques(model, rng))


# ---------------------------------------------------------------------------------
# Cross-check against Drake's contact solution.

def sim_to_control(sim, plant, pc, model):
    """Control-model (q, v) of the simulated robot (rollers dropped)."""
    qs, vs = plant.GetPositions(pc), plant.GetVelocities(pc)
    s, c = sim.indices, model.indices
    q, v = model.DefaultPositions(), np.zeros(model.nv)
    q[c.base_q], v[c.base_v] = qs[s.base_q], vs[s.base_v]
    q[c.q_indices(ENCODER_JOINTS)] = qs[s.q_indices(ENCODER_JOINTS)]
    v[c.v_indices(ENCODER_JOINTS)] = vs[s.v_indices(ENCODER_JOINTS)]
    return q, v


# Posture of the cross-check: leaning forward, waist turned, arm raised and bent, so
# that gravity, the wire and every coupling term matter.
POSE = {"waist_yaw": 0.3, "hip_pitch": 0.15, "right_j0": 0.4, "right_j1": 0.3,
        "right_j2": 0.2, "right_j3": 1.4, "right_j4": 0.3, "right_j5": 0.2,
        "right_j6": -0.1}
# The torque step is measured MEASURE_S after it is applied, by central differences of
# v over 2 ms. At 1 ms the simulated accelerations differ from the rigid model by
# 6-16 % (printed below): the compliant roller contacts (2e5 N/m) need a few ms before
# the normal forces carry the new load (the rigid model changes lambda instantly); the
# difference decays with a ~3 ms time constant and is < 1 % from 10 ms on. After
# ~40 ms the wheels start rolling over roller-to-roller bumps and the state drifts.
MEASURE_S = 0.015
# Tolerance 3 % of the upper-body acceleration norm (and 5 % of it per joint).
# Measured 0.2-0.7 % at 15 ms. What remains is genuine model difference: the 18
# rollers' spin inertia (absent in the control model, ~1e-3 of the wheel inertia),
# the residual contact transient (e^-5 ~ 0.7 %), friction regularization (slip
# ~1e-4 m/s), the coupler constraint's regularization, and O(h) time discretization.
# 3 % catches a wrong constrained model (a wrong N_c or Lambda_c, gravity with the
# wrong sign, torques on the wrong joints all shift these accelerations by >10 %).
# The velocity terms (b, J̇v) are ~0 near rest; the model-only tests above cover them.
TOL_XCHECK = 0.03


@pytest.fixture(scope="module")
def settled_sim(model):
    """The simulated robot standing on flat ground after 0.4 s with every joint held
    (Joint.Lock; the thorax follows the locked hip through the wire), then released
    under the model's holding torques for 50 ms."""
    builder = DiagramBuilder()
    sim = AddSimulatedDreamer(builder)
    plant = sim.plant
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    plant.SetPositions(pc, sim.StandingPositions(joints=POSE))
    u_port = plant.get_actuation_input_port(sim.model_instance)
    u_port.FixValue(pc, np.zeros(12))
    held = [plant.GetJointByName(n, sim.model_instance)
            for n in ENCODER_JOINTS if n != "thorax_pitch"]
    for j in held:
        j.Lock(pc)
    simulator = Simulator(diagram, ctx)
    simulator.AdvanceTo(0.4)
    for j in held:
        j.Unlock(pc)
    # Holding torques: the 12 motor torques for which the model's constrained
    # acceleration is zero (12 motors, 12 constrained DoF: a square solve).
    cset = MakeDreamerConstraints(model)
    q, v = sim_to_control(sim, plant, pc, model)
    dyn, _, _ = operators(model, q, v, FLAT, cset)
    G = dyn.UNbar @ dyn.phi_star
    tau_hold = -np.linalg.lstsq(G, dyn.qdd0, rcond=None)[0]
    # Exact at v = 0; the settled state's residual speeds (~5e-3) leave a J̇v term
    # of ~1e-5 outside the reachable accelerations.
    assert np.max(np.abs(dyn.Accelerations(tau_hold))) < 1e-4
    u_port.FixValue(pc, sim.indices.motor_torques_to_plant_u(tau_hold))
    simulator.AdvanceTo(0.45)
    return sim, diagram, ctx, tau_hold, cset


def test_holding_torques_hold_the_simulated_robot(model, settled_sim):
    """Statics cross-check: the model's holding torques keep the simulated robot still
    (gravity, wire and contact forces as the model has them)."""
    sim, diagram, ctx, tau_hold, _ = settled_sim
    _, v = sim_to_control(sim, sim.plant, sim.plant.GetMyContextFromRoot(ctx), model)
    # Without the hip's ~40 N m of the holding torques the robot reaches 1.2 rad/s
    # within these 50 ms; held, all 19 speeds stay below 0.02 rad/s (measured 0.005,
    # the settle's residual rocking on the compliant contacts).
    assert np.max(np.abs(v)) < 0.02, v


def test_upper_body_accelerations_match_simulation(model, settled_sim):
    sim, diagram, ctx0, tau_hold, cset = settled_sim
    plant, idx = sim.plant, sim.indices
    ub = model.indices.v_indices(UPPER_BODY_JOINTS)
    rng = np.random.default_rng(25)
    dyn0, _, _ = operators(model, *sim_to_control(sim, plant, plant.GetMyContextFromRoot(ctx0),
                                                   model), FLAT, cset)
    inertia = np.diag(dyn0.A)[model.indices.actuated_v]
    errors, early = [], []
    for trial in range(4):
        # Torque steps sized for O(3) rad/s^2 per joint (A_ii * 3), all 12 motors.
        tau = tau_hold + rng.uniform(-1, 1, 12) * inertia * 3.0
        ctx = ctx0.Clone()
        pc = plant.GetMyMutableContextFromRoot(ctx)
        plant.get_actuation_input_port(sim.model_instance).FixValue(
            pc, idx.motor_torques_to_plant_u(tau))
        simulator = Simulator(diagram, ctx)
        t0 = ctx.get_time()
        v_prev = sim_to_control(sim, plant, pc, model)[1]
        simulator.AdvanceTo(t0 + 0.001)
        q1, v1 = sim_to_control(sim, plant, pc, model)
        a1 = (v1 - v_prev) / 0.001
        pred1 = operators(model, q1, v1, FLAT, cset)[0].Accelerations(tau)
        early.append(np.linalg.norm(a1[ub] - pred1[ub]) / np.linalg.norm(pred1[ub]))
        simulator.AdvanceTo(t0 + MEASURE_S - 0.001)
        va = sim_to_control(sim, plant, pc, model)[1]
        simulator.AdvanceTo(t0 + MEASURE_S)
        q, v = sim_to_control(sim, plant, pc, model)
        simulator.AdvanceTo(t0 + MEASURE_S + 0.001)
        vb = sim_to_control(sim, plant, pc, model)[1]
        a_sim = (vb - va) / 0.002
        pred = operators(model, q, v, FLAT, cset)[0].Accelerations(tau)
        e = a_sim[ub] - pred[ub]
        norm = np.linalg.norm(pred[ub])
        assert norm > 1.0  # the step really accelerates the upper body
        errors.append(np.linalg.norm(e) / norm)
        assert np.linalg.norm(e) <= TOL_XCHECK * norm, (trial, a_sim[ub], pred[ub])
        assert np.max(np.abs(e)) <= 0.05 * norm, (trial, a_sim[ub], pred[ub])
    print(f"\nupper-body acceleration error vs the rigid model: at 1 ms "
          f"{np.round(early, 3)}, at {MEASURE_S * 1e3:.0f} ms {np.round(errors, 4)}")
