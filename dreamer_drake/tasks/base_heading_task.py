"""The base's heading (1): its world yaw, a PD to the goal yaw (rad).

Why a task of its own: placed above the CoM level it takes the base's yaw out of the
CoM level's reach. With the upper body at its joint limits (the joint-limit level
saturating the hip and arm), the one motion left that moves the CoM relative to the
support centroid is the whole robot turning about its vertical axis (it rotates the
CoM's offset): the CoM level then spun the base (measured on the +-9 deg tilting
platform: 1.4 rad of yaw, the wheels slipping, a fall at 12.8 s). With this level
above it the yaw held, but the CoM level then accelerated the base like a cart and it
ran off the platform (a fall at 12.6 s): in no scenario yet.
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
