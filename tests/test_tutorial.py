"""docs/tutorial.md stands: its scenario (the YAML block that starts with `# Balance on a
5 deg ramp`), with its skill that extends `balance`, loads, builds the skill it
describes, and run for its first 2 s (the push at 1 s and 0.8 s after it; the
estimator in the loop) the robot does not fall, the CoM stays over the support and the
hand returns towards its goal after the push."""

from pathlib import Path
import re

import numpy as np

from dreamer_drake.scenario.metrics_probe import SIGNAL
from dreamer_drake.scenario.run import make_skills, run
from dreamer_drake.scenario.scenario import load_scenario

TUTORIAL = Path(__file__).resolve().parents[1] / "docs" / "tutorial.md"


def tutorial_scenario(tmp_path) -> Path:
    blocks = re.findall(r"```yaml\n(.*?)```", TUTORIAL.read_text(), re.S)
    text = next(b for b in blocks if b.startswith("# Balance on a 5 deg ramp"))
    path = tmp_path / "my_ramp_push.yaml"
    path.write_text(text)
    return path


def test_the_tutorials_scenario_stands(tmp_path):
    scenario = load_scenario(tutorial_scenario(tmp_path))
    skill = make_skills(scenario)["balance_reach"]
    assert [level.name for level in skill.levels] == ["com", "hand_base", "base", "posture"]
    assert skill.Parameters()["base.kd"] == 1.0  # the balance skill's, as the text says
    result = run(scenario=scenario, duration=2.0, progress=False)
    m = result.metrics
    assert m["fell"] is False, m
    t, y, S = result.times, result.signals, SIGNAL
    com_err = np.hypot(y[S["com_x"]] - y[S["centroid_x"]], y[S["com_y"]] - y[S["centroid_y"]])
    # Once the skill runs (0.3 s) the CoM comes over the centroid and stays there
    # through the push.
    assert np.max(com_err[t >= 1.0]) < 0.02, np.max(com_err[t >= 1.0])
    hand_err = np.linalg.norm([y[S[f"hand_base_{a}"]] - y[S[f"hand_base_goal_{a}"]]
                               for a in "xyz"], axis=0)
    assert np.nanmax(hand_err[t >= 0.5]) < 0.05, np.nanmax(hand_err[t >= 0.5])
