"""Builds and runs a scenario's diagram (docs/design.md section 8): simulated robot,
controller system, disturbances, operator events, probes, Meshcat."""

from dataclasses import dataclass
import math
import time

import numpy as np
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import LogVectorOutput

from dreamer_drake.controller.paper_skills import builtin_skills
from dreamer_drake.model import ControlModel
from dreamer_drake.model.simulated_plant import SimulatedPlantConfig
from dreamer_drake.model.terrain import Terrain
from dreamer_drake.robot.simulated_robot import SimulatedRobot
from dreamer_drake.scenario.disturbances import Disturbances
from dreamer_drake.scenario.meshcat_overlay import AddMeshcatOverlay
from dreamer_drake.scenario.metrics import compute_metrics
from dreamer_drake.scenario.metrics_probe import SIGNAL, AddMetricsProbe
from dreamer_drake.scenario.report import Progress
from dreamer_drake.skills.operator_events import OperatorEventSource
from dreamer_drake.skills.skill_config import make_skill
from dreamer_drake.system.controller_system import ControllerSystem

FALL_TILT_DEG = 45.0
FALL_CHECK_PERIOD = 0.01  # s of simulated time
# How many times the replay plays (over and over: three.js needs a number).
REPLAY_REPETITIONS = 1_000_000


class GroundTouchDetector:
    """True when a robot body other than the omni rollers is in contact (the base
    column is the robot's only other collision geometry)."""

    def __init__(self, robot):
        self._robot = robot
        sim = robot.sim
        rollers = {b.index() for wheel in sim.rollers for b in wheel}
        self._watched = {b for b in sim.plant.GetBodyIndices(sim.model_instance)
                         if b not in rollers}

    def Check(self, root_context) -> bool:
        ctx = self._robot.GetMyContextFromRoot(root_context)
        results = self._robot.GetOutputPort("contact_results").Eval(ctx)
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            if info.bodyA_index() in self._watched or info.bodyB_index() in self._watched:
                return True
        return False


def SetFallMonitor(simulator, diagram, robot, probe, *, enabled: bool = True) -> dict:
    """Stops the simulation when the robot falls: the base tilted over FALL_TILT_DEG or
    a body other than the rollers touching the ground, checked at every multiple of
    FALL_CHECK_PERIOD of simulated time (the probe costs a kinematics pass; at those
    times a log of the probe at the same period has computed it already). Returns
    {"value": fell, "t": time}, filled in when it happens (never, when not enabled:
    scenario.stop_on_fall false)."""
    fell = {"value": False, "t": None}
    if not enabled:
        return fell
    touches = GroundTouchDetector(robot)
    probe_ctx = probe.GetMyContextFromRoot(simulator.get_context())
    next_check = [0.0]

    def monitor(root_context):
        t = root_context.get_time()
        if t < next_check[0] - 1e-9:  # the steps' times are multiples of 1 ms, rounded
            return EventStatus.Succeeded()
        next_check[0] = (math.floor(t / FALL_CHECK_PERIOD + 1e-6) + 1) * FALL_CHECK_PERIOD
        y = probe.get_output_port().Eval(probe_ctx)
        if y[SIGNAL["tilt_deg"]] > FALL_TILT_DEG or touches.Check(root_context):
            fell["value"], fell["t"] = True, root_context.get_time()
            return EventStatus.ReachedTermination(diagram, "the robot fell")
        return EventStatus.Succeeded()
    simulator.set_monitor(monitor)
    return fell


@dataclass
class RunResult:
    metrics: dict
    times: np.ndarray  # (N,) log times
    signals: np.ndarray  # (len(SIGNALS), N)
    torques: np.ndarray  # (12, N)
    fsm_transitions: list
    diagram: object
    context: object


def make_skills(scenario) -> dict:
    skills = builtin_skills()
    earlier = {}
    for k, cfg in enumerate(scenario.skills):
        skills[cfg.name] = make_skill(cfg, f"skills[{k}]", earlier)
        earlier[cfg.name] = cfg
    for key, value in scenario.skill_parameters.items():
        name, _, rest = key.partition(".")
        if name not in skills:
            raise ValueError(f"skill_parameters: '{key}': unknown skill '{name}', have "
                             f"{sorted(skills)}")
        try:
            skills[name].SetParameter(rest, value)
        except (KeyError, ValueError) as e:
            # A KeyError's str() is its repr (quoted): the message itself.
            raise ValueError(f"skill_parameters: '{key}': {e.args[0]}") from None
    for skill in skills.values():
        for level in skill.levels:
            for task in level.tasks:
                if task.Parameters().get("force_gain", 0.0) > 0 and \
                        not scenario.hand_force_observer.enabled:
                    raise ValueError(
                        f"skill '{skill.name}', task '{task.name}': force_gain "
                        f"{task.Parameters()['force_gain']} follows the estimated hand "
                        f"force, which needs hand_force_observer.enabled: true")
    if scenario.initial_skill not in skills:
        raise ValueError(f"initial_skill: unknown skill '{scenario.initial_skill}', have "
                         f"{sorted(skills)}")
    for k, e in enumerate(scenario.events):
        if e.kind == "start_skill" and e.skill not in skills:
            raise ValueError(f"events[{k}].skill: unknown skill '{e.skill}', have {sorted(skills)}")
    return skills


def scenario_skills(scenario) -> list:
    """The skills a scenario runs (its initial skill, those its events start, those it
    defines), in that order: the ones Meshcat offers a Start button for."""
    names = [scenario.initial_skill]
    names += [e.skill for e in scenario.events if e.kind == "start_skill"]
    names += [cfg.name for cfg in scenario.skills]
    return list(dict.fromkeys(n for n in names if n))


def AddScenarioSystems(builder, scenario, robot, controller, model, skills, meshcat=None):
    """What a scenario adds around any robot (the simulated one, or the one behind LCM:
    same port names) and the controller system: operator events, disturbances, the
    metrics probe and the logs. Returns them by name."""
    events = builder.AddNamedSystem("operator_events", OperatorEventSource(
        list(scenario.events), meshcat=meshcat, skills=scenario_skills(scenario)))
    builder.Connect(events.get_output_port(), controller.GetInputPort("operator_events"))
    builder.Connect(controller.GetOutputPort("skill"), events.GetInputPort("skill"))
    disturbances = builder.AddNamedSystem("disturbances", Disturbances(
        robot.sim, scenario.disturbances))
    builder.Connect(robot.GetOutputPort("plant_state"), disturbances.GetInputPort("plant_state"))
    builder.Connect(disturbances.GetOutputPort("spatial_forces"),
                    robot.GetInputPort("external_forces"))
    probe = AddMetricsProbe(builder, model, robot, disturbances)
    builder.Connect(controller.GetOutputPort("skill"), probe.GetInputPort("skill"))
    builder.Connect(controller.GetOutputPort("task_status"), probe.GetInputPort("task_status"))
    signal_log = LogVectorOutput(probe.get_output_port(), builder, scenario.log_period)
    torque_log = LogVectorOutput(controller.GetOutputPort("motor_torques"), builder,
                                 scenario.log_period)
    return dict(events=events, disturbances=disturbances, probe=probe,
                signal_log=signal_log, torque_log=torque_log)


def make_robot(scenario) -> SimulatedRobot:
    """The scenario's simulated robot (build() and the LCM loop, scenario/loopback.py)."""
    return SimulatedRobot(SimulatedPlantConfig(plant=scenario.plant, rollers=scenario.rollers,
                                               terrain=scenario.terrain,
                                               model_error=scenario.model_error),
                          sensor_config=scenario.sensors)


def terrain_map_for(scenario, terrain=None):
    """The estimator's terrain map (None: the base's plane under every wheel); terrain:
    the simulated robot's (robot.sim.terrain), else one is made from the scenario (a
    controller process has no simulated robot: the map is the scenario's terrain)."""
    if not scenario.estimator_terrain_map or scenario.terrain.kind == "tilt":
        return None
    if terrain is None:
        terrain = Terrain(scenario.terrain)
    return terrain


def make_controller(scenario, model, skills, terrain_map=None) -> ControllerSystem:
    """The scenario's controller system (build(), the LCM loop and the controller
    process: one definition, so the three run the same controller)."""
    pose = scenario.initial_pose
    return ControllerSystem(
        model, skills, initial_skill=scenario.initial_skill,
        period=scenario.controller_period, safety=scenario.safety,
        state_source=scenario.state_source, estimator_config=scenario.estimator,
        terrain_map=terrain_map, joint_limit_guard=scenario.joint_limit_guard,
        joint_limits=scenario.joint_limits, contact_forces=scenario.contact_forces,
        torque_limits=scenario.torque_limits, inequality_qp=scenario.inequality_qp,
        hand_force_observer=scenario.hand_force_observer, backend=scenario.backend,
        upper_body_enabled=scenario.upper_body_enabled, base_enabled=scenario.base_enabled,
        initial_pose=(pose.x, pose.y, math.radians(pose.yaw_deg)))


def build(scenario, meshcat=None):
    """The scenario's diagram; returns (diagram, parts) with the systems by name."""
    scenario.Validate()
    builder = DiagramBuilder()
    robot = builder.AddNamedSystem("simulated_robot", make_robot(scenario))
    model = ControlModel()
    skills = make_skills(scenario)
    controller = builder.AddNamedSystem("controller_system", make_controller(
        scenario, model, skills, terrain_map_for(scenario, robot.sim.terrain)))
    if scenario.state_source == "estimator":
        builder.Connect(robot.GetOutputPort("sensor_bundle"),
                        controller.GetInputPort("sensor_bundle"))
    else:
        builder.Connect(robot.GetOutputPort("true_state"), controller.GetInputPort("true_state"))
        builder.Connect(robot.GetOutputPort("true_terrain_normals"),
                        controller.GetInputPort("true_terrain_normals"))
    builder.Connect(controller.GetOutputPort("motor_torques"),
                    robot.GetInputPort("motor_torques"))
    parts = AddScenarioSystems(builder, scenario, robot, controller, model, skills, meshcat)
    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(builder, robot.GetOutputPort("query_object"), meshcat,
                                       MeshcatVisualizerParams(role=Role.kIllustration))
        ContactVisualizer.AddToBuilder(builder, robot.GetOutputPort("contact_results"),
                                       meshcat, ContactVisualizerParams(newtons_per_meter=400))
        AddMeshcatOverlay(builder, meshcat, parts["probe"], controller)
    diagram = builder.Build()
    diagram.set_name(scenario.name or "scenario")
    parts.update(robot=robot, controller=controller, model=model)
    return diagram, parts


def run(*, scenario, meshcat=None, duration=None, progress=None, realtime_rate=0.0,
        html_path=None, record=False) -> RunResult:
    """Runs the scenario (for `duration` s, default the file's). With a Meshcat and
    `record` or `html_path`: the run is recorded and, at its end, loaded into the page
    as an animation that plays at once, the camera framing the base's whole path;
    html_path: that page written as a self-contained HTML file."""
    diagram, parts = build(scenario, meshcat)
    context = diagram.CreateDefaultContext()
    robot = parts["robot"]
    pose = scenario.initial_pose
    robot.SetStanding(robot.GetMyMutableContextFromRoot(context), x=pose.x, y=pose.y,
                      yaw=math.radians(pose.yaw_deg),
                      joints={k: math.radians(v) for k, v in pose.joints_deg.items()})
    simulator = Simulator(diagram, context)
    simulator.set_target_realtime_rate(realtime_rate)
    fell = SetFallMonitor(simulator, diagram, robot, parts["probe"],
                          enabled=scenario.stop_on_fall)
    T = scenario.duration if duration is None else duration
    recording = meshcat is not None and bool(html_path or record)
    if recording:
        parts_vis = [s for s in diagram.GetSystems() if isinstance(s, MeshcatVisualizer)]
        for v in parts_vis:
            v.StartRecording()
    # progress None: a bar on a terminal, else a line every few seconds (report.py).
    shown = None if progress is False else Progress(T)
    wall0 = time.perf_counter()
    simulator.Initialize()
    step = max(0.05, min(0.5, T / 100))
    t = 0.0
    while t < T - 1e-9:
        t = min(T, t + step)
        status = simulator.AdvanceTo(t)
        if shown:
            shown.update(context.get_time())
        if status.reason() == status.ReturnReason.kReachedTerminationCondition:
            break
    wall = time.perf_counter() - wall0
    if shown:
        shown.finish(context.get_time())
    if recording:
        for v in parts_vis:
            v.StopRecording()
            # Plays on open, and over and over (once only, it is over before the
            # page is looked at).
            animation = v.get_mutable_recording()
            animation.set_autoplay(True)
            animation.set_loop_mode(animation.LoopMode.kLoopRepeat)
            animation.set_repetitions(REPLAY_REPETITIONS)
            v.PublishRecording()
        camera = diagram.GetSubsystemByName("camera_follower")
        camera.FrameWholePath()
        if html_path:
            with open(html_path, "w") as f:
                f.write(meshcat.StaticHtml())
    log = parts["signal_log"].FindLog(context)
    tlog = parts["torque_log"].FindLog(context)
    fsm = parts["controller"].GetOutputPort("fsm_state").Eval(
        parts["controller"].GetMyContextFromRoot(context))
    metrics = compute_metrics(scenario, robot.sim.terrain, log.sample_times(), log.data(),
                              tlog.data(), sim_time=context.get_time(), wall_time=wall,
                              fell=fell["value"], fell_time=fell["t"],
                              torque_limits=parts["model"].indices.effort_limits)
    return RunResult(metrics, log.sample_times(), log.data(), tlog.data(),
                     list(fsm.transitions), diagram, context)
