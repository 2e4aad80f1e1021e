"""HardwareInterface: the robot as the controller system sees it over LCM, with the
same ports as the simulated robot's sensor side (docs/design.md section 7):

  in   motor_torques   12, ACTUATED_JOINTS order (the controller system's output)
  out  sensor_bundle   46, robot/sensor_bundle.py layout, decoded from the status
                       message (the last good one when the newest is rejected)
  out  link_status     AbstractValue[LinkStatus]: counts, rejections, watchdog
  out  command         AbstractValue[dreamer_command_t]: the command published

Inside (a Diagram of pydrake.systems.lcm systems and two small LeafSystems):

  LcmInterfaceSystem(lcm)   pumps received messages into the subscribers at every
                            simulator step (the first subsystem, so that it drains the
                            LCM queue before any subscriber checks for news); left out
                            with pump_lcm=False, when the caller pumps (the real-time
                            loop does, between ticks: on Drake 1.58 a Python handler
                            of DrakeLcm.Subscribe called from inside
                            Simulator.AdvanceTo crashes the process)
  LcmSubscriberSystem       status channel -> the newest dreamer_status_t; or, with
                            status_inbox=True, a StatusInbox: every status kept in
                            arrival order, the caller delivering one per tick (below)
  StatusDecoder             status -> sensor bundle, checks, counters, watchdog
  CommandEncoder            motor torques + link status -> dreamer_command_t
  LcmPublisherSystem        -> command channel, every command_period, at offset
                            publish_offset after the controller's tick (so the
                            command carries the torques computed at that tick)

Timing. The decoder's sensor_bundle output is computed directly from the newest
message (direct feedthrough), so a status received before a tick is used at that
tick, as the simulated robot's sampled bundle is. Its state (last good bundle,
counters, watchdog) is updated by a periodic unrestricted update every
status_period (the estimator's tick).

Checks (messages.decode_status): missing, unknown or repeated joint/actuator names,
inconsistent sizes, non-finite numbers. A rejected message is counted by reason and
the last good bundle stays on the output. Messages are told apart by their sequence
number: a gap counts as missed messages (lost on the link, or two arriving between
two ticks, the older one superseded).

Delivery. The default subscriber holds the newest message only, and a DrakeLcm
subscription itself queues one unhandled message: when the controller falls behind
the robot (a tick longer than the robot's status period), the statuses that arrive
meanwhile are lost, so the estimator skips samples and reads others twice. Its
start-up calibration then averages an uneven subset of the robot's settling motion.
Measured in the two-process rehearsal on a 2-core machine at real-time x0.37: 55 %
of the statuses missed, and in one run of three the accelerometer bias came out
0.035 m/s^2 off (a 0.2 deg tilt error, 3-8 mm of CoM error for the rest of the run).
With status_inbox=True (the controller process with --clock status) every status is
queued (StatusInbox, its own LCM subscription with a deep queue) and the real-time
loop calls DeliverStatusUpTo(context, utime) before each tick: the tick reads the
status its schedule waited for (the newest one not newer than utime), the later ones
stay queued, but never more than max_status_lag (50 ms) behind the newest. Same
machine and load: 0.4-1.7 % missed, each one a status that came after the tick that
needed it had gone ahead without it. A status lost on the link is a sequence gap, as
before.

Watchdog: when no valid status has been seen for watchdog_timeout (default 20 ms),
the link state becomes "stale", the trip is counted and timed, and the encoder
publishes MODE_DAMP (zero torques) until valid statuses return. Before the first
valid status the state is "waiting" (MODE_DAMP too, not counted as a trip). Motor
torques that are not finite are never sent: the command becomes MODE_DAMP and the
event is counted (nonfinite_torques).

The command's status_sequence is the sequence number of the status the torques were
computed from. In the ControllerSystem the estimator reads the bundle at tick k and
the whole-body controller reads the estimate at tick k+1, so with pipeline_ticks = 1
(default) it is the status the decoder delivered one decoder tick before.
"""

from collections import deque
from dataclasses import dataclass, field, replace
import math
import time

import lcm as lcm_package
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.lcm import DrakeLcm
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.lcm import LcmInterfaceSystem, LcmPublisherSystem, LcmSubscriberSystem

from dreamer_drake.hardware.guard import (
    GuardedSerializer, is_undecodable, received, serial_of)
from dreamer_drake.hardware.lcmtypes import (
    MODE_DAMP, MODE_RUN, dreamer_command_t, dreamer_status_t)
from dreamer_drake.hardware.messages import (
    COMMAND_CHANNEL, REJECT_REASONS, STATUS_CHANNEL, MessageError, command_from_torques,
    decode_status, status_present, utime_of)
from dreamer_drake.hardware.order import OrderLimits, OrderState, check_order
from dreamer_drake.hardware.watchdog import StatusValidator
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE_SIZE

LINK_STATES = ("waiting", "ok", "stale")
DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"


@dataclass
class HardwareInterfaceConfig:
    # LCM channels.
    status_channel: str = STATUS_CHANNEL
    command_channel: str = COMMAND_CHANNEL
    # Tick of the decoder's bookkeeping (s): the estimator's period.
    status_period: float = 0.001
    # Command publish period (s): the controller's period.
    command_period: float = 0.001
    # The command is published this long after the controller's tick (s).
    publish_offset: float = 1e-6
    # No valid status for this long (s) -> "stale": MODE_DAMP commands.
    watchdog_timeout: float = 0.020
    # Decoder ticks between the status the estimator reads and the torques computed
    # from it (the ControllerSystem's estimator -> controller pipeline).
    pipeline_ticks: int = 1
    # With status_inbox: a tick never reads a status more than this (s) older than
    # the newest received; older ones are skipped (a controller too slow for the
    # robot then loses samples but not its bound on latency). The robot's watchdog
    # time: torques answering an older status are of no use.
    max_status_lag: float = 0.050
    # Order checks (order.py): a status stamped more than this (s) ahead of the
    # receiver's clock since the last accepted one is rejected ...
    max_status_lead: float = 0.050
    # ... and a robot restart is recognised after this many statuses of the new stream.
    restart_samples: int = 5

    def StatusOrderLimits(self, rate: float = 1.1) -> OrderLimits:
        return OrderLimits(period=self.status_period, rate=rate, max_lead=self.max_status_lead,
                           restart_samples=self.restart_samples)

    def Validate(self, where="hardware_interface"):
        for name in ("status_period", "command_period", "watchdog_timeout",
                     "max_status_lag", "max_status_lead"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"{where}.{name}: must be > 0 s, got {v}")
        if not (0 < self.publish_offset < min(self.status_period, self.command_period)):
            raise ValueError(f"{where}.publish_offset: must be in (0, period), got "
                             f"{self.publish_offset}")
        if self.pipeline_ticks not in (0, 1, 2):
            raise ValueError(f"{where}.pipeline_ticks: 0, 1 or 2, got {self.pipeline_ticks}")
        self.StatusOrderLimits().Validate(where)
        if not self.status_channel or not self.command_channel:
            raise ValueError(f"{where}: channel names must not be empty")


@dataclass(frozen=True)
class LinkStatus:
    """The controller side's view of the link (never mutated; a new one per tick)."""
    t: float = 0.0
    state: str = "waiting"  # one of LINK_STATES
    received: int = 0  # new status messages seen (valid or not)
    valid: int = 0
    rejected: dict = field(default_factory=dict)  # reason -> count
    missed: int = 0  # sequence numbers never seen
    last_sequence: int = -1  # of the newest message seen
    last_valid_sequence: int = -1
    last_valid_time: float = float("nan")  # time the newest valid status was first seen
    last_valid_utime: int = -1  # the robot's time stamp of it
    delivered: tuple = ()  # status sequence delivered at the last ticks (newest last)
    watchdog_trips: int = 0
    trip_times: tuple = ()
    recover_times: tuple = ()
    last_reject: str = ""
    last_reject_time: float = float("nan")
    last_serial: int = -1  # of the newest packet seen (guard.py)
    counted_sequence: int = -1  # of the newest status in order (for `missed`)
    order: OrderState = OrderState()  # the order checks' state (order.py)
    restarts: int = 0  # robot restarts recognised (order.py)
    restart_times: tuple = ()
    # A second source: the newest valid status says the robot sees another command
    # sender, or (GetLinkStatus, with the inbox) statuses of another session or
    # failing the authentication arrived in the last second (session.py).
    second_source: bool = False

    @property
    def rejected_total(self) -> int:
        return int(sum(self.rejected.values()))

    def answered_sequence(self, pipeline_ticks: int) -> int:
        """The status sequence the torques of this tick were computed from (-1: none)."""
        k = len(self.delivered) - 1 - pipeline_ticks
        return self.delivered[k] if k >= 0 else -1

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self


class _DecodeMemo:
    """Decode each received message object once (a pure cache)."""

    def __init__(self):
        self._key = None
        self._value = None

    def __call__(self, msg):
        key = (id(msg), msg.sequence, msg.utime, getattr(msg, "serial", 0))
        if self._key != key:
            try:
                self._value = (decode_status(msg), None)
            except MessageError as e:
                self._value = (None, e)
            self._key = key
        return self._value


class StatusDecoder(LeafSystem):
    """dreamer_status_t -> sensor bundle, with the checks and the watchdog (see the
    module docstring).

      in   status          AbstractValue[dreamer_status_t]
      out  sensor_bundle   46
      out  link_status     AbstractValue[LinkStatus]
    """

    def __init__(self, config: HardwareInterfaceConfig | None = None,
                 order_checks: bool = True):
        """order_checks=False: the statuses were checked on arrival (StatusInbox)."""
        super().__init__()
        self.config = config or HardwareInterfaceConfig()
        self.config.Validate()
        self._order = self.config.StatusOrderLimits() if order_checks else None
        self._memo = _DecodeMemo()
        self._status_in = self.DeclareAbstractInputPort(
            "status", AbstractValue.Make(dreamer_status_t()))
        self._good = self.DeclareDiscreteState(SENSOR_BUNDLE_SIZE)
        self._link = self.DeclareAbstractState(AbstractValue.Make(LinkStatus()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.config.status_period, 0.0,
                                                    self._Update)
        self.DeclareVectorOutputPort(
            "sensor_bundle", SENSOR_BUNDLE_SIZE, self._CalcBundle,
            prerequisites_of_calc={self.all_state_ticket(),
                                   self.input_port_ticket(self._status_in.get_index())})
        self.DeclareStateOutputPort("link_status", self._link)

    def _New(self, context, link: LinkStatus):
        msg = self._status_in.Eval(context)
        serial = serial_of(msg)
        if serial is not None:  # received through guard.py: new once per packet
            return msg if serial != link.last_serial else None
        if status_present(msg) and msg.sequence != link.last_sequence:
            return msg
        return None

    def _Verdict(self, msg, link: LinkStatus, t: float):
        """(bundle or None, MessageError or None, order state after it, restarted,
        in order): the order checks first (cheap, and a message out of order says
        nothing about the link), then the content."""
        order, restarted = link.order, False
        if self._order is not None and not is_undecodable(msg):
            after, reason, restarted = check_order(link.order, self._order, msg.sequence,
                                                   msg.utime, t)
            if reason is not None:
                return None, MessageError(reason, f"sequence {msg.sequence}, stamp "
                                          f"{msg.utime} us after sequence "
                                          f"{link.order.sequence}, stamp {link.order.utime}"
                                          " us"), after, False, False
            order = after
        x, err = self._memo(msg)
        if err is not None:
            return None, err, link.order, False, not is_undecodable(msg)
        return x, None, order, restarted, True

    def _CalcBundle(self, context, output):
        link = context.get_abstract_state(self._link).get_value()
        msg = self._New(context, link)
        if msg is not None:
            x, err, _, _, _ = self._Verdict(msg, link, context.get_time())
            if err is None:
                output.SetFromVector(x)
                return
        output.SetFromVector(context.get_discrete_state(self._good).value())

    def _Update(self, context, state):
        t = context.get_time()
        link = context.get_abstract_state(self._link).get_value()
        msg = self._New(context, link)
        changes = {"t": t}
        if msg is not None:
            changes["received"] = link.received + 1
            x, err, order, restarted, in_order = self._Verdict(msg, link, t)
            if serial_of(msg) is not None:
                changes["last_serial"] = serial_of(msg)
            if not is_undecodable(msg):
                changes["last_sequence"] = int(msg.sequence)
            if in_order:
                # A gap between two statuses in order: messages never seen.
                if not restarted and link.counted_sequence >= 0 and \
                        msg.sequence > link.counted_sequence + 1:
                    changes["missed"] = link.missed + int(msg.sequence
                                                          - link.counted_sequence - 1)
                changes["counted_sequence"] = int(msg.sequence)
            if err is None:
                if restarted:
                    changes.update(restarts=link.restarts + 1,
                                   restart_times=link.restart_times + (t,))
                state.get_mutable_discrete_state(self._good).SetFromVector(x)
                changes.update(valid=link.valid + 1, last_valid_sequence=int(msg.sequence),
                               last_valid_time=t, last_valid_utime=int(msg.utime),
                               order=order, second_source=bool(msg.second_source))
            else:
                rejected = dict(link.rejected)
                rejected[err.reason] = rejected.get(err.reason, 0) + 1
                # (a restart candidate grows in the order state)
                changes.update(rejected=rejected, last_reject=str(err), last_reject_time=t,
                               order=order)
        last_valid_time = changes.get("last_valid_time", link.last_valid_time)
        if math.isnan(last_valid_time):
            new_state = "waiting"
        elif t - last_valid_time > self.config.watchdog_timeout + 1e-9:
            new_state = "stale"
        else:
            new_state = "ok"
        if new_state != link.state:
            changes["state"] = new_state
            if new_state == "stale":
                changes["watchdog_trips"] = link.watchdog_trips + 1
                changes["trip_times"] = link.trip_times + (t,)
            elif link.state == "stale":
                changes["recover_times"] = link.recover_times + (t,)
        delivered = changes.get("last_valid_sequence", link.last_valid_sequence)
        changes["delivered"] = (link.delivered + (delivered,))[-3:]
        state.get_mutable_abstract_state(self._link).set_value(replace(link, **changes))


class StatusInbox(LeafSystem):
    """The status channel's messages in arrival order; the caller delivers them
    (DeliverUpTo), one tick at a time, outside a simulator step.

      out  status   AbstractValue[dreamer_status_t]: the message delivered last

    Why its own LCM instance: a DrakeLcm subscription queues one unhandled message
    (measured: a receiver that handles LCM every 20 ms gets 114 of 2000 messages sent
    at 1 kHz), so the statuses that arrive during a long controller tick are lost
    before anyone can read them. The inbox subscribes through the lcm package's
    LCM (same URL) with a queue of `capacity` messages, and Pump() moves them into
    its own queue (at most `capacity`, the oldest dropped: a sequence gap for the
    decoder). That queue is the link's I/O buffer, outside the context, like
    LcmSubscriberSystem's received message; what the diagram reads is the delivered
    message in the context.

    Checked on arrival, before anything that keeps time sees them (watchdog.py's
    StatusValidator): `check(data)` (the session's authentication, when given), the
    decoding (guard.py), then the order and time checks (order.py, against this
    machine's clock times `clock_rate`); the content is the decoder's to check. A message that fails is counted in `rejected` by reason and
    dropped: it never reaches the queue, the observers (the controller's schedule)
    or the decoder. When the order checks recognise a restart of the robot, the
    queue is cleared, the restart counted (`restarts`) and each on_restart handler
    called with (sequence, utime) of the new stream's status.

    rebind_after (s): bind to one robot session (session.py): statuses of another
    session are rejected (foreign_session) while the bound one is alive; a new
    session after this long without the bound one is a robot restart.

    lcm: an LCM URL (not memq://: that would be a queue of its own, which the other
    end's DrakeLcm never reaches) or an lcm.LCM instance. clock_rate: the robot's
    clock rate against this machine's (a rehearsal's real-time rate); clock: this
    machine's (s)."""

    def __init__(self, lcm, channel: str, capacity: int = 1000,
                 order: OrderLimits | None = None, check=None, clock_rate: float = 1.0,
                 clock=time.perf_counter, rebind_after: float | None = None):
        super().__init__()
        if not (isinstance(capacity, int) and capacity >= 1):
            raise ValueError(f"StatusInbox.capacity: an int >= 1, got {capacity!r}")
        if isinstance(lcm, str):
            if lcm.startswith("memq"):
                raise ValueError(f"StatusInbox: {lcm!r} is a queue private to one LCM "
                                 "instance; give the lcm.LCM instance the other end uses")
            lcm = lcm_package.LCM(lcm)
        self._lcm = lcm
        self._queue = deque(maxlen=capacity)
        self._observers = []
        self._restart_handlers = []
        self._validator = StatusValidator(order or OrderLimits(period=0.001), check,
                                          content=False, rebind_after=rebind_after)
        self._clock_rate = float(clock_rate)
        self._clock = clock
        self._floor_utime = None  # stamp of the message delivered last (this stream)
        self.rejected = {}  # reason -> count, of the messages dropped on arrival
        self.last_reject = ""
        self.restarts = 0
        self.lag_skips = 0  # statuses passed over for the lag bound (the caller too slow)
        self.interrupted = 0  # handle calls interrupted by a signal (retried)
        self._subscription = lcm.subscribe(channel, self._OnMessage)
        self._subscription.set_queue_capacity(capacity)
        self._delivered = self.DeclareAbstractState(AbstractValue.Make(dreamer_status_t()))
        self.DeclareStateOutputPort("status", self._delivered)

    def SecondSource(self) -> bool:
        """Statuses of another session or failing the authentication in the last
        second, or the robot reporting a second command source."""
        return self._validator.Alarm(self._clock() * self._clock_rate)

    @property
    def undecodable(self) -> int:
        return sum(self.rejected.get(r, 0) for r in ("bad_fingerprint", "malformed"))

    def AddObserver(self, handler) -> None:
        """handler(data: bytes) is called for every accepted message, as Pump handles
        it."""
        self._observers.append(handler)

    def AddRestartHandler(self, handler) -> None:
        """handler(sequence, utime) when a restart of the robot is recognised."""
        self._restart_handlers.append(handler)

    def _Reject(self, err: MessageError) -> None:
        self.rejected[err.reason] = self.rejected.get(err.reason, 0) + 1
        self.last_reject = str(err)

    def _OnMessage(self, channel, data: bytes) -> None:
        try:  # never raise into LCM's C callback
            data = bytes(data)
            msg, err, restarted = self._validator.Check(data, self._clock() * self._clock_rate)
            if err is not None:
                return self._Reject(err)
            if restarted:
                self.restarts += 1
                self._queue.clear()
                self._floor_utime = None
                for handler in self._restart_handlers:
                    handler(msg.sequence, msg.utime)
            self._queue.append((msg.utime, msg))
        except Exception as e:
            self._Reject(MessageError("malformed", repr(e)))
            return
        for handler in self._observers:
            try:
                handler(data)
            except Exception:
                pass

    def Pump(self, timeout_ms: int = 0) -> int:
        """Handles every message LCM has received for the inbox, waiting up to
        timeout_ms for the first; returns how many. A wait that a signal interrupts
        (EINTR) ends the wait early instead of raising."""
        n = 0
        while True:
            try:
                got = self._lcm.handle_timeout(int(timeout_ms) if n == 0 else 0)
            except OSError:
                self.interrupted += 1
                return n
            if got <= 0:
                return n
            n += 1

    def queued(self) -> int:
        return len(self._queue)

    def DeliverUpTo(self, context, utime_max: float, max_lag_us: float = math.inf) -> bool:
        """Pumps, then delivers the newest queued message stamped at or before
        utime_max (math.inf: the newest of all), or at or before the newest queued
        stamp minus max_lag_us when that is later; the older ones are superseded, the
        newer stay queued. Returns whether a message was delivered."""
        self.Pump()
        asked = utime_max
        if self._queue:
            utime_max = max(utime_max, self._queue[-1][0] - max_lag_us)
        chosen, passed = None, []
        while self._queue and self._queue[0][0] <= utime_max:
            utime, msg = self._queue.popleft()
            if self._floor_utime is not None and utime <= self._floor_utime:
                continue  # not newer than what was delivered (a late duplicate)
            if chosen is not None:
                passed.append(chosen_utime)
            chosen, chosen_utime = msg, utime
        if chosen is not None and chosen_utime > asked:
            # Passed over for the bound: those later than asked, and the one asked for.
            later = sum(1 for u in passed if u > asked)
            self.lag_skips += later + (1 if len(passed) > later else 0)
        if chosen is None:
            return False
        self._floor_utime = chosen_utime
        context.get_mutable_abstract_state(self._delivered).set_value(chosen)
        return True


class CommandEncoder(LeafSystem):
    """Motor torques + link status -> dreamer_command_t (MODE_RUN, or MODE_DAMP with
    zero torques when the link is not "ok" or a torque is not finite).

      in   motor_torques   12
      in   link_status     AbstractValue[LinkStatus]
      out  command         AbstractValue[dreamer_command_t]
    """

    def __init__(self, config: HardwareInterfaceConfig | None = None):
        super().__init__()
        self.config = config or HardwareInterfaceConfig()
        self._tau_in = self.DeclareVectorInputPort("motor_torques", len(ACTUATED_JOINTS))
        self._link_in = self.DeclareAbstractInputPort("link_status",
                                                      AbstractValue.Make(LinkStatus()))
        self.DeclareAbstractOutputPort("command", lambda: AbstractValue.Make(dreamer_command_t()),
                                       self._Calc)

    def Tick(self, t: float) -> int:
        """Index of the controller tick a publish at time t belongs to."""
        c = self.config
        return int(math.floor((t - c.publish_offset) / c.command_period + 0.5))

    def _Calc(self, context, output):
        c = self.config
        t = context.get_time()
        k = self.Tick(t)
        link = self._link_in.Eval(context)
        tau = np.asarray(self._tau_in.Eval(context), float)
        mode = MODE_RUN
        answered = link.answered_sequence(c.pipeline_ticks)
        if link.state != "ok" or not np.all(np.isfinite(tau)):
            mode, tau, answered = MODE_DAMP, np.zeros(len(ACTUATED_JOINTS)), -1
        output.set_value(command_from_torques(
            tau, utime=utime_of(k * c.command_period), sequence=k + 1,
            status_sequence=answered, mode=mode))


class GatedPublisher(LeafSystem):
    """Publishes the command input every period, at offset, through a CommandGate
    (watchdog.py) instead of an LcmPublisherSystem: the gate numbers the commands and
    holds RUN back while its watchdog is tripped.

      in   command   AbstractValue[dreamer_command_t]
    """

    def __init__(self, gate, period: float, offset: float):
        super().__init__()
        self.gate = gate
        self._in = self.DeclareAbstractInputPort("command",
                                                 AbstractValue.Make(dreamer_command_t()))
        self.DeclarePeriodicPublishEvent(period, offset, self._Publish)

    def _Publish(self, context):
        self.gate.Publish(self._in.Eval(context))


def handle_drake_lcm(lcm, timeout_ms: int) -> int:
    """DrakeLcm.HandleSubscriptions, a wait that a signal interrupts ending early
    (0 handled) instead of raising."""
    try:
        return lcm.HandleSubscriptions(int(timeout_ms))
    except (OSError, RuntimeError):
        return 0


class HardwareInterface(Diagram):
    """See the module docstring. lcm: a DrakeLcm (share one between the two ends for
    memq://) or an LCM URL."""

    def __init__(self, lcm=None, config: HardwareInterfaceConfig | None = None,
                 pump_lcm: bool = True, status_inbox: bool = False, clock_rate: float = 1.0,
                 gate=None, status_check=None):
        """clock_rate (status_inbox): the robot's clock against this machine's, for the
        inbox's arrival checks. gate: a watchdog.CommandGate every command is published
        through (default: an LcmPublisherSystem). status_check(data) -> MessageError |
        None: applied to every status's bytes first (the session's authentication)."""
        super().__init__()
        self.config = config or HardwareInterfaceConfig()
        self.config.Validate()
        if lcm is None or isinstance(lcm, str):
            lcm = DrakeLcm(lcm or DEFAULT_LCM_URL)
        self.lcm = lcm
        c = self.config
        b = DiagramBuilder()
        self.lcm_interface = None
        if pump_lcm:
            self.lcm_interface = b.AddNamedSystem("lcm_interface", LcmInterfaceSystem(lcm))
        if status_inbox and pump_lcm:
            raise ValueError("HardwareInterface: status_inbox needs pump_lcm=False (the "
                             "caller handles LCM and delivers the statuses)")
        self.inbox = None
        if status_inbox:
            self.inbox = self.subscriber = b.AddNamedSystem(
                "status_inbox", StatusInbox(lcm.get_lcm_url(), c.status_channel,
                                            order=c.StatusOrderLimits(),
                                            check=status_check, clock_rate=clock_rate,
                                            rebind_after=c.watchdog_timeout))
        else:
            self.subscriber = b.AddNamedSystem("status_subscriber", LcmSubscriberSystem(
                c.status_channel, GuardedSerializer(dreamer_status_t, status_check), lcm))
        self.decoder = b.AddNamedSystem("status_decoder", StatusDecoder(
            c, order_checks=not status_inbox))
        self.encoder = b.AddNamedSystem("command_encoder", CommandEncoder(c))
        self.gate = gate
        if gate is not None:
            self.publisher = b.AddNamedSystem("command_publisher", GatedPublisher(
                gate, c.command_period, c.publish_offset))
        else:
            self.publisher = b.AddNamedSystem("command_publisher", LcmPublisherSystem.Make(
                channel=c.command_channel, lcm_type=dreamer_command_t, lcm=lcm,
                publish_period=c.command_period, publish_offset=c.publish_offset,
                use_cpp_serializer=False))
        b.Connect(self.subscriber.get_output_port(), self.decoder.GetInputPort("status"))
        b.Connect(self.decoder.GetOutputPort("link_status"),
                  self.encoder.GetInputPort("link_status"))
        b.Connect(self.encoder.get_output_port(), self.publisher.get_input_port())
        b.ExportInput(self.encoder.GetInputPort("motor_torques"), "motor_torques")
        b.ExportOutput(self.decoder.GetOutputPort("sensor_bundle"), "sensor_bundle")
        b.ExportOutput(self.decoder.GetOutputPort("link_status"), "link_status")
        b.ExportOutput(self.encoder.get_output_port(), "command")
        b.BuildInto(self)
        self.set_name("hardware_interface")

    def HandleSubscriptions(self, timeout_ms: int = 0) -> int:
        """Handles the LCM messages waiting, blocking up to timeout_ms for the first
        status (with status_inbox: the inbox's LCM first, then the DrakeLcm's without
        waiting). The real-time loop's pump. Returns the number handled."""
        if self.inbox is None:
            return handle_drake_lcm(self.lcm, int(timeout_ms))
        return self.inbox.Pump(timeout_ms) + handle_drake_lcm(self.lcm, 0)

    def SubscribeStatus(self, handler) -> None:
        """handler(data: bytes) for every status message as it is handled."""
        if self.inbox is None:
            self.lcm.Subscribe(self.config.status_channel, handler)
        else:
            self.inbox.AddObserver(handler)

    def ReceiveNow(self, root_context, timeout_ms: int = 0) -> int:
        """Handles the LCM messages waiting (blocking up to timeout_ms for the first)
        and stores the newest status in the subscriber at once, outside a simulator
        step (before the first tick: the Simulator only pumps LCM after a step's
        updates). Returns the number of messages handled."""
        n = self.HandleSubscriptions(timeout_ms)
        ctx = self.subscriber.GetMyMutableContextFromRoot(root_context)
        if self.inbox is not None:
            self.inbox.DeliverUpTo(ctx, math.inf)
        else:
            self.subscriber.ExecuteForcedEvents(ctx, publish=False)
        return n

    def DeliverStatusUpTo(self, root_context, utime_max: float) -> bool:
        """status_inbox=True: delivers the newest queued status stamped at or before
        utime_max (see StatusInbox.DeliverUpTo), for the tick about to run."""
        if self.inbox is None:
            raise RuntimeError("DeliverStatusUpTo: built without status_inbox")
        return self.inbox.DeliverUpTo(self.inbox.GetMyMutableContextFromRoot(root_context),
                                      utime_max, self.config.max_status_lag * 1e6)

    def NewestStatus(self, root_context):
        return self.subscriber.get_output_port().Eval(
            self.subscriber.GetMyContextFromRoot(root_context))

    def GetLinkStatus(self, root_context) -> LinkStatus:
        """The decoder's link status, with the inbox's arrival rejections and restarts
        added (status_inbox)."""
        link = self.GetOutputPort("link_status").Eval(self.GetMyContextFromRoot(root_context))
        if self.inbox is None:
            return link
        rejected = dict(link.rejected)
        for reason, n in self.inbox.rejected.items():
            rejected[reason] = rejected.get(reason, 0) + n
        return replace(link, rejected=rejected, restarts=link.restarts + self.inbox.restarts,
                       last_reject=self.inbox.last_reject or link.last_reject,
                       second_source=link.second_source or self.inbox.SecondSource())

    def DampCommand(self, t: float, sequence: int) -> dreamer_command_t:
        """A MODE_DAMP command (zero torques), e.g. to publish when stopping."""
        return command_from_torques(np.zeros(len(ACTUATED_JOINTS)), utime=utime_of(t),
                                    sequence=sequence, status_sequence=-1, mode=MODE_DAMP)

    def PublishCommand(self, msg: dreamer_command_t) -> None:
        """Publishes msg (through the gate, renumbered, when there is one)."""
        if self.gate is not None:
            self.gate.Publish(msg)
        else:
            self.lcm.Publish(self.config.command_channel, msg.encode())


__all__ = ["HardwareInterface", "HardwareInterfaceConfig", "LinkStatus", "StatusDecoder",
           "StatusInbox", "GatedPublisher",
           "CommandEncoder", "LINK_STATES", "DEFAULT_LCM_URL", "REJECT_REASONS"]
