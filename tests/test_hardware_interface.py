"""The two ends of the link alone, over memq:// in this process, driven message by
message: HardwareInterface (status decoding, rejections, last good data, watchdog,
commands never NaN) and the robot side's motor server (modes, watchdog: damp within
watchdog_timeout + one plant period, then off; rejected commands not applied)."""

import math

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmInterfaceSystem, LcmSubscriberSystem

from dreamer_drake.hardware.guard import GuardedSerializer
from dreamer_drake.hardware.hardware_interface import (
    HardwareInterface, HardwareInterfaceConfig, StatusDecoder, StatusInbox)
from dreamer_drake.hardware.lcmtypes import (
    MODE_DAMP, MODE_OFF, MODE_RUN, dreamer_command_t, dreamer_status_t)
from dreamer_drake.hardware.messages import STATUS_CHANNEL, command_from_torques, status_from_bundle
from dreamer_drake.hardware.simulated_robot_lcm import CommandDecoder, RobotLinkConfig
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE_SIZE

DT = 1e-3
EPS = 1e-6
N_ACT = len(ACTUATED_JOINTS)


class ControllerSide:
    """HardwareInterface alone; statuses published by hand, commands collected."""

    def __init__(self, **config):
        self.lcm = DrakeLcm("memq://")
        self.config = HardwareInterfaceConfig(**config)
        b = DiagramBuilder()
        # The test pumps LCM itself, between steps (a Python handler called from inside
        # AdvanceTo crashes Drake 1.58).
        self.hw = b.AddSystem(HardwareInterface(self.lcm, self.config, pump_lcm=False))
        self.diagram = b.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.tau = np.arange(N_ACT, dtype=float)
        self.hw_ctx = self.hw.GetMyMutableContextFromRoot(self.context)
        self.hw.GetInputPort("motor_torques").FixValue(self.hw_ctx, self.tau)
        self.commands = []
        self.lcm.Subscribe(self.config.command_channel,
                           lambda data: self.commands.append(dreamer_command_t.decode(data)))
        self.sim = Simulator(self.diagram, self.context)
        self.sim.Initialize()
        self.sim.AdvanceTo(EPS)  # past the tick at 0 (it cannot see messages sent now)
        self.seq = 0

    def publish(self, x, seq=None, edit=None):
        self.seq = self.seq + 1 if seq is None else seq
        msg = status_from_bundle(x, utime=self.seq * 1000, sequence=self.seq)
        if edit is not None:
            edit(msg)
        self.lcm.Publish(self.config.status_channel, msg.encode())
        self.lcm.HandleSubscriptions(0)

    def step(self):
        """To just after the next tick (the status published before it is used), and
        the tick's command handed to self.commands."""
        t = self.context.get_time()
        k = math.floor((t - EPS) / DT + 1e-9) + 1
        self.sim.AdvanceTo(k * DT + EPS)
        self.lcm.HandleSubscriptions(0)

    def bundle(self):
        return self.hw.GetOutputPort("sensor_bundle").Eval(self.hw_ctx).copy()

    def link(self):
        return self.hw.GetLinkStatus(self.context)

    def set_torques(self, tau):
        self.hw.GetInputPort("motor_torques").FixValue(self.hw_ctx, np.asarray(tau, float))


def good(k):
    x = np.full(SENSOR_BUNDLE_SIZE, float(k))
    x[-2:] = 1.0
    return x


def test_status_decoding_rejections_and_last_good():
    c = ControllerSide()
    c.publish(good(1))
    c.step()
    np.testing.assert_array_equal(c.bundle(), good(1))
    assert c.link().state == "ok"

    def nan(msg):
        msg.position[3] = math.nan

    def missing(msg):
        msg.num_joints -= 1
        msg.joint_names = msg.joint_names[1:]
        msg.position = msg.position[1:]
        msg.velocity = msg.velocity[1:]
    c.publish(good(2), edit=nan)
    c.step()
    np.testing.assert_array_equal(c.bundle(), good(1))  # last good kept
    c.publish(good(3), edit=missing)
    c.step()
    np.testing.assert_array_equal(c.bundle(), good(1))
    link = c.link()
    assert link.rejected == {"nonfinite": 1, "missing_name": 1}
    assert link.rejected_total == 2 and link.valid == 1 and link.received == 3
    assert "position[3]" in link.last_reject or "joint" in link.last_reject
    c.publish(good(4))
    c.step()
    np.testing.assert_array_equal(c.bundle(), good(4))
    c.publish(good(7), seq=7)  # 5 and 6 lost
    c.step()
    link = c.link()
    assert link.missed == 2 and link.valid == 3 and link.last_valid_sequence == 7
    assert link.state == "ok" and link.watchdog_trips == 0
    # A repeated message is not new: not counted again.
    c.step()
    assert c.link().received == link.received
    # Commands: RUN with the torques, and the status they were computed from.
    ran = [m for m in c.commands if m.utime > 0]  # at t = 0 no status had come yet
    assert ran and all(m.mode == MODE_RUN for m in ran)
    assert c.commands[0].mode == MODE_DAMP
    np.testing.assert_array_equal(c.commands[-1].torque, c.tau)
    assert c.commands[-1].status_sequence == 7  # the one delivered a tick before


def test_nonfinite_torques_are_never_sent():
    c = ControllerSide()
    for _ in range(3):
        c.publish(good(1))
        c.step()
    bad = np.zeros(N_ACT)
    bad[5] = math.nan
    c.set_torques(bad)
    c.publish(good(1))
    c.step()
    last = c.commands[-1]
    assert last.mode == MODE_DAMP and np.all(np.isfinite(last.torque))
    assert np.all(np.asarray(last.torque) == 0.0)
    assert all(np.all(np.isfinite(m.torque)) for m in c.commands)


def test_watchdog_trips_and_recovers():
    c = ControllerSide(watchdog_timeout=0.020)
    for _ in range(30):
        c.publish(good(1))
        c.step()
    t_last = c.link().last_valid_time
    n_before = len(c.commands)
    for _ in range(40):  # no status for 40 ms
        c.step()
    link = c.link()
    assert link.state == "stale" and link.watchdog_trips == 1
    delay = link.trip_times[0] - t_last
    assert 0.020 < delay <= 0.020 + DT + 1e-9, delay
    trip_us = round(link.trip_times[0] * 1e6)
    after = [m for m in c.commands[n_before:] if m.utime >= trip_us]
    before = [m for m in c.commands[n_before:] if m.utime < trip_us]
    assert after and all(m.mode == MODE_DAMP and not any(m.torque) for m in after)
    assert before and all(m.mode == MODE_RUN for m in before)
    for _ in range(3):
        c.publish(good(2))
        c.step()
    link = c.link()
    assert link.state == "ok" and len(link.recover_times) == 1
    assert c.commands[-1].mode == MODE_RUN


def test_waiting_for_first_status_sends_damp():
    c = ControllerSide()
    for _ in range(5):
        c.step()
    assert c.link().state == "waiting" and c.link().watchdog_trips == 0
    assert c.commands and all(m.mode == MODE_DAMP for m in c.commands)


# The motors' effort limits (N m), from the model.
LIMITS = ControlModel().indices.effort_limits


class RobotSide:
    """The motor server (CommandDecoder) alone, behind the guarded subscriber;
    commands published by hand (or raw bytes), the newest published status sequence
    fixed by the test."""

    def __init__(self, **config):
        self.lcm = DrakeLcm("memq://")
        self.config = RobotLinkConfig(**config)
        b = DiagramBuilder()
        b.AddSystem(LcmInterfaceSystem(self.lcm))
        sub = b.AddSystem(LcmSubscriberSystem(self.config.command_channel,
                                              GuardedSerializer(dreamer_command_t), self.lcm))
        self.dec = b.AddSystem(CommandDecoder(DT, self.config, LIMITS))
        b.Connect(sub.get_output_port(), self.dec.GetInputPort("command"))
        self.diagram = b.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.ctx = self.dec.GetMyMutableContextFromRoot(self.context)
        self.v = np.linspace(1.0, 2.0, N_ACT)
        self.dec.GetInputPort("joint_velocities").FixValue(self.ctx, self.v)
        self.set_published(1000)
        self.sim = Simulator(self.diagram, self.context)
        self.sim.Initialize()
        self.sim.AdvanceTo(EPS)
        self.seq = 0

    def set_published(self, seq):
        self.dec.GetInputPort("published_sequence").FixValue(self.ctx, [float(seq)])

    def command(self, mode=MODE_RUN, tau=None, edit=None, status_sequence=-1):
        self.seq += 1
        tau = np.full(N_ACT, 3.0) if tau is None else tau
        msg = command_from_torques(tau, utime=int(self.context.get_time() * 1e6),
                                   sequence=self.seq, status_sequence=status_sequence,
                                   mode=mode)
        if edit is not None:
            edit(msg)
        self.lcm.Publish(self.config.command_channel, msg.encode())

    def raw(self, data: bytes):
        self.lcm.Publish(self.config.command_channel, data)

    def step(self, n=1):
        for _ in range(n):
            t = self.context.get_time()
            k = math.floor((t - EPS) / DT + 1e-9) + 1
            self.sim.AdvanceTo(k * DT + EPS)

    def torques(self):
        return self.dec.GetOutputPort("motor_torques").Eval(self.ctx).copy()

    def link(self):
        return self.dec.GetOutputPort("robot_link_status").Eval(self.ctx)


def test_motor_server_modes():
    r = RobotSide()
    r.step()
    assert r.link().mode == "waiting"
    np.testing.assert_array_equal(r.torques(), 0.0)
    r.command(MODE_RUN, np.full(N_ACT, 2.0))
    r.step()
    np.testing.assert_array_equal(r.torques(), 2.0)
    r.step(3)  # held between commands
    np.testing.assert_array_equal(r.torques(), 2.0)
    assert r.link().mode == "run"

    def nan(msg):
        msg.torque[0] = math.nan
    r.command(MODE_RUN, edit=nan)
    r.step()
    np.testing.assert_array_equal(r.torques(), 2.0)  # rejected: not applied
    assert r.link().rejected == {"nonfinite": 1}
    r.command(MODE_DAMP)
    r.step()
    np.testing.assert_allclose(r.torques(), -np.asarray(r.config.damping) * r.v)
    assert r.link().mode == "damp"
    r.command(MODE_OFF)
    r.step()
    np.testing.assert_array_equal(r.torques(), 0.0)
    assert r.link().mode == "off"


def test_motor_server_watchdog_damp_then_off():
    r = RobotSide(watchdog_timeout=0.050, damp_duration=0.1)
    for _ in range(10):
        r.command(MODE_RUN)
        r.step()
    t_last = r.link().last_valid_time
    r.step(60)
    link = r.link()
    assert link.mode == "watchdog_damp" and link.watchdog_trips == 1
    t_damp = [tr[0] for tr in link.transitions if tr[2] == "watchdog_damp"][0]
    assert 0.050 < t_damp - t_last <= 0.050 + DT + 1e-9
    np.testing.assert_allclose(r.torques(), -np.asarray(r.config.damping) * r.v)
    r.step(100)
    link = r.link()
    assert link.mode == "watchdog_off"
    np.testing.assert_array_equal(r.torques(), 0.0)
    r.command(MODE_RUN)  # latched off
    r.step(2)
    assert r.link().mode == "watchdog_off"
    np.testing.assert_array_equal(r.torques(), 0.0)


def test_motor_server_resumes_during_damping():
    r = RobotSide(watchdog_timeout=0.010, damp_duration=1.0)
    r.command(MODE_RUN)
    r.step(20)
    assert r.link().mode == "watchdog_damp"
    r.command(MODE_RUN, np.full(N_ACT, -1.0))
    r.step()
    assert r.link().mode == "run"
    np.testing.assert_array_equal(r.torques(), -1.0)
    r2 = RobotSide(watchdog_timeout=0.010, damp_duration=1.0, resume_after_damp=False)
    r2.command(MODE_RUN)
    r2.step(20)
    r2.command(MODE_RUN)
    r2.step()
    assert r2.link().mode == "watchdog_damp"


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match="watchdog_timeout"):
        HardwareInterfaceConfig(watchdog_timeout=0.0).Validate()
    with pytest.raises(ValueError, match="damping"):
        RobotLinkConfig(damping=[1.0]).Validate()


class InboxSide:
    """StatusInbox -> StatusDecoder, on one lcm.LCM memq:// instance (the test
    publishes on it: a memq queue is private to its instance)."""

    def __init__(self, capacity=1000):
        import lcm
        self.lc = lcm.LCM("memq://")
        self.now = 0.0  # the inbox's clock (s): a status arrives at its own stamp
        b = DiagramBuilder()
        config = HardwareInterfaceConfig()
        self.inbox = b.AddSystem(StatusInbox(self.lc, STATUS_CHANNEL, capacity=capacity,
                                             order=config.StatusOrderLimits(),
                                             clock=lambda: self.now))
        self.decoder = b.AddSystem(StatusDecoder(config, order_checks=False))
        b.Connect(self.inbox.get_output_port(), self.decoder.GetInputPort("status"))
        self.diagram = b.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.sim = Simulator(self.diagram, self.context)
        self.sim.Initialize()
        self.sim.AdvanceTo(EPS)

    def publish(self, k, data=None, utime=None):
        if data is None:
            utime = k * 1000 if utime is None else utime
            data = status_from_bundle(good(k), utime=utime, sequence=k).encode()
            self.now = max(self.now, k * 1e-3)
        self.lc.publish(STATUS_CHANNEL, data)
        self.inbox.Pump()  # arrives now

    def tick(self, utime_max):
        """Delivers, then runs the decoder's next tick; returns (delivered, bundle)."""
        ctx = self.inbox.GetMyMutableContextFromRoot(self.context)
        delivered = self.inbox.DeliverUpTo(ctx, utime_max)
        t = self.context.get_time()
        self.sim.AdvanceTo((math.floor((t - EPS) / DT + 1e-9) + 1) * DT + EPS)
        dctx = self.decoder.GetMyContextFromRoot(self.context)
        return delivered, self.decoder.GetOutputPort("sensor_bundle").Eval(dctx)[0]

    def link(self):
        return self.decoder.GetOutputPort("link_status").Eval(
            self.decoder.GetMyContextFromRoot(self.context))


def test_status_inbox_delivers_a_burst_in_order():
    # Nine statuses arrive during one long controller tick. The HardwareInterface's
    # default subscriber (LcmSubscriberSystem) holds the newest message: it sees 1,
    # then 10 (8 missed) ...
    side = ControllerSide()
    for k in range(1, 11):
        msg = status_from_bundle(good(k), utime=k * 1000, sequence=k)
        side.lcm.Publish(side.config.status_channel, msg.encode())
        if k == 1:
            side.lcm.HandleSubscriptions(0)
            side.step()
    side.lcm.HandleSubscriptions(0)
    side.step()
    assert side.bundle()[0] == 10.0 and side.link().missed == 8
    # ... the inbox keeps all ten and each tick reads the one its time stamp asks for.
    inbox = InboxSide()
    for k in range(1, 11):
        inbox.publish(k)
    seen = [inbox.tick(k * 1000 + 500) for k in range(1, 11)]
    assert seen == [(True, float(k)) for k in range(1, 11)]
    link = inbox.link()
    assert link.received == 10 and link.valid == 10 and link.missed == 0
    assert inbox.inbox.queued() == 0


def test_status_inbox_late_duplicate_and_undecodable():
    side = InboxSide()
    side.publish(1)
    side.publish(2)
    assert side.tick(1500) == (True, 1.0)  # 2 stays queued
    assert side.inbox.queued() == 1
    assert side.tick(2500) == (True, 2.0)
    # Status 3 is late: the tick goes ahead without it (nothing new is delivered, the
    # decoder keeps the last good bundle); when 3 and 4 come, the tick asking for 4
    # reads 4 and 3 is superseded (a sequence gap: one missed).
    assert side.tick(3500) == (False, 2.0)
    side.publish(3)
    side.publish(4)
    assert side.tick(4500) == (True, 4.0)
    assert side.link().missed == 1
    # A copy of an old status (time stamp not newer) is never delivered again.
    side.publish(2)
    assert side.tick(math.inf) == (False, 4.0)
    # Bytes too short for a time stamp, or that do not decode, are counted and dropped.
    side.publish(None, data=b"\x00\x01")
    side.publish(None, data=b"\x00" * 8 + (5000).to_bytes(8, "big") + b"\xff" * 8)
    assert side.tick(math.inf)[0] is False
    assert side.inbox.undecodable == 2
    side.publish(5)
    assert side.tick(math.inf) == (True, 5.0)


def test_status_inbox_lag_bound():
    side = InboxSide()
    for k in range(1, 61):
        side.publish(k)
    ctx = side.inbox.GetMyMutableContextFromRoot(side.context)
    # Asked for status 1 with 60 queued and a 50 ms bound: status 10 (60 - 50).
    assert side.inbox.DeliverUpTo(ctx, 1500, max_lag_us=50000)
    assert side.inbox.get_output_port().Eval(
        side.inbox.GetMyContextFromRoot(side.context)).sequence == 10
    assert side.inbox.queued() == 50
    # Without the bound the tick would have read 1: 1..9 were passed over for it.
    assert side.inbox.lag_skips == 9
    # Within the bound nothing counts: 11 and 12 queued, the tick asks for 12.
    assert side.inbox.DeliverUpTo(ctx, 12500, max_lag_us=50000)
    assert side.inbox.lag_skips == 9


def test_status_inbox_capacity_drops_the_oldest():
    side = InboxSide(capacity=3)
    for k in range(1, 6):
        side.publish(k)
    assert side.tick(1500) == (False, 0.0)  # 1 and 2 were dropped
    assert side.tick(3500) == (True, 3.0)
    assert side.inbox.queued() == 2


def test_status_inbox_refuses_bad_setup():
    with pytest.raises(ValueError, match="memq"):
        StatusInbox("memq://", STATUS_CHANNEL)
    with pytest.raises(ValueError, match="capacity"):
        StatusInbox("udpm://239.255.76.67:7667?ttl=0", STATUS_CHANNEL, capacity=0)
    with pytest.raises(ValueError, match="pump_lcm=False"):
        HardwareInterface(DrakeLcm("memq://"), status_inbox=True)


def test_motor_server_rejects_malformed_packets():
    """Each malformed form is rejected and counted by reason; nothing raises out of
    the subscriber and the last valid command stays applied."""
    r = RobotSide()
    r.command(MODE_RUN, np.full(N_ACT, 2.0))
    r.step()
    good = command_from_torques(np.full(N_ACT, 1.0), utime=2000, sequence=99,
                                status_sequence=-1, mode=MODE_RUN).encode()
    # A count of 13 over the 12 names and torques of a good command.
    counted = bytearray(good)
    counted[33:37] = (13).to_bytes(4, "big")
    forms = {
        "wrong fingerprint": (b"\x00" * 8 + good[8:], "bad_fingerprint"),
        "a status": (status_from_bundle(np.zeros(SENSOR_BUNDLE_SIZE), utime=1,
                                        sequence=1).encode(), "bad_fingerprint"),
        "half length": (good[:len(good) // 2], "malformed"),
        "12 bytes": (good[:12], "malformed"),
        "300 random bytes": (np.random.default_rng(0).bytes(300), "bad_fingerprint"),
        "count 13": (bytes(counted), "malformed"),
        "trailing bytes": (good + b"\x01\x02", "malformed"),
        "empty": (b"", "malformed"),
    }
    expected = {}
    for name, (data, reason) in forms.items():
        r.raw(data)
        r.step()
        expected[reason] = expected.get(reason, 0) + 1
        link = r.link()
        assert link.rejected == expected, name
        assert link.mode == "run", name
        np.testing.assert_array_equal(r.torques(), 2.0)
    assert link.valid == 1 and link.received == 1 + len(forms)
    assert link.last_reject.startswith("malformed: 0 bytes")  # the empty one, named


def test_motor_server_enforces_limits_and_order():
    r = RobotSide()
    r.set_published(10)
    r.command(MODE_RUN, np.full(N_ACT, 1.0), status_sequence=9)
    r.step()
    np.testing.assert_array_equal(r.torques(), 1.0)
    cases = []

    def over(k, factor):
        tau = np.full(N_ACT, 1.0)
        tau[k] = factor * LIMITS[k]
        return tau
    # Each motor over its own limit (the model's effort limits), in either direction.
    for k in range(N_ACT):
        cases.append(("over_limit", dict(tau=over(k, -1.01 if k % 2 else 1.01))))
    cases.append(("over_limit", dict(tau=np.full(N_ACT, 1e6), mode=MODE_DAMP)))
    cases.append(("unknown_status", dict(status_sequence=11)))  # never published
    cases.append(("unknown_status", dict(status_sequence=-100000)))
    cases.append(("unknown_status", dict(status_sequence=int(1e9))))
    cases.append(("stale_status", dict(status_sequence=399)))  # 101 ms old at 500
    for reason, kw in cases:
        r.set_published(500 if reason == "stale_status" else 10)
        r.command(**kw)
        r.step()
        assert r.link().rejected.get(reason), (reason, kw)
        np.testing.assert_array_equal(r.torques(), 1.0)
    # At the limit exactly: accepted.
    r.set_published(500)
    r.command(MODE_RUN, LIMITS.copy(), status_sequence=450)
    r.step()
    np.testing.assert_array_equal(r.torques(), LIMITS)
    # Sequences: an older one, one far back, one far ahead; then the next one is fine.
    # (A repeat of the newest one is the message the subscriber holds: not new.)
    for seq, reason in ((r.seq - 1, "old_sequence"), (-1000000, "old_sequence"),
                        (r.seq + 10 ** 6, "sequence_jump")):
        def edit(msg, seq=seq):
            msg.sequence = seq
        before = r.link().rejected.get(reason, 0)
        r.seq -= 1
        # Torques within every limit: only the sequence is wrong.
        r.command(MODE_RUN, 0.25 * LIMITS, status_sequence=450, edit=edit)
        r.step()
        assert r.link().rejected.get(reason, 0) == before + 1, reason
        np.testing.assert_array_equal(r.torques(), LIMITS)
    r.command(MODE_RUN, np.full(N_ACT, 0.5), status_sequence=499)
    r.step()
    np.testing.assert_array_equal(r.torques(), 0.5)
    link = r.link()
    assert link.valid == 3 and link.rejected_total == len(cases) + 3
    assert link.mode == "run"


def test_motor_server_stamps_ahead_are_rejected():
    r = RobotSide()
    r.command(MODE_RUN, np.full(N_ACT, 1.0))
    r.step()

    def ahead(msg):
        msg.utime += 1000 * 1000000
    r.command(MODE_RUN, np.full(N_ACT, 2.0), edit=ahead)
    r.step()
    assert r.link().rejected == {"time_jump": 1}
    np.testing.assert_array_equal(r.torques(), 1.0)
    r.command(MODE_RUN, np.full(N_ACT, 3.0))
    r.step()
    np.testing.assert_array_equal(r.torques(), 3.0)


def _raw_status_forms():
    good_status = status_from_bundle(good(1), utime=5000, sequence=5).encode()
    counted = bytearray(good_status)
    counted[24:28] = (14).to_bytes(4, "big")  # num_joints 14 over 13 names
    return {
        "wrong fingerprint": (b"\xff" * 8 + good_status[8:], "bad_fingerprint"),
        "a command": (command_from_torques(np.zeros(N_ACT), utime=1, sequence=1,
                                           status_sequence=-1, mode=MODE_RUN).encode(),
                      "bad_fingerprint"),
        "half length": (good_status[:len(good_status) // 2], "malformed"),
        "12 bytes": (good_status[:12], "malformed"),
        "300 random bytes": (np.random.default_rng(1).bytes(300), "bad_fingerprint"),
        "count 14": (bytes(counted), "malformed"),
        "trailing bytes": (good_status + b"\x00", "malformed"),
    }


def test_status_malformed_packets_are_rejections():
    c = ControllerSide()
    c.publish(good(1))
    c.step()
    expected = {}
    for name, (data, reason) in _raw_status_forms().items():
        c.lcm.Publish(c.config.status_channel, data)
        c.lcm.HandleSubscriptions(0)
        c.step()
        expected[reason] = expected.get(reason, 0) + 1
        assert c.link().rejected == expected, name
        np.testing.assert_array_equal(c.bundle(), good(1))
    c.publish(good(2))
    c.step()
    np.testing.assert_array_equal(c.bundle(), good(2))
    link = c.link()
    assert link.state == "ok" and link.valid == 2 and link.missed == 0


def test_forged_statuses_cannot_move_the_decoder():
    c = ControllerSide()
    for _ in range(5):
        c.publish(good(c.seq + 1))
        c.step()
    forged = (("time_jump", dict(utime=1000 * 1000000)),  # stamped +1000 s
              ("sequence_jump", dict(sequence=10 ** 9)),
              ("time_backwards", dict(utime=-1000 * 1000000)))
    for reason, fields in forged:
        def edit(msg, fields=fields):
            msg.sequence = c.seq + 1
            for k, v in fields.items():
                setattr(msg, k, v)
        c.publish(good(99), seq=c.seq, edit=edit)
        c.step()
        assert c.link().rejected.get(reason) == 1, reason
        np.testing.assert_array_equal(c.bundle(), good(5))
    for _ in range(3):
        c.publish(good(c.seq + 1))
        c.step()
        np.testing.assert_array_equal(c.bundle(), good(c.seq))
    link = c.link()
    assert link.valid == 8 and link.state == "ok" and link.missed == 0
    assert link.last_valid_utime == 8000


def test_robot_restart_is_recognised():
    c = ControllerSide(watchdog_timeout=0.003)
    for _ in range(20):
        c.publish(good(c.seq + 1))
        c.step()
    # The robot restarts: sequence and stamps from the beginning again.
    restart_t = c.context.get_time()
    seen = []
    for k in range(1, 9):
        c.publish(good(100 + k), seq=k, edit=lambda m, k=k: setattr(m, "utime", k * 1000))
        c.step()
        link = c.link()
        seen.append((link.state, link.restarts))
    # Rejected (old_sequence) until the fifth status of the new stream, damping
    # meanwhile (the watchdog, 3 ms here); then the new stream is the stream.
    assert link.rejected == {"old_sequence": 4}
    assert [r for _, r in seen] == [0, 0, 0, 0, 1, 1, 1, 1]
    assert "stale" in [s for s, _ in seen[:4]] and seen[-1][0] == "ok"
    assert link.restart_times[0] - restart_t <= 5 * DT + 1e-9
    np.testing.assert_array_equal(c.bundle(), good(108))
    assert any(m.mode == MODE_DAMP for m in c.commands[-8:])
    assert c.commands[-1].mode == MODE_RUN


def test_status_inbox_checks_on_arrival():
    side = InboxSide()
    arrived = []
    restarts = []
    side.inbox.AddObserver(arrived.append)
    side.inbox.AddRestartHandler(lambda seq, utime: restarts.append((seq, utime)))
    side.publish(1)
    side.publish(2)
    # 100 statuses stamped +1000 s: none queued, none seen by the schedule's observer.
    for k in range(3, 103):
        side.publish(k, utime=k * 1000 + 1000 * 1000000)
    for data, _ in _raw_status_forms().values():
        side.publish(None, data=data)
    assert side.inbox.queued() == 2 and len(arrived) == 2
    assert side.inbox.rejected == {"time_jump": 100, "bad_fingerprint": 3, "malformed": 4}
    assert side.tick(1500) == (True, 1.0)
    assert side.tick(2500) == (True, 2.0)
    side.publish(103)  # the next valid status is not blocked
    assert side.tick(103500) == (True, 103.0)
    # A restart: the new stream is delivered from its fifth status on.
    side.now += 0.001
    for k in range(1, 8):
        side.now += 0.001
        side.lc.publish(STATUS_CHANNEL, status_from_bundle(
            good(200 + k), utime=k * 1000, sequence=k).encode())
        side.inbox.Pump()
    assert restarts == [(5, 5000)] and side.inbox.restarts == 1
    assert side.inbox.rejected["old_sequence"] == 4
    assert side.tick(7500) == (True, 207.0)
