"""Typed configs of skills, loaded with Drake's yaml_load_typed (unknown keys are
errors), and their construction into controller Skills."""

from dataclasses import dataclass, field
import math
from typing import Optional

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from dreamer_drake.controller.paper_skills import builtin_skills, nominal_posture
from dreamer_drake.controller.skill import Level, Skill
from dreamer_drake.errors import did_you_mean
from dreamer_drake.tasks import TASK_TYPES


@dataclass
class HandPathConfig:
    """A closed polygon traced by a goal point at constant speed, smoothed at the
    corners by a minimum-jerk profile along each side (position, velocity and
    acceleration continuous)."""
    # Vertices (m), in the goal's frame (world for hand_position, base for hand_base).
    vertices: list[list[float]] = field(default_factory=list)
    # Time per side (s).
    side_time: float = 2.0
    # Start time (s) and number of laps.
    start_time: float = 0.0
    laps: int = 1


@dataclass
class TaskConfig:
    # Task type: com, hand_position, hand_base, hand_orientation, posture, joint, base,
    # base_follow_hand, base_heading.
    type: str = ""
    # Unique name in the skill (default: the type).
    name: str = ""
    # Gains (1/s^2, 1/s).
    kp: float = 0.0
    kd: float = 0.0
    # Goal values (empty: the task's default: CoM over the support centroid, posture
    # = the paper's nominal posture); hand_orientation: quaternion wxyz.
    goal: list[float] = field(default_factory=list)
    # A moving goal (hand tasks): overrides `goal`.
    path: Optional[HandPathConfig] = None
    # Saturations: of the velocity demand (per axis) and of |u|; .inf = off.
    max_velocity: float = math.inf
    max_acceleration: float = math.inf
    # Truncated-SVD threshold of the level's Lambda*^-1 (0: the task's default).
    svd_threshold: float = 0.0
    # joint task: the joint name.
    joint: str = ""
    # posture task: its joints (empty: waist, hip and the 7 arm joints).
    joints: list[str] = field(default_factory=list)
    # base_follow_hand task: the name of the hand_base task (same skill, a level
    # above) whose hand displacement the base follows; kp is then the follow gain
    # (1/s), kd the velocity gain (1/s), max_velocity the base's speed limit (m/s).
    follow: str = ""
    # base_follow_hand task: hand displacement ignored (m).
    deadband: float = 0.01
    # base_follow_hand task: > 0 follows the person's force estimated at the hand
    # (needs hand_force_observer) instead of the hand's displacement: m/s of base speed
    # per N, with a dead band of force_deadband (N).
    force_gain: float = 0.0
    force_deadband: float = 5.0
    # base and base_follow_hand tasks: the stiffness (1/s^2) holding the heading at the
    # goal's yaw (goal: [x, y, yaw]; base_follow_hand uses only the yaw; 0 off).
    heading_kp: float = 0.0
    # base and base_follow_hand tasks: the fraction (0..1) of the levels above's
    # reaction on the base's yaw that the wheels cancel (x, y stay compliant).
    yaw_compensation: float = 0.0
    # ... and of their reaction on its x and y (0: compliant to it; see BaseTask).
    xy_compensation: float = 0.0
    # com task: its goal moved downhill by this times tan(slope) on a slope (m; 0: the
    # support centroid, the paper's goal).
    slope_offset: float = 0.0
    # com task: the fraction (0..1) of the estimated hand force's moment the goal
    # makes up for (the CoP, not the CoM, at the goal; needs hand_force_observer).
    external_force_offset: float = 0.0
    # com task: 1 takes that slope from the plane through the three wheel contacts
    # instead of the mean of the wheels' terrain normals (they differ at a ramp's foot).
    slope_from_contacts: float = 0.0


@dataclass
class SkillConfig:
    # The skill's name (initial_skill, start_skill events; a built-in one's name
    # replaces it).
    name: str = ""
    # A built-in skill (docs/skills.md), or one defined earlier in the same scenario,
    # this skill starts from: its levels, gains, goals, posture law and motor switches.
    # The fields below then say what differs; `levels` must stay empty.
    extends: str = ""
    # Ordered levels, highest priority first; a level lists one or more tasks.
    levels: list[list[TaskConfig]] = field(default_factory=list)
    # With `extends`: 'task.param': value set on its tasks, e.g. {com.kp: 40, base.kd: 2}
    # (the run-time parameters of docs/skills.md: kp, kd, max_velocity, ...).
    parameters: dict[str, float] = field(default_factory=dict)
    # With `extends`: task name -> a constant goal, e.g. {hand_base: [0.35, -0.2, 1.0]}.
    goals: dict[str, list[float]] = field(default_factory=dict)
    # With `extends`: levels added, placed above the level holding the task named by
    # `insert_before` (default: above the posture level if the skill ends with one,
    # else at the end).
    insert_levels: list[list[TaskConfig]] = field(default_factory=list)
    insert_before: str = ""
    # Posture law of the posture level: weighted, weighted_static, projection (None:
    # the extended skill's, else weighted).
    posture_law: Optional[str] = None
    # Motors enabled under this skill (False: zero torque but wheel damping; None: the
    # extended skill's, else True).
    upper_body_enabled: Optional[bool] = None
    base_enabled: Optional[bool] = None


def path_trajectory(path: HandPathConfig, where: str) -> PiecewisePolynomial:
    V = np.asarray(path.vertices, float)
    if V.ndim != 2 or V.shape[1] != 3 or V.shape[0] < 2:
        raise ValueError(f"{where}.path.vertices: need a list of at least 2 points [x, y, z]")
    if not path.side_time > 0 or path.laps < 1:
        raise ValueError(f"{where}.path: side_time must be > 0 and laps >= 1")
    pts = [V[k % len(V)] for k in range(len(V) * path.laps + 1)]
    # Minimum-jerk along each side: quintic with zero end velocity and acceleration.
    times, knots = [], []
    s = np.linspace(0.0, 1.0, 11)
    blend = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
    t = path.start_time
    for a, b in zip(pts[:-1], pts[1:]):
        for k in range(len(s) - (0 if b is pts[-1] else 1)):
            times.append(t + s[k] * path.side_time)
            knots.append(a + blend[k] * (b - a))
        t += path.side_time
    times = np.array([path.start_time - 1.0] + times + [t + 1.0])
    knots = np.column_stack([pts[0]] + knots + [pts[-1]])
    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        times, knots, np.zeros(3), np.zeros(3))


# The TaskConfig fields that are run-time parameters of a task type.
TASK_PARAMETERS = {
    "base_follow_hand": ("deadband", "heading_kp", "yaw_compensation", "xy_compensation",
                         "force_gain", "force_deadband"),
    "base": ("heading_kp", "yaw_compensation", "xy_compensation"),
    "com": ("slope_offset", "external_force_offset", "slope_from_contacts"),
}
# Task types with a default goal (the others need `goal` or `path`).
DEFAULT_GOAL_TYPES = ("com", "base", "base_heading")


def make_task(config: TaskConfig, where: str, built: dict | None = None):
    """One task; `built` holds the tasks of the levels above by name."""
    if config.type not in TASK_TYPES:
        raise ValueError(f"{where}.type: unknown task type '{config.type}', allowed "
                         f"{sorted(TASK_TYPES)}")
    kwargs = dict(kp=config.kp, kd=config.kd, max_velocity=config.max_velocity,
                  max_acceleration=config.max_acceleration)
    if config.svd_threshold > 0:
        kwargs["svd_threshold"] = config.svd_threshold
    name = config.name or config.type
    goal = None
    if config.path is not None:
        goal = path_trajectory(config.path, where)
    elif config.goal:
        goal = config.goal
    cls = TASK_TYPES[config.type]
    try:
        if config.type == "joint":
            if not config.joint:
                raise ValueError("joint task needs `joint`")
            return cls(name, config.joint, goal=goal, **kwargs)
        if config.type == "posture":
            if config.joints:
                kwargs["joints"] = tuple(config.joints)
            if goal is None:
                if config.joints:
                    raise ValueError("a posture task with its own joints needs a goal")
                goal = nominal_posture()
            return cls(name, goal=goal, **kwargs)
        if config.type == "base_follow_hand":
            hand = (built or {}).get(config.follow)
            if not isinstance(hand, TASK_TYPES["hand_base"]):
                raise ValueError(f"follow: '{config.follow}' is not a hand_base task of a "
                                 f"level above; have {sorted(built or {})}")
            if goal is not None:
                kwargs["goal"] = goal
            task = cls(name, hand_task=hand, **kwargs)
        elif goal is not None:
            task = cls(name, goal=goal, **kwargs)
        elif config.type in DEFAULT_GOAL_TYPES:
            task = cls(name, **kwargs)
        else:
            raise ValueError(f"task type '{config.type}' needs a goal or a path")
        for key in TASK_PARAMETERS.get(config.type, ()):
            task.SetParameter(key, getattr(config, key))
        return task
    except (ValueError, KeyError) as e:
        raise ValueError(f"{where}: {e}") from None


def _make_levels(configs, where: str, built: dict, first: int = 0) -> list:
    levels = []
    for k, lvl in enumerate(configs, start=first):
        tasks = [make_task(t, f"{where}[{k}][{j}]", built) for j, t in enumerate(lvl)]
        built.update({t.name: t for t in tasks})
        levels.append(Level(tasks))
    return levels


def _extended(config: SkillConfig, where: str, earlier: dict) -> Skill:
    """A fresh copy of the skill `config.extends` names (built-in or an earlier
    SkillConfig of the scenario)."""
    if config.extends in earlier:
        # Made from the configs before it only: a skill that extends the built-in one
        # of its own name must not find itself.
        names = list(earlier)
        before = {n: earlier[n] for n in names[:names.index(config.extends)]}
        return make_skill(earlier[config.extends], where, before)
    builtins = builtin_skills()
    if config.extends not in builtins:
        have = sorted(set(builtins) | set(earlier))
        raise ValueError(f"{where}.extends: unknown skill '{config.extends}', have "
                         f"{have}{did_you_mean(config.extends, have)}")
    return builtins[config.extends]


def make_skill(config: SkillConfig, where: str = "skill", earlier: dict | None = None) -> Skill:
    """The Skill of a config. `earlier`: name -> SkillConfig of the skills defined before
    it in the same scenario (those `extends` may name besides the built-in ones)."""
    if not config.name:
        raise ValueError(f"{where}.name: a skill needs a name")
    where = f"{where} '{config.name}'"
    law, upper, base = config.posture_law, config.upper_body_enabled, config.base_enabled
    if not config.extends:
        for key in ("parameters", "goals", "insert_levels", "insert_before"):
            if getattr(config, key):
                raise ValueError(f"{where}.{key}: only with `extends` (a skill of its own "
                                 "lists its levels with their gains and goals)")
        levels = _make_levels(config.levels, f"{where}.levels", {})
        law = "weighted" if law is None else law
        upper = True if upper is None else upper
        base = True if base is None else base
        inactive = ()
    else:
        if config.levels:
            raise ValueError(f"{where}.levels: not with `extends` (use insert_levels, "
                             "parameters and goals to change the extended skill)")
        parent = _extended(config, where, earlier or {})
        levels = list(parent.levels)
        if config.insert_levels:
            if config.insert_before:
                at = next((k for k, lvl in enumerate(levels)
                           if config.insert_before in [t.name for t in lvl.tasks]), None)
                if at is None:
                    raise ValueError(f"{where}.insert_before: no task '{config.insert_before}' "
                                     f"in '{parent.name}'; tasks are {sorted(parent.tasks())}")
            else:
                last = levels[-1].tasks if levels else []
                at = len(levels) - 1 if len(last) == 1 and last[0].name == "posture" \
                    else len(levels)
            built = {t.name: t for lvl in levels[:at] for t in lvl.tasks}
            levels[at:at] = _make_levels(config.insert_levels, f"{where}.insert_levels",
                                         built)
        law = parent.posture_law if law is None else law
        upper = parent.upper_body_enabled if upper is None else upper
        base = parent.base_enabled if base is None else base
        inactive = parent.inactive_constraints
    try:
        skill = Skill(config.name, levels, posture_law=law, inactive_constraints=inactive,
                      upper_body_enabled=upper, base_enabled=base)
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None
    for key, value in config.parameters.items():
        try:
            skill.SetParameter(key, value)
        except (KeyError, ValueError) as e:
            raise ValueError(f"{where}.parameters: '{key}': {e.args[0]}") from None
    for task, goal in config.goals.items():
        try:
            skill.SetParameter(f"{task}.goal", goal)
        except (KeyError, ValueError) as e:
            raise ValueError(f"{where}.goals: '{task}': {e.args[0]}") from None
    return skill
