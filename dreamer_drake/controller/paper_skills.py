"""The paper's skills as task hierarchies with our default gains (all run-time
parameters). The posture goal of the paper: zero posture with the elbow bent 90 deg."""

import math

import numpy as np

from dreamer_drake.controller.skill import Level, Skill
from dreamer_drake.model.robot_indices import UPPER_BODY_JOINTS
from dreamer_drake.tasks import (BaseFollowHandTask, BaseHeadingTask, BaseTask, ComTask,
                                 HandBaseTask, HandPositionTask, PostureTask)


def nominal_posture() -> np.ndarray:
    """The paper's posture goal: zero, elbow (right_j3) at 90 deg."""
    q = np.zeros(len(UPPER_BODY_JOINTS))
    q[UPPER_BODY_JOINTS.index("right_j3")] = math.pi / 2
    return q


# The hand of the nominal posture, in the base frame (from the model at that pose).
NOMINAL_HAND_BASE = (0.3265, -0.2164, 1.0146)


def com_task(**kw) -> ComTask:
    # ~1.6 Hz, critically damped; the paper saturates velocity and acceleration.
    args = dict(kp=25.0, kd=10.0, max_velocity=0.10, max_acceleration=1.0)
    args.update(kw)
    return ComTask(**args)


def posture_task(goal=None, **kw) -> PostureTask:
    args = dict(kp=30.0, kd=11.0, goal=nominal_posture() if goal is None else goal)
    args.update(kw)
    return PostureTask(**args)


def base_damping_task(**kw) -> BaseTask:
    # A light, compliant damping (~70 N per m/s on the 70 kg robot): a person pulling
    # the hand at the paper's 0.35 m/s feels ~25 N of it.
    args = dict(kp=0.0, kd=1.0)
    args.update(kw)
    return BaseTask(**args)


def balance_skill(*, base_hold_kp: float = 0.0, posture_law="weighted", **com_kw) -> Skill:
    """CoM > base (damping, or holding its place with base_hold_kp > 0) > posture."""
    return Skill("balance", [Level([com_task(**com_kw)]),
                             Level([base_damping_task(kp=base_hold_kp)]),
                             Level([posture_task()])], posture_law=posture_law)


# The kinesthetic skill's CoM goal moves this far downhill per unit tan(slope) (m): 2 cm
# at 8 deg. Measured, one compressed 8 deg climb (true state): with the paper's goal
# (0) the arm folded into its stops and the robot fell at 8.6 s; with 0.14 m it
# climbed 0.94 m, CoM error max 2.0 cm (ComTask's docstring says why).
KINESTHETIC_COM_SLOPE_OFFSET = 0.14


def kinesthetic_skill(hand_base_goal=NOMINAL_HAND_BASE, *, hand_kp=100.0, hand_kd=20.0,
                      follow_kp=5.0, follow_kd=4.0, max_speed=0.5,
                      com_slope_offset=KINESTHETIC_COM_SLOPE_OFFSET,
                      posture_law="weighted", name="kinesthetic",
                      heading_gains=None) -> Skill:
    """The slope skill: CoM > hand relative to base > base following the hand >
    posture. The paper's hierarchy plus a base level below the hand: the base drives
    where the person pulls the hand (BaseFollowHandTask; follow_kp 0 makes it a plain
    damping of the base, the paper's passive base). com_slope_offset 0: the paper's
    CoM goal (the centroid) on slopes too. heading_gains (kp, kd): a heading level
    (BaseHeadingTask, yaw goal 0) between the CoM and the hand (the steep ramp's
    skill, kinesthetic_steep: diagrams/slope_16deg.yaml says why)."""
    hand = HandBaseTask(kp=hand_kp, kd=hand_kd, goal=hand_base_goal)
    com = com_task()
    com.SetParameter("slope_offset", com_slope_offset)
    heading = [] if heading_gains is None else \
        [Level([BaseHeadingTask(kp=heading_gains[0], kd=heading_gains[1])])]
    return Skill(name, [
        Level([com]),
        *heading,
        Level([hand]),
        Level([BaseFollowHandTask(kp=follow_kp, kd=follow_kd, max_velocity=max_speed,
                                  hand_task=hand)]),
        Level([posture_task()])], posture_law=posture_law)


def hand_tracking_skill(goal, *, kp=160.0, eta=0.9, posture_law="weighted") -> Skill:
    """Hand (world) > base damping > posture, Kd = eta 2 sqrt(Kp) (paper Fig. 5); goal a
    point or a trajectory. The CoM is not a task here (the paper's tracking skill)."""
    return Skill("hand_tracking", [
        Level([HandPositionTask(kp=kp, kd=eta * 2 * math.sqrt(kp), goal=goal)]),
        Level([base_damping_task(kp=50.0, kd=15.0)]),
        Level([posture_task()])], posture_law=posture_law)


def hold_skill() -> Skill:
    """Posture held stiffly, base damped, no CoM task: the powered-down robot's brakes
    (the state machine's skill while the upper body is not enabled)."""
    return Skill("hold", [Level([base_damping_task(kd=8.0)]),
                          Level([posture_task(kp=100.0, kd=20.0)])])


def safe_skill() -> Skill:
    """The state machine's safe skill (emergency stop, safety trigger): as `hold`, the
    base motors masked (wheel damping only)."""
    return Skill("safe", [Level([base_damping_task(kd=8.0)]),
                          Level([posture_task(kp=100.0, kd=20.0)])], base_enabled=False)


def builtin_skills() -> dict:
    """name -> Skill of every skill the package provides."""
    skills = [hold_skill(), safe_skill(), balance_skill(), kinesthetic_skill(),
              kinesthetic_skill(name="kinesthetic_steep", heading_gains=(16.0, 8.0)),
              hand_tracking_skill(goal=(0.45, -0.2, 1.0))]
    return {s.name: s for s in skills}
