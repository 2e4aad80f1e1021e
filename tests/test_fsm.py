"""The skill state machine, in a small diagram WITHOUT the simulated
robot: an OperatorEventSource (scheduled events, or Meshcat buttons pressed by injected
websocket messages) feeds the SkillFSM; its task_status and estimated_state inputs are
fixed values that the tests change between Simulator.AdvanceTo calls.

Times are checked to one controller period: a switch must happen at the first tick at
or after its cause, so it is sampled every half period around the expected time and
must fall in [t_cause, t_cause + period].

  * the paper's timeline (slope scenarios): upper body enabled at 8 s (hold ->
    kinesthetic), base at 10 s (the skill's base_enabled), and the simulated person's
    pull from 15 s (its target latched at 14 s, moving from 15 s);
  * an emergency stop (scheduled, or the Meshcat button) -> the safe skill within one
    controller period of the event;
  * safety triggers: a level of SafetyConfig.infeasible_levels infeasible for
    infeasible_ticks ticks in a row, the CoM error over max_com_error, the base tilt
    over max_tilt_deg, an invalid controller input for max_invalid_ticks ticks;
  * reset returns to the requested skill (only once the cause is gone); start_skill of
    an unknown skill is ignored with a reason; stop_skill returns to hold;
  * the events of the two sources (schedule and buttons) are all applied, whatever
    their interleaving;
  * every skill and task parameter is listed and set by name.
"""

import math
from pathlib import Path
import struct

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from dreamer_drake.controller.paper_skills import builtin_skills
from dreamer_drake.controller.whole_body_control import ControlStatus, LevelStatus
from dreamer_drake.skills.operator_events import OperatorEvent, OperatorEventSource
from dreamer_drake.skills.skill_fsm import SafetyConfig, SkillFSM

ROOT = Path(__file__).resolve().parents[1]
PERIOD = 1e-3
NQ, NV = 20, 19
EPS = 1e-9


def estimated_state(tilt_deg=0.0, axis=(1.0, 0.0, 0.0)):
    """A control-model state (q: base quaternion wxyz first) with the base tilted."""
    x = np.zeros(NQ + NV)
    half = math.radians(tilt_deg) / 2
    x[0] = math.cos(half)
    x[1:4] = math.sin(half) * np.asarray(axis) / np.linalg.norm(axis)
    return x


def level(name, error=0.0, feasible=True, dim=3):
    return LevelStatus(name=name, dim=dim, error_norm=error, rank=dim if feasible else dim - 1,
                       sigma_min=1.0 if feasible else 0.0, feasible=feasible)


def status(*levels, valid=True):
    return ControlStatus(valid=valid, fault="" if valid else "forced invalid",
                         levels=list(levels))


OK_STATUS = status(level("com", 0.01), level("hand_base", 0.01), level("base", 0.0, dim=3),
                   level("posture", 0.1, dim=9))


def _mp_str(s):
    b = s.encode()
    return (bytes([0xa0 | len(b)]) if len(b) < 32 else bytes([0xd9, len(b)])) + b


def click(meshcat, button):
    """Presses a Meshcat button as a browser would (a msgpack'ed websocket message
    {"type": "button", "name": button})."""
    meshcat._InjectWebsocketMessage(bytes([0x82]) + _mp_str("type") + _mp_str("button")
                                    + _mp_str("name") + _mp_str(button))


def slide(meshcat, slider, value):
    """Moves a Meshcat slider as a browser would ({"type": "slider", "name", "value"})."""
    meshcat._InjectWebsocketMessage(
        bytes([0x83]) + _mp_str("type") + _mp_str("slider") + _mp_str("name")
        + _mp_str(slider) + _mp_str("value") + b"\xcb" + struct.pack(">d", value))


class FsmRig:
    """OperatorEventSource -> SkillFSM (+ optionally a scenario's Disturbances on a fixed
    plant state); task_status and estimated_state are fixed inputs."""

    def __init__(self, events=(), *, skills=None, safety=None, initial_skill="balance",
                 upper_body_enabled=True, base_enabled=True, period=PERIOD, meshcat=None,
                 disturbances=None, sliders=False):
        b = DiagramBuilder()
        skills = builtin_skills() if skills is None else skills
        self.period = period
        self.source = b.AddNamedSystem("operator_events", OperatorEventSource(
            list(events), meshcat=meshcat, skills=sorted(skills)))
        self.fsm = b.AddNamedSystem("skill_fsm", SkillFSM(
            skills, initial_skill=initial_skill, period=period, safety=safety,
            upper_body_enabled=upper_body_enabled, base_enabled=base_enabled, nq=NQ))
        b.Connect(self.source.get_output_port(), self.fsm.GetInputPort("operator_events"))
        b.ExportInput(self.fsm.GetInputPort("task_status"), "task_status")
        b.ExportInput(self.fsm.GetInputPort("estimated_state"), "estimated_state")
        if sliders:
            from dreamer_drake.scenario.meshcat_overlay import GainSliders
            sliders = b.AddNamedSystem("gain_sliders", GainSliders(meshcat, self.fsm))
            b.Connect(self.fsm.GetOutputPort("skill"), sliders.GetInputPort("skill"))
        if meshcat is not None:
            b.Connect(self.fsm.GetOutputPort("skill"), self.source.GetInputPort("skill"))
        self.disturbances = None
        if disturbances is not None:
            from dreamer_drake.scenario.disturbances import Disturbances
            sim, config, plant_state = disturbances
            self.disturbances = b.AddNamedSystem("disturbances", Disturbances(sim, config))
            b.ExportInput(self.disturbances.GetInputPort("plant_state"), "plant_state")
        self.diagram = b.Build()
        self.context = self.diagram.CreateDefaultContext()
        if disturbances is not None:
            self.diagram.GetInputPort("plant_state").FixValue(self.context, plant_state)
        self.SetStatus(OK_STATUS)
        self.SetState(estimated_state())
        self.simulator = Simulator(self.diagram, self.context)
        self.simulator.Initialize()

    def SetStatus(self, value):
        self.diagram.GetInputPort("task_status").FixValue(self.context, value)

    def SetState(self, x):
        self.diagram.GetInputPort("estimated_state").FixValue(self.context, x)

    def AdvanceTo(self, t):
        self.simulator.AdvanceTo(t)

    def _eval(self, system, port):
        return system.GetOutputPort(port).Eval(system.GetMyContextFromRoot(self.context))

    def skill(self):
        return self._eval(self.fsm, "skill")

    def active(self) -> str:
        return self.skill().name

    def fsm_state(self):
        return self._eval(self.fsm, "fsm_state")

    def events(self):
        return self._eval(self.source, "operator_events")

    def first_time(self, predicate, t_end, what):
        """Advances in half periods until predicate() holds; returns that time."""
        t = self.context.get_time()
        assert not predicate(), f"{what}: already true at t = {t:.4f} s"
        while t < t_end - EPS:
            t = min(t_end, t + self.period / 2)
            self.AdvanceTo(t)
            if predicate():
                return t
        pytest.fail(f"{what}: did not happen by t = {t_end:.4f} s; FSM state "
                    f"{self.fsm_state()}", pytrace=False)

    def transitions(self):
        return list(self.fsm_state().transitions)


def assert_switch(t_switch, t_cause, period, what):
    # Sampled every half period: the switch is seen at most half a period after the tick.
    assert t_cause - EPS <= t_switch <= t_cause + period + period / 2 + EPS, (
        f"{what} at t = {t_switch:.5f} s, expected within one period ({period} s) of "
        f"{t_cause} s")


def assert_transition(transition, t_cause, period, before, after, reason):
    t, b, a, r = transition
    assert (b, a) == (before, after), transition
    assert t_cause - EPS <= t <= t_cause + period + EPS, (
        f"transition {transition} not within one period of {t_cause} s")
    assert reason in r, f"reason {r!r} lacks {reason!r}"


# --------------------------------------------------------------------------------------
# The paper's timeline

@pytest.fixture(scope="module")
def slope_scenario():
    from dreamer_drake.scenario.scenario import load_scenario
    return load_scenario(ROOT / "diagrams" / "slope_7deg.yaml")


def test_paper_timeline(slope_scenario):
    """Upper body at 8 s, base at 10 s, the pull from 15 s, as slope_7deg.yaml states."""
    from dreamer_drake.model.simulated_plant import SimulatedPlantConfig
    from dreamer_drake.robot.simulated_robot import SimulatedRobot
    from dreamer_drake.scenario.run import make_skills

    sc = slope_scenario
    assert sorted((e.time, e.kind) for e in sc.events) == [
        (8.0, "enable_upper_body"), (10.0, "enable_base")]
    assert sc.initial_skill == "kinesthetic"
    assert not sc.upper_body_enabled and not sc.base_enabled
    person = sc.disturbances.person
    assert person.enabled and person.start_time == 14.0 and person.waypoints[0][0] == 15.0

    # The person's spring acts on the simulated plant's hand; the plant is only built
    # (for its kinematics), it is not simulated: its state is the standing pose.
    robot = SimulatedRobot(SimulatedPlantConfig(plant=sc.plant, rollers=sc.rollers,
                                                terrain=sc.terrain))
    pose = sc.initial_pose
    q = robot.sim.StandingPositions(pose.x, pose.y, math.radians(pose.yaw_deg),
                                    {k: math.radians(v) for k, v in pose.joints_deg.items()})
    plant_state = np.concatenate([q, np.zeros(robot.plant.num_velocities())])
    period = sc.controller_period
    rig = FsmRig(sc.events, skills=make_skills(sc), safety=sc.safety,
                 initial_skill=sc.initial_skill, upper_body_enabled=False,
                 base_enabled=False, period=period,
                 disturbances=(robot.sim, sc.disturbances, plant_state))
    D = rig.disturbances
    dctx = D.GetMyContextFromRoot(rig.context)

    def target():
        return D.GetOutputPort("person_target").Eval(dctx)

    def force():
        return D.GetOutputPort("person_force").Eval(dctx)

    # Before 8 s: upper body off -> the hold skill (the brakes), base masked.
    rig.AdvanceTo(7.99)
    assert rig.active() == "hold" and not rig.skill().base_enabled
    assert np.all(np.isnan(target())) and np.all(force() == 0)
    t = rig.first_time(lambda: rig.active() == "kinesthetic", 8.01, "upper body enabled")
    assert_switch(t, 8.0, period, "kinesthetic skill")
    assert not rig.skill().base_enabled, "the base must stay masked until enable_base"
    rig.AdvanceTo(9.99)
    assert rig.active() == "kinesthetic" and not rig.skill().base_enabled
    t = rig.first_time(lambda: rig.skill().base_enabled, 10.01, "base enabled")
    assert_switch(t, 10.0, period, "base enabled")
    assert rig.active() == "kinesthetic"

    transitions = rig.transitions()
    assert len(transitions) == 1, transitions
    assert_transition(transitions[0], 8.0, period, "hold", "kinesthetic", "enable_upper_body")

    # The person: no force before 14 s, holds the hand from 14 s (target = the hand,
    # zero force on the still hand), pulls from 15 s along the first waypoint segment.
    rig.AdvanceTo(13.99)
    assert np.all(np.isnan(target())) and np.all(force() == 0)
    rig.AdvanceTo(14.0 + 1.5 * period)
    anchor = target().copy()
    plant_ctx = robot.plant.CreateDefaultContext()
    robot.plant.SetPositionsAndVelocities(plant_ctx, plant_state)
    hand = robot.plant.CalcPointsPositions(
        plant_ctx, robot.plant.GetFrameByName("hand", robot.sim.model_instance),
        np.zeros(3), robot.plant.world_frame()).reshape(3)
    np.testing.assert_allclose(anchor, hand, atol=1e-9)
    rig.AdvanceTo(14.999)
    np.testing.assert_allclose(target(), anchor, atol=1e-12)
    assert np.linalg.norm(force()) < 1e-6
    t = rig.first_time(lambda: np.linalg.norm(target() - anchor) > 1e-9, 15.01, "pull")
    assert_switch(t, 15.0, period, "the pull")
    rig.AdvanceTo(15.5)
    w0, w1 = np.array(person.waypoints[0]), np.array(person.waypoints[1])
    rate = (w1[1:] - w0[1:]) / (w1[0] - w0[0])
    np.testing.assert_allclose(target() - anchor, 0.5 * rate, atol=1e-9)
    # The hand is still (the plant is not simulated): the damping acts on the target's
    # velocity relative to it.
    expected = person.stiffness * 0.5 * rate + person.damping * rate
    expected *= min(1.0, person.max_force / np.linalg.norm(expected))
    np.testing.assert_allclose(force(), expected, rtol=1e-6)
    assert rig.active() == "kinesthetic" and rig.skill().base_enabled
    # After the last waypoint the target stands still: the spring alone on the still hand
    # (the path's derivative, held past its end, would add the last segment's rate).
    rig.AdvanceTo(person.waypoints[-1][0] + 0.5)
    last = np.array(person.waypoints[-1][1:])
    np.testing.assert_allclose(target() - anchor, last, atol=1e-9)
    expected = person.stiffness * (anchor + last - hand)
    expected *= min(1.0, person.max_force / max(np.linalg.norm(expected), 1e-12))
    np.testing.assert_allclose(force(), expected, rtol=1e-6, atol=1e-9)


# --------------------------------------------------------------------------------------
# Emergency stop

@pytest.mark.parametrize("period", [1e-3, 5e-3])
def test_emergency_stop_reaches_safe_skill_within_one_period(period):
    t_stop = 0.2 + 0.37 * period  # between two ticks
    rig = FsmRig([OperatorEvent("emergency_stop", t_stop)], period=period)
    rig.AdvanceTo(0.2)
    assert rig.active() == "balance" and rig.skill().base_enabled
    t = rig.first_time(lambda: rig.active() == "safe", 0.3, "emergency stop")
    assert_switch(t, t_stop, period, "safe skill")
    assert not rig.skill().base_enabled
    (tr,) = rig.transitions()
    assert_transition(tr, t_stop, period, "balance", "safe", "emergency_stop")
    # Latched: stays safe.
    rig.AdvanceTo(0.5)
    assert rig.active() == "safe"


def test_emergency_stop_button_in_meshcat():
    """The Meshcat button: the source polls the buttons every 10 ms (its period) and
    stamps the event with the poll's time; the state machine applies it at its next
    tick."""
    from pydrake.geometry import Meshcat
    meshcat = Meshcat()
    rig = FsmRig([], meshcat=meshcat)
    labels = meshcat.GetButtonNames()
    for label in ("Enable upper body", "Enable base", "Emergency stop", "Reset",
                  "Start balance", "Start kinesthetic"):
        assert label in labels, labels
    rig.AdvanceTo(0.1004)
    click(meshcat, "Emergency stop")
    t = rig.first_time(lambda: rig.active() == "safe", 0.2, "emergency stop button")
    (event,) = rig.events()
    assert event.kind == "emergency_stop"
    assert 0.1004 - EPS <= event.time <= 0.1004 + 0.01 + EPS, event
    assert_switch(t, event.time, PERIOD, "safe skill after the button")
    (tr,) = rig.transitions()
    assert_transition(tr, event.time, PERIOD, "balance", "safe", "emergency_stop")


def test_scheduled_and_button_events_are_all_applied():
    """A button press before a scheduled event: both reach the state machine once, in
    order. (The source outputs the cumulative list of events; the state machine applies
    the ones past those it has seen, so the list may only grow at its end.)"""
    from pydrake.geometry import Meshcat
    meshcat = Meshcat()
    rig = FsmRig([OperatorEvent("enable_upper_body", 0.3), OperatorEvent("enable_base", 0.35)],
                 meshcat=meshcat, upper_body_enabled=False, base_enabled=False)
    rig.AdvanceTo(0.1)
    click(meshcat, "Emergency stop")
    rig.AdvanceTo(0.2)
    assert rig.active() == "safe"
    rig.AdvanceTo(0.4)  # both scheduled events are due now
    assert rig.active() == "safe"
    click(meshcat, "Reset")
    rig.AdvanceTo(0.5)
    s = rig.fsm_state()
    assert s.upper_body_enabled, f"enable_upper_body (scheduled at 0.3 s) was lost: {s}"
    assert s.base_enabled, f"enable_base (scheduled at 0.35 s) was lost: {s}"
    assert rig.active() == "balance", rig.transitions()
    assert [(b, a) for _, b, a, _ in rig.transitions()] == [("hold", "safe"), ("safe", "balance")]
    times = [e.time for e in rig.events()]
    assert times == sorted(times), rig.events()


# --------------------------------------------------------------------------------------
# Safety triggers

def test_forced_infeasible_level_triggers_safe_skill():
    n = 50
    safety = SafetyConfig(infeasible_levels=["hand_base"], infeasible_ticks=n)
    rig = FsmRig(initial_skill="kinesthetic", safety=safety)
    bad = status(level("com", 0.01), level("hand_base", 0.05, feasible=False),
                 level("base"), level("posture", 0.1, dim=9))
    # Another level infeasible (not listed) never trips.
    other = status(level("com", 0.01), level("hand_base", 0.01),
                   level("base"), level("posture", 0.1, feasible=False, dim=9))
    rig.AdvanceTo(0.1)
    rig.SetStatus(other)
    rig.AdvanceTo(0.1 + 3 * n * PERIOD)
    assert rig.active() == "kinesthetic"
    # n - 1 infeasible ticks, one feasible tick, n - 1 infeasible ticks: no trip.
    t0 = rig.context.get_time()
    rig.SetStatus(bad)
    rig.AdvanceTo(t0 + (n - 1) * PERIOD)
    rig.SetStatus(OK_STATUS)
    rig.AdvanceTo(t0 + n * PERIOD)
    rig.SetStatus(bad)
    rig.AdvanceTo(t0 + (2 * n - 1) * PERIOD)
    assert rig.active() == "kinesthetic", rig.fsm_state()
    # The count restarted at t0 + n periods: the n-th tick in a row is at t0 + (2n - 1) p.
    t_trip = t0 + (2 * n - 1) * PERIOD
    t = rig.first_time(lambda: rig.active() == "safe", t_trip + 0.01, "infeasible trip")
    assert_switch(t, t_trip, PERIOD, "safe skill after the infeasible level")
    (tr,) = rig.transitions()
    assert_transition(tr, t_trip, PERIOD, "kinesthetic", "safe", "hand_base infeasible")
    assert not rig.skill().base_enabled


@pytest.mark.parametrize("error, trips", [(0.14, False), (0.16, True)])
def test_com_error_over_the_limit_triggers_safe_skill(error, trips):
    safety = SafetyConfig(max_com_error=0.15)
    rig = FsmRig(safety=safety)
    rig.AdvanceTo(0.1)
    rig.SetStatus(status(level("com", error), level("base"), level("posture", dim=9)))
    if not trips:
        rig.AdvanceTo(0.3)
        assert rig.active() == "balance" and not rig.transitions()
        return
    t = rig.first_time(lambda: rig.active() == "safe", 0.2, "CoM trip")
    assert_switch(t, 0.1, PERIOD, "safe skill after the CoM error")
    (tr,) = rig.transitions()
    assert_transition(tr, 0.1, PERIOD, "balance", "safe", "CoM error")


@pytest.mark.parametrize("tilt, axis, trips", [(35.0, (1, 0, 0), False), (45.0, (1, 0, 0), True),
                                               (45.0, (0, 1, 0), True), (60.0, (0, 0, 1), False)])
def test_base_tilt_over_the_limit_triggers_safe_skill(tilt, axis, trips):
    rig = FsmRig(safety=SafetyConfig(max_tilt_deg=40.0))
    rig.AdvanceTo(0.1)
    rig.SetState(estimated_state(tilt, axis))  # about z: a heading, not a tilt
    if not trips:
        rig.AdvanceTo(0.3)
        assert rig.active() == "balance" and not rig.transitions()
        return
    t = rig.first_time(lambda: rig.active() == "safe", 0.2, "tilt trip")
    assert_switch(t, 0.1, PERIOD, "safe skill after the tilt")
    (tr,) = rig.transitions()
    assert_transition(tr, 0.1, PERIOD, "balance", "safe", "tilt")


def test_invalid_controller_input_triggers_safe_skill():
    rig = FsmRig(safety=SafetyConfig(max_invalid_ticks=20))
    rig.AdvanceTo(0.1)
    rig.SetStatus(status(valid=False))
    t_trip = 0.1 + 19 * PERIOD
    rig.AdvanceTo(t_trip - PERIOD / 2)
    assert rig.active() == "balance"
    t = rig.first_time(lambda: rig.active() == "safe", 0.2, "invalid-input trip")
    assert_switch(t, t_trip, PERIOD, "safe skill after invalid inputs")
    assert "invalid" in rig.fsm_state().reason


# --------------------------------------------------------------------------------------
# Reset, start/stop skill

def test_reset_returns_once_the_cause_is_gone():
    rig = FsmRig([OperatorEvent("reset", 0.2), OperatorEvent("reset", 0.4)])
    rig.AdvanceTo(0.1)
    rig.SetStatus(status(level("com", 0.5), level("base"), level("posture", dim=9)))
    rig.AdvanceTo(0.15)
    assert rig.active() == "safe"
    # A reset while the CoM error is still over the limit: safe again at the same tick.
    rig.AdvanceTo(0.25)
    assert rig.active() == "safe", rig.transitions()
    rig.SetStatus(OK_STATUS)
    rig.AdvanceTo(0.4)
    assert rig.active() == "safe", "must stay safe until reset"
    t = rig.first_time(lambda: rig.active() == "balance", 0.45, "reset")
    assert_switch(t, 0.4, PERIOD, "reset")
    assert rig.transitions()[-1][1:] == ("safe", "balance", "reset")


def test_reset_after_emergency_stop_keeps_the_base_masked_until_enabled():
    rig = FsmRig([OperatorEvent("emergency_stop", 0.1), OperatorEvent("reset", 0.2),
                  OperatorEvent("enable_base", 0.3)])
    rig.AdvanceTo(0.25)
    assert rig.active() == "balance" and not rig.skill().base_enabled
    rig.AdvanceTo(0.35)
    assert rig.active() == "balance" and rig.skill().base_enabled


def test_unknown_skill_is_ignored_with_a_reason():
    rig = FsmRig([OperatorEvent("start_skill", 0.05, "moonwalk"),
                  OperatorEvent("start_skill", 0.1, "kinesthetic"),
                  OperatorEvent("stop_skill", 0.15)])
    rig.AdvanceTo(0.08)
    s = rig.fsm_state()
    assert rig.active() == "balance" and s.requested == "balance"
    assert "ignored" in s.reason and "moonwalk" in s.reason, s.reason
    assert not rig.transitions()
    rig.AdvanceTo(0.13)
    assert rig.active() == "kinesthetic"
    rig.AdvanceTo(0.2)
    assert rig.active() == "hold"
    assert [(b, a, r) for _, b, a, r in rig.transitions()] == [
        ("balance", "kinesthetic", "start_skill kinesthetic"), ("kinesthetic", "hold", "stop_skill")]


def test_state_machine_needs_hold_and_safe_skills():
    skills = builtin_skills()
    del skills["safe"]
    with pytest.raises(ValueError, match="safe"):
        SkillFSM(skills)
    with pytest.raises(ValueError, match="nope"):
        SkillFSM(builtin_skills(), initial_skill="nope")


# --------------------------------------------------------------------------------------
# Parameters by name

def test_every_skill_and_task_parameter_is_listed_and_set_by_name():
    rig = FsmRig(initial_skill="kinesthetic")
    fsm = rig.fsm
    params = fsm.Parameters()
    for name, skill in fsm.skills.items():
        for task in skill.tasks():
            for p in ("kp", "kd", "goal", "max_velocity", "max_acceleration", "svd_threshold"):
                assert f"{name}.{task}.{p}" in params, (name, task, p)
    # Six per task, a task type's own (the follow task's dead band), and each skill's
    # posture_law.
    extra = sum(len(skill.task(t).extra_parameters) for skill in fsm.skills.values()
                for t in skill.tasks())
    assert extra >= 1 and "kinesthetic.base_follow_hand.deadband" in params
    assert len(params) == 6 * sum(len(s.tasks()) for s in fsm.skills.values()) + extra \
        + len(fsm.skills)
    for name in fsm.skills:
        assert params[f"{name}.posture_law"] in ("weighted", "weighted_static", "projection")
    assert params["kinesthetic.com.kp"] == 25.0
    rig.AdvanceTo(0.01)
    # Set by name while running: the skill the controller reads has the new value.
    fsm.SetParameter("kinesthetic.com.kp", 42.0)
    fsm.SetParameter("kinesthetic.hand_base.goal", [0.4, -0.2, 1.0])
    rig.AdvanceTo(0.02)
    skill = rig.skill()
    assert skill.task("com").kp == 42.0
    np.testing.assert_allclose(skill.task("hand_base").goal.position(0.02), [0.4, -0.2, 1.0])
    assert fsm.Parameters()["kinesthetic.com.kp"] == 42.0
    assert fsm.Parameters()["balance.com.kp"] == 25.0, "other skills' tasks are separate"
    with pytest.raises(KeyError, match="moonwalk"):
        fsm.SetParameter("moonwalk.com.kp", 1.0)
    with pytest.raises(KeyError, match="unknown task 'elbow'"):
        fsm.SetParameter("kinesthetic.elbow.kp", 1.0)
    with pytest.raises(KeyError, match="unknown parameter 'ki'"):
        fsm.SetParameter("kinesthetic.com.ki", 1.0)
    with pytest.raises(ValueError, match=">= 0"):
        fsm.SetParameter("kinesthetic.com.kp", -1.0)


def test_gain_slider_in_meshcat_sets_the_gain_while_running():
    """A moved Meshcat slider (GainSliders, polled every 0.1 s) sets that task parameter
    of the running skill, and nothing else."""
    from pydrake.geometry import Meshcat
    meshcat = Meshcat()
    rig = FsmRig([], meshcat=meshcat, sliders=True, initial_skill="kinesthetic")
    before = rig.fsm.Parameters()
    rig.AdvanceTo(0.05)
    assert "hand_base.kp" in meshcat.GetSliderNames(), meshcat.GetSliderNames()
    slide(meshcat, "hand_base.kp", 250.0)
    rig.AdvanceTo(0.25)
    assert rig.skill().task("hand_base").kp == 250.0
    after = rig.fsm.Parameters()
    changed = {k for k in after if not np.array_equal(np.asarray(after[k], dtype=object),
                                                      np.asarray(before[k], dtype=object))}
    assert changed == {"kinesthetic.hand_base.kp"}, changed
