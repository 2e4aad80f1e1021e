"""The order and time checks a received status passes before it touches anything
that keeps time (the controller's schedule, its inbox, its decoder).

A status stream is a sequence number that only grows and a time stamp that does not go
back and does not run ahead of the receiver's own clock. With the last accepted
status (sequence S, stamp U, accepted at receiver time T), a status (s, u) arriving at
receiver time `now` is rejected as
  old_sequence    s <= S (a repeat, a replay, or a restarted sender: below)
  time_backwards  s > S but u < U
  time_jump       u - U > (now - T) * rate + max_lead (stamped in the future)
  sequence_jump   s - S > ((now - T) * rate + max_lead) / period + 1
and otherwise accepted (`rate`: the sender's clock rate against the receiver's, at
most; `max_lead`: the jitter allowed, s). So one forged status stamped far ahead, or
with a sequence far ahead, is rejected and cannot move the receiver's clock.

Restart of the sender (a robot reboot). Sequence and stamp both go back. Such a status
is rejected (old_sequence) but kept as the start of a candidate stream; statuses that
continue it (each passing the checks above against the candidate's newest) extend
it, anything else starts a new candidate, and an accepted status of the old stream
drops it. When the candidate holds `restart_samples` statuses and has lasted at least
(restart_samples - 1) periods of receiver time with the old stream silent, the
restart is recognised: its newest status is accepted, the stream is the new one, and
the caller is told (StatusOrder.Check returns rebooted=True). The receiver is without
accepted statuses meanwhile, so its watchdog damps; the re-synchronisation takes
restart_samples sender periods after the first status of the new stream (5 ms at
1 kHz by default).
"""

from dataclasses import dataclass, replace
import math


@dataclass(frozen=True)
class OrderState:
    sequence: int = -1  # of the last accepted status (-1: none yet)
    utime: int = -1
    time: float = math.nan  # receiver time it was accepted (s)
    candidate: tuple = ()  # restart candidate: (sequence, utime, time, count, first_time)
    restarts: int = 0


@dataclass(frozen=True)
class OrderLimits:
    period: float  # the sender's message period (s)
    rate: float = 1.1  # its clock against the receiver's, at most
    max_lead: float = 0.050  # s
    restart_samples: int = 5

    def Validate(self, where="order"):
        for name in ("period", "rate", "max_lead"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"{where}.{name}: must be > 0, got {v}")
        if not (isinstance(self.restart_samples, int) and self.restart_samples >= 2):
            raise ValueError(f"{where}.restart_samples: an int >= 2, got "
                             f"{self.restart_samples!r}")


def _follows(limits: OrderLimits, seq0, utime0, time0, seq, utime, now):
    """None when (seq, utime) at now may follow (seq0, utime0) seen at time0, else the
    reason it may not."""
    if seq <= seq0:
        return "old_sequence"
    if utime < utime0:
        return "time_backwards"
    allowed = max(now - time0, 0.0) * limits.rate + limits.max_lead
    if utime - utime0 > allowed * 1e6:
        return "time_jump"
    if seq - seq0 > allowed / limits.period + 1:
        return "sequence_jump"
    return None


def check_order(state: OrderState, limits: OrderLimits, sequence: int, utime: int,
                now: float):
    """(new state, reason or None, rebooted): the verdict on one status (module
    docstring). Pure."""
    sequence, utime = int(sequence), int(utime)
    if state.sequence < 0:
        return replace(state, sequence=sequence, utime=utime, time=now, candidate=()), \
            None, False
    reason = _follows(limits, state.sequence, state.utime, state.time, sequence, utime, now)
    if reason is None:
        return replace(state, sequence=sequence, utime=utime, time=now, candidate=()), \
            None, False
    if not (sequence <= state.sequence and utime < state.utime):
        return state, reason, False
    # Both went back: a restarted sender, or a forger; only a stream that lasts counts.
    cand = state.candidate
    if cand and _follows(limits, cand[0], cand[1], cand[2], sequence, utime, now) is None:
        cand = (sequence, utime, now, cand[3] + 1, cand[4])
    else:
        cand = (sequence, utime, now, 1, now)
    if (cand[3] >= limits.restart_samples
            and now - cand[4] >= (limits.restart_samples - 1) * limits.period / limits.rate
            - 1e-9):
        return OrderState(sequence=sequence, utime=utime, time=now,
                          restarts=state.restarts + 1), None, True
    return replace(state, candidate=cand), "old_sequence", False


class StatusOrder:
    """check_order with its state kept here (for a receiver outside a Drake context:
    the controller's inbox, fed at each arrival)."""

    def __init__(self, limits: OrderLimits):
        limits.Validate()
        self.limits = limits
        self.state = OrderState()

    def Check(self, sequence: int, utime: int, now: float):
        """(reason or None, rebooted)."""
        self.state, reason, rebooted = check_order(self.state, self.limits, sequence,
                                                   utime, now)
        return reason, rebooted


__all__ = ["OrderState", "OrderLimits", "check_order", "StatusOrder"]
