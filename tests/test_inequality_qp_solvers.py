"""The inequality QP's two solvers (controller/inequality_qp.py): DAQP, the default, and
Clarabel, the reference, on the same programs.

Problems: as the controller builds them. The slope_16deg.yaml controller options (its
skill kinesthetic_steep and parameters, the hand-force observer, the QP's least load
70 N and friction 0.6, the joint limits) on random states near the standing pose (the
upper body within +-0.6 rad of the nominal posture, velocities up to 0.3 of their
limits, flat ground); every tick on which the hierarchy's torque breaks a bound gives a
problem (tau_h, the levels' maps D_k, the soft rows C tau >= d, their weights, labels),
recorded where WholeBodyControl hands it to InequalityQp.Solve.

Tolerances, and why they are not round-off:
  * stage 0, the weighted slack W s*: 1e-4 of (1 + its largest) (observed 1.5e-5
    where every bound can be met, 2e-5 of it at a 2000 N least load). Clarabel stops
    at its relative gap (1e-8 of the cost |W s|^2) with slacks of that order on rows
    that need none; DAQP's active set puts them at 0.
  * the levels above the last, |D_k (tau_k - tau_h)| of each stage: 1e-4 of (1 +
    |D_k tau_h|) (observed 2e-5). Each stage keeps the levels above within their band
    delta_j = 1e-6 relative of where that solver put them, and DAQP's proximal
    iterations stop at a fixed point within 1e-6 (its eta_prox), so the sets a stage
    works in differ by about a band between the solvers.
  * the torque sent: 3e-3 of max |tau| (observed 1.3e-3), median 1e-5 (observed
    7e-7). The last level (posture, 9 rows against 12 torques, at the bounds and the
    bands of four levels) is the one where a band's difference shows: its residual
    moves by up to 2 % between the solvers, on both sides (neither is always lower).
  * the bounds held: the same wheels and joints; a motor is reported at its limit by
    one solver only if it is within 1e-3 of the report's threshold in the other.
Neither solver is trusted: each one's last stage is checked against the KKT
conditions of that stage's QP (multipliers by non-negative least squares on the
active rows).
"""

import dataclasses

import numpy as np
import pytest
import scipy.optimize

from dreamer_drake.controller import ControllerMemory, WholeBodyControl
from dreamer_drake.controller.inequality_qp import InequalityQp
from dreamer_drake.controller.paper_skills import nominal_posture
from dreamer_drake.model import ControlModel
from dreamer_drake.scenario.run import make_skills
from dreamer_drake.scenario.scenario import Scenario, apply_overrides, load_scenario
from test_priority import FLAT, random_states

SCENARIO = load_scenario(__import__("pathlib").Path(__file__).resolve().parents[1]
                         / "diagrams" / "slope_16deg.yaml")
N_STATES = 240


@pytest.fixture(scope="module")
def model():
    return ControlModel()


def recorded_problems(model, skill, states, **qp_fields):
    """The QP problems the controller builds on `states` (slope_16deg options)."""
    config = dataclasses.replace(SCENARIO.inequality_qp, **qp_fields)
    control = WholeBodyControl(model, inequality_qp=config,
                               hand_force_observer=SCENARIO.hand_force_observer)
    qp = control.inequality_qp
    problems = []
    solve = qp.Solve

    def record(*args):
        problems.append(tuple(np.array(a, copy=True) if isinstance(a, np.ndarray) else
                              list(a) for a in args))
        return solve(*args)

    qp.Solve = record
    for q, v in states:
        control.Compute(q, v, FLAT, skill, 20.0, ControllerMemory())
    return problems, config


def solvers(model, config):
    limits = model.indices.effort_limits
    return (InequalityQp(model, limits, dataclasses.replace(config, solver="daqp")),
            InequalityQp(model, limits, dataclasses.replace(config, solver="clarabel")))


@pytest.fixture(scope="module")
def skill():
    return make_skills(SCENARIO)["kinesthetic_steep"]


@pytest.fixture(scope="module")
def standing(model, skill):
    states = random_states(model, np.random.default_rng(5), N_STATES,
                           around=nominal_posture(), spread=0.6, vscale=0.3)
    problems, config = recorded_problems(model, skill, states)
    daqp_qp, clarabel_qp = solvers(model, config)
    pairs = [(p, daqp_qp.Solve(*p), clarabel_qp.Solve(*p)) for p in problems]
    return pairs, daqp_qp


def residuals(maps, stages, tau_h):
    return np.array([np.linalg.norm(D @ (t - tau_h)) for D, t in zip(maps, stages[1:])])


def assert_same_bounds(a, b, limits):
    assert a.contact_bounds == b.contact_bounds
    assert a.joint_bounds == b.joint_bounds
    threshold = 1.0 - InequalityQp.ACTIVE
    for i in set(a.motors_at_limit) ^ set(b.motors_at_limit):
        for out in (a, b):
            assert abs(abs(out.tau[i]) / limits[i] - threshold) < 1e-3, (i, out.tau[i])


def assert_equivalent(problem, a, b, limits):
    """a: DAQP's outcome, b: Clarabel's, on one problem."""
    tau_h, maps, C, d, w, labels = problem
    assert a is not None and b is not None
    assert not a.failed and not b.failed
    assert len(a.stage_torques) == len(b.stage_torques) == 1 + len(maps)
    ws = 1e-4 * (1.0 + np.abs(w * b.slacks).max(initial=0.0))
    np.testing.assert_allclose(w * a.slacks, w * b.slacks, rtol=0, atol=ws)
    assert abs(a.violation - b.violation) < ws
    scale = 1.0 + np.array([np.linalg.norm(D @ tau_h) for D in maps])
    r_a, r_b = residuals(maps, a.stage_torques, tau_h), residuals(maps, b.stage_torques, tau_h)
    assert np.all(np.abs(r_a - r_b)[:-1] <= 1e-4 * scale[:-1]), (r_a, r_b)
    assert np.all(np.abs(a.tau) <= limits) and np.all(np.abs(b.tau) <= limits)
    assert_same_bounds(a, b, limits)
    return np.abs(a.tau - b.tau).max() / np.abs(b.tau).max()


def test_daqp_equals_clarabel_near_standing(model, standing):
    pairs, _ = standing
    assert len(pairs) >= 200
    limits = model.indices.effort_limits
    rel = np.array([assert_equivalent(p, a, b, limits) for p, a, b in pairs])
    assert rel.max() < 3e-3 and np.median(rel) < 1e-5, (rel.max(), np.median(rel))


def test_bounds_met_and_bounds_the_motors_cannot_hold(model, skill, standing):
    """All bounds met by tau_h clipped to the motors' limits (stage 0 skipped), and a
    least load of 2000 N no torque can give (the robot weighs 690 N): the same
    violation from both, the motors' limits held."""
    pairs, daqp_qp = standing
    clipped = [p for p, a, b in pairs if np.all(
        p[2] @ np.clip(p[0], -daqp_qp.limits, daqp_qp.limits) >= p[3] - daqp_qp.TOLERANCE)]
    assert clipped, "no problem with only the motors' limits broken"
    states = random_states(model, np.random.default_rng(8), 12,
                           around=nominal_posture(), spread=0.6, vscale=0.3)
    problems, config = recorded_problems(model, skill, states, min_normal_force=2000.0)
    assert len(problems) >= 10
    daqp_qp, clarabel_qp = solvers(model, config)
    limits = model.indices.effort_limits
    for p in problems:
        a, b = daqp_qp.Solve(*p), clarabel_qp.Solve(*p)
        assert a.violation > 1.0
        assert abs(a.violation - b.violation) < 1e-4 * (1.0 + b.violation)
        assert_equivalent(p, a, b, limits)
        for out in (a, b):
            assert np.all(np.isfinite(out.tau)) and np.all(np.abs(out.tau) <= limits)
    for p in clipped:
        a, b = daqp_qp.Solve(*p), clarabel_qp.Solve(*p)
        np.testing.assert_array_equal(a.stage_torques[0], b.stage_torques[0])
        assert not np.any(a.slacks) and not np.any(b.slacks)


def test_a_wheel_off(model, skill):
    """A wheel's rows off (the skill's inactive_constraints): no bound of that wheel;
    the two solvers agree."""
    off = dataclasses.replace(skill, inactive_constraints=("wheel_2_rolling",
                                                           "wheel_2_normal"))
    states = random_states(model, np.random.default_rng(9), 30,
                           around=nominal_posture(), spread=0.6, vscale=0.3)
    problems, config = recorded_problems(model, off, states)
    assert len(problems) >= 10
    daqp_qp, clarabel_qp = solvers(model, config)
    for p in problems:
        assert not any(lab.startswith("wheel_2") for lab in p[5])
        assert_equivalent(p, daqp_qp.Solve(*p), clarabel_qp.Solve(*p),
                          model.indices.effort_limits)


def last_stage_qp(qp, problem, stages):
    """The last stage's QP (H, f, A, bl, bu) as InequalityQp.Solve builds it from the
    stage torques above it."""
    tau_h, maps, C, d, w, labels = problem
    s = np.zeros(len(d))
    if len(stages) and not np.allclose(stages[0], np.clip(tau_h, -qp.limits, qp.limits)):
        s = np.maximum(d - C @ stages[0], 0.0)
    A, lo, hi = [C], [d - s - qp.TOLERANCE * (1 + s)], [np.full(len(d), np.inf)]
    for D, t in zip(maps[:-1], stages[1:-1]):
        y = D @ t
        band = qp.BAND * (1.0 + np.abs(y).max())
        A.append(D), lo.append(y - band), hi.append(y + band)
    D = maps[-1]
    H = D.T @ D + qp.EPS * max(np.trace(D.T @ D), 1.0) * np.eye(len(tau_h))
    return 2 * H, -2 * H @ tau_h, np.vstack(A), np.concatenate(lo), np.concatenate(hi)


def kkt_residual(H, f, A, lo, hi, limits, x):
    """|grad - the active rows' non-negative combination| / |grad| at x, the rows
    within 1e-5 (relative) of a bound active; and the worst row violation."""
    grad = H @ x + f
    n = len(x)
    rows = np.vstack([np.eye(n), A])
    ax = rows @ x
    low = np.concatenate([-limits, lo])
    up = np.concatenate([limits, hi])
    tol = 1e-5 * (1.0 + np.abs(np.where(np.isfinite(low), low, 0.0))) * \
        (1.0 + np.linalg.norm(rows, axis=1))
    cols = [rows[i] for i in np.flatnonzero(ax - low <= tol)] + \
           [-rows[i] for i in np.flatnonzero(up - ax <= tol)]
    if cols:
        lam, res = scipy.optimize.nnls(np.array(cols).T, grad)
    else:
        res = np.linalg.norm(grad)
    violation = max(float(np.max(low - ax)), float(np.max(ax - up)))
    return res / max(np.linalg.norm(grad), 1e-9), violation


def test_each_solver_meets_the_kkt_conditions(model, standing):
    """The last stage of 40 problems: stationarity with non-negative multipliers on the
    active rows, to 1e-4 of the gradient (Clarabel's interior point is ~1e-6 off its
    active rows, which the active set's tolerance covers), feasibility to 1e-6."""
    pairs, daqp_qp = standing
    limits = model.indices.effort_limits
    worst = {"daqp": 0.0, "clarabel": 0.0}
    for p, a, b in pairs[:40]:
        for name, out in (("daqp", a), ("clarabel", b)):
            H, f, A, lo, hi = last_stage_qp(daqp_qp, p, out.stage_torques)
            res, violation = kkt_residual(H, f, A, lo, hi, limits, out.stage_torques[-1])
            assert violation < 1e-6 * (1.0 + np.abs(f).max()), (name, violation)
            worst[name] = max(worst[name], res)
    assert worst["daqp"] < 1e-4 and worst["clarabel"] < 1e-4, worst


def test_the_solver_field():
    s = apply_overrides(Scenario(), ["inequality_qp.solver=clarabel"])
    assert s.inequality_qp.solver == "clarabel"
    with pytest.raises(ValueError, match=r"inequality_qp\.solver: .*'osqp'"):
        apply_overrides(Scenario(), ["inequality_qp.solver=osqp"])
