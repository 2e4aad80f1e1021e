"""Meshcat's controls and camera for a running scenario, without a browser:
  * the gain sliders are the running skill's (its tasks' kp and kd, at its values) and
    are replaced by the next skill's on a skill change; a moved slider sets the running
    skill's gain only;
  * a Start button is offered for each of the scenario's skills but the running one;
  * the camera looks at the robot's base and moves with it (past a few cm), and at
    the end frames the base's whole path.
The page itself: tests/test_simulate_browser.py."""

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from dreamer_drake.controller.paper_skills import builtin_skills
from dreamer_drake.scenario.meshcat_overlay import CameraFollower, GainSliders, slider_range
from dreamer_drake.scenario.metrics_probe import SIGNAL, SIGNALS
from dreamer_drake.skills.operator_events import OperatorEvent

from test_fsm import FsmRig, slide


def gains(skill) -> dict:
    return {k: v for k, v in skill.Parameters().items() if k.endswith((".kp", ".kd"))}


def test_sliders_are_the_running_skills_and_follow_a_skill_change():
    meshcat = Meshcat()
    skills = builtin_skills()
    rig = FsmRig([OperatorEvent("start_skill", 0.3, "kinesthetic")], skills=skills,
                 meshcat=meshcat, sliders=True, initial_skill="balance")
    rig.AdvanceTo(0.15)
    balance = gains(skills["balance"])
    assert set(meshcat.GetSliderNames()) == set(balance), meshcat.GetSliderNames()
    assert "hand_base.kp" not in meshcat.GetSliderNames()
    for key, value in balance.items():
        assert abs(meshcat.GetSliderValue(key) - value) <= GainSliders.STEP / 2, key
    # balance runs posture.kp 30 (hold runs 100): the slider shows the running one's.
    assert meshcat.GetSliderValue("posture.kp") == 30.0
    rig.AdvanceTo(0.5)
    assert rig.active() == "kinesthetic"
    kinesthetic = gains(skills["kinesthetic"])
    assert set(meshcat.GetSliderNames()) == set(kinesthetic), meshcat.GetSliderNames()
    assert meshcat.GetSliderValue("hand_base.kp") == 100.0
    # A slider's rounding to its step is not a move: no gain changed by being shown.
    before = rig.fsm.Parameters()
    assert before["hand_tracking.hand.kd"] == skills["hand_tracking"].Parameters()["hand.kd"]
    slide(meshcat, "posture.kp", 55.0)
    rig.AdvanceTo(0.75)
    after = rig.fsm.Parameters()
    changed = {k for k in after if np.any(np.asarray(after[k], dtype=object)
                                          != np.asarray(before[k], dtype=object))}
    assert changed == {"kinesthetic.posture.kp"}, changed
    assert after["kinesthetic.posture.kp"] == 55.0


def test_a_gain_not_on_the_step_is_not_changed_by_its_slider():
    """hand_tracking's hand.kd (22.77) is not a multiple of the slider's step."""
    meshcat = Meshcat()
    skills = builtin_skills()
    kd = skills["hand_tracking"].Parameters()["hand.kd"]
    rig = FsmRig([], skills=skills, meshcat=meshcat, sliders=True,
                 initial_skill="hand_tracking")
    rig.AdvanceTo(0.35)
    assert "hand.kd" in meshcat.GetSliderNames()
    assert rig.fsm.Parameters()["hand_tracking.hand.kd"] == kd


def test_slider_ranges_hold_the_value():
    for key, value in (("com.kp", 25.0), ("hand.kp", 160.0), ("hand.kd", 22.77),
                       ("base.kd", 0.0), ("posture.kp", 100.0)):
        lo, hi = slider_range(key, value)
        assert lo == 0.0 and hi >= 2 * value and hi >= 20.0, (key, lo, hi)


def test_start_buttons_offer_the_other_skills():
    meshcat = Meshcat()
    events = [OperatorEvent("start_skill", 0.3, "kinesthetic")]
    rig = FsmRig(events, meshcat=meshcat, initial_skill="balance")
    rig.source._skills = ["balance", "kinesthetic"]  # as scenario_skills gives them
    rig.AdvanceTo(0.1)
    labels = meshcat.GetButtonNames()
    assert "Start balance" not in labels and "Start kinesthetic" in labels, labels
    assert "Emergency stop" in labels
    rig.AdvanceTo(0.5)
    labels = meshcat.GetButtonNames()
    assert "Start balance" in labels and "Start kinesthetic" not in labels, labels


def test_scenario_skills_are_those_it_runs():
    from dreamer_drake.scenario.run import scenario_skills
    from dreamer_drake.scenario.scenario import DIAGRAMS, load_scenario
    assert scenario_skills(load_scenario(DIAGRAMS / "hand_rectangle.yaml")) == ["rectangle"]
    assert scenario_skills(load_scenario(DIAGRAMS / "balance_push.yaml")) == ["balance"]


class CameraLog:
    """Stands in for Meshcat: records the camera poses set."""

    def __init__(self):
        self.poses = []

    def SetCameraPose(self, camera, target):
        self.poses.append((np.array(camera), np.array(target)))


def test_camera_follows_the_base_and_frames_its_path():
    log = CameraLog()
    b = DiagramBuilder()
    camera = b.AddSystem(CameraFollower(log, period=0.25))
    b.ExportInput(camera.get_input_port(), "signals")
    diagram = b.Build()
    context = diagram.CreateDefaultContext()
    sim = Simulator(diagram, context)

    def base_at(x, y=0.0, z=0.0):
        signals = np.full(len(SIGNALS), np.nan)
        signals[[SIGNAL["base_x"], SIGNAL["base_y"], SIGNAL["base_z"]]] = x, y, z
        diagram.get_input_port().FixValue(context, signals)

    base_at(0.5)
    sim.AdvanceTo(0.1)
    assert len(log.poses) == 1
    cam, target = log.poses[-1]
    np.testing.assert_allclose(target, [0.5, 0.0, CameraFollower.TARGET_ABOVE_BASE])
    assert 2.0 < np.linalg.norm(cam - target) < 4.0
    base_at(0.51)  # under the threshold: the view is left to the user
    sim.AdvanceTo(0.6)
    assert len(log.poses) == 1
    for k, x in enumerate((0.7, 0.9, 1.1)):  # up a ramp
        base_at(x, 0.0, 0.1 * k)
        sim.AdvanceTo(0.75 + 0.25 * k)
        cam2, target2 = log.poses[-1]
        np.testing.assert_allclose(target2, [x, 0.0, 0.1 * k + CameraFollower.TARGET_ABOVE_BASE])
        np.testing.assert_allclose(cam2 - target2, cam - target)
    n = len(log.poses)
    camera.FrameWholePath()
    assert len(log.poses) == n + 1
    cam3, target3 = log.poses[-1]
    assert 0.5 < target3[0] < 1.1
    assert np.linalg.norm(cam3 - target3) >= np.linalg.norm(cam - target)
