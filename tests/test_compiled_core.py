"""The compiled core (backend "compiled") against the numpy reference (backend
"reference") on random states: the same torques to 1e-9 relative and the same status.

Where the problem itself is ill-conditioned, 1e-9 is more than either side can give:
an eigenvector of a level's Lambda*^-1 whose eigenvalue lies close to another (a
truncated direction at 1e-5 beside a null one at 1e-14, in a matrix of norm 600) is
known only to eps |M| / gap ~ 1e-8, and the level's torque with it. There the bound is
ten times the reference's own change when its input moves by a rounding-level 1e-14
rad (a third, perturbed reference run beside the two), capped at 1e-6; such states must
stay a small minority (asserted), so the relaxation cannot hide a systematic error.
Where rounding alone decides a discrete outcome (a motor's torque at its limit plus the
active set's tolerance, an eigenvalue at its threshold: the perturbed reference decides
differently), the compiled tick must equal one of the two sides; such states too must
be rare. A level's threshold is also set on both sides of one of its eigenvalues."""

import math

import numpy as np
import pytest

from dreamer_drake import _core
from dreamer_drake.benchmarks.controller import (
    FLAT, _states, _states_in_range, paper_skill, skill_with_levels, two_arm_urdf_text)
from dreamer_drake.controller import ControllerMemory, Level, Skill, WholeBodyControl
from dreamer_drake.controller.contact_force_level import ContactForceLevelConfig
from dreamer_drake.controller.joint_limit_guard import JointLimitGuardConfig
from dreamer_drake.controller.joint_limit_level import JointLimitLevelConfig
from dreamer_drake.controller.paper_skills import builtin_skills, posture_task
from dreamer_drake.controller.torque_limit_level import TorqueLimitLevelConfig
from dreamer_drake.controller.torque_limits import limit_by_priority
from dreamer_drake.dynamics import CalcConstrainedDynamics
from dreamer_drake.dynamics.constrained_dynamics import pinv_psd
from dreamer_drake.dynamics.hand_force_observer import HandForceObserverConfig
from dreamer_drake.model import ControlModel

RTOL = 1e-9
N_STATES = 200


@pytest.fixture(scope="module")
def model():
    return ControlModel()


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    scale = max(1.0, float(np.max(np.abs(b)))) if b.size else 1.0
    return float(np.max(np.abs(a - b))) / scale if b.size else 0.0


def _close(a, b, what, rtol=RTOL):
    err = _rel(a, b)
    assert err <= rtol, f"{what}: relative difference {err:.3g} (bound {rtol:.3g})"
    return err


def _same_status(a, b, rtol=RTOL):
    sa, sb = a.status, b.status
    assert (sa.valid, sa.fault) == (sb.valid, sb.fault)
    assert [(s.name, s.dim, s.rank, s.feasible) for s in sa.levels] == \
        [(s.name, s.dim, s.rank, s.feasible) for s in sb.levels]
    for x, y in zip(sa.levels, sb.levels):
        assert math.isclose(x.error_norm, y.error_norm, rel_tol=RTOL, abs_tol=1e-12)
        assert math.isclose(x.sigma_min, y.sigma_min, rel_tol=1e-7, abs_tol=1e-12)
        assert math.isclose(x.torque_scale, y.torque_scale, rel_tol=rtol, abs_tol=1e-12)
    for field in ("saturated", "clipped", "passes", "joint_limit_guard",
                  "joint_limits_saturated", "contact_bounds_held", "torque_limits_held",
                  "qp_stages", "qp_failed"):
        assert getattr(sa, field) == getattr(sb, field), field
    _close(np.nan_to_num(sa.wheel_slip, nan=7.0), np.nan_to_num(sb.wheel_slip, nan=7.0),
           "wheel slip")
    _close(np.nan_to_num(sa.wheel_loads, nan=7.0), np.nan_to_num(sb.wheel_loads, nan=7.0),
           "wheel loads", rtol)
    _close(sa.hand_force, sb.hand_force, "hand force", rtol)




def _decisions(result):
    """The discrete outcome of a tick: ranks, active sets, passes, QP stages."""
    st = result.status
    return (tuple(s.rank for s in st.levels), st.passes, st.joint_limits_saturated,
            st.contact_bounds_held, st.torque_limits_held, st.qp_stages, st.qp_failed,
            st.clipped, tuple(s.torque_scale < 1.0 for s in st.levels))


def _compare(model, skill, states, normals=FLAT, max_relaxed_fraction=0.1,
             max_threshold_fraction=0.05, **options):
    compiled = WholeBodyControl(model, backend="compiled", **options)
    reference = WholeBodyControl(model, backend="reference", **options)
    perturbed = WholeBodyControl(model, backend="reference", **options)
    mem_c, mem_r, mem_p = ControllerMemory(), ControllerMemory(), ControllerMemory()
    joints_q = np.arange(7, model.nq)  # not the base's quaternion and position
    rng = np.random.default_rng(0)
    relaxed = at_threshold = 0
    for k, (q, v) in enumerate(states):
        t = 1e-3 * k
        a = compiled.Compute(q, v, normals, skill, t, mem_c)
        b = reference.Compute(q, v, normals, skill, t, mem_r)
        q_p = q.copy()
        q_p[joints_q] += 1e-14 * rng.choice([-1.0, 1.0], size=joints_q.size)
        p = perturbed.Compute(q_p, v, normals, skill, t, mem_p)
        if _decisions(p) != _decisions(b):
            # Rounding alone decides a bound or a truncation here: the compiled tick
            # must be one of the two sides.
            at_threshold += 1
            side = b if _decisions(a) == _decisions(b) else p
            assert _decisions(a) == _decisions(side), f"state {k}: neither side"
            _close(a.tau, side.tau, f"tau at a threshold, state {k}", 1e-6)
            continue
        sensitivity = max(_rel(p.tau, b.tau),
                          max((_rel(x, y) for x, y in zip(p.level_torques, b.level_torques)),
                              default=0.0))
        rtol = max(RTOL, min(10 * sensitivity, 1e-6))
        relaxed += rtol > RTOL
        _close(a.tau, b.tau, f"tau, state {k}", rtol)
        _same_status(a, b, rtol)
        for x, y in zip(a.level_torques, b.level_torques):
            _close(x, y, f"a level's torque, state {k}", rtol)
    assert relaxed <= max(2, max_relaxed_fraction * len(states)), \
        f"{relaxed} of {len(states)} states ill-conditioned: too many to be the exception"
    assert at_threshold <= max(2, max_threshold_fraction * len(states)), \
        f"{at_threshold} of {len(states)} states at a threshold: too many to be rounding"


def _random_states(model, n, seed):
    return _states(model, n, seed=seed)


def test_paper_skill(model):
    _compare(model, paper_skill(), _random_states(model, N_STATES, 0))


@pytest.mark.parametrize("levels", range(1, 7))
def test_one_to_six_levels(model, levels):
    _compare(model, skill_with_levels(levels), _random_states(model, N_STATES // 4, levels))


@pytest.mark.parametrize("name", sorted(builtin_skills()))
def test_builtin_skills(model, name):
    _compare(model, builtin_skills()[name], _random_states(model, N_STATES // 4, 10))


@pytest.mark.parametrize("law", ["weighted", "weighted_static", "projection"])
def test_posture_laws(model, law):
    skill = paper_skill()
    skill.posture_law = law
    _compare(model, skill, _random_states(model, N_STATES // 2, 20))


def test_26_dof_model():
    model26 = ControlModel(urdf_text=two_arm_urdf_text())
    _compare(model26, paper_skill(), _states(model26, N_STATES // 4, seed=3))


@pytest.mark.parametrize("option", [
    dict(joint_limits=JointLimitLevelConfig(enabled=True)),
    dict(contact_forces=ContactForceLevelConfig(enabled=True, min_normal_force=50.0,
                                                friction=0.6)),
    dict(torque_limits=TorqueLimitLevelConfig(enabled=True)),
    dict(joint_limit_guard=JointLimitGuardConfig(enabled=True)),
    dict(hand_force_observer=HandForceObserverConfig(enabled=True)),
    dict(apply_torque_limits=False),
], ids=["joint_limits", "contact_forces", "torque_limits", "guard", "observer",
        "no_limiter"])
def test_bound_options(model, option):
    # The torque-limit level on joints anywhere in their range holds 10-12 motors at
    # once; its active set's tolerance test is then decided by rounding (the perturbed
    # reference decides otherwise) in ~9 % of these states.
    fraction = 0.15 if "torque_limits" in option else 0.05
    _compare(model, paper_skill(), _states_in_range(model, N_STATES // 2, seed=4),
             max_threshold_fraction=fraction, **option)


def test_wheel_row_off(model):
    """With a wheel's rows off the posture level has three null directions of rounding
    size (eigenvalues ~1e-14) in every state: their eigenvectors are arbitrary on both
    sides, so every state may take the conditioning bound (still at most 1e-6)."""
    skill = paper_skill()
    skill.inactive_constraints = ("wheel_1_normal", "wheel_1_rolling")
    _compare(model, skill, _random_states(model, N_STATES // 4, 5), max_relaxed_fraction=1.0)


def test_tilted_normals(model):
    rng = np.random.default_rng(6)
    n = np.array([0.0, -math.sin(0.28), math.cos(0.28)])
    normals = np.concatenate([n, n, n + rng.normal(scale=0.02, size=3)])
    _compare(model, paper_skill(), _random_states(model, N_STATES // 4, 6), normals=normals)


def test_level_at_its_threshold(model):
    """A posture threshold just over and just under an eigenvalue of its Lambda*^-1:
    both backends truncate the same direction on each side."""
    q, v = _states(model, 1, seed=7)[0]
    probe = WholeBodyControl(model, backend="reference")
    r = probe.Compute(q, v, FLAT, paper_skill(), 0.0, ControllerMemory())
    dyn = r.dynamics
    # The posture level's eigenvalues, from the reference's own operators.
    N = np.eye(12)
    for J in r.jacobians[:-1]:
        Js = J @ dyn.UNbar @ N
        Lam, _ = pinv_psd(Js @ dyn.phi_star @ Js.T)
        N = N - dyn.phi_star @ Js.T @ Lam @ Js
    Jp = r.jacobians[-1] @ dyn.UNbar @ N
    s = np.sort(np.linalg.eigvalsh(Jp @ dyn.phi_star @ Jp.T))[::-1]
    target = s[3]
    taus = []
    for factor in (1.0 - 1e-6, 1.0 + 1e-6):
        skill = paper_skill()
        skill.levels[-1].tasks[0].SetParameter("svd_threshold", target * factor)
        a = WholeBodyControl(model, backend="compiled").Compute(
            q, v, FLAT, skill, 0.0, ControllerMemory())
        b = WholeBodyControl(model, backend="reference").Compute(
            q, v, FLAT, skill, 0.0, ControllerMemory())
        _close(a.tau, b.tau, f"tau at threshold x{factor}")
        _same_status(a, b)
        taus.append(a.tau)
        assert a.status.levels[-1].rank == (4 if factor < 1 else 3)


def test_non_finite_and_malformed_input(model):
    q, v = _states(model, 1, seed=8)[0]
    skill = paper_skill()
    cases = [(np.full_like(q, np.nan), v, FLAT), (q, np.r_[v[:-1], np.inf], FLAT),
             (q, v, np.r_[FLAT[:-1], np.nan]), (q[:-1], v, FLAT), (q, v, np.zeros(9))]
    for qq, vv, nn in cases:
        a = WholeBodyControl(model, backend="compiled").Compute(qq, vv, nn, skill, 0.0)
        b = WholeBodyControl(model, backend="reference").Compute(qq, vv, nn, skill, 0.0)
        assert not a.status.valid and a.status.fault == b.status.fault
        assert np.all(np.isfinite(a.tau))
        _close(a.tau, b.tau, "safe torque")


def test_mass_matrix_not_positive_definite(model):
    """The compiled operators refuse an indefinite mass matrix as the reference does."""
    A = -np.eye(model.nv)
    with pytest.raises(np.linalg.LinAlgError):
        _core_dynamics(model, A)


def _core_dynamics(model, A):
    from dreamer_drake.dynamics.constrained_dynamics import _compiled
    return _compiled(A, np.zeros(model.nv), np.zeros(model.nv), model.U,
                     np.zeros((0, model.nv)), np.zeros(0))


def test_constrained_dynamics_rank_deficient(model):
    """J_c with a repeated row and a zero row: the same pseudo-inverses, ranks and
    operators on both backends, over random states."""
    from dreamer_drake.constraints import MakeDreamerConstraints
    constraints = MakeDreamerConstraints(model)
    rng = np.random.default_rng(9)
    for q, v in _states(model, N_STATES // 4, seed=9):
        model.SetState(q, v)
        rows = constraints.Calc(model.context, FLAT)
        J = np.vstack([rows.J, rows.J[2], np.zeros(model.nv)])
        Jdv = np.concatenate([rows.Jdot_v, rows.Jdot_v[2:3], [0.0]])
        if rng.uniform() < 0.5:
            J, Jdv = J[1:], Jdv[1:]
        a = CalcConstrainedDynamics(model.plant, model.context, model.U, J, Jdv, "compiled")
        b = CalcConstrainedDynamics(model.plant, model.context, model.U, J, Jdv, "reference")
        assert a.constraint_rank == b.constraint_rank < J.shape[0]
        assert a.phi_star_rank == b.phi_star_rank
        for name in ("A_inv", "Lambda_c", "Jbar_c", "N_c", "phi_star", "phi_star_pinv",
                     "UNbar", "qdd0"):
            _close(getattr(a, name), getattr(b, name), name)
        La, la = a.constraint_force_map
        Lb, lb = b.constraint_force_map
        _close(La, Lb, "L")
        _close(la, lb, "l0")


def test_torque_limiter_random(model):
    """The compiled priority limiter against the reference on random level torques,
    many of them over the limits."""
    rng = np.random.default_rng(10)
    limits = model.indices.effort_limits
    for _ in range(N_STATES * 5):
        n = int(rng.integers(0, 6))
        levels = [rng.normal(scale=rng.uniform(1, 200), size=12) for _ in range(n)]
        ta, aa, ca = _core.limit_by_priority(levels, limits)
        tb, ab, cb = limit_by_priority(levels, limits)
        _close(ta, tb, "tau")
        _close(aa, ab, "alphas")
        assert ca == cb


def test_unknown_backend(model):
    with pytest.raises(ValueError, match="backend 'fast' unknown"):
        WholeBodyControl(model, backend="fast")


def test_com_rows_from_momentum(model):
    """J_com and J̇_com v read off M(q) and C(q, v) v equal Drake's CoM functions."""
    from pydrake.multibody.tree import JacobianWrtVariable
    from dreamer_drake.tasks.com_task import com_rows_from_momentum
    plant, ctx, W = model.plant, model.context, model.world_frame
    kV = JacobianWrtVariable.kV
    for q, v in _states(model, N_STATES // 4, seed=11):
        model.SetState(q, v)
        J, bias = com_rows_from_momentum(model, plant.CalcMassMatrix(ctx),
                                         plant.CalcBiasTerm(ctx))
        J_drake = plant.CalcJacobianCenterOfMassTranslationalVelocity(
            ctx, [model.model_instance], kV, W, W)[:2]
        bias_drake = plant.CalcBiasCenterOfMassTranslationalAcceleration(
            ctx, [model.model_instance], kV, W, W)[:2]
        _close(J, J_drake, "J_com")
        assert np.max(np.abs(bias - bias_drake)) <= 1e-12 * max(1.0, np.max(np.abs(bias_drake)))


@pytest.mark.parametrize("base, upper, slip", [(False, True, 0.5), (True, False, 0.5),
                                               (False, False, 0.0), (True, True, 0.0)])
def test_motor_switches_and_traction(model, base, upper, slip):
    skill = paper_skill()
    skill.base_enabled, skill.upper_body_enabled = base, upper
    _compare(model, skill, _random_states(model, N_STATES // 8, 12), slip_damping=slip)


@pytest.mark.parametrize("backend", ["compiled", "reference"])
def test_scenario_selects_the_backend(model, backend):
    """A scenario's `backend` reaches both the controller and the estimator."""
    from dreamer_drake.scenario.run import make_controller, make_skills
    from dreamer_drake.scenario.scenario import Scenario
    scenario = Scenario(backend=backend)
    system = make_controller(scenario, model, make_skills(scenario))
    assert system.controller.control.backend == backend
    assert system.estimator.core.backend == backend
