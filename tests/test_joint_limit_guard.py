"""The joint-limit guard (dreamer_drake/controller/joint_limit_guard.py) on the simulated
robot: a joint task drives right_j2 at 1.8 rad, beyond its 1.4835 rad limit, with a
PD whose velocity demand (kp/kd e ~ 3 rad/s) is three times the joint's rated speed
(0.9 rad/s). True state, 3 s, the rest of the robot balancing (CoM > joint > base >
posture).

  * guard off: the joint reaches the plant's hard stop (within 5 mrad of it)
    and overspeeds (peak over 1.5 x the rated speed): the test can tell;
  * guard on (its speed damper on too, beyond 2 x the rated speed): the joint stays at
    least 10 mrad inside the stop (its spring's equilibrium against the task's ~30
    rad/s^2 there: ~70 mrad) and its peak speed under 3.5 x the rated speed and 35 %
    of the unguarded peak (the speed guard is a damper of 200 /s on the speed beyond 2
    x the rated one, not a hard limit: against the task's 180 rad/s^2 at the start it
    lets ~0.9 rad/s of excess through);
  * the guard's torque is zero away from the limits and continuous at a zone's edge.
"""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from dreamer_drake.controller.joint_limit_guard import JointLimitGuard, JointLimitGuardConfig
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS
from dreamer_drake.scenario.run import build
from dreamer_drake.scenario.scenario import apply_overrides, Scenario

JOINT = "right_j2"
SKILL = ("skills=[{name: reach, levels: [[{type: com, kp: 25, kd: 10, max_velocity: 0.1, "
         "max_acceleration: 1.0}], [{type: joint, joint: right_j2, goal: [1.8], kp: 100, "
         "kd: 10}], [{type: base, kp: 20, kd: 9}], [{type: posture, kp: 30, kd: 11}]]}]")


def reach(guard_enabled: bool, overrides=()):
    """(peak q, peak |qd|, the JointIndex, peak base tilt in deg) of the 3 s reach."""
    s = apply_overrides(Scenario(), [SKILL, "initial_skill=reach", "state_source=true_state",
                                     "upper_body_enabled=true", "base_enabled=true",
                                     *overrides])
    diagram, parts = build(s)
    control = parts["controller"].controller.control
    # On: the position guard with the speed damper switched on (off by default).
    control.joint_limit_guard.config = JointLimitGuardConfig(
        enabled=guard_enabled, velocity_fraction=2.0, velocity_gain=200.0)
    ctx = diagram.CreateDefaultContext()
    robot = parts["robot"]
    robot.SetStanding(robot.GetMyMutableContextFromRoot(ctx),
                      joints={"right_j3": math.pi / 2})
    sim = Simulator(diagram, ctx)
    sim.Initialize()
    model = parts["model"]
    j = model.indices.joints[JOINT]
    rctx = robot.GetMyContextFromRoot(ctx)
    q_max, qd_max, tilt_max = -np.inf, 0.0, 0.0
    for k in range(1, 301):
        sim.AdvanceTo(0.01 * k)
        x = robot.GetOutputPort("true_state").Eval(rctx)
        q_max = max(q_max, x[j.q])
        qd_max = max(qd_max, abs(x[model.nq + j.v]))
        _, xq, yq, _ = x[model.indices.base_q[:4]]  # wxyz: tilt = acos(1 - 2 (x^2 + y^2))
        tilt_max = max(tilt_max, math.degrees(math.acos(min(1.0, 1 - 2 * (xq * xq + yq * yq)))))
    return q_max, qd_max, j, tilt_max


@pytest.fixture(scope="module")
def runs():
    return {enabled: reach(enabled) for enabled in (False, True)}


@pytest.mark.slow  # 3 s of closed loop
def test_without_the_guard_the_joint_hits_its_stop(runs):
    q_max, qd_max, j, _ = runs[False]
    print(f"\nguard off: {JOINT} peak {q_max:.4f} rad (limit {j.upper:.4f}), speed "
          f"{qd_max:.2f} rad/s (rated {j.velocity_limit})")
    assert j.upper - q_max < 0.005
    assert qd_max > 1.5 * j.velocity_limit


@pytest.mark.slow  # 3 s of closed loop
def test_with_the_guard_the_joint_stays_off_its_stop_and_within_its_speed(runs):
    q_max, qd_max, j, _ = runs[True]
    print(f"\nguard on: {JOINT} peak {q_max:.4f} rad (limit {j.upper:.4f}), speed "
          f"{qd_max:.2f} rad/s (rated {j.velocity_limit})")
    assert j.upper - q_max > 0.01
    assert qd_max < 3.5 * j.velocity_limit
    assert qd_max < 0.35 * runs[False][1]


def test_guard_torque_zero_inside_and_continuous_at_the_zone_edge():
    model = ControlModel()
    guard = JointLimitGuard(model, JointLimitGuardConfig(enabled=True, velocity_gain=200.0))
    j = model.indices.joints[JOINT]
    u = ACTUATED_JOINTS.index(JOINT)
    q = model.DefaultPositions(joints={"right_j3": math.pi / 2})  # elbow off its stop
    v = np.zeros(model.nv)
    M = np.ones(model.nv)
    assert np.all(guard.Torque(q, v, M) == 0.0)
    edge = j.upper - guard.config.margin
    taus = []
    for dq in (-1e-6, 1e-6, 0.05):
        q[j.q] = edge + dq
        taus.append(guard.Torque(q, v, M)[u])
    assert taus[0] == 0.0 and abs(taus[1]) < 1e-3  # no step at the edge
    assert taus[2] < 0.0  # pushes away from the upper limit
    assert np.count_nonzero(guard.Torque(q, v, M)) == 1  # only that motor
    q[j.q] = 0.0
    v[j.v] = -3.0 * j.velocity_limit  # overspeed (beyond 2 x), away from any limit
    assert guard.Torque(q, v, M)[u] > 0.0  # the damper opposes the motion
    with pytest.raises(ValueError, match="margin"):
        JointLimitGuardConfig(margin=0.0).Validate()
