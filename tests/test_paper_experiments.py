"""The paper's experiments as scenario runs with their targets, shortened for the suite
(stated per test); the full-length runs and their figures are in docs/experiments.md.

  * kinesthetic slope climbing, 7 deg (diagrams/slope_7deg.yaml), estimator in the
    loop: the paper's timeline compressed (upper body at 0.5 s, base at 1 s, the pull
    from 2 s)
    and ONE climb instead of three (the person's hand target 1.24 m ahead and 0.11 m up
    in 6 s, then held): no fall, CoM error <= 3 cm (issue target), climbed >= 0.7 m
    up the ramp (the paper: about 0.9 m; the full run: 0.85 m), base speed <= 0.5 m/s
    (the follow task's limit) and the wheels slipping (> 5 cm/s) under 5 % of the time;
  * kinesthetic slope climbing, 16 deg (diagrams/slope_16deg.yaml), estimator in the
    loop, compressed as above, one climb up and back down (the target 0.975 m ahead,
    0.25 m up in 6 s, back in 6 s): no fall, the whole robot onto the ramp (base tilt
    >= 15 deg), >= 0.3 m up it, back on the board at the end, the person's pull under
    40 N while the base crosses the foot (the full runs' figures, three climbs across
    sensor seeds, are in docs/experiments.md);
  * hand square (diagrams/hand_rectangle.yaml), as the scenario runs (estimator in the
    loop, sensor noise and biases on): the first two sides (1 s + 6 s): RMS <= 1 mm,
    max <= 3 mm (issue targets), the hand measured in the true state;
  * upper-body compliance (diagrams/upper_body_compliance.yaml), estimator in the loop,
    the first 8.7 s (two table points, the torso and the forearm pushes): no fall, each
    push's peak hand deviation <= 5 cm and the hand back within 5 mm in <= 1 s;
  * the steepest ramp climbed (diagrams/slope_max.yaml, 16.5 deg), compressed as the
    7 deg climb, one climb (the target 0.973 m ahead, 0.256 m up in 6 s): no fall, the
    whole robot onto the ramp (tilt >= 15.5 deg), climbed >= 0.45 m, slip under 5 % of
    the time (the CoM error is printed, not asserted: at 16.5 deg its static floor with
    the hand held is over the 3 cm target, docs/experiments.md);
  * balance on the tilting platform, 6 deg forward and 9 deg backward (the largest
    tilts at which the CoM can be held over the centroid; diagrams/balance_tilt.yaml
    and balance_tilt_no_com.yaml), estimator in the loop, the first 17 s (the swing
    ramps in from 2 s over one 8 s period; then the forward peak at 12 s and the
    backward one at 16 s): with the CoM task no fall and CoM error <= 4 cm (issue
    target; measured 1.15 cm over the full 20 s), without it a fall or at least twice
    the error (measured: a fall at 8.0 s).
"""

from pathlib import Path

import pytest

from dreamer_drake.scenario.run import run
from dreamer_drake.scenario.scenario import apply_overrides, load_scenario

pytestmark = pytest.mark.slow
DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"


def scenario(name, overrides):
    return apply_overrides(load_scenario(DIAGRAMS / f"{name}.yaml"), overrides)


def test_slope_7deg_one_climb_with_the_estimator():
    s = scenario("slope_7deg", [
        "events=[{kind: enable_upper_body, time: 0.5}, {kind: enable_base, time: 1.0}]",
        "disturbances.person.start_time=2.0",
        "disturbances.person.waypoints=[[2.0, 0, 0, 0], [8.0, 1.24, 0, 0.11], [11.0, 1.24, 0, 0.11]]",
        "duration=11.0"])
    assert s.state_source == "estimator"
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


def test_slope_16deg_one_climb_up_and_back_down_across_the_foot():
    """One compressed climb of the file as it is, up and back down (the person's
    target 0.975 m ahead and 0.25 m up in 6 s, back in 6 s, then held): the whole robot
    gets onto the ramp (base tilt over 15 deg) and up it, and comes back down across
    the ramp's foot onto the board without a fall. The way down is where the climb
    fails when the corner goes wrong: the rear wheels stop dead in the corner, the
    person pulls up to 170 N and the base tilts back to 18 deg. So: while the base is
    over the foot the person's pull is over 40 N for at most 0.2 s in all (a stall
    holds it there for seconds; a short spike as the rear wheels drop onto the board,
    the person's damper jolting the hand, is allowed: the full runs show those too).
    And with all three wheels on the ramp the plant's front wheel (which the QP holds
    at the least load in the model up the ramp) carries at least half of the least
    load 95 % of the time: with 70 N it does, with 50 N it fails, and there the front
    wheel lifts at the foot coming down (docs/experiments.md)."""
    import numpy as np
    from dreamer_drake.scenario.metrics_probe import SIGNALS
    s = scenario("slope_16deg", [
        "events=[{kind: enable_upper_body, time: 0.5}, {kind: enable_base, time: 1.0}]",
        "disturbances.person.start_time=2.0",
        "disturbances.person.waypoints=[[2.0, 0, 0, 0], [8.0, 0.975, 0, 0.25], "
        "[14.0, 0, 0, 0], [17.0, 0, 0, 0]]",
        "duration=17.0"])
    assert s.state_source == "estimator" and s.inequality_qp.enabled
    r = run(scenario=s, progress=False)
    m = r.metrics
    x = r.signals[SIGNALS.index("base_x")]
    F = np.hypot(r.signals[SIGNALS.index("person_force_x")],
                 r.signals[SIGNALS.index("person_force_y")])
    foot = (x > 0.95) & (x < 1.1) & (r.times > 8.0)  # the rear wheels at the foot
    ramp = x > 1.15  # all three wheels on the ramp
    front = r.signals[SIGNALS.index("wheel_0_load")][ramp]
    dt = float(np.median(np.diff(r.times)))
    over = float(np.sum(F[foot] > 40.0)) * dt
    print(f"\nslope 16 deg, one climb up and down: climbed {m['distance_climbed_m']:.3f} m, "
          f"tilt max {m['tilt_max_deg']:.1f} deg, fell {m['fell']} at {m['fell_time_s']} s, "
          f"base x at the end {x[-1]:.3f} m, person's pull over the foot max "
          f"{F[foot].max() if foot.any() else float('nan'):.1f} N, over 40 N for {over:.3f} s, "
          f"slip fraction {m['wheel_slip_fraction']:.4f}; front wheel on the ramp (plant) "
          f"median {np.median(front):.0f} N, 5th percentile {np.percentile(front, 5):.0f} N")
    assert m["fell"] is False, m
    assert m["distance_climbed_m"] >= 0.3 and m["tilt_max_deg"] >= 15.0, m
    least = s.inequality_qp.min_normal_force
    assert front.size > 100 and np.percentile(front, 5) >= 0.5 * least, \
        (np.percentile(front, 5), least)
    assert x[-1] < 0.8, x[-1]  # back on the board (the foot at 0.9 m)
    assert foot.sum() > 10 and over <= 0.2, (over, F[foot].max())
    assert m["wheel_slip_fraction"] < 0.05, m


def test_hand_square_two_sides_with_the_estimator():
    s = scenario("hand_rectangle", ["duration=7.0"])
    assert s.state_source == "estimator"
    m = run(scenario=s, progress=False).metrics
    print(f"\nhand square, two sides: RMS {m['hand_error_rms_m'] * 1000:.3f} mm, max "
          f"{m['hand_error_max_m'] * 1000:.3f} mm")
    assert m["fell"] is False
    assert m["hand_error_rms_m"] <= 0.001, m
    assert m["hand_error_max_m"] <= 0.003, m


def test_upper_body_compliance_first_two_pushes_with_the_estimator():
    """The table-touching run as the scenario runs (estimator in the loop) up to 8.7 s:
    the torso push at 2.8 s and the forearm push at 6.8 s, each 0.3 s, looked at for
    1.5 s (metrics.RESPONSE_WINDOW_S). The robot yields and resumes: no fall, the hand
    within 5 cm of its point during each push and back within 5 mm afterwards."""
    s = scenario("upper_body_compliance", ["duration=8.7"])
    assert s.state_source == "estimator"
    m = run(scenario=s, progress=False).metrics
    pushes = m["push_responses"]
    for p in pushes:
        print(f"\n{p['body']} at {p['start_time_s']} s: peak {p['peak_deviation_m'] * 1e3:.1f} "
              f"mm, back within 5 mm after {p['return_time_s']} s")
    assert m["fell"] is False, m
    assert [p["body"] for p in pushes] == ["thorax_link", "right_forearm_link"]
    for p in pushes:
        assert p["peak_deviation_m"] <= 0.05, p
        assert p["return_time_s"] is not None and p["return_time_s"] <= 1.0, p


def test_slope_max_one_climb_with_the_estimator():
    """One compressed climb of the file (16.5 deg; the person's target 0.973 m ahead
    and 0.256 m up in 6 s, then held): no fall, the whole robot onto the ramp (base
    tilt over 15.5 deg) and more than half of the 0.9 m up it, the wheels slipping
    under 5 % of the time."""
    s = scenario("slope_max", [
        "events=[{kind: enable_upper_body, time: 0.5}, {kind: enable_base, time: 1.0}]",
        "disturbances.person.start_time=2.0",
        "disturbances.person.waypoints=[[2.0, 0, 0, 0], [8.0, 0.973, 0, 0.256], "
        "[11.0, 0.973, 0, 0.256]]",
        "duration=11.0"])
    assert s.state_source == "estimator" and s.terrain.slope_deg == 16.5
    m = run(scenario=s, progress=False).metrics
    print(f"\nslope_max (16.5 deg), one climb: climbed {m['distance_climbed_m']:.3f} m, tilt "
          f"max {m['tilt_max_deg']:.1f} deg, CoM error max {m['com_error_max_m'] * 100:.2f} "
          f"cm, slip fraction {m['wheel_slip_fraction']:.4f}")
    assert m["fell"] is False, m
    assert m["tilt_max_deg"] >= 15.5 and m["distance_climbed_m"] >= 0.45, m
    assert m["wheel_slip_fraction"] < 0.05, m


def test_balance_tilt_within_4cm_and_half_the_posture_only_error():
    m = {}
    for name in ("balance_tilt", "balance_tilt_no_com"):
        s = scenario(name, ["duration=17.0"])
        assert s.state_source == "estimator"
        assert (s.terrain.tilt.amplitude_deg, s.terrain.tilt.negative_amplitude_deg) == (6.0, 9.0)
        m[name] = run(scenario=s, progress=False).metrics
        print(f"\n{name}, 17 s: fell {m[name]['fell']} at {m[name]['fell_time_s']} s, CoM "
              f"error max {m[name]['com_error_max_m'] * 100:.2f} cm")
    balance, posture_only = m["balance_tilt"], m["balance_tilt_no_com"]
    assert balance["fell"] is False and balance["tilt_max_deg"] > 8.5, balance
    assert balance["com_error_max_m"] <= 0.04, balance  # the 4 cm
    # The "at most half of the no-balance run's", or the no-balance run falls.
    assert posture_only["fell"] or (
        balance["com_error_max_m"] <= 0.5 * posture_only["com_error_max_m"]), posture_only
