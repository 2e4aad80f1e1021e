"""The real-time loop of the two processes, and what it measures.

PacedLoop advances a Simulator tick by tick, t_j = j * tick: it waits until the
tick's wall-clock time, handling LCM messages as they arrive while it waits (it is
the only pump: the diagrams are built with pump_lcm=False)
(DrakeLcm.HandleSubscriptions returns as soon as one is handled, so arrival times are
taken when a message arrives, not at the next tick), then calls
AdvanceTo(t_j + publish_offset): the subscribers store the newest messages, the tick's
updates run and the tick's messages are published, all at once. (Drake's own pacing,
set_target_realtime_rate, sleeps without pumping LCM, so a status arriving during the
sleep would wait one more tick; and it cannot say which ticks were late.)

Two schedules say when a tick is due:
  WallSchedule    t0 + (t_j - t_start) / rate: the controller with --clock wall.
                  When the loop is more than max_lag behind (a stall: the process was
                  not scheduled) it gives that time up instead of racing through it
                  (counted as slips).
  LeadSchedule    the robot-sim: the wall schedule, except that the simulated robot
                  does not run more than max_lead ahead of the newest command's tick
                  (a real robot would; but when this machine cannot run both
                  processes in real time, the controller would fall behind for good,
                  its estimator integrating time the robot did not live): then it
                  waits for the controller, at most `patience` after the newest
                  command arrived (a dead controller does not stop the robot's clock;
                  its watchdog then trips in robot time). max_lead 0: never waits.
  StatusSchedule  the controller's default (--clock status): tick j is due as soon as
                  the robot's status of the sample it reads has arrived (robot time
                  t_j - tick, the direct diagram's timing; with a HardwareInterface
                  built with status_inbox, that is the status the tick reads, the
                  newer ones staying queued: NeededUtime), or else at the time that
                  status would have come had the robot kept the rate since its newest
                  status, plus `grace`. So the controller follows the robot's clock:
                  on hardware it ticks right on the status (the least latency), and a
                  simulated robot slower than real time does not leave it running
                  ahead (its estimator would integrate time the robot did not live).
                  When the statuses stop, it goes on at the rate after `grace`: its
                  watchdog trips watchdog_timeout + grace after the last status.
                  At the start, until the robot's clock first advances (a robot
                  that waits for the first command repeats its first sample), it
                  waits up to `start_wait` instead of `grace`: the controller's clock
                  starts with the robot's.

Also here: quiet_garbage_collector (the full collections' pauses), limit_blas_threads (the BLAS thread pools of numpy and scipy spin on every
small matrix product and starve the other process on a 2-core machine: the
controller tick is ~7x slower with them), and small statistics helpers.
"""

import ctypes
from dataclasses import dataclass, field
import gc
import math
import signal
import time

import numpy as np
from pydrake.systems.analysis import SimulatorStatus


def limit_blas_threads(n: int = 1) -> list:
    """Sets the thread count of every OpenBLAS loaded in this process (numpy's and
    scipy's); returns the libraries changed. Safe when none is found."""
    try:
        import scipy.linalg  # noqa: F401  # lazy: loads scipy's own OpenBLAS, to set its threads too
    except ImportError:
        pass
    changed = []
    try:
        paths = set()
        with open("/proc/self/maps") as f:
            for line in f:
                parts = line.split()
                if len(parts) >= 6 and "openblas" in parts[-1].lower():
                    paths.add(parts[-1])
    except OSError:
        return changed
    for path in sorted(paths):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
                     "openblas_set_num_threads64_", "openblas_set_num_threads"):
            fn = getattr(lib, name, None)
            if fn is not None:
                fn(ctypes.c_int(n))
                changed.append(path)
                break
    return changed


def percentiles(values, ps=(50, 99)) -> list:
    a = np.asarray(values, float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return [None for _ in ps]
    return [float(np.percentile(a, p)) for p in ps]


def summary_us(values) -> dict:
    """median, p99, max and count of a list of durations in seconds, in microseconds."""
    a = np.asarray(values, float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return {"median_us": None, "p99_us": None, "max_us": None, "count": 0}
    return {"median_us": float(np.median(a) * 1e6), "p99_us": float(np.percentile(a, 99) * 1e6),
            "max_us": float(np.max(a) * 1e6), "count": int(a.size)}


class ArrivalLog:
    """Arrival times (time.perf_counter) of messages by sequence number, in a ring."""

    def __init__(self, size: int = 1 << 14):
        self._size = size
        self._seq = np.full(size, -1, dtype=np.int64)
        self._t = np.zeros(size)

    def put(self, seq: int, t: float) -> None:
        i = seq % self._size
        self._seq[i] = seq
        self._t[i] = t

    def get(self, seq: int):
        if seq < 0:
            return None
        i = seq % self._size
        return float(self._t[i]) if self._seq[i] == seq else None


@dataclass
class LoopStats:
    ticks: int = 0
    slips: int = 0  # stalls longer than max_lag given up (wall schedule)
    slipped_time: float = 0.0  # s of wall time given up
    late_starts: int = 0  # ticks that started more than one tick late
    deadline_ticks: int = 0  # ticks that did not get what they wait for (status
    # schedule: their status; lead schedule: the controller keeping up)
    start_lateness: list = field(default_factory=list)  # s, per tick, after its due time
    advance_time: list = field(default_factory=list)  # s, per tick (AdvanceTo's duration)
    wall_start: float = 0.0
    wall_end: float = 0.0
    sim_start: float = 0.0
    sim_end: float = 0.0
    stopped_by: str = ""

    @property
    def realtime_rate(self):
        wall = self.wall_end - self.wall_start
        return (self.sim_end - self.sim_start) / wall if wall > 0 else None

    def Summary(self) -> dict:
        late = summary_us(self.start_lateness)
        adv = summary_us(self.advance_time)
        return {"ticks": self.ticks, "realtime_rate": self.realtime_rate,
                "wall_time_s": self.wall_end - self.wall_start,
                "sim_time_s": self.sim_end - self.sim_start,
                "late_starts": self.late_starts, "slips": self.slips,
                "slipped_time_s": self.slipped_time, "deadline_ticks": self.deadline_ticks,
                "start_lateness_median_us": late["median_us"],
                "start_lateness_p99_us": late["p99_us"],
                "start_lateness_max_us": late["max_us"],
                "tick_time_median_us": adv["median_us"], "tick_time_p99_us": adv["p99_us"],
                "tick_time_max_us": adv["max_us"], "stopped_by": self.stopped_by}


# What a tick waits for (the second value of a schedule's Due).
NOW = "now"  # nothing: it is due at once
TIME = "time"  # the wall clock only
MESSAGE = "message"  # a message, until the due time


class WallSchedule:
    """Tick j is due at wall0 + (t_j - t_start) / rate."""

    def __init__(self, rate: float = 1.0, max_lag: float = 0.1):
        self.rate = float(rate)
        self.max_lag = float(max_lag)
        self.wall0 = None
        self.t_start = 0.0

    def Start(self, t_start: float, t_first: float) -> None:
        self.t_start = t_start
        self.wall0 = time.perf_counter() - (t_first - t_start) / self.rate

    def WallDue(self, t_j: float) -> float:
        return self.wall0 + (t_j - self.t_start) / self.rate

    def Due(self, j: int, t_j: float):
        """(due wall time, what the tick waits for: NOW, TIME or MESSAGE)."""
        return self.WallDue(t_j), TIME

    def Late(self, begin: float, due: float, t_j: float, stats: LoopStats) -> float:
        """The tick's lateness (s); gives up a stall longer than max_lag."""
        lateness = begin - self.WallDue(t_j)
        if lateness > self.max_lag:
            self.wall0 += lateness
            stats.slips += 1
            stats.slipped_time += lateness
            return 0.0
        return lateness


class LeadSchedule(WallSchedule):
    """See the module docstring. Feed it every command's (utime, arrival)."""

    def __init__(self, rate: float = 1.0, max_lag: float = 0.1, max_lead: float = 0.025,
                 patience: float = 0.020):
        super().__init__(rate, max_lag)
        self.max_lead = float(max_lead)
        self.patience = float(patience)
        self.newest = None
        self.arrival = None

    def OnCommand(self, utime: int, arrival: float) -> None:
        t = utime * 1e-6
        if self.newest is None or t > self.newest:
            self.newest, self.arrival = t, arrival

    def Due(self, j: int, t_j: float):
        due = self.WallDue(t_j)
        if self.max_lead <= 0 or self.newest is None or t_j - self.newest <= self.max_lead:
            return due, TIME
        return max(due, self.arrival + self.patience), MESSAGE


class StatusSchedule:
    """See the module docstring. Feed it every status's (utime, arrival) with OnStatus;
    robot time = utime * 1e-6 - time_offset is the controller's time."""

    def __init__(self, tick: float, rate: float = 1.0, grace: float = 0.005,
                 time_offset: float = 0.0, start_wait: float = 2.0):
        self.tick = float(tick)
        self.rate = float(rate)
        self.grace = float(grace)
        self.start_wait = float(start_wait)
        self.time_offset = float(time_offset)
        self.newest = None  # robot time of the newest status (controller clock)
        self.arrival = None  # its arrival (perf_counter)
        self.started = False  # the robot's clock has advanced once
        self._arrivals = ArrivalLog()  # by the robot's tick index
        self.wall = WallSchedule(rate, max_lag=math.inf)

    def OnStatus(self, utime: int, arrival: float) -> None:
        t = utime * 1e-6 - self.time_offset
        if self.newest is None or t > self.newest + 1e-9:
            self.started = self.newest is not None
            self.newest, self.arrival = t, arrival
            self._arrivals.put(int(math.floor(t / self.tick + 0.5)), arrival)

    def Start(self, t_start: float, t_first: float) -> None:
        self.wall.Start(t_start, t_first)

    def Rebase(self, utime: int, arrival: float) -> None:
        """The robot's clock restarted (its status stamped utime arrived at `arrival`):
        the controller's clock goes on from where it is, at the rate, and the robot's
        new clock is mapped onto it."""
        now = self.newest if self.newest is not None else 0.0
        if self.arrival is not None:
            now += max(arrival - self.arrival, 0.0) * self.rate
        self.time_offset = utime * 1e-6 - now
        self._arrivals = ArrivalLog()
        self.newest, self.arrival = now, arrival
        self._arrivals.put(int(math.floor(now / self.tick + 0.5)), arrival)

    def NeededUtime(self, t_j: float) -> float:
        """The robot's time stamp (us) of the status tick t_j reads (t_j - tick), plus
        half a tick against rounding: the newest status at or before it is the one."""
        return (t_j - 0.5 * self.tick + self.time_offset) * 1e6

    def Due(self, j: int, t_j: float):
        if self.newest is None:
            return self.wall.Due(j, t_j)
        needed = t_j - self.tick
        if self.newest >= needed - 1e-9:
            # Due when the status it needs arrived (the tick's lateness is then how
            # long that status waited: it grows when the controller lags the robot).
            arrived = self._arrivals.get(int(math.floor(needed / self.tick + 0.5)))
            return (self.arrival if arrived is None else arrived), NOW
        wait = self.grace if self.started else self.start_wait
        return self.arrival + (needed - self.newest) / self.rate + wait, MESSAGE

    def Late(self, begin: float, due: float, t_j: float, stats: LoopStats) -> float:
        return begin - due


class PacedLoop:
    """See the module docstring. lcm: what it pumps, anything with
    HandleSubscriptions(timeout_ms) (a DrakeLcm, or a HardwareInterface built with
    status_inbox). before_tick(j, t_j) is called when tick j is due,
    right before it runs (e.g. to deliver the status it reads); on_tick(j, t_j, due,
    wall_begin, wall_end, status) after every tick; return False from it to stop."""

    def __init__(self, simulator, lcm, tick: float, *, schedule=None,
                 publish_offset: float = 1e-6, on_tick=None, before_tick=None,
                 keep_samples: int = 200000):
        if not tick > 0:
            raise ValueError("tick must be > 0")
        self.simulator = simulator
        self.lcm = lcm
        self.tick = float(tick)
        self.schedule = schedule or WallSchedule()
        self.offset = float(publish_offset)
        self.on_tick = on_tick
        self.before_tick = before_tick
        self.keep = keep_samples
        self.stop_requested = False
        self.interrupted = 0  # LCM waits a signal interrupted
        self.stats = LoopStats()

    def Wait(self, j: int, t_j: float):
        """Handles LCM until tick j is due (at least once: what came during the last
        tick); returns (due time, what it was waiting for when it became due)."""
        self._Handle(0)
        while not self.stop_requested:
            due, kind = self.schedule.Due(j, t_j)
            remaining = due - time.perf_counter()
            if kind == NOW or remaining <= 0:
                return due, kind
            if remaining > 0.0012:
                self._Handle(max(1, int((remaining - 0.0002) * 1000)))
            elif kind == MESSAGE:
                self._Handle(1)
            else:
                time.sleep(remaining)
        return time.perf_counter(), NOW

    def _Handle(self, timeout_ms: int) -> None:
        """Handles LCM; a wait that a signal interrupts (EINTR: the stop handlers)
        just ends early."""
        try:
            self.lcm.HandleSubscriptions(timeout_ms)
        except (OSError, RuntimeError):
            self.interrupted += 1

    def Run(self, t_end: float) -> LoopStats:
        sim = self.simulator
        s = self.stats
        t_start = sim.get_context().get_time()
        j = int(math.ceil((t_start - self.offset) / self.tick - 1e-9))
        if j * self.tick + self.offset <= t_start + 1e-12:
            j += 1
        self.schedule.Start(t_start, j * self.tick)
        s.wall_start = time.perf_counter()
        s.sim_start = t_start
        s.stopped_by = "duration"
        while not self.stop_requested:
            t_j = j * self.tick
            if t_j > t_end + 1e-9:
                break
            due, kind = self.Wait(j, t_j)
            if self.stop_requested:
                break
            begin = time.perf_counter()
            if kind == MESSAGE:
                s.deadline_ticks += 1
            lateness = self.schedule.Late(begin, due, t_j, s)
            if lateness > self.tick:
                s.late_starts += 1
            if self.before_tick is not None:
                self.before_tick(j, t_j)
            status = sim.AdvanceTo(t_j + self.offset)
            end = time.perf_counter()
            s.ticks += 1
            if len(s.start_lateness) < self.keep:
                s.start_lateness.append(lateness)
                s.advance_time.append(end - begin)
            if status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition:
                s.stopped_by = "termination: " + status.message()
                break
            if self.on_tick is not None and self.on_tick(j, t_j, due, begin, end,
                                                         status) is False:
                s.stopped_by = "on_tick"
                break
            j += 1
        if self.stop_requested:
            s.stopped_by = "stop requested"
        s.wall_end = time.perf_counter()
        s.sim_end = sim.get_context().get_time()
        return s


def quiet_garbage_collector() -> None:
    """Before a real-time loop: collect once and freeze what exists (the diagram, the
    models, pydrake), so that later full collections do not walk it (they took tens
    of ms: a missed watchdog)."""
    gc.collect()
    gc.freeze()


class StopRequest:
    """SIGINT / SIGTERM set `requested` (and stop the loops attached with Attach) from
    the moment it is created: a process that installs it first ends cleanly at any
    moment of its run (the caller then stops safely)."""

    def __init__(self):
        self.requested = False
        self.signal = None
        self._loops = []
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._Handler)

    def _Handler(self, signum, frame):
        self.requested = True
        self.signal = signum
        for loop in self._loops:
            loop.stop_requested = True

    def Attach(self, loop: "PacedLoop") -> None:
        self._loops.append(loop)
        if self.requested:
            loop.stop_requested = True


def install_stop_handlers(loop: PacedLoop) -> StopRequest:
    """SIGINT / SIGTERM end the loop at the next tick (the caller then stops safely)."""
    stop = StopRequest()
    stop.Attach(loop)
    return stop
