"""Hand position relative to the base (3), expressed in the base frame B:
x = R_WB^T (p_H - p_B). With Δp = p_H - p_B, Δv = v_H - v_B, ω the base's angular
velocity (world):
  ẋ = R^T (Δv - ω x Δp),
  ẍ = R^T (Δa - α x Δp - ω x Δv) - R^T (ω x (Δv - ω x Δp)),
so J = R^T (J_H - J_B + [Δp]x J_ω) and J̇v is the second line at v̇ = 0 (Drake's bias
accelerations of the hand point and the base origin, and of the base rotation)."""

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from dreamer_drake import _core
from dreamer_drake.tasks.task import Task, TaskKinematics
from dreamer_drake.vec3 import cross, skew


class HandBaseTask(Task):
    dim = 3
    yields_to_external_force = True  # the person moves the hand against its stiffness
    default_svd_threshold = 1e-3

    def __init__(self, name="hand_base", **kwargs):
        super().__init__(name, **kwargs)

    def Kinematics(self, tick):
        m, ctx, v = tick.model, tick.context, tick.v
        plant, W, H = m.plant, m.world_frame, m.hand_frame
        B = m.base_body.body_frame()
        kV = JacobianWrtVariable.kV
        X_WB = plant.EvalBodyPoseInWorld(ctx, m.base_body)
        p_H = plant.CalcPointsPositions(ctx, H, np.zeros(3), W).reshape(3)
        J_H = m.HandJacobian(ctx)
        J_B = plant.CalcJacobianSpatialVelocity(ctx, kV, B, np.zeros(3), W, W)  # [ω; v]
        a_H = plant.CalcBiasTranslationalAcceleration(ctx, kV, H, np.zeros(3), W, W).reshape(3)
        A_B = plant.CalcBiasSpatialAcceleration(ctx, kV, B, np.zeros(3), W, W)
        if tick.backend == "compiled":
            return TaskKinematics(*_core.relative_point(
                X_WB.GetAsMatrix34(), p_H, J_H, J_B, a_H, A_B.get_coeffs(), v))
        R = X_WB.rotation().matrix()
        dp = p_H - X_WB.translation()
        J_w, J_v = J_B[:3], J_B[3:]
        alpha_b, a_B = A_B.rotational(), A_B.translational()
        w = J_w @ v
        dv = J_H @ v - J_v @ v
        rel = dv - cross(w, dp)
        J = R.T @ (J_H - J_v + skew(dp) @ J_w)
        Jdot_v = R.T @ (a_H - a_B - cross(alpha_b, dp) - cross(w, dv) - cross(w, rel))
        return TaskKinematics(R.T @ dp, R.T @ rel, J, Jdot_v)
