"""Horizontal centre of mass (2).

By default (relative=True) the task coordinate is the CoM's horizontal position
relative to the support centroid (the centre of the three wheel contact points):
x = CoM_xy - centroid_xy, goal 0 = the paper's balance goal. Rolling the whole robot
moves both equally, so the task is held by the upper body and leaves the base's
translation to the levels below (a base-damping task, or the person pulling the hand).
The centroid's velocity is that of the mean of the wheel centres (exact while the axles
are parallel to the terrain plane, where each contact point keeps a fixed offset
-R n from its wheel centre).

With relative=False the coordinate is the CoM's world x, y (absolute goal).
"""

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from dreamer_drake.tasks.task import Task, TaskKinematics


class ComTask(Task):
    dim = 2
    default_svd_threshold = 1e-5  # 1/kg: the CoM's inverse inertia is ~1/20 .. 1/70

    def __init__(self, name="com", *, goal=(0.0, 0.0), relative: bool = True, **kwargs):
        self.relative = bool(relative)
        super().__init__(name, goal=goal, **kwargs)

    def Kinematics(self, tick):
        plant, ctx, W = tick.model.plant, tick.context, tick.model.world_frame
        instances = [tick.model.model_instance]
        p = plant.CalcCenterOfMassPositionInWorld(ctx, instances)[:2]
        J = plant.CalcJacobianCenterOfMassTranslationalVelocity(
            ctx, instances, JacobianWrtVariable.kV, W, W)[:2]
        bias = plant.CalcBiasCenterOfMassTranslationalAcceleration(
            ctx, instances, JacobianWrtVariable.kV, W, W)[:2]
        if self.relative:
            wheels = [tick.contacts.wheel(i) for i in range(3)]
            p = p - support_centroid(tick.contacts)[:2]
            J = J - sum(w.J_centre[:2] for w in wheels) / 3.0
            bias = bias - sum(w.bias_centre[:2] for w in wheels) / 3.0
        return TaskKinematics(p, J @ tick.v, J, bias)


def support_centroid(contacts, wheels=(0, 1, 2)) -> np.ndarray:
    """Centre of the wheel contact points (world)."""
    return sum(contacts.wheel(i).contact for i in wheels) / len(wheels)
