"""Static poses found by a nonlinear program on the control model (independent of the
controller): the upper-body posture closest to a posture goal subject to the higher
tasks' goals (CoM over the support centroid, hand relative to the base) and the
constraints (base standing on its terrain plane, wire q_hip = q_thorax, joint limits).

Solved with scipy's SLSQP over the 9 upper-body joints (thorax follows the hip):
    minimize   |x_p - x_p,goal|^2
    subject to CoM_xy - centroid_xy = com_offset           (2, if com=True)
               p_hand^B - hand_base_goal = 0               (3, if given)
               joint limits.
"""

from dataclasses import dataclass

import numpy as np
import scipy.optimize

from dreamer_drake.constraints import WheelContactPoint
from dreamer_drake.model.robot_indices import UPPER_BODY_JOINTS, WHEEL_JOINTS


@dataclass
class StaticPose:
    q: np.ndarray  # full control-model positions
    posture: np.ndarray  # the 9 upper-body joints
    energy: float  # |x_p - goal|^2 (rad^2)
    com_residual: np.ndarray
    hand_residual: np.ndarray
    success: bool
    message: str


def _contact_centroid(model, context):
    """Centre of the wheel contacts, the terrain plane being the base's plane (the
    contact geometry of the constraint library)."""
    n = model.plant.EvalBodyPoseInWorld(context, model.base_body).rotation().matrix()[:, 2]
    v = np.zeros(model.nv)
    return np.mean([WheelContactPoint(model, i).Evaluate(context, n, v).contact
                    for i in range(len(WHEEL_JOINTS))], axis=0)


def com_and_hand(model, context):
    """(CoM_xy - centroid_xy, hand position in the base frame) at the context's state."""
    plant = model.plant
    com = plant.CalcCenterOfMassPositionInWorld(context, [model.model_instance])
    X_WB = plant.EvalBodyPoseInWorld(context, model.base_body)
    p_H = plant.CalcPointsPositions(context, model.hand_frame, np.zeros(3),
                                    model.world_frame).reshape(3)
    rel = com[:2] - _contact_centroid(model, context)[:2]
    return rel, X_WB.inverse().multiply(p_H)


def solve_static_pose(model, posture_goal, *, q_base=None, hand_base_goal=None,
                      com=True, com_offset=(0.0, 0.0), start=None, tol=1e-12,
                      restarts: int = 12, seed: int = 0) -> StaticPose:
    """The NLP above, from the goal (or `start`) and `restarts` random starts within
    the joint limits; the best feasible local minimum is returned.
    q_base: positions giving the base pose (default: level, origin)."""
    idx = model.indices
    q0 = model.DefaultPositions() if q_base is None else np.array(q_base, float)
    qi = idx.q_indices(UPPER_BODY_JOINTS)
    hip, thorax = idx.joints["hip_pitch"].q, idx.joints["thorax_pitch"].q
    lower = np.array([idx.joints[j].lower for j in UPPER_BODY_JOINTS])
    upper = np.array([idx.joints[j].upper for j in UPPER_BODY_JOINTS])
    goal = np.asarray(posture_goal, float)
    context = model.plant.CreateDefaultContext()

    def q_of(x):
        q = q0.copy()
        q[qi] = x
        q[thorax] = q[hip]
        return q

    def evaluate(x):
        model.plant.SetPositions(context, q_of(x))
        return com_and_hand(model, context)

    cons = []
    if com:
        cons.append({"type": "eq", "fun": lambda x: evaluate(x)[0] - np.asarray(com_offset)})
    if hand_base_goal is not None:
        hb = np.asarray(hand_base_goal, float)
        cons.append({"type": "eq", "fun": lambda x: evaluate(x)[1] - hb})
    rng = np.random.default_rng(seed)
    starts = [np.clip(goal if start is None else np.asarray(start, float), lower, upper)]
    starts += [rng.uniform(lower, upper) for _ in range(restarts)]
    best = None
    for x_start in starts:
        res = scipy.optimize.minimize(
            lambda x: float((x - goal) @ (x - goal)), x_start,
            jac=lambda x: 2 * (x - goal), method="SLSQP", bounds=list(zip(lower, upper)),
            constraints=cons, options={"ftol": tol, "maxiter": 500})
        rel, hand = evaluate(res.x)
        hand_res = hand - np.asarray(hand_base_goal) if hand_base_goal is not None else np.zeros(3)
        com_res = rel - np.asarray(com_offset) if com else np.zeros(2)
        feasible = bool(np.all(np.abs(com_res) < 1e-6) and np.all(np.abs(hand_res) < 1e-6))
        pose = StaticPose(q_of(res.x), res.x.copy(), float(res.fun), com_res, hand_res,
                          feasible, str(res.message))
        if best is None or (pose.success, -pose.energy) > (best.success, -best.energy):
            best = pose
    return best
