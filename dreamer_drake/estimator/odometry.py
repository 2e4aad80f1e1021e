"""The odometry (the module docstring of estimator.py, step 4): the base's twist from
the encoder joint speeds through the wheels' rows of the constraint model, J_c v = s
(s: the rolling rows' slip from the wheels' creep; zero: rolling without slip)."""

import math

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from dreamer_drake.constraints import WheelContactPoint
from dreamer_drake.estimator.attitude import cross
from dreamer_drake.model.robot_indices import WHEEL_JOINTS


class WheelKinematics:
    """The wheels' kinematics on the control model's plant (its own context)."""

    def __init__(self, model):
        self.model = model
        self.nv = model.nv
        self._ctx = model.plant.CreateDefaultContext()
        self.wheel_bodies = model.wheel_bodies
        self.wheel_points = [WheelContactPoint(model, i) for i in range(len(WHEEL_JOINTS))]
        self.radius = np.array([w.radius for w in self.wheel_points])

    def Centres(self, q) -> np.ndarray:
        """(3, 3): the wheel centres in world at positions q."""
        plant, ctx = self.model.plant, self._ctx
        plant.SetPositions(ctx, q)
        return np.array([plant.EvalBodyPoseInWorld(ctx, b).translation()
                         for b in self.wheel_bodies])

    def Rows(self, q, normals) -> np.ndarray:
        """The 6 wheel rows of J_c (3 rolling, then 3 normal; the same rows as
        MakeDreamerConstraints, wire left out) at positions q, computed without the
        J̇v terms the controller needs and the estimator does not."""
        plant, ctx, W = self.model.plant, self._ctx, self.model.world_frame
        plant.SetPositions(ctx, q)
        rows = np.empty((6, self.nv))
        for i, wheel in enumerate(self.wheel_points):
            X_WF = plant.EvalBodyPoseInWorld(ctx, wheel.body)
            R_WF = X_WF.rotation().matrix()
            a = R_WF[:, 2]
            n = normals[3 * i:3 * i + 3]
            n = n / math.sqrt(n @ n)
            sn = n - (n @ a) * a
            c_hat = sn / math.sqrt(sn @ sn)
            u = cross(a, n)
            u /= math.sqrt(u @ u)
            p_F = np.zeros((3, 2))
            p_F[:, 1] = R_WF.T @ (-wheel.radius * c_hat)
            J = plant.CalcJacobianTranslationalVelocity(
                ctx, JacobianWrtVariable.kV, wheel.frame, p_F, W, W)
            rows[i] = u @ J[3:6]
            rows[3 + i] = n @ J[0:3]
        return rows


def creep(rolling_creep, wheel_torques, wheel_radius) -> np.ndarray:
    """The rolling rows' slip (3, m/s), -rolling_creep tau / R per wheel from the
    wheels' measured motor torques; zero where a torque is not finite (the odometry
    then assumes rolling, as with rolling_creep 0)."""
    if rolling_creep == 0:
        return np.zeros(len(WHEEL_JOINTS))
    tau = np.asarray(wheel_torques, float)
    tau = np.where(np.isfinite(tau), tau, 0.0)
    return -rolling_creep * tau / wheel_radius


def odometry(J, v, joint_cols, base_v, omega_world, source, slip=None):
    """Base (linear velocity, angular velocity) in world from J_c v = s (J: the wheel
    rows, WheelKinematics.Rows; s: the rolling rows' slip, creep(); None: zero), and the
    angular velocity of the constraints alone; source "gyro": the angular velocity is
    omega_world, "constraints": the constraints' one."""
    rhs = -J[:, joint_cols] @ v[joint_cols]
    if slip is not None:
        rhs[:3] += slip  # the rolling rows come first (WheelKinematics.Rows)
    J_b = J[:, base_v]
    twist = np.linalg.solve(J_b, rhs)
    if source == "gyro":
        # Least squares by the normal equations (A is 6 x 3 and well conditioned: the
        # wheels' rolling and normal directions span the three axes).
        A = J_b[:, 3:6]
        v_lin = np.linalg.solve(A.T @ A, A.T @ (rhs - J_b[:, 0:3] @ omega_world))
        return v_lin, omega_world, twist[0:3]
    return twist[3:6], twist[0:3], twist[0:3]
