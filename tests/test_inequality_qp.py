"""The bounds as inequalities (controller/inequality_qp.py): a lexicographic QP on the
hierarchy's torque.

Checked independently of the controller's operators: the wheel loads and the joints'
accelerations from the KKT solve of Drake's dynamics (test_priority.kkt_accelerations,
test_contact_force_level.wheel_loads, itself checked against Newton's law); the
priority against SciPy's trust-constr on maps built from that solve by finite differences
(all of them affine in the torque, so differences of unit steps are exact).
"""

import numpy as np
import pytest
import scipy.optimize

from dreamer_drake.controller import WholeBodyControl
from dreamer_drake.controller.inequality_qp import InequalityQpConfig
from dreamer_drake.controller.joint_limit_level import JointLimitLevel, JointLimitLevelConfig
from dreamer_drake.controller.paper_skills import nominal_posture
from dreamer_drake.model import ControlModel
from dreamer_drake.scenario.scenario import Scenario, apply_overrides
from test_contact_force_level import states_with_a_light_wheel, wheel_loads
from test_priority import FLAT, kinesthetic, kkt_accelerations, random_states

LOAD = 50.0  # N, the least load the tests ask for


@pytest.fixture(scope="module")
def model():
    return ControlModel()


@pytest.fixture(scope="module")
def light(model):
    """Six random states; the plain hierarchy leaves the lightest wheel at -607 to
    +165 N and drives motors up to 4x past their limits."""
    return states_with_a_light_wheel(model)


def qp_control(model, **kw):
    return WholeBodyControl(model, inequality_qp=InequalityQpConfig(
        enabled=True, min_normal_force=kw.pop("min_normal_force", LOAD), **kw))


def affine_maps(model, q, v, result):
    """From the independent solve, by unit steps of each motor torque: the wheel loads
    N(tau) = N_L tau + N_0, the joints' accelerations qdd(tau) = Q tau + Q_0 and each
    level's task accelerations D_k tau + c_k."""
    nu = len(result.tau)
    base_N, _, base_qdd, _ = wheel_loads(model, q, v, np.zeros(nu))
    N_L, Q = np.zeros((3, nu)), np.zeros((model.nv, nu))
    for i in range(nu):
        e = np.zeros(nu)
        e[i] = 1.0
        N_i, _, qdd_i, _ = wheel_loads(model, q, v, e)
        N_L[:, i], Q[:, i] = N_i - base_N, qdd_i - base_qdd
    D = [J @ Q for J in result.jacobians]
    return N_L, base_N, Q, base_qdd, D


def joint_bounds(model, q, v):
    jl = JointLimitLevel(model, JointLimitLevelConfig(enabled=True))
    return jl.v_idx, jl.Bounds(q, v)


def test_a_tick_within_every_bound_is_unchanged(model):
    """Near the nominal posture, slow: the hierarchy's torque is within the limits,
    the wheels press and no joint approaches a limit; the QP is not run."""
    plain = WholeBodyControl(model)
    control = qp_control(model)
    unchanged = 0
    for q, v in random_states(model, np.random.default_rng(77), 8,
                              around=nominal_posture(), spread=0.2, vscale=0.1):
        r0 = plain.Compute(q, v, FLAT, kinesthetic())
        loads = wheel_loads(model, q, v, r0.tau)[0]
        if r0.status.saturated or loads.min() < LOAD + 1.0:
            continue
        r = control.Compute(q, v, FLAT, kinesthetic())
        assert r.status.qp_stages == 0
        np.testing.assert_array_equal(r.tau, r0.tau)
        unchanged += 1
    assert unchanged >= 4


def test_the_torque_meets_every_bound(model, light):
    for q, v, tau_plain, loads in light:
        r = qp_control(model).Compute(q, v, FLAT, kinesthetic())
        assert r.status.valid and not r.status.qp_failed, r.status
        assert r.status.qp_stages == 1 + len(r.jacobians)
        assert r.status.qp_violation < 1e-4
        limits = model.indices.effort_limits
        assert np.all(np.abs(r.tau) <= limits)
        new_loads, _, qdd, _ = wheel_loads(model, q, v, r.tau)
        assert np.all(new_loads >= LOAD - 1e-3), new_loads
        # The loads the status reports (the controller's own operators) are the
        # independent solve's for the torque sent.
        np.testing.assert_allclose(r.status.wheel_loads, new_loads, rtol=1e-6, atol=1e-4)
        for name in r.status.contact_bounds_held:
            wheel = int(name.split(".")[0][-1])
            assert new_loads[wheel] == pytest.approx(LOAD, abs=1e-2)
        v_idx, (lo, hi) = joint_bounds(model, q, v)
        a = qdd[v_idx]
        assert np.all(a <= hi + 1e-3) and np.all(a >= lo - 1e-3)
        # What the torque limiter sums (stage 0 first, then the levels' increments)
        # is the torque sent.
        total = r.saturation_torque + sum(r.level_torques)
        np.testing.assert_allclose(total, r.tau, atol=1e-9)


def test_the_levels_above_are_as_near_as_the_bounds_allow(model, light):
    """Level 1, and then level 2 with level 1 kept at its optimum: the QP's residual
    against what the hierarchy gave the level is trust-constr's on the independent maps, or
    smaller (the start: the hierarchy's torque clipped to the limits)."""
    lim = model.indices.effort_limits
    for q, v, tau_plain, loads in light[:4]:
        control = qp_control(model)
        r = control.Compute(q, v, FLAT, kinesthetic())
        tau_h = WholeBodyControl(model, apply_torque_limits=False).Compute(
            q, v, FLAT, kinesthetic()).tau
        N_L, N_0, Q, Q_0, D = affine_maps(model, q, v, r)
        v_idx, (lo, hi) = joint_bounds(model, q, v)
        # In x = tau / limit (the motors' box is [-1, 1]), every bound linear.
        S = np.diag(lim)
        rows = [N_L @ S, Q[v_idx] @ S]
        lows = [np.full(3, LOAD) - N_0, lo - Q_0[v_idx]]
        highs = [np.full(3, np.inf), hi - Q_0[v_idx]]
        x_qp = r.tau / lim
        for k in (0, 1):
            def residual(x, k=k):
                e = D[k] @ (S @ x - tau_h)
                return float(e @ e)

            def gradient(x, k=k):
                return 2.0 * S @ D[k].T @ (D[k] @ (S @ x - tau_h))

            def hessian(x, k=k):
                return 2.0 * S @ D[k].T @ D[k] @ S

            A, a_lo, a_hi = list(rows), list(lows), list(highs)
            if k == 1:  # level 1 kept where the QP put it
                A.append(D[0] @ S)
                a_lo.append(D[0] @ r.tau - 1e-9)
                a_hi.append(D[0] @ r.tau + 1e-9)
            best = scipy.optimize.minimize(
                residual, np.clip(tau_h / lim, -1, 1), jac=gradient, hess=hessian,
                method="trust-constr",
                bounds=scipy.optimize.Bounds(-np.ones(len(lim)), np.ones(len(lim))),
                constraints=[scipy.optimize.LinearConstraint(
                    np.vstack(A), np.concatenate(a_lo), np.concatenate(a_hi))],
                options={"maxiter": 3000, "gtol": 1e-12, "xtol": 1e-12})
            violation = best.constr_violation
            assert violation < 1e-6, (k, violation)
            assert residual(x_qp) <= best.fun * (1 + 1e-3) + 1e-6, \
                (k, residual(x_qp), best.fun)


def test_bounds_the_motors_cannot_hold_are_violated_least(model, light):
    """A least load of 2000 N (the robot weighs 690 N): the motors' limits hold, the
    violation is reported, the torque is finite, and the lightest wheel presses at
    least as much as under the hierarchy's torque clipped to the limits."""
    lim = model.indices.effort_limits
    for q, v, tau_plain, loads in light[:3]:
        r = qp_control(model, min_normal_force=2000.0).Compute(q, v, FLAT, kinesthetic())
        assert r.status.valid and not r.status.qp_failed
        assert np.all(np.isfinite(r.tau)) and np.all(np.abs(r.tau) <= lim)
        assert r.status.qp_violation > 1.0
        clipped = wheel_loads(model, q, v, np.clip(tau_plain, -lim, lim))[0]
        assert wheel_loads(model, q, v, r.tau)[0].min() >= clipped.min() - 1e-3


def test_the_friction_cone_holds(model, light):
    mu = 0.3
    for q, v, tau_plain, loads in light[:3]:
        r = qp_control(model, friction=mu).Compute(q, v, FLAT, kinesthetic())
        assert r.status.qp_violation < 1e-4
        new_loads, lam, _, rows = wheel_loads(model, q, v, r.tau)
        traction = np.array([-lam[rows.names.index(f"wheel_{i}_rolling")] for i in range(3)])
        assert np.all(np.abs(traction) <= mu * new_loads + 1e-3)


def test_config_errors_name_the_field():
    for field, value in [("min_normal_force", "-1.0"), ("friction", "0.0"),
                         ("joint_omega", "0.0"), ("joint_margin", "-0.1")]:
        with pytest.raises(ValueError, match="inequality_qp"):
            apply_overrides(Scenario(), [f"inequality_qp.{field}={value}"])


def test_the_scenario_field_reaches_the_controller_and_the_metric():
    """End to end: standing (hold skill, upper body on) the wheels carry 246, 222 and
    223 N; with a least load of 235 N the QP holds a wheel bound on almost every
    tick; off, never."""
    from dreamer_drake.scenario.run import run
    fractions = {}
    for enabled in (False, True):
        s = apply_overrides(Scenario(), [
            "duration=0.6", "state_source=true_state", "upper_body_enabled=true",
            f"inequality_qp.enabled={str(enabled).lower()}",
            "inequality_qp.min_normal_force=235.0"])
        m = run(scenario=s, progress=False).metrics
        fractions[enabled] = m["contact_bound_fraction"]
        assert not m["fell"]
    assert fractions[False] == 0.0
    assert fractions[True] > 0.9, fractions
