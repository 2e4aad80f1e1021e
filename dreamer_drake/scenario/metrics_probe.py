"""MetricsProbe: the true quantities a scenario's metrics are computed from, as one
vector port logged by LogVectorOutput (independent of the controller's estimate)."""

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ContactResults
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
           "hand_force_x", "hand_force_y", "hand_force_z", "contact_bounds_held",
           # Per wheel (WHEEL_JOINTS order): the true slip along the rolling direction
           # (signed, m/s), the contact's load along the true terrain normal (N), and
           # the slip the controller's state implied
           # (rad/s of wheel speed, traction_control.py).
           "wheel_0_slip", "wheel_1_slip", "wheel_2_slip",
           "wheel_0_load", "wheel_1_load", "wheel_2_load",
           "wheel_0_slip_seen", "wheel_1_slip_seen", "wheel_2_slip_seen",
           # ... and the load the controller's model predicted (N, ControlStatus).
           "wheel_0_load_model", "wheel_1_load_model", "wheel_2_load_model",
           # The simulated person's true force on the hand (N, world; the hand_force_*
           # above are the controller's estimate of it).
           "person_force_x", "person_force_y", "person_force_z")
SIGNAL = {name: k for k, name in enumerate(SIGNALS)}


class MetricsProbe(LeafSystem):
    """Reads the true state (control-model layout), the true terrain normals, the active
    skill and the controller status; evaluates the control model's kinematics on the
    TRUE state: the CoM, the wheel-contact centroid and the rolling-constraint residual
    (the slip speed of each wheel's contact along its rolling direction); from the
    contact results each wheel's load (wheel_bodies: per wheel, the plant's body
    indices that touch the ground, its rollers). AddMetricsProbe wires it."""

    def __init__(self, model, wheel_bodies):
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
        self._wheel_of_body = {b: i for i, bodies in enumerate(wheel_bodies) for b in bodies}
        self._contacts = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults()))
        self._person = self.DeclareVectorInputPort("person_force", 3)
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
        slip = rows.J[self._rolling] @ v
        y[22] = float(np.max(np.abs(slip)))
        first = SIGNAL["wheel_0_slip"]
        y[first:first + len(slip)] = slip
        y[SIGNAL["wheel_0_load"]:SIGNAL["wheel_0_load"] + 3] = self._Loads(
            context, self._normals.Eval(context).reshape(3, 3))
        status = self._status.Eval(context)
        y[24] = 1.0 if status.saturated else 0.0
        y[25] = 1.0 if status.valid else 0.0
        R = X_WB.rotation().matrix()
        y[26] = math.atan2(R[1, 0], R[0, 0])
        if status.hand_force:  # the controller's estimate (hand_force_observer.py)
            y[27:30] = status.hand_force
        # The number of wheel force bounds the contact-force level held.
        y[30] = float(len(status.contact_bounds_held))
        y[SIGNAL["person_force_x"]:SIGNAL["person_force_x"] + 3] = self._person.Eval(context)
        if len(status.wheel_loads) == 3:
            y[SIGNAL["wheel_0_load_model"]:SIGNAL["wheel_0_load_model"] + 3] = status.wheel_loads
        if len(status.wheel_slip) == 3:
            y[SIGNAL["wheel_0_slip_seen"]:SIGNAL["wheel_0_slip_seen"] + 3] = status.wheel_slip
        output.SetFromVector(y)

    def _Loads(self, context, normals):
        """Per wheel, the ground's force on its rollers along its terrain normal (N)."""
        loads = np.zeros(3)
        results = self._contacts.Eval(context)
        for k in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(k)
            for body, sign in ((info.bodyB_index(), 1.0), (info.bodyA_index(), -1.0)):
                wheel = self._wheel_of_body.get(body)
                if wheel is not None:  # the force on B is contact_force(); on A its opposite
                    loads[wheel] += sign * float(normals[wheel] @ info.contact_force())
        return loads


def AddMetricsProbe(builder, model, robot, disturbances) -> MetricsProbe:
    """Adds the probe, its inputs from `robot` (SimulatedRobot, or SimulatedRobotLcm:
    the same port names) and `disturbances` (the person's force) connected; the skill
    and task_status inputs are the caller's (the controller's, or exported)."""
    probe = builder.AddNamedSystem("metrics_probe", MetricsProbe(
        model, [[b.index() for b in wheel] for wheel in robot.sim.rollers]))
    for port in ("true_state", "true_terrain_normals", "contact_results"):
        builder.Connect(robot.GetOutputPort(port), probe.GetInputPort(port))
    builder.Connect(disturbances.GetOutputPort("person_force"),
                    probe.GetInputPort("person_force"))
    return probe
