"""Operational tasks of the whole-body controller, one concept per file."""

from dreamer_drake.tasks.goal import Goal
from dreamer_drake.tasks.task import Task, TaskKinematics, TickData
from dreamer_drake.tasks.com_task import ComTask, support_centroid
from dreamer_drake.tasks.hand_position_task import HandPositionTask
from dreamer_drake.tasks.hand_base_task import HandBaseTask
from dreamer_drake.tasks.hand_orientation_task import HandOrientationTask
from dreamer_drake.tasks.posture_task import PostureTask
from dreamer_drake.tasks.joint_task import JointTask
from dreamer_drake.tasks.base_task import BaseTask
from dreamer_drake.tasks.base_follow_hand_task import BaseFollowHandTask
from dreamer_drake.tasks.base_heading_task import BaseHeadingTask

TASK_TYPES = {
    "com": ComTask,
    "hand_position": HandPositionTask,
    "hand_base": HandBaseTask,
    "hand_orientation": HandOrientationTask,
    "posture": PostureTask,
    "joint": JointTask,
    "base": BaseTask,
    "base_follow_hand": BaseFollowHandTask,
    "base_heading": BaseHeadingTask,
}
