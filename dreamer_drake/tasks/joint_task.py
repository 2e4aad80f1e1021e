"""A single joint (1), e.g. to hold the waist yaw on its own level."""

from dreamer_drake.tasks.posture_task import PostureTask


class JointTask(PostureTask):
    def __init__(self, name, joint: str, **kwargs):
        super().__init__(name, joints=(joint,), **kwargs)
