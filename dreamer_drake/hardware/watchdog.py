"""The controller process's wall-clock watchdog and the gate every command it
publishes passes through.

The bound: from the arrival of the last valid status to the first MODE_DAMP command
on the wire is at most the watchdog time plus one command period, however slow the
controller's ticks are. (Times of the robot's clock: on a robot, wall time. A robot
whose clock runs slower than this machine's, robot-sim rehearsing on a machine too
slow for real time, is followed: the watchdog is timeout / rate of wall time, the
rate measured from the valid statuses' stamps over the last second, at least
MIN_RATE.) The controller's clock follows the robot's statuses and a
tick reads statuses that may be tens of ms old when the machine is too slow for it,
so a watchdog measured on the controller's clock trips late (when the controller has
worked through its queue); this one does not depend on the ticks:

  StatusValidator  the checks a status passes before anything trusts it, in order:
                   the session's check(data) (authentication), guarded decoding
                   (guard.py), the content (messages.decode_status), the order and
                   time (order.py). Shared by the controller's inbox and the watchdog.
  CommandGate      shared by two processes. Publishes every command, numbering
                   them itself (sequence: one more for every command published,
                   whoever publishes it; utime never going back), and replaces a
                   MODE_RUN command by MODE_DAMP (zero torques, status_sequence -1)
                   while the watchdog is tripped. Check(now) trips the watchdog when
                   no valid status arrived for `timeout` (publishing MODE_DAMP at
                   once, and again every command period while no command goes out);
                   OnValidStatus(now) clears it.
  WallWatchdog     a thread with its own LCM subscription to the status channel: it
                   validates every status as it arrives (StatusValidator) and calls
                   the gate's Check at the deadline. The controller's main thread
                   neither receives for it nor has to be between ticks: a tick that
                   runs long, or a main thread blocked waiting, does not delay the
                   DAMP (the thread gets the interpreter at the switch interval, set
                   to 1 ms by Start).
"""

import ctypes
import math
import multiprocessing
import os
import signal
import struct
import sys
import threading
import time

import lcm as lcm_package
import numpy as np

from dreamer_drake.hardware.guard import received
from dreamer_drake.hardware.lcmtypes import MODE_DAMP, MODE_RUN, dreamer_status_t
from dreamer_drake.hardware.messages import (
    REJECT_REASONS, MessageError, command_from_torques, decode_status)
from dreamer_drake.hardware.order import OrderLimits, StatusOrder
from dreamer_drake.hardware.session import SessionBinding, session_of
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS


class _Layout:
    """Where a valid status's names and numbers sit in its bytes. A packet of the same
    length whose fingerprint and name bytes are those of a status that passed every
    check, and whose numbers are finite, passes the content check too (the content
    is only names, sizes and finiteness): tens of times cheaper than decoding."""

    def __init__(self, data: bytes, msg):
        nj, na = int(msg.num_joints), int(msg.num_actuators)
        names_j = sum(4 + len(n.encode()) + 1 for n in msg.joint_names)
        names_a = sum(4 + len(n.encode()) + 1 for n in msg.actuator_names)
        a = 28  # fingerprint, utime, sequence, num_joints
        self.names = [(0, 8), (24, a + names_j)]
        self.doubles = [(a + names_j, 2 * nj)]
        b = a + names_j + 16 * nj
        self.names.append((b, b + 4 + names_a))
        self.doubles.append((b + 4 + names_a, na + 6))
        self.length = len(data)
        self.data = bytes(data)

    def Matches(self, data: bytes) -> bool:
        if len(data) != self.length:
            return False
        for lo, hi in self.names:
            if data[lo:hi] != self.data[lo:hi]:
                return False
        for lo, n in self.doubles:
            if not np.all(np.isfinite(np.frombuffer(data, ">f8", n, lo))):
                return False
        return True


class StatusValidator:
    """check(data) -> MessageError | None (the session's; optional), then decoding,
    content (content=False: left to the decoder) and order (module docstring). Not
    thread-safe: one per receiver."""

    def __init__(self, order: OrderLimits, check=None, content: bool = True,
                 rebind_after: float | None = None):
        """rebind_after: bind to one robot session (session.py's SessionBinding: a
        status of another session is rejected, foreign_session, until the bound one
        has been silent this long, s of the receiver's clock; then the new session is
        a restarted robot). None: no binding."""
        self._limits = order
        self._order = StatusOrder(order)
        self._check = check
        self._content = content
        self._layout = None
        self.binding = None if rebind_after is None else SessionBinding(rebind_after)
        self.robot_alarm = False  # the newest accepted status's second_source

    @property
    def order(self) -> StatusOrder:
        return self._order

    def _Session(self, data, now):
        """(MessageError or None, rebound) of the session binding."""
        if self.binding is None:
            return None, False
        err, rebound = self.binding.Check(session_of(data), now)
        if rebound:
            self._order = StatusOrder(self._limits)  # a new robot: its numbering
        return err, rebound

    def _Rejected(self, err, now):
        if self.binding is not None:
            self.binding.Rejected(err.reason, now)
        return err

    def Alarm(self, now: float) -> bool:
        """A second source on the status channel in the last second, or the robot
        reporting one."""
        return self.robot_alarm or (self.binding is not None and self.binding.Alarm(now))

    def _OrderVerdict(self, seq, utime, now):
        last = self._order.state
        reason, restarted = self._order.Check(seq, utime, now)
        if reason is not None:
            return MessageError(reason, f"sequence {seq}, stamp {utime} us after sequence "
                                f"{last.sequence}, stamp {last.utime} us"), False
        return None, restarted

    def Valid(self, data: bytes, now: float):
        """(MessageError or None, restarted): Check without the message, with a fast
        path for a packet laid out as the last valid one. Never raises."""
        try:
            if self._content and self._layout is not None and self._layout.Matches(data):
                err = self._check(data) if self._check is not None else None
                if err is None:
                    err, rebound = self._Session(data, now)
                if err is not None:
                    return self._Rejected(err, now), False
                utime, seq = struct.unpack_from(">qq", data, 8)
                err, restarted = self._OrderVerdict(seq, utime, now)
                if err is not None:
                    return err, False
                if self.binding is not None:
                    self.binding.Accepted(session_of(data), now)
                return None, restarted or rebound
        except Exception as e:  # nothing raises out of a receiver
            return MessageError("malformed", repr(e)), False
        return self.Check(data, now)[1:]

    def Check(self, data: bytes, now: float):
        """(message or None, MessageError or None, restarted). Never raises."""
        try:
            err = self._check(data) if self._check is not None else None
            if err is not None:
                return None, self._Rejected(err, now), False
            msg = received(dreamer_status_t, data)
            if msg.error is not None:
                return None, msg.error, False
            if self._content:
                decode_status(msg)
            err, rebound = self._Session(data, now)
            if err is not None:
                return None, self._Rejected(err, now), False
            err, restarted = self._OrderVerdict(msg.sequence, msg.utime, now)
            if err is not None:
                return None, err, False
            if self._content:
                self._layout = _Layout(data, msg)
            if self.binding is not None:
                self.binding.Accepted(int(msg.session), now)
            self.robot_alarm = bool(msg.second_source)
            return msg, None, restarted or rebound
        except MessageError as e:
            return None, e, False
        except Exception as e:  # nothing raises out of a receiver
            return None, MessageError("malformed", repr(e)), False


_I = dict(sequence=0, utime=1, tripped=2, trips=3, blocked=4, published=5,
          damp_published=6, armed=7, errors=8, lock_timeouts=9)
_F = dict(last_valid=0, last_time=1, trip_time=2, deadline=3, rate=4)
_DELAYS = 64  # trip delays kept (a ring)


class CommandGate:
    """See the module docstring. Its state lives in shared memory under a
    process-shared lock: the gate may be handed to a watchdog process (multiprocessing,
    spawn) and both publish through it. publish(data) sends one encoded command
    (default: an lcm.LCM of lcm_url, one per process, on `channel`); encode(msg) ->
    bytes (default msg.encode(); the session signs here; it must pickle)."""

    LOCK_WAIT = 0.002  # s: the most the watchdog's DAMP waits for a busy controller

    def __init__(self, timeout: float, period: float, *, lcm_url: str | None = None,
                 channel: str = "", publish=None, encode=None, clock=time.perf_counter):
        if not (timeout > 0 and period > 0):
            raise ValueError(f"CommandGate: timeout and period must be > 0, got {timeout}, "
                             f"{period}")
        self.timeout = float(timeout)
        self.period = float(period)
        self._url = lcm_url
        self._channel = channel
        self._publish_fn = publish
        self._encode = encode
        self._clock = clock
        self._lock = multiprocessing.get_context("spawn").Lock()
        self._i = multiprocessing.RawArray("q", len(_I))
        self._f = multiprocessing.RawArray("d", len(_F) + 2 * _DELAYS)
        self._f[_F["last_time"]] = -math.inf
        self._lcm = None  # (pid, lcm.LCM): made in the process that publishes
        self.last = None  # the last command this process published

    def __getstate__(self):
        d = dict(self.__dict__)
        d["_lcm"] = None
        d["last"] = None
        return d

    def _Get(self, name):
        return self._i[_I[name]]

    def _Add(self, name, n=1):
        self._i[_I[name]] += n

    sequence = property(lambda self: self._Get("sequence"))
    trips = property(lambda self: self._Get("trips"))
    blocked = property(lambda self: self._Get("blocked"))
    tripped = property(lambda self: bool(self._Get("tripped")))

    @property
    def trip_delays(self) -> list:
        """s, last valid status -> the trip's DAMP published, per trip (the last 64)."""
        n = self._Get("trips")
        base = len(_F)
        return [self._f[base + k % _DELAYS] for k in range(max(0, n - _DELAYS), n)]

    @property
    def recover_delays(self) -> list:
        n = self._Get("trips") - self._Get("tripped")
        base = len(_F) + _DELAYS
        return [self._f[base + k % _DELAYS] for k in range(max(0, n - _DELAYS), n)]

    def _Wire(self, data: bytes) -> None:
        if self._publish_fn is not None:
            return self._publish_fn(data)
        if self._lcm is None or self._lcm[0] != os.getpid():
            self._lcm = (os.getpid(), lcm_package.LCM(self._url))
        self._lcm[1].publish(self._channel, data)

    def _Send(self, msg, now, wait: float | None = None) -> None:
        """Numbers msg and publishes it, holding the shared lock throughout (so the
        commands go out in the order of their numbers). wait (the watchdog's trip):
        at most this long (s) for the lock; a controller process preempted while it
        holds the lock then delays the DAMP by no more than that, and the DAMP goes
        out anyway (numbered after the newest number seen: at worst the robot rejects
        one of the two as an old sequence)."""
        got = self._lock.acquire() if wait is None else self._lock.acquire(timeout=wait)
        if not got:
            self._Add("lock_timeouts")  # (the watchdog's counter: one writer)
        try:
            self._Add("sequence")
            msg.sequence = self._Get("sequence")
            msg.utime = max(int(msg.utime), self._Get("utime"))
            self._i[_I["utime"]] = msg.utime
            self._f[_F["last_time"]] = now
            self._Add("published")
            self._Add("damp_published", int(msg.mode == MODE_DAMP))
            try:
                self._Wire(msg.encode() if self._encode is None else self._encode(msg))
            except Exception:
                self._Add("errors")
            self.last = msg
        finally:
            if got:
                self._lock.release()

    @staticmethod
    def _Damp(msg):
        msg.mode = MODE_DAMP
        msg.torque = [0.0] * int(msg.num_actuators)
        msg.status_sequence = -1
        return msg

    @staticmethod
    def _DampCommand(utime):
        return command_from_torques(np.zeros(len(ACTUATED_JOINTS)), utime=utime, sequence=0,
                                    status_sequence=-1, mode=MODE_DAMP)

    def Publish(self, msg):
        """Publishes a copy of msg (renumbered; DAMP while tripped); returns it."""
        out = command_from_torques(msg.torque, utime=msg.utime, sequence=0,
                                   status_sequence=msg.status_sequence, mode=msg.mode)
        if not np.all(np.isfinite(np.asarray(out.torque, float))):
            self._Damp(out)  # never a non-finite torque on the wire
        if self._Get("tripped") and out.mode == MODE_RUN:
            self._Add("blocked")  # (the controller's counter: one writer)
            self._Damp(out)
        self._Send(out, self._clock())
        return out

    def Damp(self):
        """Publishes a MODE_DAMP command now (e.g. when stopping); returns it."""
        msg = self._DampCommand(self._Get("utime"))
        self._Send(msg, self._clock())
        return msg

    # The watchdog's side: last_valid, armed, tripped, trips and the delays have one
    # writer, the watchdog (OnValidStatus, Check); the controller only reads them.
    def OnValidStatus(self, now: float | None = None, rate: float = 1.0) -> None:
        """A valid status arrived at `now`; rate: the robot's clock against this
        machine's (1 on a robot; less in a rehearsal on a slow machine): the watchdog
        trips `timeout` of the robot's clock later, timeout / rate of wall time."""
        now = self._clock() if now is None else now
        self._f[_F["last_valid"]] = now
        self._f[_F["rate"]] = rate
        self._f[_F["deadline"]] = now + self.timeout / rate
        self._i[_I["armed"]] = 1
        if self._Get("tripped"):
            k = self._Get("trips") - 1
            self._f[len(_F) + _DELAYS + k % _DELAYS] = now - self._f[_F["trip_time"]]
            self._i[_I["tripped"]] = 0

    def Check(self, now: float | None = None) -> float:
        """Trips (publishing DAMP) when no valid status came for `timeout`, and
        repeats DAMP every period while tripped and no command went out; returns the
        time of the next check due."""
        now = self._clock() if now is None else now
        if not self._Get("armed"):
            return now + self.period
        last_valid = self._f[_F["last_valid"]]
        deadline = self._f[_F["deadline"]]
        if not self._Get("tripped"):
            if now < deadline:
                return deadline
            k = self._Get("trips")
            self._f[len(_F) + k % _DELAYS] = now - last_valid
            self._f[_F["trip_time"]] = now
            self._i[_I["tripped"]] = 1  # from here on the controller's RUN is held back
            self._Add("trips")
        elif now < self._f[_F["last_time"]] + self.period:
            return self._f[_F["last_time"]] + self.period
        self._Send(self._DampCommand(self._Get("utime")), now, wait=self.LOCK_WAIT)
        return now + self.period

    def Summary(self) -> dict:
        d = np.asarray(self.trip_delays, float) * 1e3
        return {"wall_watchdog_trips": self._Get("trips"),
                "wall_watchdog_robot_clock_rate": self._f[_F["rate"]],
                "wall_watchdog_trip_delay_max_ms": float(d.max()) if d.size else None,
                "wall_watchdog_trip_delays_ms": d.tolist(),
                "commands_blocked_by_watchdog": self._Get("blocked"),
                "commands_published": self._Get("published"),
                "damp_commands_published": self._Get("damp_published"),
                "command_publish_errors": self._Get("errors"),
                "watchdog_lock_timeouts": self._Get("lock_timeouts")}


class WallWatchdog:
    """See the module docstring. lcm_url: the status channel's (not memq://, a queue
    private to one LCM instance). make_lcm(url): the LCM the loop creates and handles
    (default lcm.LCM; anything with subscribe(channel, handler) and
    handle_timeout(ms)). Start() runs the loop in a process of its own (spawned: its
    own interpreter, so a busy controller holding its interpreter cannot delay it; it
    asks for real-time scheduling (SCHED_FIFO 10) or else nice -10, when allowed); Start(thread=True) in a
    thread of this process (tests)."""

    MIN_RATE = 0.05  # the slowest robot clock the watchdog follows (a rehearsal's)

    def __init__(self, gate: CommandGate, validator: StatusValidator, lcm_url: str | None,
                 channel: str, clock_rate: float = 1.0, clock=time.perf_counter,
                 make_lcm=None):
        """clock_rate: the robot's clock against this machine's (the order checks)."""
        self.gate = gate
        self._make_lcm = make_lcm
        self.validator = validator
        self._rate = float(clock_rate)
        self.url = lcm_url
        self.channel = channel
        self._clock = clock
        ctx = multiprocessing.get_context("spawn")
        self._stop = ctx.Event()
        self._counts = multiprocessing.RawArray("q", len(REJECT_REASONS) + 2)  # + valid, failed
        self._reasons = REJECT_REASONS
        self._runner = None
        self._parent = None  # the controller's pid (the watchdog process ends with it)
        self._marks = []  # (arrival, utime) of valid statuses, every 50 ms, the last 1 s

    def __getstate__(self):
        d = dict(self.__dict__)
        d["_runner"] = None
        return d

    @property
    def valid(self) -> int:
        return self._counts[-2]

    @property
    def rejected(self) -> dict:
        return {r: self._counts[k] for k, r in enumerate(self._reasons) if self._counts[k]}

    @property
    def failure(self) -> str:
        """Why the loop ended early (it then cannot trip), or ""."""
        if self._counts[-1]:
            return "the watchdog loop failed (its error was printed)"
        if isinstance(self._runner, _Process) and self._runner.exitcode not in (None, 0):
            return f"the watchdog process exited with {self._runner.exitcode}"
        return ""

    def OnStatus(self, data: bytes, now: float | None = None) -> None:
        """One status as it arrives (the loop's handler; callable directly)."""
        now = self._clock() if now is None else now
        err, _ = self.validator.Valid(bytes(data), now * self._rate)
        if err is not None:
            self._counts[self._reasons.index(err.reason)] += 1
            return
        self._counts[-2] += 1
        self.gate.OnValidStatus(now, self._Rate(now, bytes(data)))

    def _Rate(self, now: float, data: bytes) -> float:
        """The robot's clock rate against this machine's, from the valid statuses of
        the last second (their stamps against their arrivals), in [MIN_RATE, 1]; 1
        until 0.2 s of statuses were seen."""
        utime = struct.unpack_from(">q", data, 8)[0]
        marks = self._marks
        if not marks or now - marks[-1][0] >= 0.05:
            marks.append((now, utime))
            while len(marks) > 2 and now - marks[1][0] >= 1.0:
                marks.pop(0)
        t0, u0 = marks[0]
        if now - t0 < 0.2:
            return 1.0
        return min(1.0, max(self.MIN_RATE, (utime - u0) * 1e-6 / (now - t0)))

    def Run(self) -> None:
        """The loop (until Stop)."""
        try:
            if self._make_lcm is None:
                lc = lcm_package.LCM(self.url)
            else:
                lc = self._make_lcm(self.url)
            sub = lc.subscribe(self.channel, lambda ch, data: self.OnStatus(data))
            if hasattr(sub, "set_queue_capacity"):
                sub.set_queue_capacity(1000)
            while not self._stop.is_set():
                if self._parent is not None and os.getppid() != self._parent:
                    break  # the controller is gone: nothing to guard
                now = self._clock()
                due = self.gate.Check(now)
                wait_ms = max(0, min(int(math.ceil((due - now) * 1e3)), 5))
                try:
                    lc.handle_timeout(wait_ms)
                except OSError:  # interrupted by a signal: go on
                    pass
        except Exception as e:
            self._counts[-1] = 1
            print(f"[controller] WATCHDOG FAILED: {e!r}", file=sys.stderr, flush=True)

    def Start(self, thread: bool = False) -> None:
        if thread:
            sys.setswitchinterval(0.001)
            self._runner = threading.Thread(target=self.Run, name="wall-watchdog",
                                            daemon=True)
        else:
            self._parent = os.getpid()
            self._runner = multiprocessing.get_context("spawn").Process(
                target=_process_main, args=(self,), name="wall-watchdog", daemon=True)
        self._runner.start()

    def Stop(self) -> None:
        self._stop.set()
        if self._runner is not None:
            self._runner.join(timeout=2.0)
            if isinstance(self._runner, _Process) and self._runner.is_alive():
                self._runner.kill()
                self._runner.join()


def _process_main(dog: WallWatchdog) -> None:
    """The watchdog process: SIGINT / SIGTERM are the controller's to act on (it stops
    this process after its last DAMP), so they are ignored here; it ends with the
    controller, however that ends (killed: the kernel kills it, PR_SET_PDEATHSIG, and
    its loop checks its parent)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        ctypes.CDLL(None).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except Exception:
        pass
    if os.getppid() != dog._parent:
        return  # the controller ended before this process started
    try:  # when allowed: woken first among this machine's processes
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
    except (OSError, AttributeError):
        try:
            os.nice(-10)
        except OSError:
            pass
    dog.Run()


import multiprocessing.process as _mp_process  # noqa: E402

_Process = _mp_process.BaseProcess


__all__ = ["StatusValidator", "CommandGate", "WallWatchdog"]
