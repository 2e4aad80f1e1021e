"""Generates docs/skills.md from the code: the built-in skills' levels with their tasks,
gains, saturations and goals (controller/paper_skills.py), the task types and their
run-time parameters, where the robot, its hand and the terrain's features start, the
operator events and the metrics. `python -m dreamer_drake.scenario.skill_docs >
docs/skills.md`; a test checks it is current."""

import math

import numpy as np

from dreamer_drake.controller.paper_skills import NOMINAL_HAND_BASE, builtin_skills
from dreamer_drake.model.robot_indices import UPPER_BODY_JOINTS
from dreamer_drake.model.terrain import TerrainConfig
from dreamer_drake.scenario.metrics import METRIC_INFO
from dreamer_drake.scenario.scenario import InitialPoseConfig
from dreamer_drake.skills.operator_events import EVENT_KINDS, EVENT_MEANINGS
from dreamer_drake.tasks import TASK_TYPES
from dreamer_drake.tasks.task import Task

# One line per built-in skill: what it is for.
PURPOSE = {
    "hold": "what runs while the upper body is not enabled: the posture held stiffly, "
            "the base damped, no CoM task (the powered-down robot's brakes)",
    "safe": "the safety skill (emergency stop, a safety trigger): as `hold`, the wheel "
            "motors off",
    "balance": "balance on the spot: the CoM over the support centroid, the base damped, "
               "the posture",
    "kinesthetic": "the paper's slope climbing: the CoM, the hand held relative to the "
                   "base, the base following where a person pulls the hand",
    "kinesthetic_steep": "the steep ramp's variant: a heading level above the hand",
    "hand_tracking": "the paper's hand tracking (Fig. 5): the hand to a world goal, "
                     "Kd = 0.9 * 2 sqrt(Kp)",
}


def _num(v) -> str:
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return f"{v:g}"


def _goal(task) -> str:
    goal = task.goal
    if goal is None:
        return "default (" + ("the support centroid" if task.name == "com" or
                              type(task).__name__ == "ComTask" else "the state at start") + ")"
    if goal.is_trajectory:
        return "a trajectory"
    value = np.asarray(goal.position(0.0), float)
    if type(task).__name__ in ("PostureTask", ) and value.size == len(UPPER_BODY_JOINTS):
        bent = [f"{j} {math.degrees(a):g} deg" for j, a in zip(UPPER_BODY_JOINTS, value) if a]
        return "zero" + (", " + ", ".join(bent) if bent else "")
    return "[" + ", ".join(f"{v:g}" for v in value) + "]"


def _skill_section(skill) -> list:
    lines = [f"### `{skill.name}`", "", PURPOSE.get(skill.name, ""), "",
             f"Posture law `{skill.posture_law}`; upper body "
             f"{'on' if skill.upper_body_enabled else 'off'}, base motors "
             f"{'on' if skill.base_enabled else 'off (damping only)'}.", "",
             "| level | task (type) | kp (1/s^2) | kd (1/s) | max_velocity | "
             "max_acceleration | goal | other parameters |",
             "|---|---|---|---|---|---|---|---|"]
    type_names = {cls: name for name, cls in TASK_TYPES.items()}
    for k, level in enumerate(skill.levels):
        for task in level.tasks:
            p = task.Parameters()
            other = ", ".join(f"{key} {_num(p[key])}" for key in task.extra_parameters
                              if p[key])
            lines.append(f"| {k} | `{task.name}` ({type_names.get(type(task), '?')}) | "
                         f"{_num(p['kp'])} | {_num(p['kd'])} | {_num(p['max_velocity'])} | "
                         f"{_num(p['max_acceleration'])} | {_goal(task)} | {other or '-'} |")
    return lines + [""]


def _task_types() -> list:
    lines = ["| type | class | dimension | default svd_threshold | its own parameters (default) |",
             "|---|---|---|---|---|"]
    for name, cls in TASK_TYPES.items():
        dim = cls.dim if cls.dim else "its joints"
        extra = ", ".join(f"`{k}` {_num(v)}" for k, v in cls.extra_parameters.items())
        lines.append(f"| `{name}` | {cls.__name__} | {dim} | {_num(cls.default_svd_threshold)}"
                     f" | {extra or '-'} |")
    return lines


def render() -> str:
    terrain, pose = TerrainConfig(), InitialPoseConfig()
    skills = builtin_skills()
    hx, hy, hz = NOMINAL_HAND_BASE
    lines = [
        "# Skills, events and metrics",
        "",
        "Generated from the code by `python -m dreamer_drake.scenario.skill_docs > "
        "docs/skills.md`",
        "(the built-in skills are `controller/paper_skills.py`); a test checks it is current.",
        "How to write a skill and a scenario of one's own, step by step, is in",
        "[tutorial.md](tutorial.md); every scenario field is in",
        "[diagrams/FIELDS.md](../diagrams/FIELDS.md).",
        "",
        "## Writing a skill",
        "",
        "A skill is a task hierarchy: levels, the highest priority first, each one or more",
        "tasks. A scenario's `skills:` section defines skills in one of two ways:",
        "",
        "- its own `levels`, every task with its type, gains, goal and saturations "
        "(a gain left out is 0);",
        "- `extends: <skill>` (a built-in one below, or one defined earlier in the file), "
        "then only what differs: `parameters` ('task.param': value), `goals` (task: goal), "
        "`insert_levels` (placed above the task `insert_before`, by default above the "
        "posture), `posture_law`, `upper_body_enabled`, `base_enabled`. A skill named as "
        "a built-in one replaces it (`name: balance, extends: balance` retunes it).",
        "",
        "Every task's run-time parameters are `kp`, `kd` (1/s^2, 1/s, every axis), `goal`,",
        "`max_velocity` (the PD's velocity demand per axis; inf: off), `max_acceleration`",
        "(|u|; inf: off) and `svd_threshold` (the level's truncated SVD), and the type's",
        "own (below). The same names set a skill's parameters from the scenario",
        "(`skill_parameters: {balance.com.kp: 40}`) and from Meshcat's sliders.",
        "",
        "## Built-in skills",
        "",
    ]
    for name in skills:
        lines += _skill_section(skills[name])
    lines += ["## Task types", ""] + _task_types() + [
        "",
        "A `com` task's goal is an offset (m) from the support centroid, [0, 0] by default;",
        "a `base` task's is [x, y, yaw] in the world (m, rad), [0, 0, 0] by default; a",
        "`posture` task's the paper's posture (zero, elbow `right_j3` 90 deg);",
        "the others need a `goal` or a `path`. The TaskConfig fields of each type are in",
        "[FIELDS.md](../diagrams/FIELDS.md) (`skills[].levels[].`).",
        "",
        "## Where things start",
        "",
        f"- The robot: its base at `initial_pose` (x {_num(pose.x)} m, y {_num(pose.y)} m, "
        f"heading {_num(pose.yaw_deg)} deg by default) standing on the terrain, the joints "
        f"at `initial_pose.joints_deg` ({', '.join(f'{k} {v:g} deg' for k, v in pose.joints_deg.items())}"
        ", the others 0: the paper's posture).",
        f"- The hand in that posture: ({hx}, {hy}, {hz}) m in the base frame (x forward, "
        "z up); on flat ground at the default pose it starts there in the world too. A "
        "hand goal near it needs no large motion at the start.",
        f"- The `slope` terrain: a flat board {_num(terrain.flat_board_length)} m long "
        f"centred on x = 0, then the ramp: its foot at x = "
        f"{_num(terrain.flat_board_length / 2)} m (`terrain.flat_board_length` / 2), "
        f"{_num(terrain.ramp_length)} m long along its slope and "
        f"{_num(terrain.ramp_width)} m wide. A robot put on the ramp "
        "(`initial_pose.x` past the foot) stands on it.",
        "- The `tilt` terrain: a platform of side "
        f"{_num(terrain.tilt.size)} m under the robot, tilting about an axis in the "
        "ground plane (`terrain.tilt`).",
        "",
        "## Operator events",
        "",
        "`events:` lists them with their `time` (s); in Meshcat they are buttons.",
        "",
        "| kind | what it does |",
        "|---|---|",
    ]
    lines += [f"| `{k}` | {EVENT_MEANINGS[k]} |" for k in EVENT_KINDS]
    lines += [
        "",
        "## Metrics",
        "",
        "A run's metrics (`--metrics-json`: SI units, as the name's suffix says; the table",
        "`simulate` prints: the unit below). `metrics:` in a scenario keeps a subset.",
        "",
        "| metric | shown in | meaning |",
        "|---|---|---|",
    ]
    lines += [f"| `{name}` | {info.unit or '-'} | {info.meaning} |"
              for name, info in METRIC_INFO.items()]
    return "\n".join(lines)


if __name__ == "__main__":
    print(render())
