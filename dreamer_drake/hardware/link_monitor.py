"""The live state of the hardware link, counted in a third process that only listens
(`dreamer-drake link-status`, apps/link_status.py: it can run beside a real robot and
controller).

Every --interval seconds it prints (or, with --json, writes one JSON object per line):
  status / command rate (Hz over the interval) and the sequence numbers missed,
  the status -> command latency seen here (the arrival of status N to the arrival of
    the command whose status_sequence is N: both cross the same link to this
    listener, so it is the controller's share plus the link's, median and p99),
  the age of the newest status and command (ms),
  the robot's motor mode (run / damp / off, from the status) and the controller's
    command mode, and a verdict on each watchdog:
      controller watchdog  tripped when the controller sends MODE_DAMP while the
                           robot's statuses still flow (it has stopped trusting them)
      robot watchdog       tripped when the robot damps or is off while the newest
                           command asks it to run, or no command came for 50 ms
      link                 "down" when no status came for 50 ms
and the packets it could not use, by reason (guard.py: bad_fingerprint, malformed;
order.py: old_sequence, time_backwards, time_jump, sequence_jump; with the link's key,
session.py: unauthenticated), per channel. A packet that fails is counted and changes
nothing else: no rate, sequence or mode.

SECOND SOURCE (`second_source` in --json): commands of two sessions within the last
second, a command failing the authentication (with the key), or the robot's own
alarm in its status (it saw another command sender). The sessions seen are reported
(`command_sessions`, `status_sessions`).
"""

from dreamer_drake.hardware.guard import received
from dreamer_drake.hardware.lcmtypes import dreamer_command_t, dreamer_status_t
from dreamer_drake.hardware.order import OrderLimits, OrderState, check_order
from dreamer_drake.hardware.realtime import ArrivalLog, percentiles

STALE_S = 0.050
_MODE_NAMES = {0: "off", 1: "damp", 2: "run"}


class LinkStats:
    """Counts what it is fed (raw message bytes and their arrival times, s)."""

    def __init__(self, verify=None):
        """verify(data) -> MessageError | None: the link key's check (session.py)."""
        self._verify = verify
        self._sessions = {"status": {}, "command": {}}  # session -> last arrival
        self._bound, self._bound_time = {}, {}
        self.robot_alarm = False
        self._foreign_time = None  # newest command that failed the authentication
        self._arrivals = ArrivalLog()
        self.status_total = 0
        self.command_total = 0
        self.status_missed = 0
        self.command_missed = 0
        self.status_undecodable = 0
        self._status_seq = None
        self._command_seq = None
        self.last_status_time = None
        self.last_command_time = None
        self.robot_mode = None
        self.command_mode = None
        self.robot_last_command_sequence = None
        self.rejected = {"status": {}, "command": {}}  # reason -> count
        # Periods: the fastest either side sends at (1 kHz).
        self._order = {k: (OrderState(), OrderLimits(period=0.001))
                       for k in ("status", "command")}
        self._window()

    def _window(self):
        self.w_status = 0
        self.w_command = 0
        self.w_latency = []

    def _Reject(self, which: str, reason: str) -> None:
        counts = self.rejected[which]
        counts[reason] = counts.get(reason, 0) + 1

    def _Order(self, which: str, msg, t: float) -> bool:
        state, limits = self._order[which]
        after, reason, _ = check_order(state, limits, msg.sequence, msg.utime, t)
        self._order[which] = (after, limits)
        if reason is not None:
            self._Reject(which, reason)
            return False
        return True

    def _Session(self, which, msg, t) -> bool:
        """Whether msg is of the channel's session: the first one heard, until it has
        been silent for STALE_S (then the next one heard: a restarted sender). A
        message of another session is a second sender: counted, not fed to the
        order checks (they follow one stream)."""
        seen = self._sessions[which]
        session = int(msg.session)
        seen[session] = t
        bound = self._bound.get(which)
        if bound is None or (bound != session and t - self._bound_time[which] > STALE_S):
            self._bound[which] = bound = session
        if session == bound:
            self._bound_time[which] = t
        for old in [k for k, u in seen.items() if t - u > 1.0]:
            del seen[old]
        return session == bound

    def SecondSource(self, now: float) -> bool:
        live = [s for s, u in self._sessions["command"].items() if now - u <= 1.0]
        return len(live) > 1 or self.robot_alarm or (
            self._foreign_time is not None and now - self._foreign_time <= 1.0)

    def OnStatus(self, data: bytes, t: float) -> None:
        msg = received(dreamer_status_t, data, self._verify)
        if msg.error is not None:
            self.status_undecodable += 1
            return self._Reject("status", msg.error.reason)
        self._Session("status", msg, t)
        if not self._Order("status", msg, t):
            return
        self.robot_alarm = bool(msg.second_source)
        seq = int(msg.sequence)
        self.status_total += 1
        self.w_status += 1
        if self._status_seq is not None and seq > self._status_seq + 1:
            self.status_missed += seq - self._status_seq - 1
        self._status_seq = seq
        self._arrivals.put(seq, t)
        self.last_status_time = t
        self.robot_mode = int(msg.mode)
        self.robot_last_command_sequence = int(msg.last_command_sequence)

    def OnCommand(self, data: bytes, t: float) -> None:
        msg = received(dreamer_command_t, data, self._verify)
        if msg.error is not None:
            if msg.error.reason == "unauthenticated":
                self._foreign_time = t
            return self._Reject("command", msg.error.reason)
        if not self._Session("command", msg, t):
            return self._Reject("command", "foreign_session")
        if not self._Order("command", msg, t):
            return
        seq, status_seq = int(msg.sequence), int(msg.status_sequence)
        self.command_total += 1
        self.w_command += 1
        if self._command_seq is not None and seq > self._command_seq + 1:
            self.command_missed += seq - self._command_seq - 1
        self._command_seq = seq
        self.last_command_time = t
        self.command_mode = int(msg.mode)
        sent = self._arrivals.get(status_seq)
        if sent is not None:
            self.w_latency.append(t - sent)

    def Report(self, now: float, interval: float) -> dict:
        med, p99 = percentiles(self.w_latency)
        status_age = None if self.last_status_time is None else now - self.last_status_time
        command_age = None if self.last_command_time is None else now - self.last_command_time
        link_up = status_age is not None and status_age < STALE_S
        commands_flow = command_age is not None and command_age < STALE_S
        robot_tripped = link_up and (
            (self.robot_mode != 2 and self.command_mode == 2 and commands_flow)
            or (self.robot_mode != 2 and not commands_flow and self.command_total > 0))
        controller_tripped = link_up and commands_flow and self.command_mode == 1
        r = {
            "status_rate_hz": self.w_status / interval if interval > 0 else None,
            "command_rate_hz": self.w_command / interval if interval > 0 else None,
            "status_total": self.status_total, "command_total": self.command_total,
            "status_missed": self.status_missed, "command_missed": self.command_missed,
            "latency_median_us": None if med is None else med * 1e6,
            "latency_p99_us": None if p99 is None else p99 * 1e6,
            "status_age_ms": None if status_age is None else status_age * 1e3,
            "command_age_ms": None if command_age is None else command_age * 1e3,
            "robot_mode": _MODE_NAMES.get(self.robot_mode),
            "command_mode": _MODE_NAMES.get(self.command_mode),
            "robot_last_command_sequence": self.robot_last_command_sequence,
            "status_rejected": dict(self.rejected["status"]),
            "command_rejected": dict(self.rejected["command"]),
            "link": "up" if link_up else "down",
            "second_source": self.SecondSource(now),
            "command_sessions": sorted(f"{s & (2 ** 64 - 1):016x}"
                                       for s in self._sessions["command"]),
            "status_sessions": sorted(f"{s & (2 ** 64 - 1):016x}"
                                      for s in self._sessions["status"]),
            "robot_watchdog": "tripped" if robot_tripped else ("ok" if link_up else "unknown"),
            "controller_watchdog": "tripped" if controller_tripped else
            ("ok" if commands_flow else "unknown"),
        }
        self._window()
        return r


def format_report(t: float, r: dict) -> str:
    def f(v, fmt):
        return "-" if v is None else format(v, fmt)
    return (f"t = {t:7.1f} s  link {r['link']:4s}  status {f(r['status_rate_hz'], '6.0f')} Hz "
            f"(missed {r['status_missed']})  command {f(r['command_rate_hz'], '5.0f')} Hz "
            f"(missed {r['command_missed']})  latency med/p99 "
            f"{f(r['latency_median_us'], '.0f')}/{f(r['latency_p99_us'], '.0f')} us  "
            f"ages {f(r['status_age_ms'], '.1f')}/{f(r['command_age_ms'], '.1f')} ms  "
            f"robot {r['robot_mode'] or '-'} (watchdog {r['robot_watchdog']})  "
            f"controller {r['command_mode'] or '-'} (watchdog {r['controller_watchdog']})"
            + _rejected_text(r)
            + ("  SECOND SOURCE (another command sender on the link)"
               if r.get("second_source") else ""))


def _rejected_text(r: dict) -> str:
    parts = [f"{which} {', '.join(f'{k} {v}' for k, v in sorted(r[key].items()))}"
             for which, key in (("status", "status_rejected"), ("command", "command_rejected"))
             if r.get(key)]
    return ("  REJECTED " + "; ".join(parts)) if parts else ""
