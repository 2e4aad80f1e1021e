"""The closed loop of a scenario with the LCM link inside one process:

  ControllerSystem <-> HardwareInterface <-LCM-> SimulatedRobotLcm (SimulatedRobot)

over one DrakeLcm (memq:// by default: nothing leaves the process), with the same
disturbances, operator events and metrics probe as scenario/run.py's direct diagram.
It is what a hardware run does, minus the second process and the real-time pacing.

Timing against the direct diagram (scenario/run.py). Over the direct wire the
estimator's tick at t_{k+1} reads the sample taken at t_k, and the plant's step at
t_{k+1} applies the torques of the controller's tick at t_k (the discrete plant is
stepped in the same phase as the controller's update, so it reads the torques held
before that instant's update: measured, see tests/test_lcm_loopback.py). Over the
link, the status of the sample taken at t_k and the command of the tick at t_k are
both published just after t_k (publish_offset, 1 us) and both are received before
t_{k+1}: the same timing, so the loop reproduces the direct diagram to the last bit,
as long as the link loses nothing.
"""

from dataclasses import dataclass
import math
import time

import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from dreamer_drake.hardware.hardware_interface import HardwareInterface, HardwareInterfaceConfig
from dreamer_drake.hardware.simulated_robot_lcm import SimulatedRobotLcm
from dreamer_drake.model import ControlModel
from dreamer_drake.scenario.metrics import compute_metrics
from dreamer_drake.scenario.run import (
    AddScenarioSystems, SetFallMonitor, make_controller, make_robot, make_skills,
    terrain_map_for)


def hardware_config_for(scenario, **overrides) -> HardwareInterfaceConfig:
    """The decoder ticks with the estimator, the commands go out with the controller."""
    cfg = HardwareInterfaceConfig(status_period=scenario.estimator.period,
                                  command_period=scenario.controller_period)
    for k, v in overrides.items():
        setattr(cfg, k, v)
    return cfg


def set_standing(robot, root_context, scenario):
    pose = scenario.initial_pose
    robot.SetStanding(robot.GetMyMutableContextFromRoot(root_context), x=pose.x, y=pose.y,
                      yaw=math.radians(pose.yaw_deg),
                      joints={k: math.radians(v) for k, v in pose.joints_deg.items()})


def build_loopback(scenario, lcm=None, hw_config=None, link_config=None):
    """(diagram, parts): the scenario's closed loop through HardwareInterface and
    SimulatedRobotLcm over `lcm` (default a new memq:// DrakeLcm). Needs state_source
    "estimator": only sensors cross the link."""
    if scenario.state_source != "estimator":
        raise ValueError("scenario.state_source: must be 'estimator' over a hardware link "
                         "(only the sensors cross it)")
    scenario.Validate()
    b = DiagramBuilder()
    sim_robot = make_robot(scenario)
    model = ControlModel()
    skills = make_skills(scenario)
    controller = b.AddNamedSystem("controller_system", make_controller(
        scenario, model, skills, terrain_map_for(scenario, sim_robot.sim.terrain)))
    lcm = lcm or DrakeLcm("memq://")
    robot = b.AddNamedSystem("robot", SimulatedRobotLcm(sim_robot, lcm, link_config))
    hw = b.AddNamedSystem("hardware_interface", HardwareInterface(
        lcm, hw_config or hardware_config_for(scenario)))
    b.Connect(hw.GetOutputPort("sensor_bundle"), controller.GetInputPort("sensor_bundle"))
    b.Connect(controller.GetOutputPort("motor_torques"), hw.GetInputPort("motor_torques"))
    scenario_parts = AddScenarioSystems(b, scenario, robot, controller, model, skills)
    applied_log = LogVectorOutput(robot.GetOutputPort("applied_torques"), b,
                                  scenario.log_period)
    diagram = b.Build()
    diagram.set_name(f"{scenario.name or 'scenario'}_lcm_loopback")
    parts = dict(controller=controller, model=model, robot_lcm=robot, hw=hw, lcm=lcm,
                 robot=sim_robot, applied_log=applied_log, **scenario_parts)
    return diagram, parts


@dataclass
class LoopbackResult:
    metrics: dict
    times: np.ndarray
    signals: np.ndarray  # (len(SIGNALS), N)
    torques: np.ndarray  # (12, N) the controller's motor torques
    applied: np.ndarray  # (12, N) the torques the robot side applied
    link: object  # LinkStatus
    robot_link: object  # RobotLinkStatus
    diagram: object
    context: object


def run_loopback(scenario, duration=None, lcm=None, hw_config=None,
                 link_config=None) -> LoopbackResult:
    """Runs the scenario's closed loop over the link (as fast as it goes, not paced)
    and returns its logs and the link status of both ends."""
    diagram, parts = build_loopback(scenario, lcm, hw_config, link_config)
    context = diagram.CreateDefaultContext()
    set_standing(parts["robot"], context, scenario)
    simulator = Simulator(diagram, context)
    fell = SetFallMonitor(simulator, diagram, parts["robot"], parts["probe"],
                          enabled=scenario.stop_on_fall)
    wall0 = time.perf_counter()
    simulator.Initialize()
    # The initial sample reaches the estimator's first tick, as the direct wire's
    # initialization sample does (the Simulator pumps LCM only after a step).
    parts["robot_lcm"].PublishStatusNow(context, sequence=1)
    parts["robot_lcm"].SetSequenceOffset(context, 1)
    parts["hw"].ReceiveNow(context)
    T = scenario.duration if duration is None else duration
    # Advanced in the chunks scenario/run.py uses, so that both logs end at the same
    # sample (its chunks add up to a hair under T).
    step = max(0.05, min(0.5, T / 100))
    t = 0.0
    while t < T - 1e-9:
        t = min(T, t + step)
        status = simulator.AdvanceTo(t)
        if status.reason() == status.ReturnReason.kReachedTerminationCondition:
            break
    wall = time.perf_counter() - wall0
    log = parts["signal_log"].FindLog(context)
    tlog = parts["torque_log"].FindLog(context)
    alog = parts["applied_log"].FindLog(context)
    metrics = compute_metrics(scenario, parts["robot"].sim.terrain, log.sample_times(),
                              log.data(), tlog.data(), sim_time=context.get_time(),
                              wall_time=wall, fell=fell["value"], fell_time=fell["t"],
                              torque_limits=parts["model"].indices.effort_limits)
    return LoopbackResult(metrics, log.sample_times(), log.data(), tlog.data(), alog.data(),
                          parts["hw"].GetLinkStatus(context),
                          parts["robot_lcm"].GetLinkStatus(context), diagram, context)
