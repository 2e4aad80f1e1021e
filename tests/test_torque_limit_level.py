"""The torque-limit level (controller/torque_limit_level.py): motors held at their
limit inside the hierarchy, the levels redistributed on the other motors.

Checked on random states where the plain hierarchy needs more than the motors give
(test_priority.random_states, the kinesthetic skill): the accelerations the levels get
are those of an independent solve of the constrained dynamics (the KKT system of Drake's
terms: test_priority.kkt_accelerations) at the torque sent, not the controller's own
prediction.
"""

import numpy as np
import pytest

from dreamer_drake.controller import WholeBodyControl
from dreamer_drake.controller.torque_limit_level import TorqueLimitLevelConfig
from dreamer_drake.model import ControlModel
from dreamer_drake.scenario.scenario import Scenario, apply_overrides
from dreamer_drake.controller import paper_skills
from test_priority import FLAT, kinesthetic, kkt_accelerations, random_states


@pytest.fixture(scope="module")
def model():
    return ControlModel()


def over_limit_states(model, n=12, seed=5):
    """States where the plain hierarchy's torque exceeds the motor limits."""
    rng = np.random.default_rng(seed)
    plain = WholeBodyControl(model, apply_torque_limits=False)
    out = []
    for q, v in random_states(model, rng, n, vscale=0.5):
        tau = plain.Compute(q, v, FLAT, kinesthetic()).tau
        if np.any(np.abs(tau) > plain.limits):
            out.append((q, v))
    return out


def top_level_error(model, result, q, v):
    """|xdd - u| of the first level at the torque sent, from the independent solve."""
    qdd, _ = kkt_accelerations(model, q, v, result.tau)
    J = result.jacobians[0]
    return float(np.linalg.norm(J @ qdd + result.drifts[0] - result.commands[0]))


def test_the_levels_above_the_last_keep_more_of_their_torque(model):
    states = over_limit_states(model)
    assert len(states) >= 5  # the check is not vacuous
    scaled = WholeBodyControl(model)  # the limiter alone (torque_limits.py)
    held = WholeBodyControl(model, torque_limits=TorqueLimitLevelConfig(enabled=True))
    kept = 0
    for q, v in states:
        r0 = scaled.Compute(q, v, FLAT, kinesthetic())
        r1 = held.Compute(q, v, FLAT, kinesthetic())
        assert r1.status.valid, r1.status.fault
        assert np.all(np.abs(r1.tau) <= held.limits + 1e-9)
        assert r1.status.torque_limits_held, "a motor over its limit is held"
        assert r0.status.saturated
        # The levels above the last keep at least the torque the limiter alone leaves
        # them (it scales whole levels; the last one may still be scaled by both).
        s0 = [lev.torque_scale for lev in r0.status.levels[:-1]]
        s1 = [lev.torque_scale for lev in r1.status.levels[:-1]]
        assert all(b >= a - 1e-12 for a, b in zip(s0, s1)), (s0, s1)
        kept += any(b > a + 1e-9 for a, b in zip(s0, s1))
        e0, e1 = top_level_error(model, r0, q, v), top_level_error(model, r1, q, v)
        assert e1 <= e0 + 1e-6 * max(1.0, np.linalg.norm(r0.commands[0])), (e0, e1)
    assert kept >= 3, kept  # measured 5 of 12: the limiter alone scaled the hand level


def test_within_the_limits_the_level_leaves_a_tick_alone(model):
    rng = np.random.default_rng(1)
    plain = WholeBodyControl(model)
    held = WholeBodyControl(model, torque_limits=TorqueLimitLevelConfig(enabled=True))
    left = 0
    for q, v in random_states(model, rng, 8, around=paper_skills.nominal_posture(),
                              spread=0.2, vscale=0.05):
        r0 = plain.Compute(q, v, FLAT, kinesthetic())
        if r0.status.saturated:
            continue
        left += 1
        r1 = held.Compute(q, v, FLAT, kinesthetic())
        assert r1.status.torque_limits_held == () and r1.status.passes == 1
        np.testing.assert_array_equal(r1.tau, r0.tau)
    assert left >= 4


def test_config_errors_name_the_field():
    with pytest.raises(ValueError, match="torque_limits.max_passes"):
        apply_overrides(Scenario(), ["torque_limits.max_passes=0"])
