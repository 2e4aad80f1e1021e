"""Run inside a network namespace by test_hardware_signals.py: signals `dreamer-drake
controller` and `dreamer-drake robot-sim` at random moments, TRIALS times, and writes
one JSON line per trial to the file given as argv[1].

Start-up is paid once: this process imports the package and its heavy dependencies,
then each trial forks a child that runs the command's main (cli.main) from there, so a
trial costs the command's own start-up (scenario, model, diagram) and not the
interpreter's. The phases signalled:
  startup   a random moment from 50 ms to 1.5 s after the fork (loading, building the
            diagram, or already waiting; the first ms are the command line's parsing
            in cli.main, before the command's own code: a signal there ends the
            process by its default action, see docs/hardware.md)
  waiting   after the command says it waits for its peer (none comes)
  running   after its first message from the peer (this process plays the peer: a
            standing robot's statuses at 1 kHz for the controller, zero-torque RUN
            commands at 200 Hz for robot-sim), at a random moment in the next 0.4 s
For each: the exit status, whether the controller's DAMP came on the wire after the
signal (this process listens), whether the metrics JSON was written and parses.
"""

import json
import os
import signal
import sys
import threading
import time

import numpy as np

TRIALS = 20
STATUS, COMMAND = "SIG_STATUS", "SIG_COMMAND"
URL = "udpm://239.255.76.67:7667?ttl=0"


def _argv(kind, scenario, metrics):
    common = ["--scenario", scenario, "--lcm-url", URL, "--status-channel", STATUS,
              "--command-channel", COMMAND, "--quiet", "--metrics-json", metrics,
              "--duration", "30"]
    if kind == "controller":
        return ["controller", *common, "--wait-timeout", "0"]
    return ["robot-sim", *common, "--no-meshcat", "--wait-timeout", "0"]


class Peer(threading.Thread):
    """The other end: statuses (for a controller) or RUN commands (for robot-sim)."""

    def __init__(self, lc, kind):
        super().__init__(daemon=True)
        self.lc, self.kind = lc, kind
        self.stop = threading.Event()

    def run(self):
        from dreamer_drake.hardware.adversary import standing_status
        from dreamer_drake.hardware.lcmtypes import MODE_RUN
        from dreamer_drake.hardware.messages import command_from_torques
        from dreamer_drake.hardware.session import Session
        session = Session(None)
        t0 = time.perf_counter()
        seq = 0
        period = 0.001 if self.kind == "controller" else 0.005
        while not self.stop.is_set():
            seq += 1
            now = time.perf_counter() - t0
            if self.kind == "controller":
                msg = standing_status(seq, int(now * 1e6))
                self.lc.publish(STATUS, session.Sign(msg))
            else:
                msg = command_from_torques(np.zeros(12), utime=int(now * 1e6), sequence=seq,
                                           status_sequence=-1, mode=MODE_RUN)
                self.lc.publish(COMMAND, session.Sign(msg))
            time.sleep(max(0.0, t0 + seq * period - time.perf_counter()))


def _wait_text(path, text, timeout, pid):
    deadline = time.perf_counter() + timeout
    while time.perf_counter() < deadline:
        try:
            if text in open(path).read():
                return True
        except OSError:
            pass
        if os.waitpid(pid, os.WNOHANG) != (0, 0):
            return False
        time.sleep(0.01)
    return False


def trial(k, rng, scenario, tmp):
    import lcm
    kind = "controller" if k % 2 == 0 else "robot-sim"
    phase = ("startup", "waiting", "running")[(k // 2) % 3]
    sig = (signal.SIGTERM, signal.SIGINT)[(k // 6) % 2]
    metrics = os.path.join(tmp, f"trial{k}.json")
    err = os.path.join(tmp, f"trial{k}.err")
    pid = os.fork()
    if pid == 0:  # the command, as `dreamer-drake ...` runs it
        fd = os.open(err, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        os.dup2(fd, 2)
        os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
        from dreamer_drake.cli import main
        try:
            rc = main(_argv(kind, scenario, metrics))
        except SystemExit as e:
            rc = e.code if isinstance(e.code, int) else 1
        except BaseException:
            import traceback
            traceback.print_exc()
            rc = 99
        sys.stderr.flush()
        os._exit(rc or 0)
    lc = lcm.LCM(URL)
    damp_times = []

    def on_command(channel, data):
        from dreamer_drake.hardware.guard import received
        from dreamer_drake.hardware.lcmtypes import MODE_DAMP, dreamer_command_t
        msg = received(dreamer_command_t, data)
        if msg.error is None and msg.mode == MODE_DAMP:
            damp_times.append(time.perf_counter())
    lc.subscribe(COMMAND, on_command)
    stop = threading.Event()

    def listen():
        while not stop.is_set():
            lc.handle_timeout(20)
    listener = threading.Thread(target=listen, daemon=True)
    listener.start()
    peer = None
    reached = True
    if phase == "startup":
        time.sleep(float(rng.uniform(0.05, 1.5)))
    elif phase == "waiting":
        reached = _wait_text(err, "waiting for", 60, pid)
        time.sleep(float(rng.uniform(0.0, 0.3)))
    else:
        peer = Peer(lcm.LCM(URL), kind)
        peer.start()
        reached = _wait_text(err, "first status" if kind == "controller" else
                             "first command", 60, pid)
        time.sleep(float(rng.uniform(0.0, 0.4)))
    t_signal = time.perf_counter()
    try:
        os.kill(pid, sig)
    except ProcessLookupError:
        pass
    deadline = time.perf_counter() + 60
    status = None
    while time.perf_counter() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        time.sleep(0.01)
    else:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        status = None
    t_exit = time.perf_counter()
    time.sleep(0.05)  # the last packets
    stop.set()
    listener.join()
    if peer is not None:
        peer.stop.set()
        peer.join()
    try:
        with open(metrics) as f:
            json.load(f)
        metrics_ok = True
    except (OSError, ValueError):
        metrics_ok = False
    text = open(err).read()
    return {"trial": k, "kind": kind, "phase": phase, "signal": int(sig), "reached": reached,
            "rc": None if status is None else (os.WEXITSTATUS(status) if os.WIFEXITED(status)
                                               else -os.WTERMSIG(status)),
            "exit_s": t_exit - t_signal,
            "damp_after_signal": any(t >= t_signal for t in damp_times),
            "metrics": metrics_ok, "stopped_text": "stopped" in text,
            "tail": text[-600:]}


def main():
    out, scenario, tmp = sys.argv[1], sys.argv[2], sys.argv[3]
    # What the command imports before its main: paid once here, not per trial.
    import dreamer_drake.apps.controller  # noqa: F401
    import dreamer_drake.apps.robot_sim  # noqa: F401
    import dreamer_drake.cli  # noqa: F401
    import dreamer_drake.hardware.hardware_interface  # noqa: F401
    import pydrake.systems.analysis  # noqa: F401
    import pydrake.geometry  # noqa: F401
    rng = np.random.default_rng(int(os.environ.get("SIGNAL_SEED", "0")))
    with open(out, "w") as f:
        for k in range(TRIALS):
            f.write(json.dumps(trial(k, rng, scenario, tmp)) + "\n")
            f.flush()


if __name__ == "__main__":
    main()
