"""SimulatedRobotLcm: the simulated robot behind the LCM channels, the way the real
robot's motor server is: it subscribes to the command channel, applies the torques,
and publishes one status message per sensor sample (the plant rate).

  in   external_forces        as SimulatedRobot (pushes, the simulated person)
  out  true_state, true_terrain_normals, plant_state, query_object, contact_results,
       sensor_bundle          as SimulatedRobot
  out  applied_torques        12, what the motor server sends to the motors
  out  robot_link_status      AbstractValue[RobotLinkStatus]
  out  status                 AbstractValue[dreamer_status_t], the message published

Inside: LcmInterfaceSystem(lcm) (first, it pumps the LCM queue at every simulator
step; left out with pump_lcm=False, see HardwareInterface), LcmSubscriberSystem(command channel), CommandDecoder (checks, modes, the
watchdog; its torques go to SimulatedRobot's motor_torques input), the SimulatedRobot,
StatusEncoder (sensor bundle -> dreamer_status_t) and LcmPublisherSystem (status
channel, every sensor sample period, publish_offset after the sample).

Modes of the motor server (RobotLinkStatus.mode):
  waiting        no valid command yet: no torque
  run            applying the newest valid MODE_RUN command's torques (held between
                 commands)
  damp, off      commanded by MODE_DAMP / MODE_OFF
  watchdog_damp  no valid command for watchdog_timeout: joint damping
                 tau = -damping * qdot on every motor (the drives' own loop: it reads
                 the joint velocities, no model); back to the commanded mode when valid
                 commands return (if resume_after_damp)
  watchdog_off   damping lasted damp_duration: no torque, latched until restart
The watchdog trips at the first plant tick more than watchdog_timeout after the last
valid command was received, i.e. within watchdog_timeout + one plant period.

Checks, in this order (a rejected command is counted by reason and ignored: for the
watchdog it never arrived):
  bytes      a packet that is not a dreamer_command_t (guard.py: bad_fingerprint,
             malformed)
  session    unauthenticated (guard.py, before decoding, with the session's key: the mac does not match);
             foreign_session: another controller session than the one obeyed, while
             that one is alive (a valid command within watchdog_timeout); after that
             a new session binds (a restarted controller: its numbering afresh). Both
             raise the second_source alarm for SECOND_SOURCE_HOLD (1 s), reported in
             every status
  content    names, sizes, non-finite torques, bad mode (messages.decode_command)
  limits     over_limit: a torque beyond its motor's effort limit (the model's
             RobotIndices.effort_limits) in any mode. Rejected, not clamped: a
             controller that asks for more than the motor gives is broken or not the
             controller, and clamping would apply a torque nobody computed
  order      its sequence must follow the last valid command's and its time stamp
             must not go back or run ahead (order.py, against this robot's clock:
             old_sequence, time_backwards, time_jump, sequence_jump); a restarted
             controller (both restarting together for restart_samples commands) is
             recognised
  status     unknown_status: status_sequence newer than the newest status published,
             or below -1 (-1: computed from no status, the first ticks);
             stale_status: older than max_status_age of statuses
"""

from dataclasses import dataclass, field, replace
import math

import lcm as lcm_package
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.lcm import DrakeLcm
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.lcm import LcmInterfaceSystem, LcmPublisherSystem, LcmSubscriberSystem
from pydrake.systems.primitives import MatrixGain

from dreamer_drake.hardware.guard import (
    GuardedSerializer, is_undecodable, received, serial_of)
from dreamer_drake.hardware.hardware_interface import DEFAULT_LCM_URL, handle_drake_lcm
from dreamer_drake.hardware.lcmtypes import (
    MODE_DAMP, MODE_OFF, MODE_RUN, dreamer_command_t, dreamer_status_t)
from dreamer_drake.hardware.messages import (
    COMMAND_CHANNEL, STATUS_CHANNEL, MessageError, command_present, decode_command,
    status_from_bundle, utime_of)
from dreamer_drake.hardware.order import OrderLimits, OrderState, check_order
from dreamer_drake.hardware.session import ALARM_REASONS, SECOND_SOURCE_HOLD, Session
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE_SIZE

ROBOT_MODES = ("waiting", "run", "damp", "off", "watchdog_damp", "watchdog_off")
# What the status message reports for each mode.
MODE_CODE = {"waiting": MODE_OFF, "run": MODE_RUN, "damp": MODE_DAMP, "off": MODE_OFF,
             "watchdog_damp": MODE_DAMP, "watchdog_off": MODE_OFF}
_COMMANDED = {MODE_RUN: "run", MODE_DAMP: "damp", MODE_OFF: "off"}

# Joint damping of the motor drives (N m s/rad, ACTUATED_JOINTS order): explicit, so
# each gain stays under half of (joint inertia / plant step) for the 1 ms step (the
# wheels' and wrists' inertias are ~0.002-0.004 kg m^2).
DEFAULT_DAMPING = [1.5, 1.5, 1.5, 20.0, 80.0, 10.0, 10.0, 5.0, 5.0, 0.5, 0.5, 0.5]


@dataclass
class RobotLinkConfig:
    status_channel: str = STATUS_CHANNEL
    command_channel: str = COMMAND_CHANNEL
    # Status published this long after each sensor sample (s).
    publish_offset: float = 1e-6
    # No valid command for this long (s) -> joint damping ...
    watchdog_timeout: float = 0.050
    # ... for this long (s), then motors off (latched).
    damp_duration: float = 2.0
    # Back to the commanded mode when valid commands return during the damping.
    resume_after_damp: bool = True
    # Joint damping (N m s/rad), ACTUATED_JOINTS order.
    damping: list = field(default_factory=lambda: list(DEFAULT_DAMPING))
    # A command answering a status older than this (s) is rejected (stale_status).
    max_status_age: float = 0.100
    # Order checks of the commands (order.py): time stamps ahead by more than this (s).
    max_command_lead: float = 0.050
    # A restarted controller is recognised after this many commands.
    restart_samples: int = 5

    def Validate(self, where="robot_link"):
        if not (self.watchdog_timeout > 0 and math.isfinite(self.watchdog_timeout)):
            raise ValueError(f"{where}.watchdog_timeout: must be > 0 s, got {self.watchdog_timeout}")
        if not (self.damp_duration >= 0 and math.isfinite(self.damp_duration)):
            raise ValueError(f"{where}.damp_duration: must be >= 0 s, got {self.damp_duration}")
        d = np.asarray(self.damping, float)
        if d.shape != (len(ACTUATED_JOINTS),) or not np.all(np.isfinite(d)) or np.any(d < 0):
            raise ValueError(f"{where}.damping: {len(ACTUATED_JOINTS)} gains >= 0 needed")
        if not self.status_channel or not self.command_channel:
            raise ValueError(f"{where}: channel names must not be empty")
        for name in ("max_status_age", "max_command_lead"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"{where}.{name}: must be > 0 s, got {v}")
        if not (isinstance(self.restart_samples, int) and self.restart_samples >= 2):
            raise ValueError(f"{where}.restart_samples: an int >= 2, got "
                             f"{self.restart_samples!r}")


def torque_limit_error(tau, limits):
    """MessageError (over_limit) when a torque exceeds its motor's effort limit."""
    over = np.flatnonzero(np.abs(tau) > np.asarray(limits) * (1 + 1e-9))
    if over.size:
        k = int(over[0])
        return MessageError("over_limit", f"torque {ACTUATED_JOINTS[k]} = {tau[k]:.6g} N m, "
                            f"limit {limits[k]:g} N m")
    return None


@dataclass(frozen=True)
class RobotLinkStatus:
    """The robot side's view of the link (never mutated; a new one when it changes)."""
    t: float = 0.0  # time of the last change
    mode: str = "waiting"  # one of ROBOT_MODES
    received: int = 0  # new command messages seen
    valid: int = 0
    rejected: dict = field(default_factory=dict)
    missed: int = 0
    last_sequence: int = -1
    last_valid_sequence: int = -1
    last_valid_time: float = float("nan")  # robot time the newest valid command arrived
    last_status_sequence: int = -1  # status_sequence of the newest valid command
    commanded_mode: int = MODE_OFF  # mode of the newest valid command
    torques: tuple = (0.0,) * len(ACTUATED_JOINTS)  # of the newest valid command
    watchdog_trips: int = 0
    transitions: tuple = ()  # (t, from, to, reason)
    last_reject: str = ""
    last_serial: int = -1  # of the newest packet seen (guard.py)
    order: OrderState = OrderState()  # the commands' order checks (order.py)
    restarts: int = 0  # controller restarts recognised
    bound_session: int | None = None  # the controller session obeyed (session.py)
    rebinds: int = 0  # new controller sessions bound after the old one went silent
    # The alarm: commands of another session or failing the authentication in the
    # last SECOND_SOURCE_HOLD s (session.py); reported in every status.
    second_source: bool = False
    second_source_time: float = float("nan")

    @property
    def rejected_total(self) -> int:
        return int(sum(self.rejected.values()))

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self


class CommandDecoder(LeafSystem):
    """The motor server: dreamer_command_t -> motor torques, with its modes and
    watchdog (module docstring).

      in   command            AbstractValue[dreamer_command_t]
      in   joint_velocities   12, the actuated joints' velocities (for the damping)
      out  motor_torques      12
      out  robot_link_status  AbstractValue[RobotLinkStatus]
    """

    def __init__(self, period: float, config: RobotLinkConfig | None = None,
                 effort_limits=None, batch: bool = False):
        """effort_limits: the motors' (12, ACTUATED_JOINTS order), the model's
        RobotIndices.effort_limits. batch: the command input is a CommandInbox's
        tuple of packets (every one checked, in arrival order), not one message."""
        super().__init__()
        self.config = config or RobotLinkConfig()
        self.config.Validate()
        limits = np.asarray(effort_limits, float) if effort_limits is not None else None
        if limits is None or limits.shape != (len(ACTUATED_JOINTS),) or \
                not np.all(limits >= 0):
            raise ValueError(f"CommandDecoder.effort_limits: {len(ACTUATED_JOINTS)} limits "
                             f">= 0 needed (RobotIndices.effort_limits), got {effort_limits!r}")
        self._limits = limits
        self._order = OrderLimits(period=period, max_lead=self.config.max_command_lead,
                                  restart_samples=self.config.restart_samples)
        self._damping = np.asarray(self.config.damping, float)
        self._memo = {}
        self._batch = bool(batch)
        self._cmd_in = self.DeclareAbstractInputPort(
            "command", AbstractValue.Make(()) if batch else
            AbstractValue.Make(dreamer_command_t()))
        self._v_in = self.DeclareVectorInputPort("joint_velocities", len(ACTUATED_JOINTS))
        # The sequence number of the newest status published (-1: none yet).
        self._published_in = self.DeclareVectorInputPort("published_sequence", 1)
        self._link = self.DeclareAbstractState(AbstractValue.Make(RobotLinkStatus()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._Update)
        self.DeclareVectorOutputPort("motor_torques", len(ACTUATED_JOINTS), self._CalcTorques)
        self.DeclareStateOutputPort("robot_link_status", self._link)

    def _Decode(self, msg):
        key = (id(msg), msg.sequence, msg.utime, getattr(msg, "serial", 0))
        value = self._memo.get(key)
        if value is None:
            try:
                mode, tau = decode_command(msg)
                err = torque_limit_error(tau, self._limits)
                value = (None, err) if err is not None else ((mode, tau), None)
            except MessageError as e:
                value = (None, e)
            if len(self._memo) > 256:
                self._memo.clear()
            self._memo[key] = value
        return value

    def _StatusError(self, context, msg):
        newest = int(self._published_in.Eval(context)[0])
        s = int(msg.status_sequence)
        if s < -1 or s > newest:
            return MessageError("unknown_status", f"status_sequence {s}, newest status "
                                f"published {newest}")
        age = (newest - s) * self._order.period
        if s >= 0 and age > self.config.max_status_age + 1e-9:
            return MessageError("stale_status", f"status_sequence {s} is {1e3 * age:.0f} ms "
                                f"old (limit {1e3 * self.config.max_status_age:g} ms)")
        return None

    def _Fresh(self, context, link: RobotLinkStatus) -> list:
        """The command packets not yet seen, in arrival order: the newest message (an
        LcmSubscriberSystem's), or, batch=True, those of the delivered tuple
        (CommandInbox's) after the last one seen."""
        value = self._cmd_in.Eval(context)
        if self._batch:
            return [m for m in value if m.serial > link.last_serial]
        serial = serial_of(value)
        fresh = serial != link.last_serial if serial is not None else \
            (command_present(value) and value.sequence != link.last_sequence)
        return [value] if fresh else []

    def _Resolve(self, context, link: RobotLinkStatus):
        """(mode, reason, changes to the link status) at this instant."""
        t = context.get_time()
        changes = {}
        for msg in self._Fresh(context, link):
            cur = replace(link, **changes) if changes else link
            changes.update(self._Check(context, cur, msg, t))
        link0, link = link, (replace(link, **changes) if changes else link)
        changes = {k: v for k, v in changes.items()}
        return self._Mode(link0, link, t, changes)

    def _Check(self, context, link: RobotLinkStatus, msg, t: float) -> dict:
        """The changes one command packet makes to the link status (module docstring's
        checks)."""
        changes = {}
        serial = serial_of(msg)
        changes["received"] = link.received + 1
        err, order = None, link.order
        if serial is not None:
            changes["last_serial"] = serial
        rebind = False
        if is_undecodable(msg):
            err = msg.error
        else:
            changes["last_sequence"] = int(msg.sequence)
            session, base = int(msg.session), link.order
            if link.bound_session is not None and session != link.bound_session:
                if not math.isnan(link.last_valid_time) and \
                        t - link.last_valid_time <= self.config.watchdog_timeout + 1e-9:
                    err = MessageError("foreign_session", f"session {session:x}, "
                                       f"obeying {link.bound_session:x}")
                else:  # the bound controller is gone: a new one may take over
                    rebind, base = True, OrderState()
        decoded = None
        if err is None:
            # Content before order: a broken torque is reported as what it is, even
            # when it also arrives late.
            decoded, err = self._Decode(msg)
        if err is None:
            order, reason, restarted = check_order(base, self._order, msg.sequence,
                                                   msg.utime, t)
            if reason is not None:
                err = MessageError(reason, f"command sequence {msg.sequence}, stamp "
                                   f"{msg.utime} us after sequence {link.order.sequence},"
                                   f" stamp {link.order.utime} us")
                changes["order"] = order  # a restart candidate grows
            if restarted:
                changes["restarts"] = link.restarts + 1
        if err is None:
            err = self._StatusError(context, msg)
        if err is None:
            mode, tau = decoded
            if link.last_valid_sequence >= 0 and msg.sequence > link.last_valid_sequence + 1:
                changes["missed"] = link.missed + int(msg.sequence
                                                      - link.last_valid_sequence - 1)
            changes.update(valid=link.valid + 1, last_valid_sequence=int(msg.sequence),
                           last_valid_time=t, last_status_sequence=int(msg.status_sequence),
                           commanded_mode=mode, torques=tuple(tau.tolist()), order=order,
                           bound_session=int(msg.session))
            if rebind:
                changes["rebinds"] = link.rebinds + 1
        else:
            rejected = dict(link.rejected)
            rejected[err.reason] = rejected.get(err.reason, 0) + 1
            changes.update(rejected=rejected, last_reject=str(err))
            if err.reason in ALARM_REASONS:
                changes["second_source_time"] = t
        return changes

    def _Mode(self, link0, link, t, changes):
        """(mode, reason, changes) from the link status after this instant's packets."""
        c = self.config
        last_valid = link.last_valid_time
        commanded = link.commanded_mode
        if link0.mode == "watchdog_off":
            return "watchdog_off", "latched", changes
        if math.isnan(last_valid):
            return "waiting", "no valid command yet", changes
        age = t - last_valid
        if age > c.watchdog_timeout + 1e-9:
            if age > c.watchdog_timeout + c.damp_duration + 1e-9:
                return "watchdog_off", f"damped for {c.damp_duration:g} s", changes
            return "watchdog_damp", (f"no valid command for {1e3 * age:.1f} ms "
                                     f"(timeout {1e3 * c.watchdog_timeout:g} ms)"), changes
        if link.mode == "watchdog_damp" and not c.resume_after_damp:
            return "watchdog_damp", "latched", changes
        return _COMMANDED[commanded], "command", changes

    def _CalcTorques(self, context, output):
        link = context.get_abstract_state(self._link).get_value()
        mode, _, changes = self._Resolve(context, link)
        if mode == "run":
            output.SetFromVector(np.asarray(changes.get("torques", link.torques)))
        elif mode in ("damp", "watchdog_damp"):
            output.SetFromVector(-self._damping * self._v_in.Eval(context))
        else:
            output.SetFromVector(np.zeros(len(ACTUATED_JOINTS)))

    def _Update(self, context, state):
        t = context.get_time()
        link = context.get_abstract_state(self._link).get_value()
        mode, reason, changes = self._Resolve(context, link)
        seen = changes.get("second_source_time", link.second_source_time)
        alarm = not math.isnan(seen) and t - seen <= SECOND_SOURCE_HOLD + 1e-9
        if alarm != link.second_source:
            changes["second_source"] = alarm
        if not changes and mode == link.mode:
            return  # nothing new (the state keeps its value)
        changes["t"] = t
        if mode != link.mode:
            changes["mode"] = mode
            changes["transitions"] = link.transitions + ((t, link.mode, mode, reason),)
            if mode == "watchdog_damp" and link.mode != "watchdog_damp":
                changes["watchdog_trips"] = link.watchdog_trips + 1
        state.get_mutable_abstract_state(self._link).set_value(replace(link, **changes))


class StatusEncoder(LeafSystem):
    """Sensor bundle + robot link status -> dreamer_status_t. The sequence number of
    the sample at t_k = k * period is sequence_offset + k + 1 (a numeric parameter, so
    that statuses published before the simulation starts keep the numbering)."""

    def __init__(self, period: float, publish_offset: float):
        super().__init__()
        self._period = float(period)
        self._offset = float(publish_offset)
        self._bundle_in = self.DeclareVectorInputPort("sensor_bundle", SENSOR_BUNDLE_SIZE)
        self._link_in = self.DeclareAbstractInputPort("robot_link_status",
                                                      AbstractValue.Make(RobotLinkStatus()))
        self._seq_param = self.DeclareNumericParameter(BasicVector([0.0]))
        self.DeclareAbstractOutputPort("status", lambda: AbstractValue.Make(dreamer_status_t()),
                                       self._Calc)
        self.DeclareVectorOutputPort("published_sequence", 1, self._CalcPublished,
                                     {self.time_ticket(), self.all_parameters_ticket()})

    def SetSequenceOffset(self, context, offset: int) -> None:
        context.get_mutable_numeric_parameter(self._seq_param).SetFromVector([float(offset)])

    def SequenceAt(self, context, t: float) -> int:
        offset = int(context.get_numeric_parameter(self._seq_param).get_value()[0])
        return offset + int(math.floor((t - self._offset) / self._period + 0.5)) + 1

    def Message(self, context, *, t=None, sequence=None) -> dreamer_status_t:
        t = context.get_time() if t is None else t
        link = self._link_in.Eval(context)
        k = int(math.floor((t - self._offset) / self._period + 0.5))
        seq = self.SequenceAt(context, t) if sequence is None else sequence
        return status_from_bundle(self._bundle_in.Eval(context),
                                  utime=utime_of(max(k, 0) * self._period), sequence=seq,
                                  mode=MODE_CODE[link.mode],
                                  last_command_sequence=link.last_valid_sequence,
                                  second_source=link.second_source)

    def _Calc(self, context, output):
        output.set_value(self.Message(context))

    def _CalcPublished(self, context, output):
        """The sequence of the newest status published by now (the sample at t_k goes
        out at t_k + publish_offset), or the offset (those published before the start)."""
        offset = int(context.get_numeric_parameter(self._seq_param).get_value()[0])
        k = math.floor((context.get_time() - self._offset) / self._period + 1e-9)
        output.SetAtIndex(0, float(offset + k + 1 if k >= 0 else offset))


class CommandInbox(LeafSystem):
    """Every command packet, in arrival order, for a CommandDecoder built with
    batch=True: a motor server must check each one (a subscriber that keeps only the
    newest lets a flood or a second sender hide the real controller's commands).

      out  commands   AbstractValue[tuple of guard.Received commands]: those delivered
                      and not yet seen by the decoder

    Its own LCM subscription (the lcm package, a deep queue: a DrakeLcm subscription
    keeps one unhandled message); Pump() handles what arrived, Deliver(context,
    seen_serial) puts the packets after seen_serial (the decoder's last_serial) into
    the context, before each tick. Packets are decoded guarded as they arrive
    (check(data): the session's authentication first)."""

    def __init__(self, lcm, channel: str, check=None, capacity: int = 10000):
        super().__init__()
        if isinstance(lcm, str):
            if lcm.startswith("memq"):
                raise ValueError(f"CommandInbox: {lcm!r} is a queue private to one LCM "
                                 "instance; give the lcm.LCM instance the other end uses")
            lcm = lcm_package.LCM(lcm)
        self._lcm = lcm
        self._check = check
        self._pending = []
        self._observers = []
        self.dropped = 0  # packets beyond the capacity between two ticks (oldest first)
        self._capacity = int(capacity)
        sub = lcm.subscribe(channel, self._OnMessage)
        sub.set_queue_capacity(capacity)
        self._state = self.DeclareAbstractState(AbstractValue.Make(()))
        self.DeclareStateOutputPort("commands", self._state)

    def AddObserver(self, handler) -> None:
        """handler(data: bytes) for every packet, as Pump handles it."""
        self._observers.append(handler)

    def _OnMessage(self, channel, data) -> None:
        data = bytes(data)
        self._pending.append(received(dreamer_command_t, data, self._check))
        if len(self._pending) > self._capacity:
            del self._pending[0]
            self.dropped += 1
        for handler in self._observers:
            try:
                handler(data)
            except Exception:
                pass

    def Pump(self, timeout_ms: int = 0) -> int:
        """Handles what arrived, waiting up to timeout_ms for the first; a wait that a
        signal interrupts ends early."""
        n = 0
        while True:
            try:
                got = self._lcm.handle_timeout(int(timeout_ms) if n == 0 else 0)
            except OSError:
                return n
            if got <= 0:
                return n
            n += 1

    def KeepNewest(self, n: int = 1) -> None:
        """Drops all but the n newest packets not yet delivered (the start of a run:
        what came while the robot waited for its first command is old)."""
        self.Pump()
        self._pending = self._pending[-n:] if n > 0 else []

    def Deliver(self, context, seen_serial: int) -> int:
        """Puts the packets after seen_serial into the context; returns how many."""
        self._pending = [m for m in self._pending if m.serial > seen_serial]
        context.get_mutable_abstract_state(self._state).set_value(tuple(self._pending))
        return len(self._pending)


class SimulatedRobotLcm(Diagram):
    """See the module docstring. robot: a SimulatedRobot (not yet in a builder);
    lcm: a DrakeLcm or an LCM URL."""

    def __init__(self, robot, lcm=None, config: RobotLinkConfig | None = None,
                 pump_lcm: bool = True, session: Session | None = None,
                 command_inbox: bool = False):
        """session: this robot's (session.py; default: no key, a random id): it signs
        the statuses and checks the commands' authentication. command_inbox: every
        command packet is checked (CommandInbox, needs pump_lcm=False and an LCM URL
        other than memq://; the caller pumps with HandleSubscriptions and calls
        DeliverCommands before each tick); else the newest one at each tick."""
        super().__init__()
        self.session = session or Session(None)
        self.config = config or RobotLinkConfig()
        self.config.Validate()
        if lcm is None or isinstance(lcm, str):
            lcm = DrakeLcm(lcm or DEFAULT_LCM_URL)
        self.lcm = lcm
        c = self.config
        plant_period = robot.plant.time_step()
        sample_period = robot.sensor_config.sample_period
        if not (0 < c.publish_offset < min(plant_period, sample_period)):
            raise ValueError("robot_link.publish_offset: must be in (0, plant period)")
        b = DiagramBuilder()
        self.lcm_interface = None
        if pump_lcm:
            self.lcm_interface = b.AddNamedSystem("lcm_interface", LcmInterfaceSystem(lcm))
        self.inbox = None
        if command_inbox:
            if pump_lcm:
                raise ValueError("SimulatedRobotLcm: command_inbox needs pump_lcm=False")
            self.inbox = self.subscriber = b.AddNamedSystem("command_inbox", CommandInbox(
                lcm.get_lcm_url(), c.command_channel, self.session.Verify))
        else:
            self.subscriber = b.AddNamedSystem("command_subscriber", LcmSubscriberSystem(
                c.command_channel, GuardedSerializer(dreamer_command_t, self.session.Verify),
                lcm))
        self.robot = b.AddSystem(robot)
        self.decoder = b.AddNamedSystem("motor_server", CommandDecoder(
            plant_period, c, robot.control_model_indices.effort_limits,
            batch=command_inbox))
        self.encoder = b.AddNamedSystem("status_encoder", StatusEncoder(sample_period,
                                                                        c.publish_offset))
        self.publisher = b.AddNamedSystem("status_publisher", LcmPublisherSystem(
            c.status_channel, GuardedSerializer(dreamer_status_t, sign=self.session.Sign),
            lcm, publish_period=sample_period, publish_offset=c.publish_offset))
        # The drives' joint velocities: the actuated joints of the true state.
        idx = robot.control_model_indices
        select = np.zeros((len(ACTUATED_JOINTS), idx.nq + idx.nv))
        select[np.arange(len(ACTUATED_JOINTS)), idx.nq + idx.actuated_v] = 1.0
        velocities = b.AddNamedSystem("joint_velocities", MatrixGain(select))
        b.Connect(robot.GetOutputPort("true_state"), velocities.get_input_port())
        b.Connect(velocities.get_output_port(), self.decoder.GetInputPort("joint_velocities"))
        b.Connect(self.subscriber.get_output_port(), self.decoder.GetInputPort("command"))
        b.Connect(self.decoder.GetOutputPort("motor_torques"), robot.GetInputPort("motor_torques"))
        b.Connect(robot.GetOutputPort("sensor_bundle"), self.encoder.GetInputPort("sensor_bundle"))
        b.Connect(self.decoder.GetOutputPort("robot_link_status"),
                  self.encoder.GetInputPort("robot_link_status"))
        b.Connect(self.encoder.GetOutputPort("status"), self.publisher.get_input_port())
        b.Connect(self.encoder.GetOutputPort("published_sequence"),
                  self.decoder.GetInputPort("published_sequence"))
        b.ExportInput(robot.GetInputPort("external_forces"), "external_forces")
        for name in ("true_state", "true_terrain_normals", "plant_state", "query_object",
                     "contact_results", "sensor_bundle"):
            b.ExportOutput(robot.GetOutputPort(name), name)
        b.ExportOutput(self.decoder.GetOutputPort("motor_torques"), "applied_torques")
        b.ExportOutput(self.decoder.GetOutputPort("robot_link_status"), "robot_link_status")
        b.ExportOutput(self.encoder.GetOutputPort("status"), "status")
        b.BuildInto(self)
        self.set_name("simulated_robot_lcm")
        self.sim = robot.sim
        self.plant = robot.plant
        self.plant_period = plant_period
        self.sample_period = sample_period

    def SetStanding(self, root_context, **kwargs):
        self.robot.SetStanding(self.robot.GetMyMutableContextFromRoot(root_context), **kwargs)

    def PublishStatusNow(self, root_context, sequence: int) -> dreamer_status_t:
        """Publishes the status of the current sample with the given sequence number,
        outside a simulator step (before the start). Returns the message."""
        ctx = self.encoder.GetMyContextFromRoot(root_context)
        msg = self.encoder.Message(ctx, sequence=sequence)
        self.lcm.Publish(self.config.status_channel, self.session.Sign(msg))
        return msg

    def SetSequenceOffset(self, root_context, offset: int) -> None:
        self.encoder.SetSequenceOffset(self.encoder.GetMyMutableContextFromRoot(root_context),
                                       offset)

    def HandleSubscriptions(self, timeout_ms: int = 0) -> int:
        """Handles the LCM messages waiting, blocking up to timeout_ms for the first
        (with the command inbox: its LCM first, then the DrakeLcm's without waiting):
        the real-time loop's pump."""
        if self.inbox is None:
            return handle_drake_lcm(self.lcm, int(timeout_ms))
        return self.inbox.Pump(timeout_ms) + handle_drake_lcm(self.lcm, 0)

    def SubscribeCommands(self, handler) -> None:
        """handler(data: bytes) for every command packet as it is handled."""
        if self.inbox is None:
            self.lcm.Subscribe(self.config.command_channel, handler)
        else:
            self.inbox.AddObserver(handler)

    def DeliverCommands(self, root_context) -> None:
        """command_inbox: the packets the motor server has not seen, for the tick
        about to run."""
        if self.inbox is not None:
            self.inbox.Deliver(self.inbox.GetMyMutableContextFromRoot(root_context),
                               self.GetLinkStatus(root_context).last_serial)

    def ReceiveNow(self, root_context, timeout_ms: int = 0) -> int:
        """As HardwareInterface.ReceiveNow, for the command subscriber."""
        n = self.HandleSubscriptions(int(timeout_ms))
        if self.inbox is not None:
            self.DeliverCommands(root_context)
            return n
        ctx = self.subscriber.GetMyMutableContextFromRoot(root_context)
        self.subscriber.ExecuteForcedEvents(ctx, publish=False)
        return n

    def GetLinkStatus(self, root_context) -> RobotLinkStatus:
        return self.GetOutputPort("robot_link_status").Eval(self.GetMyContextFromRoot(root_context))


__all__ = ["SimulatedRobotLcm", "RobotLinkConfig", "RobotLinkStatus", "CommandDecoder",
           "CommandInbox",
           "StatusEncoder", "ROBOT_MODES", "DEFAULT_DAMPING"]
