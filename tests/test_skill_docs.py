"""Skills a user writes, and their documentation.

docs/skills.md is current: it equals what `python -m dreamer_drake.scenario.skill_docs`
generates from the code (the built-in skills' levels and gains, the task types, where
things start, every operator event and metric). Regenerate it with
    python -m dreamer_drake.scenario.skill_docs > docs/skills.md

`extends`: a skill made from a built-in one (or an earlier one of the same scenario)
with what differs: parameters, goals, levels inserted, the posture law; the built-in
skill itself unchanged; bad input named on one line.
"""

import difflib
from pathlib import Path

import pytest

from dreamer_drake.controller.paper_skills import builtin_skills
from dreamer_drake.scenario.metrics import METRIC_INFO
from dreamer_drake.scenario.run import make_skills
from dreamer_drake.scenario.scenario import Scenario
from dreamer_drake.scenario import skill_docs
from dreamer_drake.skills.operator_events import EVENT_KINDS, EVENT_MEANINGS
from dreamer_drake.skills.skill_config import SkillConfig, TaskConfig, make_skill

SKILLS_MD = Path(__file__).resolve().parents[1] / "docs" / "skills.md"


def test_skills_md_is_current():
    expected = skill_docs.render()
    actual = SKILLS_MD.read_text()
    if actual.rstrip("\n") != expected.rstrip("\n"):
        diff = "".join(difflib.unified_diff(
            actual.splitlines(True), (expected + "\n").splitlines(True),
            "docs/skills.md", "skill_docs.render()", n=1))
        raise AssertionError("docs/skills.md is out of date; regenerate it with `python -m "
                             f"dreamer_drake.scenario.skill_docs > docs/skills.md`:\n{diff[:4000]}")


def test_skills_md_lists_every_skill_event_and_metric():
    text = skill_docs.render()
    for name in builtin_skills():
        assert f"### `{name}`" in text, name
    for kind in EVENT_KINDS:
        assert f"| `{kind}` | {EVENT_MEANINGS[kind]} |" in text, kind
    for name, info in METRIC_INFO.items():
        assert f"| `{name}` | {info.unit or '-'} | {info.meaning} |" in text, name
    # The balance skill's base damping, the gain a first skill of one's own gets wrong.
    assert "| 1 | `base` (base) | 0 | 1 | inf | inf | [0, 0, 0] | - |" in text


def _skills(*configs):
    return make_skills(Scenario(skills=list(configs)))


def test_extends_changes_only_what_it_says():
    skills = _skills(SkillConfig(name="stiff_balance", extends="balance",
                                 parameters={"com.kp": 40.0, "base.kd": 2.0},
                                 posture_law="projection"))
    mine, builtin = skills["stiff_balance"], skills["balance"]
    assert [lvl.name for lvl in mine.levels] == ["com", "base", "posture"]
    p, b = mine.Parameters(), builtin.Parameters()
    assert (p["com.kp"], p["base.kd"], p["posture_law"]) == (40.0, 2.0, "projection")
    assert (b["com.kp"], b["base.kd"], b["posture_law"]) == (25.0, 1.0, "weighted")
    for key in ("com.kd", "com.max_velocity", "posture.kp", "base.kp"):
        assert p[key] == b[key], key
    assert mine.levels[0].tasks[0] is not builtin.levels[0].tasks[0]


def test_extends_inserts_levels_above_the_posture_and_sets_goals():
    hand = TaskConfig(type="hand_base", kp=100.0, kd=20.0, goal=[0.38, -0.2, 1.03])
    skills = _skills(
        SkillConfig(name="reach", extends="balance", insert_levels=[[hand]]),
        SkillConfig(name="reach_high", extends="reach", goals={"hand_base": [0.38, -0.2, 1.2]}),
        SkillConfig(name="heading_first", extends="balance", insert_before="base",
                    insert_levels=[[TaskConfig(type="base_heading", kp=16.0, kd=8.0)]]))
    assert [lvl.name for lvl in skills["reach"].levels] == ["com", "base", "hand_base", "posture"]
    assert list(skills["reach_high"].task("hand_base").goal.position(0.0)) == [0.38, -0.2, 1.2]
    assert list(skills["reach"].task("hand_base").goal.position(0.0)) == [0.38, -0.2, 1.03]
    assert [lvl.name for lvl in skills["heading_first"].levels] == \
        ["com", "base_heading", "base", "posture"]


def test_a_skill_extending_the_builtin_of_its_name_replaces_it():
    skills = _skills(SkillConfig(name="balance", extends="balance",
                                 parameters={"com.kp": 36.0}))
    assert skills["balance"].Parameters()["com.kp"] == 36.0


@pytest.mark.parametrize("config, must_contain", [
    (SkillConfig(name="s", extends="balanse"),
     ["skills[0] 's'.extends", "'balanse'", "did you mean 'balance'?"]),
    (SkillConfig(name="s", extends="balance", levels=[[TaskConfig(type="com")]]),
     ["skills[0] 's'.levels", "not with `extends`"]),
    (SkillConfig(name="s", parameters={"com.kp": 3.0}, levels=[[TaskConfig(type="com")]]),
     ["skills[0] 's'.parameters", "only with `extends`"]),
    (SkillConfig(name="s", extends="balance", parameters={"com.kpp": 3.0}),
     ["skills[0] 's'.parameters", "'com.kpp'", "unknown parameter 'kpp'"]),
    (SkillConfig(name="s", extends="balance", goals={"hand": [0.4, -0.2, 1.0]}),
     ["skills[0] 's'.goals", "'hand'", "unknown task 'hand'"]),
    (SkillConfig(name="s", extends="balance", goals={"com": [0.1]}),
     ["skills[0] 's'.goals", "'com'"]),
    (SkillConfig(name="s", extends="balance", insert_before="hand",
                 insert_levels=[[TaskConfig(type="com", name="com2")]]),
     ["skills[0] 's'.insert_before", "no task 'hand'"]),
], ids=["unknown", "levels", "parameters_alone", "bad_parameter", "unknown_task_goal",
        "goal_size", "insert_before"])
def test_bad_extends_is_one_line_naming_the_field(config, must_contain):
    with pytest.raises(ValueError) as info:
        _skills(config)
    message = str(info.value)
    assert "\n" not in message
    for s in must_contain:
        assert s in message, (s, message)
