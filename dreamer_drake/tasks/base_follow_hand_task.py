"""Planar base motion (3) that follows the hand: an admittance for kinesthetic
guidance. Where the hand is displaced from its rest point in the base frame (a person
pulling it against the hand-base task above), the base drives towards it:

    v_goal = sat(kp * dz(R_z (p_HB - p_HB_goal)_xy)),
    u_xy = kd (v_goal - v),    u_yaw = heading_kp (yaw_goal - yaw) - kd yaw_rate,

with dz a dead band (so that the hand-base task's small static error does not make the
base creep) and sat a speed limit (max_velocity, on the norm). Units: kp in 1/s (m/s of
base speed per metre of hand displacement), kd in 1/s.

Why: with a purely damped base (BaseTask, kp = 0) the person's pull must reach the
base through the arm and torso, so the whole push force (gravity along a ramp,
inertia, the bump at the ramp's foot) acts at the hand, ~1 m up, and tips the robot
forward over its front wheel (measured: the 7 deg scenario fell at the ramp's foot).
Following, the wheels push the base and the person only displaces the hand a few cm.

Following the force instead (force_gain > 0, m/s per N; needs the hand force
observer): v_goal = sat(force_gain dz(F_xy)), F the person's force estimated at the
hand (TickData.hand_force), dz a dead band of force_deadband (N). Why: on a steep ramp
the CoM level above uses the arm too; at 16 deg it held the hand 19 cm ahead of its
rest point while the person pulled with 3 N, and the displacement law read that as a
pull and asked the base for its full 0.35 m/s up the ramp on the way down. The force
is the person's alone.

An optional heading hold (heading_kp > 0) pulls the yaw to the task's goal yaw (the
third goal value, world frame). Off by default: the pull on the right hand, 0.22 m off
the base's centre line, turns the base on a ramp, but a heading hold on this level
does not stop it (the model predicts the commanded yaw acceleration; the simulated
robot, whose hand the person holds, does not follow it) and raises the 7 deg climb's
CoM error; the steep skill holds the heading in a level of its own (base_heading_task).
"""

import math

import numpy as np

from dreamer_drake.tasks.base_task import BaseTask


class BaseFollowHandTask(BaseTask):
    # deadband: m of hand displacement ignored (heading_kp: BaseTask's heading hold).
    # force_gain (m/s per N, 0 = off): follow the person's force estimated at the hand
    # (TickData.hand_force, hand_force_observer.py) instead of the hand's displacement,
    # v_goal = sat(force_gain dz(F_xy)) with a dead band of force_deadband (N).
    extra_parameters = {**BaseTask.extra_parameters, "deadband": 0.01,
                        "force_gain": 0.0, "force_deadband": 5.0}

    def __init__(self, name="base_follow_hand", *, hand_task, **kwargs):
        # hand_task: the HandBaseTask whose goal is the hand's rest point (read at each
        # tick, so a goal set while running moves the rest point too). Of the base's
        # own goal only the yaw is used: the heading held.
        if not hasattr(hand_task, "goal") or getattr(hand_task, "dim", 0) != 3:
            raise ValueError(f"task '{name}': hand_task must be a hand_base task, "
                             f"got {hand_task!r}")
        self.hand_task = hand_task
        super().__init__(name, **kwargs)

    def HandDisplacement(self, tick) -> np.ndarray:
        """The hand's displacement from its rest point, planar, in world axes."""
        m, ctx = tick.model, tick.context
        X = m.plant.EvalBodyPoseInWorld(ctx, m.base_body)
        p_H = m.plant.CalcPointsPositions(ctx, m.hand_frame, np.zeros(3),
                                          m.world_frame).reshape(3)
        R = X.rotation().matrix()
        goal = self.hand_task.GoalAt(tick).position(tick.t)
        d_B = R.T @ (p_H - X.translation()) - goal
        return (R @ d_B)[:2]

    def VelocityGoal(self, d, force=None) -> np.ndarray:
        """v_goal for the hand displacement d (planar, world axes), or with force_gain
        > 0 for the estimated hand force (planar, world axes)."""
        if self._params["force_gain"] > 0:
            d, gain, db = np.asarray(force, float)[:2], self._params["force_gain"], \
                self._params["force_deadband"]
        else:
            gain, db = self.kp, self._params["deadband"]
        n = float(np.linalg.norm(d))
        if not n > db:
            return np.zeros(2)
        v = gain * (n - db) * d / n
        vmax = self._params["max_velocity"]
        speed = float(np.linalg.norm(v))
        return v * (vmax / speed) if speed > vmax else v

    def Command(self, tick, kin):
        d = self.HandDisplacement(tick)
        v_goal = self.VelocityGoal(d, tick.hand_force)
        u = self.kd * (np.array([v_goal[0], v_goal[1], 0.0]) - kin.xd)
        yaw_goal = self.GoalAt(tick).position(tick.t)[2]
        u[2] += self.HeadingHold(math.remainder(yaw_goal - kin.x[2], 2 * math.pi))
        amax = self._params["max_acceleration"]
        if math.isfinite(amax) and np.linalg.norm(u) > amax:
            u = u * (amax / np.linalg.norm(u))
        # The "error" reported for the level is the hand displacement being followed.
        return u, np.array([d[0], d[1], 0.0])
