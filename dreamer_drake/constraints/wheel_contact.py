"""Kinematics of an omni wheel's ground contact (docs/design.md section 3).

For wheel i with centre C, axle unit vector a (the wheel frame's z axis, in world),
radius R and terrain normal n (unit, in world):
  s = n - (n.a) a,   ĉ = s / |s|,    contact point c = C - R ĉ,
  rolling direction u = (a x n) / |a x n|.
The rolling constraint is u^T v_m = 0 with v_m the velocity of the wheel's material
point at c; the normal constraint is n^T v_C = 0. Their J̇v terms are the exact time
derivatives of u(q)^T J_m(q) v and n^T J_C(q) v at fixed v (n is a terrain property,
constant in time):
  d/dt(u^T v_m) = u̇^T v_m + u^T (a_C - R α x ĉ - R ω x ĉ̇),
where, at v̇ = 0, a_C - R α x ĉ = bias_m - ω x (ω x (c - C)) and bias_m is Drake's
bias acceleration of the material point at c. With ȧ = ω x a:
  ṡ = -(n.ȧ) a - (n.a) ȧ,  ĉ̇ = (I - ĉĉ^T) ṡ / |s|,  u̇ = (I - uu^T)(ȧ x n) / |a x n|.
"""

from dataclasses import dataclass

import math

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from dreamer_drake import _core
from dreamer_drake.model.robot_indices import WHEEL_JOINTS
from dreamer_drake.vec3 import cross


@dataclass
class WheelContactKinematics:
    centre: np.ndarray  # C, world
    axle: np.ndarray  # a, world
    normal: np.ndarray  # n, world
    contact: np.ndarray  # c, world
    rolling_dir: np.ndarray  # u, world
    J_centre: np.ndarray  # (3, nv) translational Jacobian of C
    J_contact: np.ndarray  # (3, nv) of the wheel's material point at c
    bias_centre: np.ndarray  # J̇_C v, Drake's bias acceleration of C
    rolling_Jdot_v: float  # d/dt(u^T J_contact) v
    normal_Jdot_v: float  # n^T bias of C


def _unit(x, what):
    norm = math.sqrt(float(x @ x))
    if not norm > 1e-9:
        raise ValueError(f"degenerate wheel contact geometry: {what} has zero length")
    return x / norm, norm


class WheelContactPoint:
    """Evaluates WheelContactKinematics of one wheel of the control model."""

    def __init__(self, model, wheel: int, backend: str = "compiled"):
        self.backend = backend
        self.wheel = wheel
        self.name = WHEEL_JOINTS[wheel]
        self.body = model.wheel_bodies[wheel]
        self.frame = self.body.body_frame()
        self.radius = float(model.wheel_radius[wheel])
        self._plant = model.plant
        self._world = model.plant.world_frame()

    def Evaluate(self, context, normal: np.ndarray, v: np.ndarray) -> WheelContactKinematics:
        if self.backend == "compiled":
            return self._EvaluateCompiled(context, normal, v)
        return self._EvaluateReference(context, normal, v)

    def _EvaluateCompiled(self, context, normal, v) -> WheelContactKinematics:
        """The frame's origin quantities from Drake, the contact geometry in the core
        (cpp/wheel_contact.cpp): the point's Jacobian and bias shifted from the centre."""
        plant, W, F = self._plant, self._world, self.frame
        X_WF = plant.EvalBodyPoseInWorld(context, self.body)
        J = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, F,
                                              np.zeros(3), W, W)
        bias = plant.CalcBiasSpatialAcceleration(context, JacobianWrtVariable.kV, F,
                                                 np.zeros(3), W, W).get_coeffs()
        omega = plant.EvalBodySpatialVelocityInWorld(context, self.body).rotational()
        (C, a, n, c, u, J_C, J_c, bias_C, rolling, normal_jv) = _core.wheel_contact(
            X_WF.rotation().matrix(), X_WF.translation(), J, bias, omega,
            np.asarray(normal, float), v, self.radius)
        return WheelContactKinematics(C, a, n, c, u, J_C, J_c, bias_C, rolling, normal_jv)

    def _EvaluateReference(self, context, normal, v) -> WheelContactKinematics:
        plant, W, F = self._plant, self._world, self.frame
        X_WF = plant.EvalBodyPoseInWorld(context, self.body)
        R_WF = X_WF.rotation().matrix()
        C = X_WF.translation()
        a = R_WF[:, 2]
        n, _ = _unit(normal, "terrain normal")
        s = n - (n @ a) * a
        c_hat, s_norm = _unit(s, "normal projected on the wheel plane (axle parallel to the normal)")
        w = cross(a, n)
        u, w_norm = _unit(w, "axle x normal")
        c = C - self.radius * c_hat
        p_F = np.zeros((3, 2))  # columns: the centre and the contact point, in F
        p_F[:, 1] = R_WF.T @ (c - C)
        J = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, F, p_F, W, W)  # (6, nv): rows C then c
        bias = plant.CalcBiasTranslationalAcceleration(
            context, JacobianWrtVariable.kV, F, p_F, W, W)  # (3, 2)
        J_C, J_c = J[:3], J[3:]
        omega = plant.EvalBodySpatialVelocityInWorld(context, self.body).rotational()
        v_m = J_c @ v
        r = c - C
        a_dot = cross(omega, a)
        s_dot = -(n @ a_dot) * a - (n @ a) * a_dot
        c_hat_dot = (s_dot - c_hat * (c_hat @ s_dot)) / s_norm
        w_dot = cross(a_dot, n)
        u_dot = (w_dot - u * (u @ w_dot)) / w_norm
        acc = bias[:, 1] - cross(omega, cross(omega, r)) \
            - self.radius * cross(omega, c_hat_dot)
        return WheelContactKinematics(
            C, a, n, c, u, J_C, J_c, bias[:, 0],
            rolling_Jdot_v=float(u_dot @ v_m + u @ acc),
            normal_Jdot_v=float(n @ bias[:, 0]))
