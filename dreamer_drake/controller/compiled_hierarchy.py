"""Algorithm 1 on the compiled core (cpp/hierarchy.cpp): the same pass as
WholeBodyControl._HierarchyReference, with the tasks' kinematics and commands gathered
here and every matrix product of the levels done in one call.

The tasks' commands u_k do not depend on the hierarchy (they are functions of the
state, the goal and the gains), so they are evaluated before the call; the posture
level's command, which does (through its controllable directions), is formed inside
it from the posture error."""

import numpy as np

from dreamer_drake import _core
from dreamer_drake.controller.control_status import ControlResult, ControlStatus, LevelStatus
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS
from dreamer_drake.tasks import PostureTask

_LAW = {"weighted": 0, "weighted_static": 1, "projection": 2}


def posture_selection(task, nu: int) -> np.ndarray:
    """S (dim x nu): posture joint j -> its motor (the projection law's map)."""
    S = np.zeros((task.dim, nu))
    for i, joint in enumerate(task.joints):
        if joint not in ACTUATED_JOINTS:
            raise ValueError(f"task '{task.name}': joint '{joint}' has no motor; the "
                             "projection law needs actuated posture joints")
        S[i, ACTUATED_JOINTS.index(joint)] = 1.0
    return S


def _level_input(level, kins, tick, skill, memory, filter_tau, nu):
    tasks = level.tasks
    if len(kins) == 1:
        J, Jdot_v = kins[0].J, kins[0].Jdot_v
    else:
        J = np.vstack([k.J for k in kins])
        Jdot_v = np.concatenate([k.Jdot_v for k in kins])
    if len(tasks) == 1:
        task = tasks[0]
        yields = np.full(task.dim, float(task.yields_to_external_force))
        mask = task.CompensationMask()
        threshold = task.svd_threshold
    else:
        yields = np.concatenate([np.full(t.dim, float(t.yields_to_external_force))
                                 for t in tasks])
        mask = np.concatenate([t.CompensationMask() for t in tasks])
        threshold = max(t.svd_threshold for t in tasks)
    if len(tasks) == 1 and isinstance(tasks[0], PostureTask):
        task, kin = tasks[0], kins[0]
        goal = task.GoalAt(tick)
        law = skill.posture_law
        history = None
        if law == "weighted":
            history = memory.projectors.get(task.name)
            if not isinstance(history, _core.ProjectorHistory):
                history = None  # none yet (or the reference backend's)
        S = posture_selection(task, nu) if law == "projection" else None
        return _core.posture_level(
            J, Jdot_v, yields, mask, threshold, _LAW[law], kin.x - goal.position(tick.t),
            kin.xd - goal.velocity(tick.t), np.asarray(goal.acceleration(tick.t), float),
            task.kp, task.kd, S, history, filter_tau), J, Jdot_v
    cmds = [task.Command(tick, k) for task, k in zip(tasks, kins)]
    if len(cmds) == 1:
        u, e = cmds[0]
    else:
        u = np.concatenate([c[0] for c in cmds])
        e = np.concatenate([c[1] for c in cmds])
    return _core.task_level(J, Jdot_v, np.asarray(u, float), np.asarray(e, float), yields,
                            mask, threshold), J, Jdot_v


_NO_VALUES = np.zeros(0)


def compiled_hierarchy(control, tick, dyn, skill, memory, saturated, kinematics=None,
                       held_motors=None) -> ControlResult:
    """One pass of Algorithm 1 (the contract of WholeBodyControl._Hierarchy)."""
    nu = control._nu
    result = ControlResult(None, ControlStatus(t=tick.t), dyn)
    inputs = []
    for k_level, level in enumerate(skill.levels):
        kins = kinematics[k_level] if kinematics is not None else \
            [task.Kinematics(tick) for task in level.tasks]
        result.kinematics.append(kins)
        level_in, J, Jdot_v = _level_input(level, kins, tick, skill, memory,
                                           control.projector_filter_tau, nu)
        inputs.append(level_in)
        result.jacobians.append(J)
        result.drifts.append(Jdot_v)
    held_level, held_motor, held_value = [], [], []
    for k, motors in (held_motors or {}).items():
        for j, value in motors.items():
            held_level.append(k)
            held_motor.append(j)
            held_value.append(value)
    G, r = saturated if saturated is not None else (None, None)
    out = _core.hierarchy(dyn.phi_star, dyn.phi_star_pinv, dyn.UNbar, dyn.qdd0, dyn.qdd_ext,
                          inputs, G, r, held_level, held_motor,
                          np.array(held_value) if held_value else _NO_VALUES, tick.t)
    result.tau = out.tau
    if out.has_saturation:
        result.saturation_torque = out.saturation_torque
    for level, lo, J in zip(skill.levels, out.levels, result.jacobians):
        result.status.levels.append(LevelStatus(level.name, J.shape[0], lo.error_norm,
                                                lo.rank, lo.sigma_min, lo.feasible))
        result.level_torques.append(lo.tau)
        result.commands.append(lo.u)
        if skill.posture_law == "weighted" and len(level.tasks) == 1 and \
                isinstance(level.tasks[0], PostureTask):
            memory.projectors[level.tasks[0].name] = lo.history
    return result
