"""A hostile robot for tests and rehearsals: plays the robot's side of the link against
`dreamer-drake controller` and throws faults at it, then reports what came back. With
`--play controller` it is a hostile second controller against `dreamer-drake
robot-sim` instead (controller_main), and with `--probe` a listener that measures the
watchdog's bound on the wire (probe_main).

    python -m dreamer_drake.hardware.adversary --lcm-url URL [--valid-s 1.5]
        [--attack-s 1.0] [--recover-s 1.0] [--listen-s 0.3] [--flood 10000]
        [--report-json PATH]

Phases (wall clock): valid standing statuses at 1 kHz for --valid-s; then, for
--attack-s, valid statuses go on; at its start it sends 100 statuses stamped +1000 s,
100 with a sequence 10^9 ahead, one of each malformed form (wrong fingerprint, half length,
12 bytes, 300 random bytes, a joint count that does not fit, trailing bytes) and a
flood of --flood random packets spread over the phase; valid statuses again for
--recover-s; then nothing, listening for --listen-s. It records every command's
arrival, mode and whether its torques are finite. The report (JSON) gives the
figures, among them `damp_after_last_status_ms`: the time from the last status sent
to the first DAMP command received, on this process's clock (a busy process reads
late: `--probe` measures it on the wire, see probe_main).
"""

import argparse
import json
import math
import os
import signal
import sys
import time

import lcm as lcm_module
import numpy as np

from dreamer_drake.hardware.guard import received
from dreamer_drake.hardware.hardware_interface import DEFAULT_LCM_URL
from dreamer_drake.hardware.lcmtypes import (
    MODE_DAMP, MODE_NAMES, MODE_RUN, dreamer_command_t, dreamer_status_t)
from dreamer_drake.hardware.messages import (
    COMMAND_CHANNEL, STATUS_CHANNEL, command_from_torques, status_from_bundle)
from dreamer_drake.hardware.session import Session, load_key
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE, SENSOR_BUNDLE_SIZE


def standing_status(sequence: int, utime: int):
    """A status of a robot at rest: joints at 0, gravity on the accelerometer, motors
    enabled."""
    x = np.zeros(SENSOR_BUNDLE_SIZE)
    x[SENSOR_BUNDLE.accelerometer] = (0.0, 0.0, 9.81)
    x[SENSOR_BUNDLE.motor_enable] = 1.0
    return status_from_bundle(x, utime=utime, sequence=sequence)


def malformed_forms(good: bytes, rng) -> list:
    counted = bytearray(good)
    counted[24:28] = (14).to_bytes(4, "big")
    return [b"\xff" * 8 + good[8:], good[:len(good) // 2], good[:12], rng.bytes(300),
            bytes(counted), good + b"\x00"]


def probe_main(argv=None) -> int:
    """`python -m dreamer_drake.hardware.adversary --probe --report-json PATH`: listens
    to both channels until SIGTERM / SIGINT and reports, for the last status packet
    heard (the type's fingerprint), the time to the first DAMP command heard after it
    (`damp_after_last_status_ms`). It only peeks at the bytes and asks for real-time
    scheduling (when allowed), so its clock is the wire's, not that of a busy sender."""
    p = argparse.ArgumentParser(prog="python -m dreamer_drake.hardware.adversary --probe")
    p.add_argument("--probe", action="store_true")
    p.add_argument("--lcm-url", default=DEFAULT_LCM_URL)
    p.add_argument("--report-json", required=True)
    args = p.parse_args(argv)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))
    except (OSError, AttributeError):
        pass
    stop = {"now": False}

    def on_signal(signum, frame):
        stop["now"] = True
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    status_fp = dreamer_status_t._get_packed_fingerprint()
    command_fp = dreamer_command_t._get_packed_fingerprint()
    last = {"status": None, "damp": None, "statuses": 0, "commands": 0}

    def on_status(channel, data):
        if data[:8] == status_fp:
            last["status"] = time.perf_counter()
            last["damp"] = None
            last["statuses"] += 1

    def on_command(channel, data):
        if data[:8] == command_fp and len(data) > 32:
            last["commands"] += 1
            if data[32] == MODE_DAMP and last["damp"] is None and last["status"] is not None:
                last["damp"] = time.perf_counter()
    lc = lcm_module.LCM(args.lcm_url)
    lc.subscribe(STATUS_CHANNEL, on_status).set_queue_capacity(10000)
    lc.subscribe(COMMAND_CHANNEL, on_command).set_queue_capacity(10000)
    print("probe listening", file=sys.stderr, flush=True)
    while not stop["now"]:
        try:
            lc.handle_timeout(50)
        except OSError:
            pass
    report = {"statuses": last["statuses"], "commands": last["commands"],
              "damp_after_last_status_ms": None if last["damp"] is None
              else 1e3 * (last["damp"] - last["status"])}
    with open(args.report_json, "w") as f:
        json.dump(report, f)
    return 0


def controller_main(argv=None) -> int:
    """`python -m dreamer_drake.hardware.adversary --play controller --lcm-url URL
    [--key-file PATH] [--valid-s 1] [--attack-s 1] [--recover-s 1.5] [--flood 10000]
    --report-json PATH`: a hostile second controller against a robot (robot-sim) that
    a real controller drives. Phases (wall clock): it listens for --valid-s (the real
    controller's session is the one its commands carry); then for --attack-s:
      second    its own session's RUN commands (zero torques) at 1 kHz, signed with
                the key when it has one (a second controller started by mistake)
      hijack    at each real command (sequence s), s+1 first with the real session
                and zero torques, but a MAC it cannot make (an outsider)
      huge      s+1 with the real session, 1e6 N m on every motor, signed with the
                key when it has one (a broken controller sharing the session)
      nan       the same with NaN torques
      flood     --flood random packets on the command channel, spread evenly
    (hijack, huge, nan: one of each for the newest real command heard, as soon as it
    is heard; one that reaches the robot after the real s+1 is an old sequence to
    it); then it listens for
    --recover-s. It records every status (motor mode, second_source) by phase; the
    report gives what it sent and what the robot reported."""
    p = argparse.ArgumentParser(prog="python -m dreamer_drake.hardware.adversary "
                                "--play controller")
    p.add_argument("--play", choices=("controller",))
    p.add_argument("--lcm-url", default=DEFAULT_LCM_URL)
    p.add_argument("--key-file", default=None)
    p.add_argument("--valid-s", type=float, default=1.0)
    p.add_argument("--attack-s", type=float, default=1.0)
    p.add_argument("--recover-s", type=float, default=1.5)
    p.add_argument("--flood", type=int, default=10000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--report-json")
    args = p.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    key = load_key(args.key_file)
    mine = Session(key)
    lc = lcm_module.LCM(args.lcm_url)
    phase = {"now": "valid"}
    real = {"session": None, "sequence": None, "utime": 0}
    newest_status = {"sequence": -1}
    statuses = {}  # phase -> counts
    answered = {"sequence": None}  # the newest real command answered

    def on_status(channel, data):
        msg = received(dreamer_status_t, data)
        if msg.error is not None:
            return
        newest_status["sequence"] = max(newest_status["sequence"], int(msg.sequence))
        d = statuses.setdefault(phase["now"], {"statuses": 0, "run": 0, "second_source": 0,
                                               "modes": {}})
        d["statuses"] += 1
        d["run"] += msg.mode == MODE_RUN
        d["second_source"] += bool(msg.second_source)
        name = MODE_NAMES.get(int(msg.mode), str(msg.mode))
        d["modes"][name] = d["modes"].get(name, 0) + 1

    fingerprint = dreamer_command_t._get_packed_fingerprint()

    def on_command(channel, data):
        if data[:8] != fingerprint or len(data) < 48 or \
                int.from_bytes(data[-40:-32], "big", signed=True) == mine.id:
            return  # its own flood and commands, echoed back
        msg = received(dreamer_command_t, data)
        if msg.error is not None:
            return
        if real["session"] is None:
            real["session"] = int(msg.session)
        if msg.session == real["session"] and (real["sequence"] is None
                                               or msg.sequence > real["sequence"]):
            real["sequence"], real["utime"] = int(msg.sequence), int(msg.utime)
    lc.subscribe(STATUS_CHANNEL, on_status).set_queue_capacity(10000)
    lc.subscribe(COMMAND_CHANNEL, on_command).set_queue_capacity(10000)
    sent = {"second": 0, "hijack": 0, "huge": 0, "nan": 0, "flood": 0}
    t0 = time.perf_counter()
    t_attack = t0 + args.valid_s
    t_recover = t_attack + args.attack_s
    t_end = t_recover + args.recover_s
    own_seq, next_own = 0, t_attack
    while True:
        now = time.perf_counter()
        if now >= t_end:
            break
        phase["now"] = "valid" if now < t_attack else "attack" if now < t_recover else \
            "recover"
        if phase["now"] == "attack":
            while now >= next_own:  # the second controller, 1 kHz
                own_seq += 1
                msg = command_from_torques(np.zeros(12), utime=int((now - t_attack) * 1e6),
                                           sequence=own_seq,
                                           status_sequence=newest_status["sequence"],
                                           mode=MODE_RUN)
                lc.publish(COMMAND_CHANNEL, mine.Sign(msg))
                sent["second"] += 1
                next_own += 0.001
            if real["session"] is not None and real["sequence"] != answered["sequence"]:
                seq, utime = real["sequence"], real["utime"]
                answered["sequence"] = seq
                for kind in ("hijack", "huge", "nan"):
                    tau = {"hijack": 0.0, "huge": 1e6, "nan": math.nan}[kind]
                    msg = command_from_torques(np.full(12, tau), utime=utime, sequence=seq + 1,
                                               status_sequence=newest_status["sequence"],
                                               mode=MODE_RUN)
                    forger = Session(key if kind != "hijack" else None,
                                     session_id=real["session"])
                    data = forger.Sign(msg)
                    if kind == "hijack":  # a MAC it cannot make: random bytes
                        data = data[:-32] + rng.bytes(32)
                    lc.publish(COMMAND_CHANNEL, data)
                    sent[kind] += 1
            due = int(args.flood * min(1.0, (now - t_attack) / args.attack_s))
            while sent["flood"] < due:
                lc.publish(COMMAND_CHANNEL, rng.bytes(int(rng.integers(1, 600))))
                sent["flood"] += 1
        try:  # everything that came (one message per call)
            n = 0
            while lc.handle_timeout(0 if n or phase["now"] == "attack" else 1) > 0 and n < 2000:
                n += 1
        except OSError:
            pass
    report = {"sent": sent, "statuses": statuses,
              "real_session": None if real["session"] is None else f"{real['session']:x}",
              "my_session": f"{mine.id:x}", "authenticated": key is not None}
    print(json.dumps(report), flush=True)
    if args.report_json:
        with open(args.report_json, "w") as f:
            json.dump(report, f)
    return 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if "--probe" in argv:
        return probe_main(argv)
    if "--play" in argv:
        return controller_main(argv)
    p = argparse.ArgumentParser(prog="python -m dreamer_drake.hardware.adversary",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--lcm-url", default=DEFAULT_LCM_URL)
    p.add_argument("--valid-s", type=float, default=1.5)
    p.add_argument("--attack-s", type=float, default=1.0)
    p.add_argument("--recover-s", type=float, default=1.0)
    p.add_argument("--listen-s", type=float, default=0.3)
    p.add_argument("--flood", type=int, default=10000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--report-json")
    args = p.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    lc = lcm_module.LCM(args.lcm_url)
    commands = []  # (arrival, mode, finite, phase)
    phase = {"now": "valid"}

    def on_command(channel, data):
        msg = received(dreamer_command_t, data)
        if msg.error is None:
            commands.append((time.perf_counter(), int(msg.mode),
                             bool(np.all(np.isfinite(msg.torque))), phase["now"]))
    lc.subscribe(COMMAND_CHANNEL, on_command)
    sent = {"valid": 0, "forged_time": 0, "forged_sequence": 0, "malformed": 0, "flood": 0}
    t0 = time.perf_counter()
    t_attack = t0 + args.valid_s
    t_recover = t_attack + args.attack_s
    t_quiet = t_recover + args.recover_s
    t_end = t_quiet + args.listen_s
    seq, next_status = 0, t0
    forged = 0
    flood_left = args.flood
    forms = None
    last_status = None
    while True:
        now = time.perf_counter()
        if now >= t_end:
            break
        if now >= t_recover and phase["now"] == "attack":
            # The recovery and the silence last their full time from when the attack
            # actually ended (a busy machine may have kept this loop in it longer).
            t_quiet = now + args.recover_s
            t_end = t_quiet + args.listen_s
        phase["now"] = ("valid" if now < t_attack else "attack" if now < t_recover else
                        "recover" if now < t_quiet else "quiet")
        if now >= next_status and now < t_quiet:
            seq += 1
            data = standing_status(seq, int((now - t0) * 1e6)).encode()
            lc.publish(STATUS_CHANNEL, data)
            sent["valid"] += 1
            last_status = time.perf_counter()
            next_status += 0.001
            if phase["now"] == "attack":
                if forms is None:
                    forms = malformed_forms(data, rng)
                    for bad in forms:
                        lc.publish(STATUS_CHANNEL, bad)
                    sent["malformed"] += len(forms)
                while forged < 100:  # all at the attack's start, between two valid ones
                    lc.publish(STATUS_CHANNEL, standing_status(
                        seq + 1 + forged, int((now - t0 + 1000.0) * 1e6)).encode())
                    lc.publish(STATUS_CHANNEL, standing_status(
                        seq + 10 ** 9 + forged, int((now - t0) * 1e6)).encode())
                    sent["forged_time"] += 1
                    sent["forged_sequence"] += 1
                    forged += 1
                # The flood, spread evenly over the phase.
                due = int(args.flood * min(1.0, (now - t_attack) / args.attack_s))
                burst = 0
                while args.flood - flood_left < due and burst < 50:  # (statuses go on)
                    burst += 1
                    lc.publish(STATUS_CHANNEL, rng.bytes(int(rng.integers(1, 600))))
                    flood_left -= 1
                    sent["flood"] += 1
        wait = max(0.0, min(next_status, t_end) - time.perf_counter())
        try:  # everything that came (one message per call)
            n = 0
            while lc.handle_timeout(max(0, int(wait * 1000)) if n == 0 else 0) > 0 \
                    and n < 2000:
                n += 1
        except OSError:
            pass
    damp = [a for a, mode, _, ph in commands if ph == "quiet" and mode == MODE_DAMP]
    by_phase = {}
    for _, mode, finite, ph in commands:
        d = by_phase.setdefault(ph, {"commands": 0, "run": 0, "nonfinite": 0})
        d["commands"] += 1
        d["run"] += mode == MODE_RUN
        d["nonfinite"] += not finite
    report = {"sent": sent, "commands": by_phase,
              "damp_after_last_status_ms": None if not damp or last_status is None
              else 1e3 * (damp[0] - last_status)}
    print(json.dumps(report), flush=True)
    if args.report_json:
        with open(args.report_json, "w") as f:
            json.dump(report, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
