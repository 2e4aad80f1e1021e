"""`dreamer-drake scenarios [NAME]`: the list has every scenario of diagrams/ with its
description; NAME shows its terrain with the ramp's foot, the robot's and the hand's
start, the skills it runs with their levels and gains, the events and pushes; an
unknown NAME is a one-line error with a "did you mean"."""

import pytest

from dreamer_drake import cli
from dreamer_drake.scenario.scenario import DIAGRAMS, load_scenario, scenario_names


def run(argv, capsys):
    try:
        code = cli.main(["scenarios", *argv])
    except SystemExit as e:
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def test_the_list_has_every_scenario_with_its_description(capsys):
    code, out, err = run([], capsys)
    assert code == 0, err
    lines = out.splitlines()
    for name in scenario_names():
        description = load_scenario(DIAGRAMS / f"{name}.yaml").description
        assert any(l.split(None, 1) == [name, description] for l in lines), (name, out)


def test_a_ramp_scenario_shows_where_things_start_and_its_skill(capsys):
    code, out, err = run(["slope_7deg"], capsys)
    assert code == 0, err
    assert "terrain: a 7 deg ramp" in out and "the ramp's foot at x = 0.9 m" in out, out
    assert "robot: the base at x 0.5 m" in out
    assert "hand: at (0.3265, -0.2164, 1.0146) m in the base frame" in out
    assert "kinesthetic (built in)" in out and "1: hand_base kp 100 kd 20" in out, out
    assert "8.00 s  enable_upper_body" in out and "person pulling the hand: 7 waypoints" in out


def test_a_scenarios_own_skill_and_pushes(capsys):
    code, out, err = run(["upper_body_compliance"], capsys)
    assert code == 0, err
    assert "touch_points (defined in the file)" in out and "2: base kp 20 kd 9" in out, out
    assert "(0.3265, -0.2164, 1.0146) m in the world" in out  # flat ground, default pose
    assert "push: right_forearm_link, force [0, 15, 0] N at 6.8 s for 0.3 s" in out, out


@pytest.mark.parametrize("name", ["slope7", "nothing_like_it"])
def test_an_unknown_name_is_one_line(name, capsys):
    code, out, err = run([name], capsys)
    assert code == 2 and "\n" not in err.strip(), err
    assert f"no scenario '{name}'" in err
    assert ("did you mean 'slope_7deg'?" in err) == (name == "slope7"), err
