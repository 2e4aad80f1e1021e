"""MetricsProbe: the true quantities a scenario's metrics are computed from, as one
vector port logged by LogVectorOutput (independent of the controller's estimate)."""

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from dreamer_drake.constraints import MakeDreamerConstraints
from dreamer_drake.controller.skill import Skill
from dreamer_drake.controller.whole_body_control import ControlStatus
from dreamer_drake.model.robot_indices import UPPER_BODY_JOINTS
from dreamer_drake.tasks import HandBaseTask, HandPositionTask, PostureTask, support_centroid

SIGNALS = ("com_x", "com_y", "centroid_x", "centroid_y",
           "hand_x", "hand_y", "hand_z", "hand_base_x", "hand_base_y", "hand_base_z",
           "hand_goal_x", "hand_goal_y", "hand_goal_z",
           "hand_base_goal_x", "hand_base_goal_y", "hand_base_goal_z",
           "base_x", "base_y", "base_z", "base_vx", "base_vy", "tilt_deg",
           "wheel_slip", "posture_error", "saturated", "status_valid", "base_yaw",
           "hand_force_x", "hand_force_y", "hand_force_z", "contact_bounds_held")
SIGNAL = {name: k for k, name in enumerate(SIGNALS)}


class MetricsProbe(LeafSystem):
    """Reads the true state (control-model layout), the true terrain normals, the active
    skill and the controller status; evaluates the control model's kinematics on the
    TRUE state: the CoM, the wheel-contact centroid and the rolling-constraint residual
    (the slip speed of each wheel's contact along its rolling direction)."""

    def __init__(self, model):
        super().__init__()
        self._model = model
        self._ctx = model.plant.CreateDefaultContext()
        self._constraints = MakeDreamerConstraints(model)
        self._rolling = [i for i, n in enumerate(self._constraints.names) if n.endswith("_rolling")]
        self._x = self.DeclareVectorInputPort("true_state", model.nq + model.nv)
        self._normals = self.DeclareVectorInputPort("true_terrain_normals", 9)
        self._skill = self.DeclareAbstractInputPort("skill", AbstractValue.Make(Skill("none")))
        self._status = self.DeclareAbstractInputPort("task_status", AbstractValue.Make(ControlStatus()))
        self._q_post = model.indices.q_indices(UPPER_BODY_JOINTS)
        self.DeclareVectorOutputPort("signals", len(SIGNALS), self._Calc)

    def _Calc(self, context, output):
        m, ctx = self._model, self._ctx
        x = self._x.Eval(context)
        q, v = x[:m.nq], x[m.nq:]
        y = np.full(len(SIGNALS), np.nan)
        if not np.all(np.isfinite(x)):
            output.SetFromVector(y)
            return
        m.plant.SetPositions(ctx, q)
        m.plant.SetVelocities(ctx, v)
        rows = self._constraints.Calc(ctx, self._normals.Eval(context).reshape(3, 3))
        com = m.plant.CalcCenterOfMassPositionInWorld(ctx, [m.model_instance])
        y[0:2] = com[:2]
        y[2:4] = support_centroid(rows.kinematics)[:2]
        X_WB = m.plant.EvalBodyPoseInWorld(ctx, m.base_body)
        p_H = m.plant.CalcPointsPositions(ctx, m.hand_frame, np.zeros(3), m.world_frame).reshape(3)
        y[4:7] = p_H
        y[7:10] = X_WB.inverse().multiply(p_H)
        skill = self._skill.Eval(context)
        t = context.get_time()
        for level in skill.levels:
            for task in level.tasks:
                if isinstance(task, HandPositionTask) and task.goal is not None:
                    y[10:13] = task.goal.position(t)
                elif isinstance(task, HandBaseTask) and task.goal is not None:
                    y[13:16] = task.goal.position(t)
                elif isinstance(task, PostureTask) and task.goal is not None and \
                        task.dim == len(UPPER_BODY_JOINTS):
                    y[23] = float(np.linalg.norm(q[self._q_post] - task.goal.position(t)))
        y[16:19] = X_WB.translation()
        y[19:21] = v[m.indices.base_v[3:5]]
        z = X_WB.rotation().matrix()[:, 2]
        y[21] = math.degrees(math.acos(max(-1.0, min(1.0, z[2]))))
        y[22] = float(np.max(np.abs(rows.J[self._rolling] @ v)))
        status = self._status.Eval(context)
        y[24] = 1.0 if status.saturated else 0.0
        y[25] = 1.0 if status.valid else 0.0
        R = X_WB.rotation().matrix()
        y[26] = math.atan2(R[1, 0], R[0, 0])
        if status.hand_force:  # the controller's estimate (hand_force_observer.py)
            y[27:30] = status.hand_force
        # The number of wheel force bounds the contact-force level held.
        y[30] = float(len(status.contact_bounds_held))
        output.SetFromVector(y)
