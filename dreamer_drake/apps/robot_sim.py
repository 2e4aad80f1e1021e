"""`dreamer-drake robot-sim --scenario FILE --lcm-url URL`: the simulated robot of a
scenario (the same plant, rollers, wire, sensors, terrain and disturbances as
`simulate`) behind the LCM channels, paced in real time: it subscribes to the command
channel and publishes one status per sensor sample (1 kHz), like the real robot's
motor server. Run `dreamer-drake controller` against it to rehearse a hardware run on
one machine.

Start-up: the physics waits (the robot held at its initial pose, the initial sample
published every plant period) until the first valid MODE_RUN command arrives
(--wait-timeout), then runs from t = 0 for --duration (default the scenario's).

Pacing: the wall clock at --realtime-rate; but on a machine too slow to run both
processes in real time, it does not run more than --max-lead-ms (default 10) ahead of
the controller's newest command (it waits for it, at most 20 ms after that command
arrived): the controller, which follows the robot's clock, would otherwise fall behind
for good. The controller reads every status in order, so this lead is what the
rehearsal adds to the status -> command latency (in robot time): 10 ms, two
controller periods at 200 Hz (benchmarks/link.py at 200 Hz on a 2-core machine, real-time
x0.55-0.64: latency median 8.3 ms with the 10 ms lead, 30 ms with 25). --max-lead-ms 0
never waits, as a real robot.

Its own watchdog (the motor server's): no valid command for --watchdog-ms (default
50) -> joint damping on every motor for --damp-s (default 2) -> motors off (latched).
Mode changes are printed and reported. It stops early if the robot falls (base tilt
over 45 deg or a body other than the wheels on the ground), as `simulate` does.

--metrics-json writes the scenario's metrics (scenario/metrics.py, from the true
state; the hand errors need the controller's goals and are not computed here) and the
link figures: round-trip latency (status published -> the command computed from it
received), commands received / rejected / missed, the mode transitions, the loop's
real-time rate and lateness.
"""

import json
import math
import sys
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.lcm import DrakeLcm
from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from dreamer_drake.controller.skill import Skill
from dreamer_drake.controller.whole_body_control import ControlStatus
from dreamer_drake.apps.scenario_arg import load_scenario_arg
from dreamer_drake.errors import UsageError
from dreamer_drake.hardware.guard import received
from dreamer_drake.hardware.hardware_interface import DEFAULT_LCM_URL
from dreamer_drake.hardware.lcmtypes import MODE_RUN, dreamer_command_t
from dreamer_drake.hardware.messages import MessageError, decode_command, peek_command
from dreamer_drake.hardware.realtime import (
    ArrivalLog, LeadSchedule, PacedLoop, StopRequest, limit_blas_threads, percentiles,
    quiet_garbage_collector, summary_us)
from dreamer_drake.hardware.session import Session, load_key
from dreamer_drake.hardware.simulated_robot_lcm import (
    RobotLinkConfig, SimulatedRobotLcm, torque_limit_error)
from dreamer_drake.model import ControlModel
from dreamer_drake.scenario.disturbances import Disturbances
from dreamer_drake.scenario.loopback import set_standing
from dreamer_drake.scenario.metrics import compute_metrics
from dreamer_drake.scenario.metrics_probe import SIGNALS, AddMetricsProbe
from dreamer_drake.scenario.run import SetFallMonitor, make_robot


def add_arguments(parser):
    parser.add_argument("--scenario", required=True, metavar="FILE",
                        help="scenario YAML (diagrams/*.yaml)")
    parser.add_argument("--lcm-url", default=None, metavar="URL",
                        help="LCM URL (default udpm://239.255.76.67:7667?ttl=0)")
    parser.add_argument("--duration", type=float, help="simulated time (s), overrides the file")
    parser.add_argument("--no-meshcat", action="store_true", help="run without Meshcat")
    parser.add_argument("--metrics-json", metavar="PATH", help="write the metrics as JSON")
    parser.add_argument("--log", metavar="PATH", help="write the logged signals (.npz)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scenario field, e.g. --set terrain.slope_deg=16")
    parser.add_argument("--watchdog-ms", type=float, default=50.0,
                        help="no valid command for this long -> damping (default 50)")
    parser.add_argument("--damp-s", type=float, default=2.0,
                        help="damping this long, then motors off (default 2)")
    parser.add_argument("--wait-timeout", type=float, default=60.0,
                        help="seconds to wait for the first command (0: forever; default 60)")
    parser.add_argument("--realtime-rate", type=float, default=1.0,
                        help="clock rate against the wall clock (default 1)")
    parser.add_argument("--status-channel", default=None, help="default DREAMER_STATUS")
    parser.add_argument("--command-channel", default=None, help="default DREAMER_COMMAND")
    parser.add_argument("--max-lead-ms", type=float, default=10.0,
                        help="rehearsal on a slow machine: do not run more than this far "
                        "ahead of the newest command (waiting at most 20 ms for it; "
                        "0: never wait, as a real robot; default 10)")
    parser.add_argument("--key-file", default=None, metavar="PATH",
                        help="the link's pre-shared key (default $DREAMER_LINK_KEY_FILE or "
                        "$DREAMER_LINK_KEY; none: not authenticated, a rehearsal)")
    parser.add_argument("--quiet", action="store_true", help="no periodic status line")


def _check(args):
    scenario, _ = load_scenario_arg(args.scenario, args.set)
    if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
        raise UsageError(f"--duration: must be > 0 s, got {args.duration}")
    if not (args.watchdog_ms > 0 and math.isfinite(args.watchdog_ms)):
        raise UsageError(f"--watchdog-ms: must be > 0, got {args.watchdog_ms}")
    if not (args.damp_s >= 0 and math.isfinite(args.damp_s)):
        raise UsageError(f"--damp-s: must be >= 0, got {args.damp_s}")
    if not (args.wait_timeout >= 0):
        raise UsageError(f"--wait-timeout: must be >= 0 s, got {args.wait_timeout}")
    if not (args.max_lead_ms >= 0 and math.isfinite(args.max_lead_ms)):
        raise UsageError(f"--max-lead-ms: must be >= 0, got {args.max_lead_ms}")
    if not (0 < args.realtime_rate <= 10):
        raise UsageError(f"--realtime-rate: must be in (0, 10], got {args.realtime_rate}")
    try:
        args.key = load_key(args.key_file)
    except ValueError as e:
        raise UsageError(str(e)) from None
    return scenario


def build(scenario, lcm, link_config, meshcat=None, session=None):
    """(diagram, parts): SimulatedRobotLcm, disturbances, the metrics probe, logs."""
    scenario.Validate()
    b = DiagramBuilder()
    sim_robot = make_robot(scenario)
    robot = b.AddNamedSystem("robot", SimulatedRobotLcm(sim_robot, lcm, link_config,
                                                        pump_lcm=False, session=session,
                                                        command_inbox=True))
    model = ControlModel()
    disturbances = b.AddNamedSystem("disturbances", Disturbances(sim_robot.sim,
                                                                 scenario.disturbances))
    b.Connect(robot.GetOutputPort("plant_state"), disturbances.GetInputPort("plant_state"))
    b.Connect(disturbances.GetOutputPort("spatial_forces"),
              robot.GetInputPort("external_forces"))
    probe = AddMetricsProbe(b, model, robot, disturbances)
    b.ExportInput(probe.GetInputPort("skill"), "skill")
    b.ExportInput(probe.GetInputPort("task_status"), "task_status")
    signal_log = LogVectorOutput(probe.get_output_port(), b, scenario.log_period)
    torque_log = LogVectorOutput(robot.GetOutputPort("applied_torques"), b, scenario.log_period)
    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(b, robot.GetOutputPort("query_object"), meshcat,
                                       MeshcatVisualizerParams(role=Role.kIllustration))
        ContactVisualizer.AddToBuilder(b, robot.GetOutputPort("contact_results"), meshcat,
                                       ContactVisualizerParams(newtons_per_meter=400))
    diagram = b.Build()
    diagram.set_name("robot_sim_process")
    return diagram, dict(robot_lcm=robot, robot=sim_robot, probe=probe, model=model,
                         disturbances=disturbances, signal_log=signal_log,
                         torque_log=torque_log)


class _Watch:
    """Status publish times, command arrivals (round-trip latency), mode reports."""

    def __init__(self, robot_lcm, context, quiet=False, print_every=1.0):
        self.robot_lcm = robot_lcm
        self.context = context
        self.published = ArrivalLog()
        self.roundtrip = []
        self.window = []
        self.latest_command = None
        self.first_command = None
        self.counting = False
        self.schedule = None  # a LeadSchedule to feed
        self.quiet = quiet
        self.print_every = print_every
        self._next_print = time.perf_counter() + print_every
        self._transitions_seen = 0
        self._valid_seen = 0
        self._alarm = False
        self.second_source_alarms = 0

    def OnCommand(self, data: bytes) -> None:
        try:
            now = time.perf_counter()
            self.latest_command = data
            if self.counting:
                _, _, status_seq = peek_command(data)
                sent = self.published.get(status_seq)
                if sent is not None:
                    self.roundtrip.append(now - sent)
                    self.window.append(now - sent)
        except Exception:  # never raise into LCM's C callback
            pass

    def OnTick(self, j, t, target, begin, end, status):
        r = self.robot_lcm
        enc_ctx = r.encoder.GetMyContextFromRoot(self.context)
        self.published.put(r.encoder.SequenceAt(enc_ctx, t + r.config.publish_offset), end)
        link = r.GetLinkStatus(self.context)
        if link.valid != self._valid_seen and self.schedule is not None:
            # Paced by the commands the motor server accepted (a forged stamp is not).
            self._valid_seen = link.valid
            self.schedule.OnCommand(link.order.utime, end)
        if link.second_source != self._alarm:
            self._alarm = link.second_source
            if link.second_source:
                self.second_source_alarms += 1
                print(f"[robot-sim] t = {t:8.3f} s  SECOND COMMAND SOURCE: commands of "
                      f"another session or failing the authentication ({link.last_reject}); "
                      f"obeying session {link.bound_session or 0:x} only",
                      file=sys.stderr, flush=True)
            else:
                print(f"[robot-sim] t = {t:8.3f} s  second command source gone (none for "
                      "1 s)", file=sys.stderr, flush=True)
        if len(link.transitions) > self._transitions_seen:
            for tr in link.transitions[self._transitions_seen:]:
                print(f"[robot-sim] t = {tr[0]:8.3f} s  motors {tr[1]} -> {tr[2]}  ({tr[3]})",
                      file=sys.stderr, flush=True)
            self._transitions_seen = len(link.transitions)
        if not self.quiet and end >= self._next_print:
            self._next_print = end + self.print_every
            med, p99 = percentiles(self.window)
            self.window = []
            lat = "-" if med is None else f"{med * 1e6:.0f}/{p99 * 1e6:.0f} us"
            print(f"[robot-sim] t = {t:8.3f} s  motors {link.mode:13s} commands {link.valid} "
                  f"rejected {link.rejected_total} missed {link.missed}  round trip med/p99 "
                  f"{lat}", file=sys.stderr, flush=True)
        return True


def _wait_first_command(robot_lcm, context, watch, lcm, timeout, url, limits, stop,
                        session):
    """Publishes the initial sample every plant period until a valid MODE_RUN command
    (within the motors' limits) arrives; returns the number of statuses published
    (None on timeout)."""
    c = robot_lcm.config
    print(f"[robot-sim] waiting for commands on {c.command_channel} at {url} (publishing "
          f"{c.status_channel}) ...", file=sys.stderr, flush=True)
    deadline = None if timeout == 0 else time.perf_counter() + timeout
    period = robot_lcm.sample_period
    seq = 0
    next_pub = time.perf_counter()
    while not stop.requested:
        now = time.perf_counter()
        if now >= next_pub:
            seq += 1
            robot_lcm.PublishStatusNow(context, seq)
            next_pub = max(next_pub + period, now)
        robot_lcm.HandleSubscriptions(max(1, int(1000 * (next_pub - time.perf_counter()))))
        if watch.latest_command is not None:
            data, watch.latest_command = watch.latest_command, None
            msg = received(dreamer_command_t, data, session.Verify)
            try:
                mode, tau = decode_command(msg)
            except MessageError:
                continue
            if mode == MODE_RUN and torque_limit_error(tau, limits) is None:
                watch.first_command = data
                return seq
        if deadline is not None and time.perf_counter() > deadline:
            return None
    return None


def main(args) -> int:
    stop = StopRequest()  # from here on a signal ends the run cleanly
    scenario = _check(args)
    limit_blas_threads(1)
    url = args.lcm_url or DEFAULT_LCM_URL
    link_config = RobotLinkConfig(watchdog_timeout=args.watchdog_ms / 1e3,
                                  damp_duration=args.damp_s)
    if args.status_channel:
        link_config.status_channel = args.status_channel
    if args.command_channel:
        link_config.command_channel = args.command_channel
    try:
        link_config.Validate()
    except ValueError as e:
        raise UsageError(str(e)) from None
    lcm = DrakeLcm(url)
    meshcat = None
    if not args.no_meshcat:
        meshcat = Meshcat()
        print(f"Meshcat: {meshcat.web_url()}", flush=True)
    session = Session(args.key)
    print(f"[robot-sim] {session.Describe()}", file=sys.stderr, flush=True)
    diagram, parts = build(scenario, lcm, link_config, meshcat, session)
    robot_lcm, probe = parts["robot_lcm"], parts["probe"]
    context = diagram.CreateDefaultContext()
    diagram.GetInputPort("skill").FixValue(context, AbstractValue.Make(Skill("none")))
    diagram.GetInputPort("task_status").FixValue(context, AbstractValue.Make(ControlStatus()))
    set_standing(parts["robot"], context, scenario)
    simulator = Simulator(diagram, context)
    fell = SetFallMonitor(simulator, diagram, parts["robot"], probe,
                          enabled=scenario.stop_on_fall)
    watch = _Watch(robot_lcm, context, quiet=args.quiet)
    robot_lcm.SubscribeCommands(watch.OnCommand)
    simulator.Initialize()
    frozen = _wait_first_command(robot_lcm, context, watch, lcm, args.wait_timeout, url,
                                 parts["model"].indices.effort_limits, stop, session)
    if frozen is None and stop.requested:
        print("[robot-sim] stopped before the first command (motors off)", file=sys.stderr)
        metrics = {"stopped_by": "signal before the first command", "lcm_url": url,
                   "motor_mode": "waiting"}
        print(json.dumps(metrics, indent=2))
        if args.metrics_json:
            with open(args.metrics_json, "w") as f:
                json.dump(metrics, f, indent=2)
        return 0
    if frozen is None:
        print(f"[robot-sim] no valid MODE_RUN command on {link_config.command_channel} at "
              f"{url} within {args.wait_timeout:g} s", file=sys.stderr)
        return 3
    robot_lcm.SetSequenceOffset(context, frozen)
    schedule = LeadSchedule(rate=args.realtime_rate, max_lead=args.max_lead_ms / 1e3)
    schedule.OnCommand(peek_command(watch.first_command)[0], time.perf_counter())
    watch.schedule = schedule
    watch.counting = True
    robot_lcm.inbox.KeepNewest(1)
    robot_lcm.ReceiveNow(context)
    print(f"[robot-sim] first command: running {scenario.name or args.scenario} "
          f"(watchdog {args.watchdog_ms:g} ms, damping {args.damp_s:g} s then off)",
          file=sys.stderr, flush=True)
    T = scenario.duration if args.duration is None else args.duration
    loop = PacedLoop(simulator, robot_lcm, robot_lcm.plant_period,
                     schedule=schedule,
                     publish_offset=link_config.publish_offset, on_tick=watch.OnTick,
                     before_tick=lambda j, t_j: robot_lcm.DeliverCommands(context))
    stop.Attach(loop)
    quiet_garbage_collector()
    stats = loop.Run(T)
    if stop.requested:
        print(f"[robot-sim] stopped by signal {stop.signal} at t = {context.get_time():.3f} s",
              file=sys.stderr, flush=True)
    wall = stats.wall_end - stats.wall_start
    log = parts["signal_log"].FindLog(context)
    tlog = parts["torque_log"].FindLog(context)
    metrics = compute_metrics(scenario, parts["robot"].sim.terrain, log.sample_times(),
                              log.data(), tlog.data(), sim_time=context.get_time(),
                              wall_time=wall, fell=fell["value"], fell_time=fell["t"],
                              torque_limits=parts["model"].indices.effort_limits)
    link = robot_lcm.GetLinkStatus(context)
    rt = summary_us(watch.roundtrip)
    metrics.update({
        "roundtrip_latency_median_us": rt["median_us"], "roundtrip_latency_p99_us": rt["p99_us"],
        "roundtrip_latency_max_us": rt["max_us"], "roundtrip_latency_count": rt["count"],
        "statuses_published": robot_lcm.encoder.SequenceAt(
            robot_lcm.encoder.GetMyContextFromRoot(context), context.get_time()),
        "statuses_before_start": frozen,
        "commands_received": link.received, "commands_valid": link.valid,
        "commands_rejected": link.rejected_total, "commands_rejected_by_reason": dict(link.rejected),
        "commands_missed": link.missed, "watchdog_trips": link.watchdog_trips,
        "controller_restarts": link.restarts,
        "commands_dropped_by_inbox": robot_lcm.inbox.dropped,
        "controller_session": link.bound_session, "controller_rebinds": link.rebinds,
        "second_source_alarms": watch.second_source_alarms,
        "second_source_now": link.second_source, "authenticated": session.authenticated,
        "motor_mode": link.mode, "mode_transitions": [list(tr) for tr in link.transitions],
        "last_valid_command_time_s": None if math.isnan(link.last_valid_time)
        else link.last_valid_time,
        "watchdog_timeout_s": link_config.watchdog_timeout,
        "damp_duration_s": link_config.damp_duration,
        "plant_period_s": robot_lcm.plant_period, "lcm_url": url,
        "max_lead_s": args.max_lead_ms / 1e3,
    })
    metrics.update({f"loop_{k}": v for k, v in stats.Summary().items()})
    if metrics["fell"]:
        print(f"[robot-sim] The robot FELL at t = {metrics['fell_time_s']:.2f} s; the run "
              "stopped there.", file=sys.stderr)
    print(json.dumps(metrics, indent=2))
    if args.metrics_json:
        with open(args.metrics_json, "w") as f:
            json.dump(metrics, f, indent=2)
    if args.log:
        np.savez(args.log, t=log.sample_times(), torques=tlog.data(),
                 **{name: log.data()[k] for k, name in enumerate(SIGNALS)})
    return 0
