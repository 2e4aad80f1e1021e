"""link-status's counting (LinkStats), fed message bytes and arrival times."""

import numpy as np

from dreamer_drake.hardware.lcmtypes import MODE_DAMP, MODE_RUN
from dreamer_drake.hardware.link_monitor import LinkStats, format_report
from dreamer_drake.hardware.messages import command_from_torques, status_from_bundle


def status(seq, mode=MODE_RUN):
    return status_from_bundle(np.zeros(46), utime=seq * 1000, sequence=seq, mode=mode,
                              last_command_sequence=seq // 5).encode()


def command(seq, status_seq, mode=MODE_RUN):
    return command_from_torques(np.zeros(12), utime=seq * 5000, sequence=seq,
                                status_sequence=status_seq, mode=mode).encode()


def test_rates_latency_drops_and_watchdogs():
    s = LinkStats()
    t = 0.0
    for k in range(1, 1001):  # 1 s: 1 kHz statuses (every 10th lost), 200 Hz commands
        t = k * 1e-3
        if k % 10:
            s.OnStatus(status(k), t)
        if k % 5 == 0:
            s.OnCommand(command(k // 5, k - 1), t + 0.0007)
    r = s.Report(t + 0.001, 1.0)
    assert r["status_missed"] == 99  # the last one lost is not known yet
    assert abs(r["status_rate_hz"] - 900) < 1 and abs(r["command_rate_hz"] - 200) < 1
    # Commands answer status k-1, which arrived 1 ms before k; sent 0.7 ms after k.
    # (Every 10th answered status was lost: those have no arrival.)
    assert abs(r["latency_median_us"] - 1700) < 1
    assert r["link"] == "up" and r["robot_watchdog"] == "ok"
    assert r["controller_watchdog"] == "ok" and r["robot_mode"] == "run"
    # The controller damps while statuses still flow: its watchdog tripped.
    s.OnStatus(status(1001), t + 0.002)
    s.OnCommand(command(201, -1, MODE_DAMP), t + 0.003)
    r = s.Report(t + 0.004, 0.003)
    assert r["controller_watchdog"] == "tripped" and r["command_mode"] == "damp"
    # Commands stop, the robot damps on its own: its watchdog tripped.
    s.OnStatus(status(1100, MODE_DAMP), t + 0.1)
    r = s.Report(t + 0.1005, 0.1)
    assert r["robot_watchdog"] == "tripped" and r["robot_mode"] == "damp"
    # Nothing for 50 ms: the link is down.
    r = s.Report(t + 0.2, 0.1)
    assert r["link"] == "down"
    assert "link down" in format_report(1.0, r)


def test_bad_packets_are_counted_and_change_nothing():
    s = LinkStats()
    for k in range(1, 11):
        s.OnStatus(status(k), k * 1e-3)
        s.OnCommand(command(k, k - 1), k * 1e-3 + 5e-4)
    before = s.Report(0.0106, 0.01)
    good_status, good_command = status(11), command(11, 10)
    bad = [b"", good_status[:12], good_status[:len(good_status) // 2], b"\x00" * 300,
           good_command, good_status + b"\x00",
           status(10 ** 9)]  # a command, trailing bytes, a sequence and stamp far ahead
    # A forged stamp +1000 s, a sequence far ahead with a plausible stamp, one far back.
    forged = [status_from_bundle(np.zeros(46), utime=utime, sequence=seq).encode()
              for utime, seq in ((1000 * 10 ** 6 + 11000, 11), (11000, 10 ** 9))]
    for data in bad + forged + [status(3)]:
        s.OnStatus(data, 0.0107)
    far = command_from_torques(np.zeros(12), utime=11 * 5000, sequence=10 ** 9,
                               status_sequence=10, mode=MODE_RUN).encode()
    for data in (b"\x01" * 40, good_status, far, command(2, 1)):
        s.OnCommand(data, 0.0107)
    r = s.Report(0.0108, 0.0002)
    assert r["status_rejected"] == {"malformed": 4, "bad_fingerprint": 2,
                                    "sequence_jump": 1, "time_jump": 2, "old_sequence": 1}, r
    assert r["command_rejected"] == {"bad_fingerprint": 2, "sequence_jump": 1,
                                     "old_sequence": 1}, r
    assert r["status_total"] == before["status_total"] == 10
    assert r["command_total"] == 10 and r["status_missed"] == 0 and r["command_missed"] == 0
    assert r["robot_mode"] == "run" and r["status_rate_hz"] == 0
    assert "REJECTED status" in format_report(1.0, r)
    s.OnStatus(good_status, 0.011)
    assert s.Report(0.0111, 0.0003)["status_total"] == 11


def test_second_command_source():
    from dreamer_drake.hardware.session import Session
    key = b"0123456789abcdef0123456789abcdef"
    real, intruder = Session(key, session_id=5), Session(key, session_id=6)
    s = LinkStats(real.Verify)

    def signed(session, data_fn, *a):
        from dreamer_drake.hardware.lcmtypes import dreamer_command_t, dreamer_status_t
        data = data_fn(*a)
        cls = dreamer_status_t if data_fn is status else dreamer_command_t
        return session.Sign(cls.decode(data))
    for k in range(1, 101):
        s.OnStatus(signed(real, status, k), k * 1e-3)
        if k % 5 == 0:
            s.OnCommand(signed(real, command, k // 5, k - 1), k * 1e-3 + 5e-4)
    r = s.Report(0.1006, 0.1)
    assert not r["second_source"] and r["command_sessions"] == ["0000000000000005"]
    assert "SECOND SOURCE" not in format_report(0.1, r)
    # A second controller session beside the real one: counted, not in the rates.
    for k in range(101, 201):
        s.OnStatus(signed(real, status, k), k * 1e-3)
        if k % 5 == 0:
            s.OnCommand(signed(real, command, k // 5, k - 1), k * 1e-3 + 5e-4)
            s.OnCommand(signed(intruder, command, k // 5 + 1, k - 1), k * 1e-3 + 6e-4)
    r = s.Report(0.2006, 0.1)
    assert r["second_source"] and r["command_rejected"] == {"foreign_session": 20}
    assert abs(r["command_rate_hz"] - 200) < 1 and r["command_missed"] == 0
    assert "SECOND SOURCE" in format_report(0.2, r)
    # After a second without it: gone. Then one forged command (no key): again.
    t = 1.3
    s.OnCommand(signed(real, command, 300, 199), t)
    assert not s.Report(t, 1.0)["second_source"]
    s.OnCommand(command(301, 199), t + 0.001)
    r = s.Report(t + 0.002, 0.002)
    assert r["second_source"] and r["command_rejected"]["unauthenticated"] == 1
    # The robot's own alarm in its status.
    s2 = LinkStats()
    st = status_from_bundle(np.zeros(46), utime=1000, sequence=1, second_source=True)
    s2.OnStatus(st.encode(), 0.001)
    assert s2.Report(0.002, 0.001)["second_source"]
