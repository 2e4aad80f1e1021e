"""The joint position limits inside the hierarchy (controller/joint_limit_level.py).

On the control model, accelerations from an independent solution of the constrained
equations of motion (test_priority.kkt_accelerations: Drake's mass matrix, bias and
gravity, the constraint rows):
  * a joint task driving right_j2 past its limit: without the level the joint's
    acceleration is past the bound (so the test can tell), with it exactly at the bound
    (1e-6 relative), and the CoM level above keeps its command (1e-6);
  * the same joint pulled away from its limit: not saturated, the torque identical to
    the hierarchy without the level;
  * 40 random states (test_priority's, joints anywhere in their range, velocities up to
    their rated speeds), passes not capped (10): every state converges, no limited
    joint's acceleration past its bound, each saturated joint at its bound.
On the simulated robot (true state, 3 s, the reach of test_joint_limit_guard.py): the
joint stays off the plant's hard stop (>= 10 mrad inside; without the level it reaches
the stop, test_joint_limit_guard.py) and the robot stands.
"""

import math

import numpy as np
import pytest

from dreamer_drake.controller import Level, Skill, WholeBodyControl
from dreamer_drake.controller import paper_skills
from dreamer_drake.controller.joint_limit_guard import JointLimitGuardConfig
from dreamer_drake.controller.joint_limit_level import JointLimitLevel, JointLimitLevelConfig
from dreamer_drake.model import ControlModel
from dreamer_drake.scenario.scenario import apply_overrides, Scenario
from dreamer_drake.tasks import JointTask
from test_joint_limit_guard import JOINT, reach
from test_priority import FLAT, kkt_accelerations, random_states, kinesthetic

RTOL = 1e-6


@pytest.fixture(scope="module")
def model():
    return ControlModel()


def controls(model):
    off = JointLimitGuardConfig(enabled=False)
    return (WholeBodyControl(model, apply_torque_limits=False, joint_limit_guard=off),
            WholeBodyControl(model, apply_torque_limits=False, joint_limit_guard=off,
                             joint_limits=JointLimitLevelConfig(enabled=True)))


def reach_skill(goal):
    return Skill("reach", [Level([paper_skills.com_task()]),
                           Level([JointTask("reach_j2", JOINT, kp=100.0, kd=10.0, goal=[goal])]),
                           Level([paper_skills.posture_task()])])


def near_limit_state(model):
    """Standing, right_j2 5 cm under its upper limit moving towards it at 0.5 rad/s."""
    j = model.indices.joints[JOINT]
    q = model.DefaultPositions(joints={"right_j3": math.pi / 2})
    q[j.q] = j.upper - 0.05
    v = np.zeros(model.nv)
    v[j.v] = 0.5
    return q, v, j


def test_a_joint_driven_past_its_bound_is_saturated_and_the_com_level_keeps_its_command(model):
    off, on = controls(model)
    q, v, j = near_limit_state(model)
    level = on.joint_limit_level
    k = level.names.index(JOINT)
    hi = level.Bounds(q, v)[1][k]
    r_off = off.Compute(q, v, FLAT, reach_skill(1.8), 1.0)
    r_on = on.Compute(q, v, FLAT, reach_skill(1.8), 1.0)
    assert r_off.status.valid and r_on.status.valid
    qdd_off = kkt_accelerations(model, q, v, r_off.tau)[0]
    qdd_on = kkt_accelerations(model, q, v, r_on.tau)[0]
    print(f"\n{JOINT}: bound {hi:.2f} rad/s^2, without the level {qdd_off[j.v]:.2f}, "
          f"with it {qdd_on[j.v]:.6f}; saturated {r_on.status.joint_limits_saturated}, "
          f"{r_on.status.passes} passes")
    assert qdd_off[j.v] > hi + 1.0
    assert r_on.status.joint_limits_saturated == (JOINT,)
    assert abs(qdd_on[j.v] - hi) <= RTOL * max(abs(hi), 1.0)
    com = r_on.jacobians[0] @ qdd_on + r_on.drifts[0]
    u = r_on.commands[0]
    assert np.linalg.norm(com - u) <= RTOL * max(np.linalg.norm(u), 1e-3)


def test_a_joint_pulled_away_from_its_limit_is_left_free(model):
    off, on = controls(model)
    q, v, _ = near_limit_state(model)
    v[:] = 0.0
    r_off = off.Compute(q, v, FLAT, reach_skill(1.0), 1.0)
    r_on = on.Compute(q, v, FLAT, reach_skill(1.0), 1.0)
    assert r_on.status.joint_limits_saturated == ()
    assert r_on.status.passes == 1
    assert np.array_equal(r_on.tau, r_off.tau)


def test_random_states_end_within_the_bounds(model):
    # Passes enough for every state here (at most 5 needed, measured); with the
    # default 4, 8 of these 40 states are cut short and left to the hard stops.
    on = WholeBodyControl(model, apply_torque_limits=False,
                          joint_limit_guard=JointLimitGuardConfig(enabled=False),
                          joint_limits=JointLimitLevelConfig(enabled=True, max_passes=10))
    level = on.joint_limit_level
    n_saturated = 0
    for q, v in random_states(model, np.random.default_rng(77), 40):
        r = on.Compute(q, v, FLAT, kinesthetic(), 1.0)
        assert r.status.valid, r.status.fault
        qdd = kkt_accelerations(model, q, v, r.tau)[0][level.v_idx]
        lo, hi = level.Bounds(q, v)
        scale = np.maximum(1.0, np.maximum(abs(lo), abs(hi)))
        over = np.maximum(qdd - hi, lo - qdd) / scale
        assert r.status.passes < level.config.max_passes  # it converged
        assert np.all(over <= RTOL), (level.names, over)
        for name in r.status.joint_limits_saturated:
            k = level.names.index(name)
            assert min(abs(qdd[k] - hi[k]), abs(qdd[k] - lo[k])) <= RTOL * scale[k]
        n_saturated += bool(r.status.joint_limits_saturated)
    print(f"\n{n_saturated} of 40 random states had a joint saturated")
    assert n_saturated >= 5  # the random states do reach the bounds


def test_config_errors_name_the_field(model):
    with pytest.raises(ValueError, match="joint_limits.omega"):
        JointLimitLevelConfig(omega=0.0).Validate()
    with pytest.raises(ValueError, match="joint_limits.max_passes"):
        JointLimitLevelConfig(max_passes=0).Validate()
    with pytest.raises(ValueError, match="joint_limits.margin"):
        JointLimitLevel(model, JointLimitLevelConfig(margin=2.0))
    with pytest.raises(ValueError, match="scenario.joint_limits.margin"):
        apply_overrides(Scenario(), ["joint_limits.margin=-1"]).Validate()


@pytest.mark.slow  # 3 s of closed loop
def test_closed_loop_the_joint_stays_off_its_stop():
    q_max, _, j, tilt_max = reach(False, ["joint_limits.enabled=true"])
    print(f"\nlevel on: {JOINT} peak {q_max:.4f} rad (limit {j.upper:.4f}); base tilt max "
          f"{tilt_max:.2f} deg")
    assert j.upper - q_max >= 0.01
    assert q_max > j.upper - 0.1  # it does go to the bound (the task asks for 1.8 rad)
    assert tilt_max < 2.0
