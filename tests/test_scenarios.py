"""Scenarios:
  * every diagrams/*.yaml loads, its skills build, and it runs for 1 s of simulated time
    without error: no fall, finite torques, the controller's status valid at the end,
    and a metrics dict with every key of the issue (the ramp distance where there is a
    ramp); the 1 s runs are marked slow (about 10-30 s of wall time each on 2 cores);
  * parameter reflection: a gain set by name (SkillFSM.SetParameter) between
    Simulator.AdvanceTo calls changes the closed-loop response. The hand-base goal of
    the kinesthetic skill steps by 5 cm at t = 0.05 s on the simulated robot (true
    state, no estimator), once with the skill's gains (Kp 100, Kd 20) and once with
    Kp 400, Kd 40 set by name at the step. 0.1 s after the step the ideal responses of
    xdd = Kp (g - x) - Kd xd have covered 26.4 % and 59.4 % of the step; each run must
    be within 8 % of the step of its ideal (measured: about 1 %), i.e. the response
    follows the gains that were set while running.
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from dreamer_drake.controller.paper_skills import NOMINAL_HAND_BASE
from dreamer_drake.scenario.metrics_probe import SIGNAL
from dreamer_drake.scenario.run import build, make_robot, make_skills, run
from dreamer_drake.scenario.scenario import METRIC_NAMES, Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / "diagrams").glob("*.yaml"))
RUN_S = 1.0


def test_there_are_scenarios():
    names = {p.stem for p in SCENARIOS}
    for name in ("slope_7deg", "slope_16deg", "balance_tilt", "hand_rectangle"):
        assert name in names, f"diagrams/{name}.yaml missing; have {sorted(names)}"


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_scenario_loads_and_its_skills_build(path):
    scenario = load_scenario(path)
    assert scenario.name == path.stem, "the scenario's name should be its file's"
    skills = make_skills(scenario)
    assert scenario.initial_skill in skills
    assert scenario.duration > RUN_S


def _robot_weight(scenario) -> float:
    """m g of the simulated plant's robot (its mass properties, not its contacts)."""
    sim = make_robot(scenario).sim
    ctx = sim.plant.CreateDefaultContext()
    g = -sim.plant.gravity_field().gravity_vector()[2]
    return sim.plant.CalcTotalMass(ctx, [sim.model_instance]) * g


@pytest.mark.slow
@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_scenario_runs_for_1s(path):
    scenario = load_scenario(path)
    result = run(scenario=scenario, duration=RUN_S, progress=False)
    m = result.metrics
    print(f"{path.stem}: real-time factor {m['realtime_factor']:.3f}, "
          f"{m['wall_time_s']:.1f} s of wall time; transitions {result.fsm_transitions}")
    missing = [k for k in METRIC_NAMES if k not in m]
    assert not missing, f"metrics lack {missing}"
    json.dumps(m, allow_nan=False)
    assert m["fell"] is False, m
    assert m["sim_time_s"] == pytest.approx(RUN_S, abs=1e-9)
    assert m["wall_time_s"] > 0 and m["realtime_factor"] > 0
    for key in ("com_error_max_m", "com_error_rms_m", "posture_error_final_rad",
                "base_speed_max_mps", "wheel_slip_max_mps", "torque_saturation_fraction"):
        assert m[key] is not None and math.isfinite(m[key]), (key, m[key])
    if scenario.terrain.kind == "slope":
        assert m["distance_climbed_m"] is not None
    else:
        assert m["distance_climbed_m"] is None
    assert result.times[-1] == pytest.approx(RUN_S, abs=1e-9)
    assert np.all(np.isfinite(result.torques))
    valid = result.signals[SIGNAL["status_valid"]]
    assert valid[-1] == 1.0, "the controller's input is invalid at the end of the run"
    # The probe's per-wheel signals: the slip's max is the largest per-wheel magnitude,
    # and standing still (no disturbance acts in the first second) the wheels' loads
    # from the contact results carry the plant's weight.
    y = result.signals
    slips = np.abs([y[SIGNAL[f"wheel_{i}_slip"]] for i in range(3)])
    assert np.allclose(slips.max(axis=0), y[SIGNAL["wheel_slip"]])
    # (Their mean over the second half second: the posture_stability_projection
    # scenario chatters, its last sample alone is 1.8 % under.)
    late = result.times > 0.5 * RUN_S
    loads = np.mean(sum(y[SIGNAL[f"wheel_{i}_load"]][late] for i in range(3)))
    assert loads == pytest.approx(_robot_weight(scenario), rel=0.01), loads


# --------------------------------------------------------------------------------------
# Parameter reflection

STEP_T = 0.05  # s
STEP = 0.05  # m, hand-base goal step in the base's x
MEASURE_AFTER = 0.1  # s after the step
TOL = 0.08  # of the step


def ideal_progress(t, kp, kd):
    """Fraction of a unit step covered at t by xdd = kp (1 - x) - kd xd from rest
    (critically damped or overdamped gains only)."""
    w = math.sqrt(kp)
    assert abs(kd - 2 * w) < 1e-9, "critically damped only"
    return 1.0 - (1.0 + w * t) * math.exp(-w * t)


def hand_base_step(gains=None):
    """Runs the kinesthetic skill standing on flat ground; at STEP_T sets the hand-base
    goal (and `gains`: {'kp': .., 'kd': ..}) by name; returns (t, progress) samples."""
    scenario = Scenario(name="reflection", duration=STEP_T + MEASURE_AFTER,
                        state_source="true_state", initial_skill="kinesthetic",
                        upper_body_enabled=True, base_enabled=True, log_period=0.005)
    diagram, parts = build(scenario)
    context = diagram.CreateDefaultContext()
    robot = parts["robot"]
    robot.SetStanding(robot.GetMyMutableContextFromRoot(context),
                      joints={"right_j3": math.pi / 2})
    simulator = Simulator(diagram, context)
    simulator.Initialize()
    fsm = parts["controller"].fsm
    simulator.AdvanceTo(STEP_T)
    for name, value in (gains or {}).items():
        fsm.SetParameter(f"kinesthetic.hand_base.{name}", value)
    goal = np.array(NOMINAL_HAND_BASE) + [STEP, 0.0, 0.0]
    fsm.SetParameter("kinesthetic.hand_base.goal", goal)
    simulator.AdvanceTo(STEP_T + MEASURE_AFTER)
    log = parts["signal_log"].FindLog(context)
    t, y = log.sample_times(), log.data()
    x = y[SIGNAL["hand_base_x"]]
    x0 = np.interp(STEP_T, t, x)
    after = t >= STEP_T - 1e-9
    # The probe logs the goal the controller runs: it stepped at STEP_T.
    assert np.allclose(y[SIGNAL["hand_base_goal_x"]][t > STEP_T + 1e-9], goal[0])
    return fsm, t[after] - STEP_T, (x[after] - x0) / STEP


@pytest.fixture(scope="module")
def default_gains_run():
    return hand_base_step()


@pytest.fixture(scope="module")
def high_gains_run():
    return hand_base_step({"kp": 400.0, "kd": 40.0})


def test_gain_set_by_name_while_running_changes_the_response(default_gains_run,
                                                             high_gains_run):
    fsm, t, slow = default_gains_run
    params = fsm.Parameters()
    assert params["kinesthetic.hand_base.kp"] == 100.0
    assert params["kinesthetic.hand_base.kd"] == 20.0
    fsm_high, t_high, fast = high_gains_run
    assert fsm_high.Parameters()["kinesthetic.hand_base.kp"] == 400.0
    at = MEASURE_AFTER
    slow_end = float(np.interp(at, t, slow))
    fast_end = float(np.interp(at, t_high, fast))
    ideal_slow = ideal_progress(at, 100.0, 20.0)
    ideal_fast = ideal_progress(at, 400.0, 40.0)
    report = (f"{at} s after the step: Kp 100 covered {slow_end:.3f} (ideal {ideal_slow:.3f}), "
              f"Kp 400 set by name covered {fast_end:.3f} (ideal {ideal_fast:.3f})")
    print(report)
    assert abs(slow_end - ideal_slow) < TOL, report
    assert abs(fast_end - ideal_fast) < TOL, report
    assert fast_end - slow_end > 0.25, report


def test_push_responses_from_a_known_signal():
    """Two pushes; the hand error is 2 mm, jumps to 30 mm during the first push and
    decays linearly back under 5 mm 0.42 s after it ends (and leaves the band
    again at 2 s, which the return time ignores); during the second it rises to
    8 mm and never comes back under 5 mm before the log ends."""
    from dreamer_drake.scenario.disturbances import PushConfig
    from dreamer_drake.scenario.metrics import push_responses
    s = Scenario(name="pushes")
    s.disturbances.pushes = [PushConfig(start_time=3.0, duration=0.3),
                             PushConfig(start_time=1.0, duration=0.2)]
    t = np.arange(0.0, 4.0, 0.001)
    err = np.full_like(t, 0.002)
    err[(t >= 1.0) & (t < 1.2)] = 0.030
    decay = (t >= 1.2) & (t < 1.7)
    err[decay] = 0.030 - (t[decay] - 1.2) * (0.030 - 0.0) / 0.5  # 5 mm at 1.6167 s
    err[(t >= 2.0) & (t < 2.1)] = 0.009  # tracking a moving goal later: not counted
    err[t >= 3.0] = 0.008
    first, second = push_responses(s, t, err)  # sorted by start time
    assert first["start_time_s"] == 1.0 and second["start_time_s"] == 3.0
    assert first["deviation_before_m"] == pytest.approx(0.002)
    assert first["peak_deviation_m"] == pytest.approx(0.030)
    assert first["return_time_s"] == pytest.approx(1.6167 - 1.2, abs=2e-3)
    assert second["peak_deviation_m"] == pytest.approx(0.008)
    assert second["return_time_s"] is None


def test_a_yaml_com_task_takes_its_slope_options():
    from dreamer_drake.skills.skill_config import SkillConfig, TaskConfig, make_skill
    com = TaskConfig(type="com", kp=25.0, kd=10.0, slope_offset=0.34, slope_from_contacts=1.0)
    params = make_skill(SkillConfig(name="climb", levels=[[com]])).task("com").Parameters()
    assert params["slope_offset"] == 0.34 and params["slope_from_contacts"] == 1.0
    with pytest.raises(ValueError, match="slope_from_contacts"):
        make_skill(SkillConfig(name="climb", levels=[[TaskConfig(
            type="com", kp=25.0, kd=10.0, slope_from_contacts=0.5)]]))


def test_skill_parameters_are_set_before_the_run_and_checked():
    s = Scenario(skill_parameters={"kinesthetic.com.slope_offset": 0.2,
                                   "balance.posture.kp": 12.0})
    skills = make_skills(s)
    assert skills["kinesthetic"].task("com").Parameters()["slope_offset"] == 0.2
    assert skills["balance"].task("posture").kp == 12.0
    assert make_skills(Scenario())["kinesthetic"].task("com").Parameters()["slope_offset"] \
        == pytest.approx(0.14)  # the skill's default, untouched by the other scenario
    for bad, match in (({"nope.com.kp": 1.0}, "unknown skill 'nope'"),
                       ({"kinesthetic.nope.kp": 1.0}, "unknown task 'nope'"),
                       ({"kinesthetic.com.slope_offset": -1.0}, "slope_offset")):
        with pytest.raises(ValueError, match=match):
            make_skills(Scenario(skill_parameters=bad))


def test_following_the_hand_force_needs_the_observer():
    """A base that follows the estimated hand force without the observer running would
    never move: a clear error naming the task and the setting, at build."""
    key = {"kinesthetic.base_follow_hand.force_gain": 0.015}
    with pytest.raises(ValueError, match=r"base_follow_hand.*force_gain.*hand_force_observer"):
        make_skills(Scenario(skill_parameters=key))
    s = Scenario(skill_parameters=key)
    s.hand_force_observer.enabled = True
    assert make_skills(s)["kinesthetic"].task("base_follow_hand").Parameters()[
        "force_gain"] == 0.015


def test_the_steep_ramp_skill_holds_the_heading_above_the_hand():
    """kinesthetic_steep is the kinesthetic skill with a heading level between the CoM
    and the hand (the same tasks otherwise, the hand's rest point included)."""
    skills = make_skills(Scenario())
    steep, plain = skills["kinesthetic_steep"], skills["kinesthetic"]
    names = [[t.name for t in level.tasks] for level in steep.levels]
    assert names == [["com"], ["base_heading"], ["hand_base"], ["base_follow_hand"],
                     ["posture"]]
    assert [[t.name for t in level.tasks] for level in plain.levels] == \
        [n for n in names if n != ["base_heading"]]
    assert (steep.task("base_heading").kp, steep.task("base_heading").kd) == (16.0, 8.0)
    np.testing.assert_array_equal(steep.task("hand_base").goal.position(0.0),
                                  plain.task("hand_base").goal.position(0.0))


def test_the_fall_monitor_stops_a_tipped_robot_and_not_a_standing_one():
    """SetFallMonitor (shared by the scenario run, the LCM loopback and robot-sim): the
    robot standing, then the same robot with its base tipped 60 deg about x, then tipped
    with the monitor off (a scenario's stop_on_fall: false)."""
    from pydrake.math import RigidTransform, RollPitchYaw
    from dreamer_drake.scenario.run import SetFallMonitor
    scenario = load_scenario(ROOT / "diagrams" / "hand_rectangle.yaml")
    for tip_deg, enabled in ((0.0, True), (60.0, True), (60.0, False)):
        diagram, parts = build(scenario)
        context = diagram.CreateDefaultContext()
        robot = parts["robot"]
        robot_ctx = robot.GetMyMutableContextFromRoot(context)
        robot.SetStanding(robot_ctx)
        plant = robot.plant
        plant_ctx = robot.GetMutableSubsystemContext(plant, robot_ctx)
        base = plant.GetBodyByName("base_link")
        X = plant.EvalBodyPoseInWorld(plant_ctx, base)
        plant.SetFreeBodyPose(plant_ctx, base, RigidTransform(
            RollPitchYaw(math.radians(tip_deg), 0, 0), X.translation() + [0, 0, 0.3]))
        simulator = Simulator(diagram, context)
        fell = SetFallMonitor(simulator, diagram, robot, parts["probe"], enabled=enabled)
        simulator.Initialize()
        status = simulator.AdvanceTo(0.05)
        stopped = status.reason() == status.ReturnReason.kReachedTerminationCondition
        print(f"\ntipped {tip_deg} deg, monitor {enabled}: fell {fell}, stopped {stopped}")
        expect = tip_deg > 0 and enabled
        assert fell["value"] is expect and stopped is expect, fell
        if expect:
            assert fell["t"] <= 0.02, fell  # within two 10 ms checks
