"""The prioritized whole-body compliant controller."""

from dreamer_drake.controller.skill import Level, Skill, POSTURE_LAWS
from dreamer_drake.controller import paper_skills
from dreamer_drake.controller.whole_body_controller import WholeBodyController
from dreamer_drake.controller.whole_body_control import (
    ControlResult, ControlStatus, ControllerMemory, LevelStatus, WholeBodyControl)
