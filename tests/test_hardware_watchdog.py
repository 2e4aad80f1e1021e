"""The controller's wall-clock watchdog and command gate (hardware/watchdog.py), in
this process: statuses fed to the watchdog by hand, commands collected from the gate.

  - the gate numbers every command it publishes, whoever publishes it, and never lets
    RUN or a non-finite torque out while tripped;
  - the trip comes at the watchdog time after the last valid status while the
    controller's process is busy in one long stretch of Python (a tick that runs
    long): the bound (watchdog + one command period) is met by the watchdog's own
    process;
  - invalid statuses (bytes, content, order) do not feed the watchdog.
"""

import math
import multiprocessing
import threading
import time

import numpy as np
import pytest

from dreamer_drake.hardware.lcmtypes import MODE_DAMP, MODE_RUN, dreamer_command_t
from dreamer_drake.hardware.messages import command_from_torques, status_from_bundle
from dreamer_drake.hardware.order import OrderLimits
from dreamer_drake.hardware.watchdog import CommandGate, StatusValidator, WallWatchdog
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE, SENSOR_BUNDLE_SIZE

TIMEOUT = 0.020
PERIOD = 0.005


def _status(seq, utime):
    x = np.zeros(SENSOR_BUNDLE_SIZE)
    x[SENSOR_BUNDLE.accelerometer] = (0, 0, 9.81)
    return status_from_bundle(x, utime=utime, sequence=seq).encode()


def _run_command(tau=1.0):
    return command_from_torques(np.full(len(ACTUATED_JOINTS), tau), utime=5000, sequence=77,
                                status_sequence=3, mode=MODE_RUN)


class Wire:
    def __init__(self):
        self.lock = threading.Lock()
        self.sent = []  # (time, message)

    def __call__(self, data):
        with self.lock:
            self.sent.append((time.perf_counter(), dreamer_command_t.decode(data)))


def test_gate_numbers_commands_and_blocks_run_while_tripped():
    wire = Wire()
    t = [0.0]
    gate = CommandGate(TIMEOUT, PERIOD, publish=wire, clock=lambda: t[0])
    gate.Publish(_run_command())
    assert gate.Check(0.0) == pytest.approx(PERIOD)  # not armed before a valid status
    gate.OnValidStatus(0.0)
    t[0] = 0.001
    gate.Publish(_run_command())
    assert gate.Check(0.019) == pytest.approx(TIMEOUT)
    gate.Check(0.0201)  # trips: DAMP now
    t[0] = 0.021
    gate.Publish(_run_command())  # a tick's RUN while tripped: DAMP
    gate.Check(0.022)  # a command went out 1 ms ago: nothing
    gate.Check(0.0265)  # none for a period: DAMP again
    gate.OnValidStatus(0.030)
    t[0] = 0.031
    gate.Publish(_run_command())
    nan = _run_command()
    nan.torque = [math.nan] * len(ACTUATED_JOINTS)
    gate.Publish(nan)
    gate.Damp()
    msgs = [m for _, m in wire.sent]
    assert [m.sequence for m in msgs] == list(range(1, len(msgs) + 1))
    assert [m.mode for m in msgs] == [MODE_RUN, MODE_RUN, MODE_DAMP, MODE_DAMP, MODE_DAMP,
                                      MODE_RUN, MODE_DAMP, MODE_DAMP]
    for m in msgs:
        assert np.all(np.isfinite(m.torque))
        if m.mode == MODE_DAMP:
            assert m.status_sequence == -1 and not np.any(m.torque)
    assert [m.utime for m in msgs] == sorted(m.utime for m in msgs)
    assert gate.trips == 1 and gate.blocked == 1
    assert gate.trip_delays == [pytest.approx(0.0201)]
    assert gate.recover_delays == [pytest.approx(0.030 - 0.0201)]


def test_validator_rejects_what_the_inbox_rejects():
    v = StatusValidator(OrderLimits(period=0.001))
    assert v.Check(_status(1, 1000), 0.0)[1] is None
    good = _status(2, 2000)
    cases = {"bad_fingerprint": b"\xff" * 8 + good[8:], "malformed": good[:40],
             "old_sequence": _status(2, 2000)}
    x = np.zeros(SENSOR_BUNDLE_SIZE)
    x[0] = math.nan
    cases["nonfinite"] = status_from_bundle(x, utime=2000, sequence=2).encode()
    cases["time_jump"] = _status(3, 10 ** 9)
    for reason, data in cases.items():
        if reason == "old_sequence":
            assert v.Check(data, 0.002)[1] is None  # accepted once
        msg, err, _ = v.Check(data, 0.002)
        assert msg is None and err.reason == reason, (reason, err)


def _burn_python(seconds):
    t_end = time.perf_counter() + seconds
    n = 0
    while time.perf_counter() < t_end:
        n += sum(k * k for k in range(200))
    return n


class PipeLcm:
    """subscribe / handle_timeout over the reading end of a pipe that this test writes
    statuses into (the watchdog's LCM, without a network; picklable, for the watchdog
    process)."""

    def __init__(self, conn):
        self.conn = conn
        self.handler = None

    def __call__(self, url):
        return self

    def subscribe(self, channel, handler):
        self.handler = handler

    def handle_timeout(self, ms):
        if not self.conn.poll(ms / 1000):
            return 0
        self.handler("X", self.conn.recv_bytes())
        return 1


class FileWire:
    """The gate's publish: one line (time published, mode, sequence) per command."""

    def __init__(self, path):
        self.path = str(path)

    def __call__(self, data):
        m = dreamer_command_t.decode(data)
        with open(self.path, "a") as f:
            f.write(f"{time.perf_counter()!r} {m.mode} {m.sequence}\n")


def test_trip_is_on_time_while_the_controller_is_busy(tmp_path):
    """Valid statuses at 1 kHz into the watchdog process's LCM, then none, while this
    process is in one 120 ms stretch of Python (a tick far longer than the watchdog,
    holding its interpreter), five times over: each time the DAMP goes out within
    the watchdog plus one command period of the last valid status, and RUN is held
    back until the statuses return."""
    ctx = multiprocessing.get_context("spawn")
    reader, writer = ctx.Pipe(duplex=False)
    wire = tmp_path / "wire.txt"
    gate = CommandGate(TIMEOUT, PERIOD, publish=FileWire(wire))
    dog = WallWatchdog(gate, StatusValidator(OrderLimits(period=0.001)), "test", "X",
                       make_lcm=PipeLcm(reader))
    dog.Start()
    seq, t0, last, silences = 0, time.perf_counter(), [], []
    try:
        repeats = 0
        while dog.valid == 0 and time.perf_counter() - t0 < 30:  # its start-up
            writer.send_bytes(_status(1, 0))  # (repeats: rejected as old)
            repeats += 1
            time.sleep(0.002)
        seq, t0 = 1, time.perf_counter()
        while time.perf_counter() < t0 + 1.2:  # a second of the robot's clock rate
            seq += 1
            writer.send_bytes(_status(seq, int((time.perf_counter() - t0) * 1e6)))
            time.sleep(0.001)
        for trial in range(5):
            t_flow = time.perf_counter() + 0.05
            while time.perf_counter() < t_flow:
                seq += 1
                now = time.perf_counter()
                writer.send_bytes(_status(seq, int((now - t0) * 1e6)))
                time.sleep(0.001)
            assert not gate.tripped, (trial, dog.rejected, dog.valid)
            gate.Publish(_run_command())  # a tick's RUN while statuses flow: RUN
            last.append(now)
            _burn_python(0.12)  # the statuses stop; this process is busy
            silences.append(time.perf_counter())
            gate.Publish(_run_command())  # still none: held back
        # A robot whose clock runs at half this machine's (a rehearsal on a slow
        # machine): the watchdog follows its clock, 20 ms of it = 40 ms of wall time.
        u = int((time.perf_counter() - t0) * 1e6)
        t_half = time.perf_counter()
        while time.perf_counter() < t_half + 1.2:
            seq += 1
            now = time.perf_counter()
            writer.send_bytes(_status(seq, u + int((now - t_half) * 0.5e6)))
            time.sleep(0.001)
        t_half_last = now
        _burn_python(0.12)
    finally:
        dog.Stop()
    assert not dog.failure and dog.rejected == {"old_sequence": repeats - 1}
    sent = []
    for line in wire.read_text().splitlines():
        t, mode, seq = line.split()
        sent.append((float(t), int(mode), int(seq)))
    assert [q for _, _, q in sent] == list(range(1, len(sent) + 1))
    delays = []
    for t_last, t_silent in zip(last, silences):
        window = [(t, mode) for t, mode, _ in sent if t_last < t <= t_silent + 0.001]
        damp = [t for t, mode in window if mode == MODE_DAMP]
        assert damp, "no DAMP"
        delays.append(damp[0] - t_last)
        assert window[-1][1] == MODE_DAMP  # the RUN asked for while tripped
    half = [t for t, mode, _ in sent if t > t_half_last and mode == MODE_DAMP]
    assert half, "no DAMP at half rate"
    half_delay = half[0] - t_half_last
    print(f"\nrobot clock at half rate: DAMP {1e3 * half_delay:.1f} ms after its last status "
          f"(40 ms of wall time = 20 ms of its clock)")
    assert 2 * TIMEOUT <= half_delay <= 2 * (TIMEOUT + PERIOD)
    print(f"last valid status -> DAMP published, this process busy: "
          f"{', '.join(f'{1e3 * d:.1f}' for d in delays)} ms (bound "
          f"{1e3 * (TIMEOUT + PERIOD):g} ms); {gate.trips} trips")
    assert max(delays) <= TIMEOUT + PERIOD
    assert min(delays) >= TIMEOUT
    assert gate.trips == 6 and gate.blocked == 5
