"""`dreamer-drake controller --scenario FILE --lcm-url URL`: the controller system of a
scenario (skill state machine, estimator, whole-body controller, the scenario's
operator events) run in real time against the robot's LCM channels, through the
HardwareInterface (dreamer_drake/hardware). Nothing of the controller system changes
from `simulate`.

Start-up: it waits for the first valid status (--wait-timeout), then starts its clock
at 0 (the scenario's event times count from there) and ticks every estimator period
(1 ms), the whole-body controller every controller_period of the scenario (override
with --set controller_period=0.005). Each command is published right after its tick.

Clock (--clock): "status" (default) ticks as soon as the robot's status for the tick
has arrived, or, when it is late, at the time it was due plus --sync-grace-ms: the
controller follows the robot's clock (least latency on hardware; a simulated robot
slower than real time is followed, not outrun); each tick reads that status, the
newer ones staying queued (HardwareInterface status_inbox: when the controller lags,
the estimator still gets every sample in order, as in `simulate`). "wall" ticks on
this machine's clock at --realtime-rate, whatever the robot does, and reads the
newest status.

Watchdog: no valid status for --watchdog-ms (default 20) -> MODE_DAMP commands until
valid statuses return; every trip is printed and counted. It runs on this machine's
wall clock in a thread of its own that receives the statuses itself
(hardware/watchdog.py), so the first DAMP goes out at most the watchdog time plus one
command period after the last valid status arrived, however far behind the robot the
ticks are; every command goes out through its gate, which numbers them and holds RUN
back while it is tripped. (The decoder's watchdog on the controller's clock, which
follows the robot's statuses, is kept and reported too: `watchdog_trips`.) A tick whose command goes
out later than one controller period after its scheduled time is an overrun (counted).
On Ctrl-C / SIGTERM, or at the end of --duration, it publishes MODE_DAMP commands and
exits (the robot damps its joints at once instead of waiting for its own watchdog).

--metrics-json writes: latency_median_us, latency_p99_us (status received -> the
command computed from it published), overruns, watchdog_trips, rejected_messages,
and the loop and link figures.
"""

import json
import math
import sys
import time

from pydrake.geometry import Meshcat
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from dreamer_drake.apps.scenario_arg import load_scenario_arg
from dreamer_drake.errors import UsageError
from dreamer_drake.hardware.hardware_interface import DEFAULT_LCM_URL, HardwareInterface
from dreamer_drake.hardware.lcmtypes import MODE_RUN
from dreamer_drake.hardware.messages import (
    MessageError, decode_status, peek_status, status_present)
from dreamer_drake.hardware.realtime import (
    ArrivalLog, PacedLoop, StatusSchedule, StopRequest, WallSchedule, limit_blas_threads,
    percentiles, quiet_garbage_collector, summary_us)
from dreamer_drake.hardware.session import Session, load_key
from dreamer_drake.hardware.watchdog import CommandGate, StatusValidator, WallWatchdog
from dreamer_drake.model import ControlModel
from dreamer_drake.scenario.loopback import hardware_config_for
from dreamer_drake.scenario.run import make_controller, make_skills, terrain_map_for
from dreamer_drake.skills.operator_events import OperatorEventSource


def add_arguments(parser):
    parser.add_argument("--scenario", required=True, metavar="FILE",
                        help="scenario YAML (diagrams/*.yaml); state_source must be estimator")
    parser.add_argument("--lcm-url", default=None, metavar="URL",
                        help="LCM URL (default udpm://239.255.76.67:7667?ttl=0)")
    parser.add_argument("--duration", type=float, default=None,
                        help="run time (s; default the scenario's duration; 0: until stopped)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scenario field, e.g. --set controller_period=0.005")
    parser.add_argument("--watchdog-ms", type=float, default=20.0,
                        help="no valid status for this long -> damp commands (default 20)")
    parser.add_argument("--wait-timeout", type=float, default=30.0,
                        help="seconds to wait for the first status (0: forever; default 30)")
    parser.add_argument("--clock", choices=("status", "wall"), default="status",
                        help="tick on the robot's statuses (default) or on the wall clock")
    parser.add_argument("--sync-grace-ms", type=float, default=5.0,
                        help="--clock status: how long a late status is waited for (default 5)")
    parser.add_argument("--realtime-rate", type=float, default=1.0,
                        help="clock rate against the wall clock (default 1; <1 to rehearse "
                        "on a slow machine, with robot-sim at the same rate)")
    parser.add_argument("--status-channel", default=None, help="default DREAMER_STATUS")
    parser.add_argument("--command-channel", default=None, help="default DREAMER_COMMAND")
    parser.add_argument("--metrics-json", metavar="PATH", help="write the run's figures as JSON")
    parser.add_argument("--meshcat", action="store_true",
                        help="operator buttons (enable upper body / base, emergency stop) "
                        "in Meshcat")
    parser.add_argument("--key-file", default=None, metavar="PATH",
                        help="the link's pre-shared key (default $DREAMER_LINK_KEY_FILE or "
                        "$DREAMER_LINK_KEY; none: not authenticated, a rehearsal)")
    parser.add_argument("--quiet", action="store_true", help="no periodic status line")


def _check(args):
    scenario, _ = load_scenario_arg(args.scenario, args.set)
    if scenario.state_source != "estimator":
        raise UsageError(f"{args.scenario}: state_source must be 'estimator' for a hardware "
                         f"run (only the sensors cross the link), got '{scenario.state_source}'")
    if args.duration is not None and not (args.duration >= 0 and math.isfinite(args.duration)):
        raise UsageError(f"--duration: must be >= 0 s, got {args.duration}")
    if not (args.watchdog_ms > 0 and math.isfinite(args.watchdog_ms)):
        raise UsageError(f"--watchdog-ms: must be > 0, got {args.watchdog_ms}")
    if not (args.wait_timeout >= 0):
        raise UsageError(f"--wait-timeout: must be >= 0 s, got {args.wait_timeout}")
    if not (args.sync_grace_ms >= 0 and math.isfinite(args.sync_grace_ms)):
        raise UsageError(f"--sync-grace-ms: must be >= 0, got {args.sync_grace_ms}")
    if not (0 < args.realtime_rate <= 10):
        raise UsageError(f"--realtime-rate: must be in (0, 10], got {args.realtime_rate}")
    try:
        args.key = load_key(args.key_file)
    except ValueError as e:
        raise UsageError(str(e)) from None
    return scenario


def build(scenario, lcm, hw_config, meshcat=None, status_inbox=False, clock_rate=1.0,
          gate=None, status_check=None):
    """(diagram, parts): ControllerSystem + HardwareInterface + the operator events.
    status_inbox: the statuses queued and delivered one per tick (--clock status);
    gate: the watchdog.CommandGate the commands go out through; status_check: the
    session's check of each status's bytes."""
    b = DiagramBuilder()
    model = ControlModel()
    skills = make_skills(scenario)
    controller = b.AddNamedSystem("controller_system", make_controller(
        scenario, model, skills, terrain_map_for(scenario)))
    hw = b.AddNamedSystem("hardware_interface", HardwareInterface(
        lcm, hw_config, pump_lcm=False, status_inbox=status_inbox, clock_rate=clock_rate,
        gate=gate, status_check=status_check))
    b.Connect(hw.GetOutputPort("sensor_bundle"), controller.GetInputPort("sensor_bundle"))
    b.Connect(controller.GetOutputPort("motor_torques"), hw.GetInputPort("motor_torques"))
    events = b.AddNamedSystem("operator_events", OperatorEventSource(
        list(scenario.events), meshcat=meshcat, skills=sorted(skills)))
    b.Connect(events.get_output_port(), controller.GetInputPort("operator_events"))
    diagram = b.Build()
    diagram.set_name("controller_process")
    return diagram, dict(controller=controller, hw=hw, events=events, model=model)


class _Watch:
    """Arrival times of statuses, and the per-command bookkeeping of the loop."""

    def __init__(self, hw, context, hw_config, print_every=1.0, quiet=False):
        self.hw = hw
        self.context = context
        self.config = hw_config
        self.arrivals = ArrivalLog()
        self.latency = []  # s, status arrival -> command published
        self.cmd_time = []  # s, scheduled tick -> command published
        self.overruns = 0
        self.commands = 0
        self.damp_commands = 0
        self.ratio = max(1, int(round(hw_config.command_period / hw_config.status_period)))
        self.budget = hw_config.command_period
        self.quiet = quiet
        self.print_every = print_every
        self._next_print = time.perf_counter() + print_every
        self._trips_seen = 0
        self._wall_trips_seen = 0
        self._alarm = False
        self.second_source_alarms = 0
        self._recover_seen = 0
        self._lag_seen = 0
        self._next_lag_print = 0.0
        self._window = []
        self.schedule = None  # a StatusSchedule to feed

    def OnStatus(self, data: bytes) -> None:
        try:
            now = time.perf_counter()
            utime, seq = peek_status(data)
            self.arrivals.put(seq, now)
            if self.schedule is not None:
                self.schedule.OnStatus(utime, now)
        except Exception:  # never raise into LCM's C callback
            pass

    def OnTick(self, j, t, target, begin, end, status):
        hw_ctx = self.hw.GetMyContextFromRoot(self.context)
        if j % self.ratio == 0:
            gate = self.hw.gate
            msg = gate.last if gate is not None and gate.last is not None else \
                self.hw.GetOutputPort("command").Eval(hw_ctx)
            self.commands += 1
            if msg.mode == MODE_RUN:
                arrived = self.arrivals.get(msg.status_sequence)
                if arrived is not None:
                    self.latency.append(end - arrived)
                    self._window.append(end - arrived)
            else:
                self.damp_commands += 1
            self.cmd_time.append(end - target)
            if end - target > self.budget:
                self.overruns += 1
        link = self.hw.GetLinkStatus(self.context)
        gate = self.hw.gate
        if gate is not None and gate.trips > self._wall_trips_seen:
            self._wall_trips_seen = gate.trips
            print(f"[controller] t = {t:8.3f} s  WATCHDOG: no valid status for "
                  f"{1e3 * gate.trip_delays[-1]:.1f} ms (wall clock, limit "
                  f"{1e3 * gate.timeout:g} ms) -> DAMP sent (trip {gate.trips})",
                  file=sys.stderr, flush=True)
        if link.second_source != self._alarm:
            self._alarm = link.second_source
            if link.second_source:
                self.second_source_alarms += 1
            print(f"[controller] t = {t:8.3f} s  " + (
                f"SECOND SOURCE on the link (the robot reports another command sender, or "
                f"statuses of another session / failing the authentication: "
                f"{link.last_reject})" if link.second_source else
                "second source gone (none for 1 s)"), file=sys.stderr, flush=True)
        if link.watchdog_trips > self._trips_seen:
            self._trips_seen = link.watchdog_trips
            print(f"[controller] t = {t:8.3f} s  WATCHDOG: no valid status for more than "
                  f"{1e3 * self.config.watchdog_timeout:g} ms -> sending DAMP "
                  f"(trip {link.watchdog_trips})", file=sys.stderr, flush=True)
        inbox = self.hw.inbox
        if inbox is not None and inbox.lag_skips > self._lag_seen and end >= self._next_lag_print:
            # Printed even with --quiet: the estimator then steps over skipped samples.
            self._next_lag_print = end + 1.0
            print(f"[controller] t = {t:8.3f} s  LAGGING: more than "
                  f"{1e3 * self.config.max_status_lag:g} ms behind the robot's newest status, "
                  f"{inbox.lag_skips - self._lag_seen} statuses skipped (this machine is too "
                  f"slow for the controller period)", file=sys.stderr, flush=True)
            self._lag_seen = inbox.lag_skips
        if len(link.recover_times) > self._recover_seen:
            self._recover_seen = len(link.recover_times)
            print(f"[controller] t = {t:8.3f} s  status back: sending RUN", file=sys.stderr,
                  flush=True)
        if not self.quiet and end >= self._next_print:
            self._next_print = end + self.print_every
            med, p99 = percentiles(self._window)
            self._window = []
            lat = "-" if med is None else f"{med * 1e6:.0f}/{p99 * 1e6:.0f} us"
            print(f"[controller] t = {t:8.3f} s  link {link.state:7s} statuses {link.valid} "
                  f"rejected {link.rejected_total} missed {link.missed}  latency med/p99 {lat}"
                  f"  overruns {self.overruns}", file=sys.stderr, flush=True)
        return True


def _wait_first_status(hw, context, timeout, channel, url, stop):
    deadline = None if timeout == 0 else time.perf_counter() + timeout
    print(f"[controller] waiting for status on {channel} at {url} ...", file=sys.stderr,
          flush=True)
    while not stop.requested:
        hw.ReceiveNow(context, timeout_ms=50)
        msg = hw.NewestStatus(context)
        if status_present(msg):
            try:
                decode_status(msg)
                return msg
            except MessageError:
                pass
        if deadline is not None and time.perf_counter() > deadline:
            return None
    return None


def main(args) -> int:
    stop = StopRequest()  # from here on a signal ends the run cleanly
    scenario = _check(args)
    limit_blas_threads(1)
    url = args.lcm_url or DEFAULT_LCM_URL
    overrides = dict(watchdog_timeout=args.watchdog_ms / 1e3)
    if args.status_channel:
        overrides["status_channel"] = args.status_channel
    if args.command_channel:
        overrides["command_channel"] = args.command_channel
    try:
        hw_config = hardware_config_for(scenario, **overrides)
        hw_config.Validate()
    except ValueError as e:
        raise UsageError(str(e)) from None
    lcm = DrakeLcm(url)
    session = Session(args.key)
    print(f"[controller] {session.Describe()}", file=sys.stderr, flush=True)
    gate = CommandGate(hw_config.watchdog_timeout, hw_config.command_period, lcm_url=url,
                       channel=hw_config.command_channel, encode=session)
    watchdog = WallWatchdog(gate, StatusValidator(
        hw_config.StatusOrderLimits(), session.Verify,
        rebind_after=hw_config.watchdog_timeout), url, hw_config.status_channel,
        clock_rate=args.realtime_rate)
    meshcat = None
    if args.meshcat:
        meshcat = Meshcat()
        print(f"Meshcat (operator buttons): {meshcat.web_url()}", flush=True)
    diagram, parts = build(scenario, lcm, hw_config, meshcat,
                           status_inbox=args.clock == "status", clock_rate=args.realtime_rate,
                           gate=gate, status_check=session.Verify)
    hw = parts["hw"]
    context = diagram.CreateDefaultContext()
    simulator = Simulator(diagram, context)
    watch = _Watch(hw, context, hw_config, quiet=args.quiet)
    hw.SubscribeStatus(watch.OnStatus)
    simulator.Initialize()
    # The watchdog process starts now (its start-up is not the run's); it is armed by
    # the first valid status: from then on DAMP is on the wire within the watchdog.
    watchdog.Start()
    first = _wait_first_status(hw, context, args.wait_timeout, hw_config.status_channel, url,
                               stop)
    if first is None:
        watchdog.Stop()
    if first is None and stop.requested:
        for k in range(3):
            hw.PublishCommand(hw.DampCommand(0.0, 1 + k))
        print("[controller] stopped before the first status: sent DAMP", file=sys.stderr)
        metrics = {"stopped_by": "signal before the first status", "commands": 0,
                   "rejected_messages": hw.GetLinkStatus(context).rejected_total,
                   "lcm_url": url, "clock": args.clock}
        print(json.dumps(metrics, indent=2))
        if args.metrics_json:
            with open(args.metrics_json, "w") as f:
                json.dump(metrics, f, indent=2)
        return 0
    if first is None:
        print(f"[controller] no valid status on {hw_config.status_channel} at {url} within "
              f"{args.wait_timeout:g} s", file=sys.stderr)
        return 3
    print(f"[controller] first status (sequence {first.sequence}); running "
          f"{scenario.name or args.scenario}, controller period "
          f"{1e3 * scenario.controller_period:g} ms, watchdog {args.watchdog_ms:g} ms",
          file=sys.stderr, flush=True)
    T = scenario.duration if args.duration is None else args.duration
    if T == 0:
        T = math.inf
    if args.clock == "status":
        schedule = StatusSchedule(hw_config.status_period, rate=args.realtime_rate,
                                  grace=args.sync_grace_ms / 1e3,
                                  time_offset=first.utime * 1e-6)
        schedule.OnStatus(first.utime, time.perf_counter())
        watch.schedule = schedule

        def on_restart(sequence, utime):
            # The robot restarted: its clock starts again; the controller's goes on.
            schedule.Rebase(utime, time.perf_counter())
            print(f"[controller] t = {context.get_time():8.3f} s  ROBOT RESTARTED (status "
                  f"sequence {sequence}, stamp {utime * 1e-6:.3f} s): re-synchronised",
                  file=sys.stderr, flush=True)
        hw.inbox.AddRestartHandler(on_restart)
    else:
        schedule = WallSchedule(rate=args.realtime_rate)
    before_tick = None
    if args.clock == "status":
        def before_tick(j, t_j):
            # The tick reads the status its schedule waited for, not a newer one.
            hw.DeliverStatusUpTo(context, schedule.NeededUtime(t_j))
    loop = PacedLoop(simulator, hw, hw_config.status_period, schedule=schedule,
                     publish_offset=hw_config.publish_offset, on_tick=watch.OnTick,
                     before_tick=before_tick)
    stop.Attach(loop)
    quiet_garbage_collector()
    try:
        stats = loop.Run(T)
    finally:
        # Stop safely: the robot damps at once.
        watchdog.Stop()
        for k in range(3):
            gate.Damp()
            time.sleep(0.001)
    if stop.requested:
        print(f"[controller] stopped by signal {stop.signal}: sent DAMP", file=sys.stderr,
              flush=True)
    link = hw.GetLinkStatus(context)
    lat = summary_us(watch.latency)
    cmd = summary_us(watch.cmd_time)
    metrics = {
        "latency_median_us": lat["median_us"], "latency_p99_us": lat["p99_us"],
        "latency_max_us": lat["max_us"], "latency_count": lat["count"],
        "overruns": watch.overruns, "watchdog_trips": link.watchdog_trips,
        "rejected_messages": link.rejected_total, "rejected_by_reason": dict(link.rejected),
        "statuses_received": link.received, "statuses_valid": link.valid,
        "statuses_missed": link.missed, "commands": watch.commands,
        "statuses_undecodable": (hw.inbox.undecodable if hw.inbox is not None else
                                 sum(link.rejected.get(r, 0) for r in
                                     ("bad_fingerprint", "malformed"))),
        "robot_restarts": link.restarts,
        "statuses_skipped_for_lag": hw.inbox.lag_skips if hw.inbox is not None else None,
        "damp_commands": watch.damp_commands, "trip_times_s": list(link.trip_times),
        "recover_times_s": list(link.recover_times),
        "last_valid_status_time_s": None if math.isnan(link.last_valid_time)
        else link.last_valid_time, "final_link_state": link.state,
        "command_time_median_us": cmd["median_us"], "command_time_p99_us": cmd["p99_us"],
        "command_time_max_us": cmd["max_us"],
        "controller_period_s": scenario.controller_period,
        "status_period_s": hw_config.status_period,
        "watchdog_timeout_s": hw_config.watchdog_timeout,
        "lcm_url": url, "clock": args.clock,
    }
    metrics.update({f"loop_{k}": v for k, v in stats.Summary().items()})
    metrics.update(gate.Summary())
    metrics["wall_watchdog_rejected_by_reason"] = dict(watchdog.rejected)
    metrics["wall_watchdog_failure"] = watchdog.failure
    metrics.update(second_source_alarms=watch.second_source_alarms,
                   second_source_now=link.second_source,
                   authenticated=session.authenticated, session=f"{session.id:016x}")
    fsm = parts["controller"].GetOutputPort("fsm_state").Eval(
        parts["controller"].GetMyContextFromRoot(context))
    metrics["fsm_transitions"] = [list(tr) for tr in fsm.transitions]
    print(json.dumps(metrics, indent=2))
    if args.metrics_json:
        with open(args.metrics_json, "w") as f:
            json.dump(metrics, f, indent=2)
    return 0
