"""The model's static limits on a tilted plane (dreamer_drake/analysis/tilt_limits.py):
the smallest CoM - support centroid distance a posture within the joint limits reaches
(the CoM task's error on a ramp, against the target "CoM error at most 3 cm"), checked against
random postures (the optimizer's answer must not be beaten) and against the plane's
geometry (0 on level ground; growing with the slope; holding the hand can only make it
larger)."""

import math

import numpy as np
import pytest

from dreamer_drake.analysis.tilt_limits import (balance_posture, min_centroid_offset, tilt_limit,
                                                wheel_loads)
from dreamer_drake.controller.paper_skills import NOMINAL_HAND_BASE, nominal_posture
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import UPPER_BODY_JOINTS

UPHILL = 180.0  # downhill direction in the base frame: the robot faces uphill


@pytest.fixture(scope="module")
def model():
    return ControlModel()


def offset_of(model, posture, alpha_deg):
    """Independent evaluation: the CoM of the posture on the tilted plane, projected
    along gravity, against the centre of the wheel contacts, seen from above."""
    idx = model.indices
    ctx = model.plant.CreateDefaultContext()
    q = model.DefaultPositions()
    q[idx.q_indices(UPPER_BODY_JOINTS)] = posture
    q[idx.joints["thorax_pitch"].q] = q[idx.joints["hip_pitch"].q]
    model.plant.SetPositions(ctx, q)
    c = model.plant.CalcCenterOfMassPositionInWorld(ctx, [model.model_instance])
    wheels = np.array([model.plant.EvalBodyPoseInWorld(ctx, b).translation()[:2]
                       for b in model.wheel_bodies])
    a = math.radians(alpha_deg)
    # Rotate the level robot's CoM (relative to the plane at z = 0) by the tilt about
    # the base's y axis (downhill -x): the plane's frame -> world.
    R = np.array([[math.cos(a), 0, -math.sin(a)], [0, 1, 0], [math.sin(a), 0, math.cos(a)]])
    rel = R @ np.array([*(c[:2] - wheels.mean(axis=0)), c[2]])
    return float(np.hypot(rel[0], rel[1]))


def test_min_centroid_offset_is_not_beaten_by_random_postures(model):
    idx = model.indices
    lo = np.array([idx.joints[j].lower for j in UPPER_BODY_JOINTS])
    hi = np.array([idx.joints[j].upper for j in UPPER_BODY_JOINTS])
    rng = np.random.default_rng(1)
    samples = rng.uniform(lo, hi, (1500, len(lo)))
    for alpha in (10.0, 16.0):
        best, posture = min_centroid_offset(model, alpha, UPHILL, nominal_posture())
        assert np.all(posture >= lo - 1e-9) and np.all(posture <= hi + 1e-9)
        assert offset_of(model, posture, alpha) == pytest.approx(best, abs=1e-6)
        sampled = min(offset_of(model, x, alpha) for x in samples)
        print(f"{alpha} deg: optimum {best * 100:.2f} cm, best of {len(samples)} random "
              f"postures {sampled * 100:.2f} cm")
        assert best <= sampled + 1e-6


def test_min_centroid_offset_across_slopes(model):
    free = {a: min_centroid_offset(model, a, UPHILL, nominal_posture())[0]
            for a in (0.0, 7.0, 16.0)}
    held = {a: min_centroid_offset(model, a, UPHILL, nominal_posture(),
                                   hand_base_goal=NOMINAL_HAND_BASE)[0] for a in (7.0, 16.0)}
    print({k: round(v * 100, 2) for k, v in free.items()},
          {k: round(v * 100, 2) for k, v in held.items()})
    assert free[0.0] < 1e-4  # level ground: the centroid is reachable
    assert free[0.0] <= free[7.0] + 1e-6 and free[7.0] <= free[16.0]
    for a in held:
        assert held[a] >= free[a] - 1e-6
    # The finding reported in docs/experiments.md: on the 16 deg ramp no posture brings
    # the CoM within the target's 3 cm of the centroid.
    assert free[16.0] > 0.03


def test_min_centroid_offset_with_a_margin(model):
    """Keeping the joints 0.1 rad inside their limits (the joint-limit guard's zone)
    keeps the posture there and can only cost offset; the independent evaluation
    agrees with the returned distance."""
    idx = model.indices
    lo = np.array([idx.joints[j].lower for j in UPPER_BODY_JOINTS])
    hi = np.array([idx.joints[j].upper for j in UPPER_BODY_JOINTS])
    full, _ = min_centroid_offset(model, 10.0, UPHILL, nominal_posture(),
                                  hand_base_goal=NOMINAL_HAND_BASE)
    inner, posture = min_centroid_offset(model, 10.0, UPHILL, nominal_posture(),
                                         hand_base_goal=NOMINAL_HAND_BASE, margin=0.1)
    print(f"10 deg, hand held: {full * 100:.2f} cm, 0.1 rad inside the limits {inner * 100:.2f} cm")
    assert np.all(posture >= lo + 0.1 - 1e-9) and np.all(posture <= hi - 0.1 + 1e-9)
    assert inner >= full - 1e-6
    assert offset_of(model, posture, 10.0) == pytest.approx(inner, abs=1e-6)
    with pytest.raises(ValueError, match="margin"):
        min_centroid_offset(model, 10.0, UPHILL, nominal_posture(), margin=2.0)


FORWARD = 0.0  # downhill towards the front wheel (the tilting platform's forward half)


@pytest.mark.parametrize("direction,margin", [(FORWARD, 0.1), (UPHILL, 0.0)])
def test_balance_posture_holds_the_com_over_the_centroid(model, direction, margin):
    """balance_posture's tilt and posture: the posture keeps the joints `margin` inside
    their limits and, on the plane tilted by that much (the independent evaluation
    above; its tilt about the base's y axis puts downhill at -x, so the forward
    direction takes the negative angle), holds the CoM over the centroid."""
    idx = model.indices
    lo = np.array([idx.joints[j].lower for j in UPPER_BODY_JOINTS])
    hi = np.array([idx.joints[j].upper for j in UPPER_BODY_JOINTS])
    alpha, posture = balance_posture(model, direction, nominal_posture(), margin=margin)
    print(f"downhill {direction} deg, margin {margin}: {alpha:.2f} deg")
    assert np.all(posture >= lo + margin - 1e-9) and np.all(posture <= hi - margin + 1e-9)
    signed = alpha if direction == UPHILL else -alpha
    assert offset_of(model, posture, signed) < 1e-4
    # Not a trivial tilt: the nominal posture is far off the centroid there.
    assert offset_of(model, nominal_posture(), signed) > 0.01


def test_balance_posture_agrees_with_the_least_offset(model):
    """Two different programs on the same question: just below balance_posture's tilt
    (joint limits, no margin) the least CoM - centroid distance over the postures is
    zero; just above it is not."""
    alpha, _ = balance_posture(model, FORWARD, nominal_posture())
    below, _ = min_centroid_offset(model, alpha - 0.25, FORWARD, nominal_posture())
    above, _ = min_centroid_offset(model, alpha + 0.5, FORWARD, nominal_posture())
    print(f"{alpha:.2f} deg: least offset {below * 1000:.2f} mm at -0.25 deg, "
          f"{above * 1000:.2f} mm at +0.5 deg")
    assert below < 1e-3 < above


def test_tilt_balance_scenario_posture_goal_balances_5deg_forward(model):
    """diagrams/balance_tilt.yaml's posture goal (written out from balance_posture with
    the joint-limit guard's 0.1 rad margin) keeps that margin and holds the CoM over
    the centroid at 5 deg forward, where the nominal posture is centimetres off."""
    from pathlib import Path
    from dreamer_drake.scenario.scenario import load_scenario
    path = Path(__file__).resolve().parents[1] / "diagrams" / "balance_tilt.yaml"
    scenario = load_scenario(path)
    (skill,) = [s for s in scenario.skills if s.name == scenario.initial_skill]
    (posture,) = [t for level in skill.levels for t in level if t.type == "posture"]
    goal = np.array(posture.goal)
    idx = model.indices
    lo = np.array([idx.joints[j].lower for j in UPPER_BODY_JOINTS])
    hi = np.array([idx.joints[j].upper for j in UPPER_BODY_JOINTS])
    assert np.all(goal >= lo + 0.1 - 1e-3) and np.all(goal <= hi - 0.1 + 1e-3)
    assert offset_of(model, goal, -5.0) < 2e-3
    assert offset_of(model, nominal_posture(), -5.0) > 0.02
    assert scenario.joint_limit_guard.enabled and scenario.joint_limit_guard.margin == 0.1


def test_tipping_limit_with_the_hand_held(model):
    """The kinesthetic skill's static tipping limit (the person holds the hand at its
    rest point): no higher than with the hand free; its posture holds the hand; and at
    that tilt the wheel loads, from a separate computation (the linear force and moment
    balance, not the ray to the triangle's boundary), put one wheel at zero."""
    free = tilt_limit(model, UPHILL, nominal_posture())
    held = tilt_limit(model, UPHILL, nominal_posture(), hand_base_goal=NOMINAL_HAND_BASE)
    print(f"tipping facing uphill: hand free {free.alpha_max_deg:.2f} deg, held "
          f"{held.alpha_max_deg:.2f} deg, nominal {held.alpha_nominal_deg:.2f} deg")
    assert held.alpha_nominal_deg <= held.alpha_max_deg <= free.alpha_max_deg + 1e-6
    ctx = model.plant.CreateDefaultContext()
    q = model.DefaultPositions()
    q[model.indices.q_indices(UPPER_BODY_JOINTS)] = held.posture
    q[model.indices.joints["thorax_pitch"].q] = q[model.indices.joints["hip_pitch"].q]
    model.plant.SetPositions(ctx, q)
    hand = model.plant.CalcPointsPositions(ctx, model.hand_frame, np.zeros(3),
                                           model.world_frame).reshape(3)
    assert np.linalg.norm(hand - NOMINAL_HAND_BASE) < 1e-4
    for posture, alpha in ((held.posture, held.alpha_max_deg),
                           (free.posture, free.alpha_max_deg)):
        N = wheel_loads(model, posture, alpha, UPHILL)
        assert abs(N.min()) < 1e-3 * N.sum()  # on the tipping edge
        # A degree less: all three wheels carry load; a degree more: one would pull.
        assert wheel_loads(model, posture, alpha - 1.0, UPHILL).min() > 0
        assert wheel_loads(model, posture, alpha + 1.0, UPHILL).min() < 0


def test_front_wheel_load_on_the_ramp(model):
    """The figure docs/experiments.md reports for the climbs: in the posture nearest the CoM goal
    with the hand held, the front wheel's share of the weight falls with the slope (a
    person's pull or its release at the hand moves the load between the wheels)."""
    shares = {}
    for a in (7.0, 12.0, 16.0):
        _, posture = min_centroid_offset(model, a, UPHILL, nominal_posture(),
                                         hand_base_goal=NOMINAL_HAND_BASE)
        N = wheel_loads(model, posture, a, UPHILL)
        assert np.all(N > 0)
        shares[a] = N[0] / N.sum()
    print({a: round(s, 3) for a, s in shares.items()})
    assert shares[7.0] > shares[12.0] > shares[16.0]
    assert shares[16.0] < 0.1
