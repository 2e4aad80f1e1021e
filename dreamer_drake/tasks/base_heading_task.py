"""The base's heading (1): its world yaw, a PD to the goal yaw (rad).

Why a task of its own: a level of its own decides which tasks the yaw gives way to.
The built-in kinesthetic_steep skill (slope_16deg.yaml, slope_max.yaml) puts it
between the CoM and the hand: where the inequality QP's friction cones bind, the hand
gives way rather than the base turning under the hand level's reaction. Placed above
the CoM level it takes the yaw out of the CoM level's reach, which matters when the
upper body is at its joint limits and turning the whole robot is the CoM level's last
way to move the CoM; the CoM level then accelerates the base like a cart instead
(docs/experiments.md, "Balance on a tilting platform").
"""

import math

import numpy as np

from dreamer_drake.tasks.task import Task, TaskKinematics


class BaseHeadingTask(Task):
    dim = 1
    default_svd_threshold = 1e-3  # 1/(kg m^2): the base's yaw inverse inertia is ~0.1-1

    def __init__(self, name="base_heading", *, goal=(0.0,), **kwargs):
        self._J = None
        super().__init__(name, goal=goal, **kwargs)

    def Kinematics(self, tick):
        m = tick.model
        if self._J is None:
            self._J = np.zeros((1, m.nv))
            self._J[0, m.indices.base_v[2]] = 1.0  # wz, world
        R = m.plant.EvalBodyPoseInWorld(tick.context, m.base_body).rotation().matrix()
        yaw = math.atan2(R[1, 0], R[0, 0])
        return TaskKinematics(np.array([yaw]), self._J @ tick.v, self._J, np.zeros(1))

    def Error(self, x, x_goal):
        return np.array([math.remainder(float(x_goal[0] - x[0]), 2 * math.pi)])
