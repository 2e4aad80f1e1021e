"""The link's session and authentication (hardware/session.py), in this process:
the key's sources, signing and verifying, and both receivers' session binding (the
motor server behind its guarded subscriber, the controller's inbox) with the second
source alarm."""


import numpy as np
import pytest

from dreamer_drake.hardware.guard import GuardedSerializer
from dreamer_drake.hardware.hardware_interface import (
    HardwareInterfaceConfig, StatusDecoder, StatusInbox)
from dreamer_drake.hardware.lcmtypes import MODE_RUN, dreamer_command_t, dreamer_status_t
from dreamer_drake.hardware.messages import (
    STATUS_CHANNEL, command_from_torques, status_from_bundle)
from dreamer_drake.hardware.session import (
    KEY_ENV, KEY_FILE_ENV, SECOND_SOURCE_HOLD, Session, load_key, session_of)
from dreamer_drake.hardware.simulated_robot_lcm import CommandDecoder, RobotLinkConfig

from test_hardware_interface import DT, EPS, LIMITS, N_ACT, RobotSide, good

KEY = b"0123456789abcdef0123456789abcdef"


def test_key_sources(tmp_path):
    assert load_key(None, environ={}) is None
    f = tmp_path / "key"
    f.write_bytes(KEY + b"\n")
    assert load_key(str(f), environ={}) == KEY
    assert load_key(None, environ={KEY_FILE_ENV: str(f), KEY_ENV: "other-key-0123456"}) == KEY
    assert load_key(None, environ={KEY_ENV: " " + KEY.decode() + " "}) == KEY
    with pytest.raises(ValueError, match="at least 16 needed"):
        load_key(None, environ={KEY_ENV: "short"})
    with pytest.raises(ValueError, match="link key file .*missing"):
        load_key(str(tmp_path / "missing"), environ={})


def test_sign_and_verify():
    me, other = Session(KEY), Session(b"another key, 16+ bytes")
    msg = command_from_torques(np.ones(N_ACT), utime=5, sequence=6, status_sequence=-1,
                               mode=MODE_RUN)
    data = me.Sign(msg)
    assert session_of(data) == me.id and dreamer_command_t.decode(data).session == me.id
    assert me.Verify(data) is None
    assert Session(KEY, session_id=7).Verify(data) is None  # same key, any session
    assert other.Verify(data).reason == "unauthenticated"
    for k in (0, 20, len(data) - 41, len(data) - 1):  # any byte changed
        bad = bytearray(data)
        bad[k] ^= 1
        assert me.Verify(bytes(bad)).reason == "unauthenticated", k
    assert me.Verify(data[:10]).reason == "unauthenticated"
    keyless = Session(None)
    plain = keyless.Sign(msg)
    assert plain[-32:] == bytes(32) and keyless.Verify(plain) is None
    assert me.Verify(plain).reason == "unauthenticated"
    st = status_from_bundle(good(1), utime=1000, sequence=1)
    sdata = me.Sign(st)
    assert me.Verify(sdata) is None and dreamer_status_t.decode(sdata).session == me.id
    assert "NOT authenticated" in keyless.Describe() and "HMAC" in me.Describe()


class SessionRobot(RobotSide):
    """RobotSide whose subscriber checks a key."""

    def __init__(self, key=KEY, **config):
        from pydrake.lcm import DrakeLcm
        from pydrake.systems.analysis import Simulator
        from pydrake.systems.framework import DiagramBuilder
        from pydrake.systems.lcm import LcmInterfaceSystem, LcmSubscriberSystem
        self.session = Session(key)
        self.lcm = DrakeLcm("memq://")
        self.config = RobotLinkConfig(**config)
        b = DiagramBuilder()
        b.AddSystem(LcmInterfaceSystem(self.lcm))
        sub = b.AddSystem(LcmSubscriberSystem(
            self.config.command_channel,
            GuardedSerializer(dreamer_command_t, self.session.Verify), self.lcm))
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

    def send(self, session, tau=3.0, seq=None, key=KEY):
        """A command of `session` signed with `key` (None: unsigned)."""
        self.seq = self.seq + 1 if seq is None else seq
        msg = command_from_torques(np.full(N_ACT, tau),
                                   utime=int(self.context.get_time() * 1e6),
                                   sequence=self.seq, status_sequence=-1, mode=MODE_RUN)
        self.raw(Session(key, session_id=session).Sign(msg))


def test_motor_server_binds_one_session_and_raises_the_alarm():
    r = SessionRobot()
    real, intruder = 11, 22
    r.send(real, 3.0)
    r.step()
    assert r.link().bound_session == real and r.link().mode == "run"
    # A second controller session, correctly signed (a second controller started by
    # mistake): rejected while the real one is alive, the alarm raised.
    for k in range(20):
        r.send(intruder, 5.0, seq=r.seq + 1)
        r.step()
        r.send(real, 3.0)
        r.step()
    link = r.link()
    assert link.rejected == {"foreign_session": 20} and link.second_source
    np.testing.assert_array_equal(r.torques(), np.full(N_ACT, 3.0))
    # Forged commands (no key, a wrong key), the next sequence number first: rejected
    # before anything else, the real controller's command after them applied.
    r.send(real, 9.0, seq=r.seq + 1, key=None)
    r.step()
    r.send(real, 9.0, seq=r.seq, key=b"not the key, but long enough")
    r.step()
    r.send(real, 3.0, seq=r.seq)
    r.step()
    link = r.link()
    assert link.rejected == {"foreign_session": 20, "unauthenticated": 2}
    assert link.valid == 22 and link.last_valid_sequence == r.seq
    np.testing.assert_array_equal(r.torques(), np.full(N_ACT, 3.0))
    # The alarm holds for a second after the last foreign command, then clears.
    t_last = r.context.get_time()
    while r.context.get_time() < t_last + SECOND_SOURCE_HOLD - 0.01:
        r.send(real, 3.0)
        r.step(5)
    assert r.link().second_source
    r.step(20)
    r.send(real, 3.0)
    r.step()
    assert not r.link().second_source and r.link().mode == "run"
    # The real controller goes silent for longer than the watchdog: a new session may
    # bind (a restarted controller), its sequence starting afresh.
    r.step(60)
    assert r.link().mode == "watchdog_damp"
    r.seq = 0
    r.send(intruder, 2.0)
    r.step()
    link = r.link()
    assert link.bound_session == intruder and link.rebinds == 1 and link.mode == "run"
    np.testing.assert_array_equal(r.torques(), np.full(N_ACT, 2.0))


class SessionInbox:
    """StatusInbox -> StatusDecoder with a key and the session binding."""

    def __init__(self):
        import lcm
        from pydrake.systems.analysis import Simulator
        from pydrake.systems.framework import DiagramBuilder
        self.lc = lcm.LCM("memq://")
        self.now = 0.0
        config = HardwareInterfaceConfig()
        b = DiagramBuilder()
        self.inbox = b.AddSystem(StatusInbox(
            self.lc, STATUS_CHANNEL, order=config.StatusOrderLimits(),
            check=Session(KEY).Verify, clock=lambda: self.now,
            rebind_after=config.watchdog_timeout))
        self.decoder = b.AddSystem(StatusDecoder(config, order_checks=False))
        b.Connect(self.inbox.get_output_port(), self.decoder.GetInputPort("status"))
        self.restarts = []
        self.inbox.AddRestartHandler(lambda seq, utime: self.restarts.append(seq))
        self.diagram = b.Build()
        self.sim = Simulator(self.diagram, self.diagram.CreateDefaultContext())
        self.sim.Initialize()

    def publish(self, session, k, key=KEY, second_source=False):
        msg = status_from_bundle(good(k), utime=k * 1000, sequence=k,
                                 second_source=second_source)
        self.lc.publish(STATUS_CHANNEL, Session(key, session_id=session).Sign(msg))
        self.inbox.Pump()


def test_controller_inbox_binds_the_robot_session():
    s = SessionInbox()
    for k in range(1, 4):
        s.now = k * 1e-3
        s.publish(100, k)
    assert not s.inbox.SecondSource()
    s.publish(200, 4)  # another robot session while this one is alive
    s.publish(100, 4, key=None)  # unsigned
    assert s.inbox.rejected == {"foreign_session": 1, "unauthenticated": 1}
    assert s.inbox.queued() == 3 and s.inbox.SecondSource()
    s.now += SECOND_SOURCE_HOLD + 0.01
    assert not s.inbox.SecondSource()
    # The robot reports a second command source in its status: the alarm again.
    s.publish(100, 5 + int(1000 * SECOND_SOURCE_HOLD), second_source=True)
    assert s.inbox.queued() == 4 and s.inbox.SecondSource()
    # The bound robot silent for the watchdog time, then a new session: a restart,
    # re-synchronised at its first status.
    s.now += 0.021
    s.publish(300, 1)
    assert s.restarts == [1] and s.inbox.restarts == 1 and s.inbox.queued() == 1
