"""The paper's experiments as scenario runs with their targets (issue 7), shortened for
the suite (stated per test); the full-length runs and their figures are in README.md.

  * kinesthetic slope climbing, 7 deg (diagrams/slope_7deg.yaml), true state: the
    paper's timeline compressed (upper body at 0.5 s, base at 1 s, the pull from 2 s)
    and ONE climb instead of three (the person's hand target 1.24 m ahead and 0.11 m up
    in 6 s, then held): no fall, CoM error <= 3 cm (issue target), climbed >= 0.7 m
    up the ramp (the paper: about 0.9 m; the full run: 0.86 m), base speed <= 0.5 m/s
    (the follow task's limit) and the wheels slipping (> 5 cm/s) under 5 % of the time;
  * hand square (diagrams/hand_rectangle.yaml), true state: the first two sides (1 s
    + 6 s): RMS <= 1 mm, max <= 3 mm (issue targets).
"""

from pathlib import Path

import pytest

from dreamer_drake.scenario.run import run
from dreamer_drake.scenario.scenario import apply_overrides, load_scenario

pytestmark = pytest.mark.slow
DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"


def scenario(name, overrides):
    return apply_overrides(load_scenario(DIAGRAMS / f"{name}.yaml"), overrides)


def test_slope_7deg_one_climb_true_state():
    s = scenario("slope_7deg", [
        "state_source=true_state",
        "events=[{kind: enable_upper_body, time: 0.5}, {kind: enable_base, time: 1.0}]",
        "disturbances.person.start_time=2.0",
        "disturbances.person.waypoints=[[2.0, 0, 0, 0], [8.0, 1.24, 0, 0.11], [11.0, 1.24, 0, 0.11]]",
        "duration=11.0"])
    m = run(scenario=s, progress=False).metrics
    print(f"\nslope 7 deg, one climb: climbed {m['distance_climbed_m']:.3f} m, CoM error max "
          f"{m['com_error_max_m'] * 100:.2f} cm, base speed max {m['base_speed_max_mps']:.3f} "
          f"m/s, hand-base error max {m['hand_base_error_max_m'] * 100:.1f} cm, slip "
          f"fraction {m['wheel_slip_fraction']:.4f}, real-time x{m['realtime_factor']:.2f}")
    assert m["fell"] is False, m
    assert m["com_error_max_m"] <= 0.03, m
    assert m["distance_climbed_m"] >= 0.7, m
    assert m["base_speed_max_mps"] <= 0.5 + 0.02, m
    assert m["wheel_slip_fraction"] < 0.05, m


def test_hand_square_two_sides_true_state():
    s = scenario("hand_rectangle", ["state_source=true_state", "duration=7.0"])
    m = run(scenario=s, progress=False).metrics
    print(f"\nhand square, two sides: RMS {m['hand_error_rms_m'] * 1000:.3f} mm, max "
          f"{m['hand_error_max_m'] * 1000:.3f} mm")
    assert m["fell"] is False
    assert m["hand_error_rms_m"] <= 0.001, m
    assert m["hand_error_max_m"] <= 0.003, m
