"""Horizontal centre of mass (2): the CoM's world x, y. Its goal defaults to the
horizontal centre of the three wheel contact points (the paper's balance goal)."""

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from dreamer_drake.tasks.goal import Goal
from dreamer_drake.tasks.task import Task, TaskKinematics


class ComTask(Task):
    dim = 2
    default_svd_threshold = 1e-5  # 1/kg: the CoM's inverse inertia is ~1/70

    def __init__(self, name="com", *, goal=None, **kwargs):
        # goal None: track the support centroid (the wheel-contact centre) each tick.
        super().__init__(name, goal=goal, **kwargs)

    def Kinematics(self, tick):
        plant, ctx, W = tick.model.plant, tick.context, tick.model.world_frame
        instances = [tick.model.model_instance]
        p = plant.CalcCenterOfMassPositionInWorld(ctx, instances)
        J = plant.CalcJacobianCenterOfMassTranslationalVelocity(
            ctx, instances, JacobianWrtVariable.kV, W, W)
        bias = plant.CalcBiasCenterOfMassTranslationalAcceleration(
            ctx, instances, JacobianWrtVariable.kV, W, W)
        return TaskKinematics(p[:2], J[:2] @ tick.v, J[:2], bias[:2])

    def GoalAt(self, tick):
        if self.goal is not None:
            return self.goal
        return Goal(support_centroid(tick.contacts)[:2], 2)


def support_centroid(contacts, wheels=(0, 1, 2)) -> np.ndarray:
    """Centre of the wheel contact points (world)."""
    return np.mean([contacts.wheel(i).contact for i in wheels], axis=0)
