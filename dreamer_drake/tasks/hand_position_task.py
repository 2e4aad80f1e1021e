"""Hand position in world (3): the `hand` frame's origin (the hand midpoint)."""

from pydrake.multibody.tree import JacobianWrtVariable
import numpy as np

from dreamer_drake.tasks.task import Task, TaskKinematics


class HandPositionTask(Task):
    dim = 3
    yields_to_external_force = True  # the person moves the hand against its stiffness
    default_svd_threshold = 1e-3  # 1/kg: the hand's inverse inertia is ~0.1-1

    def __init__(self, name="hand", **kwargs):
        super().__init__(name, **kwargs)

    def Kinematics(self, tick):
        plant, ctx, W = tick.model.plant, tick.context, tick.model.world_frame
        H = tick.model.hand_frame
        p = plant.CalcPointsPositions(ctx, H, np.zeros(3), W).reshape(3)
        J = tick.model.HandJacobian(ctx)
        bias = plant.CalcBiasTranslationalAcceleration(ctx, JacobianWrtVariable.kV, H,
                                                       np.zeros(3), W, W).reshape(3)
        return TaskKinematics(p, J @ tick.v, J, bias)
