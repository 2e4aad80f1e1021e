"""The contact-force level (controller/contact_force_level.py): unilateral wheel
contacts inside the hierarchy.

The wheel loads are checked against the constraint forces of an independent solve of
the constrained dynamics (the KKT system of Drake's mass matrix, bias and gravity with
the constraint rows: test_priority.kkt_accelerations) and against Newton's law on the
whole robot (the ground's forces on the wheels sum to m (a_CoM - g), with a_CoM from
Drake's centre-of-mass Jacobian and bias): neither uses the controller's operators.
"""

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable

from dreamer_drake.constraints import MakeDreamerConstraints
from dreamer_drake.controller import WholeBodyControl
from dreamer_drake.controller.contact_force_level import ContactForceLevelConfig
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import WHEEL_JOINTS
from dreamer_drake.scenario.scenario import Scenario, apply_overrides
from test_priority import FLAT, kinesthetic, kkt_accelerations, random_states

NORMAL_ROWS = [f"{w}_normal" for w in WHEEL_JOINTS]


@pytest.fixture(scope="module")
def model():
    return ControlModel()


def wheel_loads(model, q, v, tau):
    """Each wheel's normal load (N, compression > 0) from the independent KKT solve,
    and the KKT's accelerations and constraint rows."""
    qdd, rows = kkt_accelerations(model, q, v, tau)
    plant = model.plant
    ctx = plant.CreateDefaultContext()
    model.SetState(q, v, ctx)
    A = plant.CalcMassMatrix(ctx)
    rhs = model.U.T @ tau - plant.CalcBiasTerm(ctx) + plant.CalcGravityGeneralizedForces(ctx)
    # J_c^T lambda = rhs - A qdd; least squares (J_c has full row rank).
    lam = np.linalg.lstsq(rows.J.T, rhs - A @ qdd, rcond=None)[0]
    return np.array([-lam[rows.names.index(n)] for n in NORMAL_ROWS]), lam, qdd, rows


def ground_force_residual(model, q, v, qdd, lam, rows):
    """|sum of the ground's forces on the wheels - m (a_CoM - g)| (N): Newton's law for
    the whole robot (the wire is internal)."""
    plant = model.plant
    ctx = plant.CreateDefaultContext()
    model.SetState(q, v, ctx)
    W = plant.world_frame()
    J = plant.CalcJacobianCenterOfMassTranslationalVelocity(ctx, JacobianWrtVariable.kV, W, W)
    bias = plant.CalcBiasCenterOfMassTranslationalAcceleration(ctx, JacobianWrtVariable.kV, W, W)
    a_com = J @ qdd + bias
    mass = plant.CalcTotalMass(ctx)
    g = plant.gravity_field().gravity_vector()
    f = np.zeros(3)
    kin = rows.kinematics
    for i in range(len(WHEEL_JOINTS)):
        k = kin.wheel(i)
        f += -lam[rows.names.index(f"{WHEEL_JOINTS[i]}_normal")] * k.normal
        f += -lam[rows.names.index(f"{WHEEL_JOINTS[i]}_rolling")] * k.rolling_dir
    return np.linalg.norm(f - mass * (a_com - g))


def states_with_a_light_wheel(model, n=6, seed=3):
    """Random states (upper body anywhere in its range, moving) and each wheel's load
    under the plain hierarchy: in most of them one wheel presses little or is pulled
    on (adhesion, which the bilateral model allows)."""
    rng = np.random.default_rng(seed)
    plain = WholeBodyControl(model, apply_torque_limits=False)
    out = []
    for q, v in random_states(model, rng, n, vscale=0.3):
        tau = plain.Compute(q, v, FLAT, kinesthetic()).tau
        loads = wheel_loads(model, q, v, tau)[0]
        out.append((q, v, tau, loads))
    return out


def test_the_loads_are_the_plant_dynamics_forces(model):
    """The check below is sound: the KKT loads obey Newton's law on the whole robot."""
    for q, v, tau, loads in states_with_a_light_wheel(model, n=3):
        _, lam, qdd, rows = wheel_loads(model, q, v, tau)
        assert ground_force_residual(model, q, v, qdd, lam, rows) < 1e-6 * np.abs(lam).max()
        assert np.all(np.isfinite(loads))


def test_a_wheel_under_its_least_load_is_held_at_it(model):
    acted = 0
    for q, v, tau_plain, loads in states_with_a_light_wheel(model):
        bound = max(float(loads.min()), 0.0) + 80.0
        control = WholeBodyControl(model, apply_torque_limits=False, contact_forces=(
            ContactForceLevelConfig(enabled=True, min_normal_force=bound)))
        r = control.Compute(q, v, FLAT, kinesthetic())
        assert r.status.valid, r.status.fault
        held = r.status.contact_bounds_held
        assert f"{WHEEL_JOINTS[int(np.argmin(loads))]}.normal" in held
        new_loads, lam, qdd, rows = wheel_loads(model, q, v, r.tau)
        # Every wheel presses at least the bound; a held one exactly it (the model's
        # prediction is the plant's dynamics: the solve is independent).
        assert np.all(new_loads >= bound - 1e-6 * bound), (new_loads, bound)
        for name in held:
            wheel = WHEEL_JOINTS.index(name.split(".")[0])
            assert new_loads[wheel] == pytest.approx(bound, rel=1e-6)
        # The model's predicted accelerations are the KKT's.
        np.testing.assert_allclose(r.PredictedAccelerations(), qdd, rtol=0,
                                   atol=1e-6 * max(1.0, np.abs(qdd).max()))
        assert r.status.passes >= 2
        acted += 1
    assert acted == 6


def test_the_level_leaves_a_tick_alone_when_every_wheel_presses_enough(model):
    left = 0
    for q, v, tau_plain, loads in states_with_a_light_wheel(model, n=10):
        if loads.min() < 2.0:
            continue
        left += 1
        control = WholeBodyControl(model, apply_torque_limits=False, contact_forces=(
            ContactForceLevelConfig(enabled=True, min_normal_force=float(loads.min()) - 1.0)))
        r = control.Compute(q, v, FLAT, kinesthetic())
        assert r.status.contact_bounds_held == ()
        assert r.status.passes == 1
        np.testing.assert_array_equal(r.tau, tau_plain)
    assert left >= 5


def level_residual(model, q, v, result, k):
    """|xdd_k - u_k| of level k at the torque sent, from the independent solve."""
    qdd, _ = kkt_accelerations(model, q, v, result.tau)
    return float(np.linalg.norm(result.jacobians[k] @ qdd + result.drifts[k]
                                - result.commands[k]))


def test_holding_a_wheel_keeps_the_levels_above_the_posture(model):
    """The CoM and hand levels keep their commands (measured: on all six states), from
    the independent solve. (Whether the posture level, infeasible with and without the
    bound, ends nearer or further from its command differs between numpy builds: not
    checked.)"""
    plain = WholeBodyControl(model, apply_torque_limits=False)
    for q, v, tau_plain, loads in states_with_a_light_wheel(model):
        control = WholeBodyControl(model, apply_torque_limits=False, contact_forces=(
            ContactForceLevelConfig(enabled=True,
                                    min_normal_force=max(float(loads.min()), 0.0) + 80.0)))
        r0 = plain.Compute(q, v, FLAT, kinesthetic())
        r = control.Compute(q, v, FLAT, kinesthetic())
        assert r.status.contact_bounds_held
        for k in (0, 1):
            assert r0.status.levels[k].feasible
            assert r.status.levels[k].feasible, (k, r.status.levels[k])
            assert level_residual(model, q, v, r, k) <= 1e-3 * (
                np.linalg.norm(r.commands[k]) + 1e-3)


def test_the_traction_is_kept_inside_the_friction_cone(model):
    """With a low friction coefficient most states need more traction than the cone
    gives; the level holds those wheels on the cone's edge."""
    mu, bound = 0.05, 80.0
    control = WholeBodyControl(model, apply_torque_limits=False, contact_forces=(
        ContactForceLevelConfig(enabled=True, min_normal_force=bound, friction=mu,
                                max_passes=8)))
    on_edge = 0
    for q, v, tau_plain, loads in states_with_a_light_wheel(model):
        r = control.Compute(q, v, FLAT, kinesthetic())
        new_loads, lam, _, rows = wheel_loads(model, q, v, r.tau)
        traction = np.array([-lam[rows.names.index(f"{w}_rolling")] for w in WHEEL_JOINTS])
        assert np.all(new_loads >= bound - 1e-6 * bound)
        assert np.all(np.abs(traction) <= mu * new_loads + 1e-6 * bound), (traction, new_loads)
        for name in r.status.contact_bounds_held:
            wheel, kind = name.split(".")
            if kind == "traction":
                k = WHEEL_JOINTS.index(wheel)
                assert abs(traction[k]) == pytest.approx(mu * new_loads[k], rel=1e-6)
                on_edge += 1
    assert on_edge >= 3


def test_a_bound_the_motors_cannot_hold_is_let_go(model):
    """With the torque limits on, a bound whose held rows alone need more than the
    motors give is not held (the skill's levels keep the torque); with
    within_torque_limits false it is held and the limiter then clips."""
    let_go = 0
    for q, v, tau_plain, loads in states_with_a_light_wheel(model):
        bound = max(float(loads.min()), 0.0) + 400.0
        results = {}
        for within in (True, False):
            control = WholeBodyControl(model, contact_forces=ContactForceLevelConfig(
                enabled=True, min_normal_force=bound, within_torque_limits=within))
            results[within] = control.Compute(q, v, FLAT, kinesthetic())
        r = results[True]
        assert r.status.valid, r.status.fault
        if r.saturation_torque is not None:
            assert np.all(np.abs(r.saturation_torque) <= control.limits)
        held_anyway = results[False]
        if set(held_anyway.status.contact_bounds_held) - set(r.status.contact_bounds_held):
            let_go += 1
            assert np.any(np.abs(held_anyway.saturation_torque) > control.limits)
        assert np.all(np.abs(r.tau) <= control.limits)
    assert let_go >= 2


def test_config_errors_name_the_field():
    for field, value in [("min_normal_force", "-1.0"), ("min_normal_force", ".nan"),
                         ("friction", "0.0"), ("max_passes", "0")]:
        with pytest.raises(ValueError, match=f"contact_forces.{field}"):
            apply_overrides(Scenario(), [f"contact_forces.{field}={value}"])


def test_the_scenario_field_reaches_the_controller_and_the_metric():
    """End to end: scenario -> controller -> status -> probe -> metrics. Standing (hold
    skill, upper body on) the wheels carry 246, 222 and 223 N; a least load of 235 N
    holds a bound on almost every tick (the motors can give it); with the level off
    it never acts."""
    from dreamer_drake.scenario.run import run
    fractions = {}
    for enabled in (False, True):
        s = apply_overrides(Scenario(), [
            "duration=0.6", "state_source=true_state", "upper_body_enabled=true",
            f"contact_forces.enabled={str(enabled).lower()}",
            "contact_forces.min_normal_force=235.0"])
        m = run(scenario=s, progress=False).metrics
        fractions[enabled] = m["contact_bound_fraction"]
    assert fractions[False] == 0.0
    assert fractions[True] > 0.95, fractions
