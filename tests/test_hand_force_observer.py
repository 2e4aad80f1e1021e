"""The external force at the hand estimated from the model's dynamics
(dynamics/hand_force_observer.py) and its use in the hierarchy.

On the control model, with a force F on the hand and torques and contact forces that
hold the robot still, solved directly from Drake's gravity and the constraint rows
(independent of the observer's row selection):
  * the observer recovers F exactly (1e-6 relative) on flat ground and with the front
    wheel on the 16 deg ramp and the rear ones on the flat, where the contact forces
    are large and unequal: none of them leaks into the estimate;
  * with F in the model the CoM level's command is what the robot, pulled by F, gets
    (accelerations from an independent KKT solve with J_h^T F), and the hand level
    yields: it gets its command plus F's effect; without the observer the CoM level's
    command is missed by F's effect (so the test can tell).
On the simulated robot (SAP contact, rollers, the estimator with sensor noise), a 3 s
run standing with a push of 31 N on the hand for 1.5 s: before the push the estimate's
mean is within 2 N of 0 and its peaks (the sensors' noise through the 5 Hz filter)
under 10 N (measured: 0.3 N mean, 6.6 N peak), during the push's last 0.5 s its mean is
within 10 % + 2 N of the push (measured: 0.3 N off), and from 0.5 s after the push
ends it is back to the same bounds.
"""

import math

import numpy as np
import pytest

from dreamer_drake.constraints import MakeDreamerConstraints
from dreamer_drake.controller import WholeBodyControl
from dreamer_drake.controller.joint_limit_guard import JointLimitGuardConfig
from dreamer_drake.controller.whole_body_control import ControllerMemory
from dreamer_drake.dynamics import CalcConstrainedDynamics
from dreamer_drake.dynamics.hand_force_observer import (
    HandForceObserver, HandForceObserverConfig, HandForceObserverState)
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS
from dreamer_drake.scenario.metrics_probe import SIGNAL
from dreamer_drake.scenario.run import run
from dreamer_drake.scenario.scenario import Scenario, apply_overrides
from test_priority import FLAT, kinesthetic

RAMP16 = np.array([-math.sin(math.radians(16)), 0.0, math.cos(math.radians(16))])
# Wheel 0 (the front one) on the 16 deg ramp, the rear two on the flat.
KINK = np.concatenate([RAMP16, [0, 0, 1], [0, 0, 1]])
F_HAND = np.array([60.0, -25.0, 30.0])  # N, world: a person pulling forward and up


@pytest.fixture(scope="module")
def model():
    return ControlModel()


def static_hold(model, q, normals, F):
    """(tau, lambda, rows) holding the robot still at q (v = 0) with F on the hand:
    U^T tau - J_c^T lambda = g - J_h^T F, from Drake's gravity (the paper's sign
    convention A qdd + b + g + J_c^T lambda = U^T tau + J_h^T F)."""
    model.SetState(q, np.zeros(model.nv))
    rows = MakeDreamerConstraints(model).Calc(model.context, normals)
    g = -model.plant.CalcGravityGeneralizedForces(model.context)
    K = np.hstack([model.U.T, -rows.J.T])
    sol, *_ = np.linalg.lstsq(K, g - model.HandJacobian().T @ F, rcond=None)
    assert np.linalg.norm(K @ sol - (g - model.HandJacobian().T @ F)) < 1e-9
    return sol[:model.U.shape[0]], sol[model.U.shape[0]:], rows


def kkt_with_force(model, q, v, normals, tau, F):
    """qdd of [A J_c^T; J_c 0][qdd; lambda] = [U^T tau - b - g + J_h^T F; -J̇_c v]."""
    model.SetState(q, v)
    rows = MakeDreamerConstraints(model).Calc(model.context, normals)
    plant, ctx = model.plant, model.context
    A = plant.CalcMassMatrix(ctx)
    rhs = (model.U.T @ tau - plant.CalcBiasTerm(ctx) + plant.CalcGravityGeneralizedForces(ctx)
           + model.HandJacobian().T @ F)
    m = rows.J.shape[0]
    Kkt = np.block([[A, rows.J.T], [rows.J, np.zeros((m, m))]])
    return np.linalg.solve(Kkt, np.concatenate([rhs, -rows.Jdot_v]))[:model.nv]


def standing(model):
    return model.DefaultPositions(joints={"right_j3": math.pi / 2})


@pytest.mark.parametrize("normals", [FLAT, KINK], ids=["flat", "front_wheel_on_16deg_ramp"])
def test_a_static_force_on_the_hand_is_recovered_exactly(model, normals):
    q = standing(model)
    tau, lam, rows = static_hold(model, q, normals, F_HAND)
    print(f"\ncontact forces holding it: {np.round(lam, 1)}")
    assert np.max(np.abs(lam)) > 100.0  # the wheels carry the robot: large contact forces
    dyn = CalcConstrainedDynamics(model.plant, model.context, model.U, rows.J, rows.Jdot_v)
    obs = HandForceObserver(model, HandForceObserverConfig(enabled=True))
    v = np.zeros(model.nv)
    first, state = obs.Update(HandForceObserverState(), dyn, q, v, tau, 0.0)
    np.testing.assert_array_equal(first.F, 0.0)  # the first tick starts the filters
    est, state = obs.Update(state, dyn, q, v, tau, 0.001)
    F, tau_ext = est.F, est.tau_hand
    print(f"estimated {np.round(F, 6)} N, applied {F_HAND}")
    assert np.linalg.norm(F - F_HAND) <= 1e-6 * np.linalg.norm(F_HAND)
    np.testing.assert_allclose(tau_ext, model.HandJacobian().T @ F, atol=1e-9)


@pytest.mark.parametrize("joint, at", [("right_j3", "upper"), ("right_j3", "lower"),
                                       ("hip_pitch", "upper")])
def test_a_joint_against_its_hard_stop_does_not_bias_the_estimate(model, joint, at):
    """A joint at a position limit, held there by its stop: the stop's torque s (pushing
    away from the limit) is on the joint's row and not in the motors' torque. The
    observer recovers F and s exactly; without the stop handling (stop_margin 0) F is
    off. A residual of the sign a stop cannot give (the stop would have to pull) is not
    absorbed: that estimate equals the one without the stop handling."""
    ix = model.indices
    names = ["hip_pitch", "thorax_pitch"] if joint == "hip_pitch" else [joint]
    limit = getattr(ix.joints[names[0]], at)
    q = standing(model)
    for n in names:
        q[ix.joints[n].q] = limit
    tau, _, rows = static_hold(model, q, FLAT, F_HAND)
    dyn = CalcConstrainedDynamics(model.plant, model.context, model.U, rows.J, rows.Jdot_v)
    sign = 1.0 if at == "lower" else -1.0  # the stop's push
    k = list(ACTUATED_JOINTS).index(joint)

    def estimate(stop_torque, **config):
        # The motor sends what the stop does not give: tau_k - s.
        sent = tau.copy()
        sent[k] -= stop_torque
        obs = HandForceObserver(model, HandForceObserverConfig(enabled=True, **config))
        v = np.zeros(model.nv)
        _, state = obs.Update(HandForceObserverState(), dyn, q, v, sent, 0.0)
        est, _ = obs.Update(state, dyn, q, v, sent, 0.001)
        return est

    s = 30.0 * sign  # N m (the elbow logged up to 30, the hip up to 300 on the 16 deg ramp)
    est = estimate(s)
    plain = estimate(s, stop_margin=0.0)
    wrong = estimate(-s)
    wrong_plain = estimate(-s, stop_margin=0.0)
    v_joint = ix.joints[joint].v
    print(f"\n{joint} at its {at} limit, stop torque {s} N m: estimated F {np.round(est.F, 6)} "
          f"(applied {F_HAND}), stop {est.tau_stops[v_joint]:.6f} N m; without the stop "
          f"handling {np.round(plain.F, 2)}; a pulling 'stop' {np.round(wrong.F, 2)}")
    assert np.linalg.norm(est.F - F_HAND) <= 1e-6 * np.linalg.norm(F_HAND)
    assert est.tau_stops[v_joint] == pytest.approx(s, abs=1e-6)
    assert np.count_nonzero(est.tau_stops) == 1
    assert np.linalg.norm(plain.F - F_HAND) > 10.0
    np.testing.assert_allclose(wrong.F, wrong_plain.F, atol=1e-6)
    np.testing.assert_array_equal(wrong.tau_stops, 0.0)


def test_the_estimate_is_bounded(model):
    q = standing(model)
    tau, _, rows = static_hold(model, q, FLAT, 10.0 * F_HAND)  # ~700 N
    dyn = CalcConstrainedDynamics(model.plant, model.context, model.U, rows.J, rows.Jdot_v)
    obs = HandForceObserver(model, HandForceObserverConfig(enabled=True, max_force=100.0))
    _, state = obs.Update(HandForceObserverState(), dyn, q, np.zeros(model.nv), tau, 0.0)
    F = obs.Update(state, dyn, q, np.zeros(model.nv), tau, 0.001)[0].F
    assert np.linalg.norm(F) == pytest.approx(100.0)
    np.testing.assert_allclose(F / 100.0, F_HAND / np.linalg.norm(F_HAND), atol=1e-6)


@pytest.mark.parametrize("bad, words", [
    (dict(cutoff_hz=0.0), ["cutoff_hz", "0.0", "(0, 100]"]),
    (dict(cutoff_hz=float("nan")), ["cutoff_hz", "nan"]),
    (dict(max_force=-1.0), ["max_force", "> 0"]),
    (dict(stop_margin=-0.1), ["stop_margin", "-0.1", "[0, 0.5]"]),
    (dict(max_stop_torque=0.0), ["max_stop_torque", "> 0"]),
])
def test_bad_observer_config_is_a_clear_error(bad, words):
    with pytest.raises(ValueError) as info:
        HandForceObserverConfig(**bad).Validate()
    for w in words:
        assert w in str(info.value)


@pytest.mark.parametrize("normals", [FLAT, KINK], ids=["flat", "front_wheel_on_16deg_ramp"])
def test_with_the_force_in_the_model_the_com_gets_its_command_and_the_hand_yields(model, normals):
    q = standing(model)
    v = np.zeros(model.nv)
    tau_hold, _, rows = static_hold(model, q, normals, F_HAND)
    off = JointLimitGuardConfig(enabled=False)
    plain = WholeBodyControl(model, apply_torque_limits=False, joint_limit_guard=off)
    observing = WholeBodyControl(model, apply_torque_limits=False, joint_limit_guard=off,
                                 hand_force_observer=HandForceObserverConfig(enabled=True))
    # The observer's filters settled on the held state (b = 0 at rest).
    dyn = CalcConstrainedDynamics(model.plant, model.context, model.U, rows.J, rows.Jdot_v)
    memory = ControllerMemory(hand_force=HandForceObserverState(
        t=0.0, v_f=v.copy(), h_f=dyn.g - model.U.T @ tau_hold), last_tau=tau_hold)
    skill = kinesthetic()
    r_obs = observing.Compute(q, v, normals, skill, 0.001, memory)
    r_plain = plain.Compute(q, v, normals, skill, 0.001)
    assert r_obs.status.valid and r_plain.status.valid
    np.testing.assert_allclose(r_obs.status.hand_force, F_HAND, rtol=1e-6)
    for r, name in ((r_obs, "observer"), (r_plain, "no observer")):
        qdd = kkt_with_force(model, q, v, normals, r.tau, F_HAND)
        com = r.jacobians[0] @ qdd + r.drifts[0]
        hand = r.jacobians[1] @ qdd + r.drifts[1]
        print(f"\n{name}: CoM acc {np.round(com, 4)} vs command {np.round(r.commands[0], 4)}; "
              f"hand acc {np.round(hand, 3)} vs command {np.round(r.commands[1], 3)}")
        if r is r_obs:
            np.testing.assert_allclose(com, r.commands[0], atol=1e-6)
            # The hand yields: its command plus what F alone does to it.
            dqdd_F = r.dynamics.qdd_ext
            np.testing.assert_allclose(hand, r.commands[1] + r.jacobians[1] @ dqdd_F,
                                       rtol=1e-6, atol=1e-6)
            assert np.linalg.norm(r.jacobians[1] @ dqdd_F) > 1.0
        else:
            assert np.linalg.norm(com - r.commands[0]) > 0.05


@pytest.mark.slow  # 3.5 s of closed loop
def test_on_the_simulated_robot_a_push_on_the_hand_is_estimated(tmp_path):
    push = [25.0, -10.0, 15.0]
    scenario = apply_overrides(Scenario(), [
        "duration=3.5", "state_source=estimator", "initial_skill=kinesthetic",
        "upper_body_enabled=true", "base_enabled=true",
        "initial_pose.joints_deg={right_j3: 90.0}",
        "hand_force_observer.enabled=true",
        f"disturbances.pushes=[{{body: hand, force: {push}, start_time: 1.0, duration: 1.5}}]"])
    result = run(scenario=scenario, progress=False)
    assert not result.metrics["fell"]
    t = result.times
    F = result.signals[[SIGNAL[f"hand_force_{a}"] for a in "xyz"]]

    def mean(t0, t1):
        k = (t >= t0) & (t <= t1)
        return F[:, k].mean(axis=1), np.abs(F[:, k]).max(axis=1)

    before, before_max = mean(0.5, 1.0)
    during, _ = mean(2.0, 2.5)
    after, after_max = mean(3.0, 3.5)
    print(f"\nbefore the push max |F| {np.round(before_max, 2)}; during (2.0-2.5 s) mean "
          f"{np.round(during, 2)} vs {push}; after (3.0-3.5 s) max {np.round(after_max, 2)}")
    print(f"means before {np.round(before, 2)}, after {np.round(after, 2)}")
    assert np.all(np.abs(before) < 2.0) and np.all(before_max < 10.0)
    assert np.linalg.norm(during - push) <= 0.1 * np.linalg.norm(push) + 2.0
    assert np.all(np.abs(after) < 2.0) and np.all(after_max < 10.0)
