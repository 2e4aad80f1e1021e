"""A lossy link for rehearsals and tests: relays the status channel from one LCM
channel to another, dropping a fraction of the messages and corrupting chosen ones.

    python -m dreamer_drake.hardware.faults --lcm-url URL \\
        --from DREAMER_STATUS_RAW --to DREAMER_STATUS --drop 0.1 \\
        --nan-at 3000 --missing-joint-at 4000 [--seed 0] [--duration S] [--stats-json P]

(robot-sim --status-channel DREAMER_STATUS_RAW publishes into it; the controller
listens on DREAMER_STATUS as usual). Drops are drawn per message from a seeded
generator; --nan-at SEQ puts a NaN in the first joint position of the status with
sequence number SEQ (repeatable), --missing-joint-at SEQ removes its last joint;
the statuses that follow a corrupted one are held back for --hold-ms (default 12), so
that it stays the newest long enough for the receiver to see it (a receiver that keeps
only the newest message would otherwise often never see it).
SIGTERM / SIGINT / --duration end it; it then prints (and writes) its counts.
"""

import argparse
import json
import math
import signal
import sys
import time

import lcm as lcm_module
import numpy as np

from dreamer_drake.hardware.hardware_interface import DEFAULT_LCM_URL
from dreamer_drake.hardware.lcmtypes import dreamer_status_t
from dreamer_drake.hardware.messages import peek_status


class StatusFaults:
    """The relay's decision per message (pure: bytes in, bytes or None out)."""

    def __init__(self, drop=0.0, nan_at=(), missing_joint_at=(), seed=0, hold=0.012):
        self.drop = float(drop)
        self.hold = float(hold)
        self._hold_until = -1.0
        self.nan_at = set(int(s) for s in nan_at)
        self.missing_at = set(int(s) for s in missing_joint_at)
        self._rng = np.random.default_rng(seed)
        self.counts = {"received": 0, "forwarded": 0, "dropped": 0, "held": 0, "nan": 0,
                       "missing_joint": 0}

    def __call__(self, data: bytes, now: float = 0.0):
        self.counts["received"] += 1
        _, seq = peek_status(data)
        corrupt = seq in self.nan_at or seq in self.missing_at
        if not corrupt and now < self._hold_until:
            self.counts["held"] += 1
            return None
        if not corrupt and self.drop > 0 and self._rng.random() < self.drop:
            self.counts["dropped"] += 1
            return None
        if corrupt:
            self._hold_until = now + self.hold
            msg = dreamer_status_t.decode(data)
            if seq in self.nan_at:
                msg.position = [math.nan] + list(msg.position[1:])
                self.counts["nan"] += 1
            if seq in self.missing_at:
                msg.num_joints -= 1
                msg.joint_names = list(msg.joint_names[:-1])
                msg.position = list(msg.position[:-1])
                msg.velocity = list(msg.velocity[:-1])
                self.counts["missing_joint"] += 1
            data = msg.encode()
        self.counts["forwarded"] += 1
        return data


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m dreamer_drake.hardware.faults",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--lcm-url", default=DEFAULT_LCM_URL)
    p.add_argument("--from", dest="source", default="DREAMER_STATUS_RAW")
    p.add_argument("--to", dest="target", default="DREAMER_STATUS")
    p.add_argument("--drop", type=float, default=0.0)
    p.add_argument("--nan-at", type=int, action="append", default=[])
    p.add_argument("--missing-joint-at", type=int, action="append", default=[])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--hold-ms", type=float, default=12.0)
    p.add_argument("--duration", type=float, default=0.0)
    p.add_argument("--stats-json")
    args = p.parse_args(argv)
    if not 0 <= args.drop < 1:
        p.error(f"--drop: must be in [0, 1), got {args.drop}")
    if args.source == args.target:
        p.error("--from and --to must differ")
    faults = StatusFaults(args.drop, args.nan_at, args.missing_joint_at, args.seed,
                          args.hold_ms / 1e3)
    lc = lcm_module.LCM(args.lcm_url)

    def relay(channel, data):
        out = faults(data, time.perf_counter())
        if out is not None:
            lc.publish(args.target, out)
    lc.subscribe(args.source, relay)
    stop = {"now": False}

    def handler(signum, frame):
        stop["now"] = True
    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    t0 = time.perf_counter()
    print(f"[faults] relaying {args.source} -> {args.target} (drop {args.drop:g})",
          file=sys.stderr, flush=True)
    errors = 0
    while not stop["now"]:
        if args.duration and time.perf_counter() - t0 > args.duration:
            break
        try:
            lc.handle_timeout(50)
            errors = 0
        except OSError:  # interrupted by a signal (its handler runs after this)
            errors += 1
            if errors > 100:
                raise
    print(json.dumps(faults.counts), flush=True)
    if args.stats_json:
        with open(args.stats_json, "w") as f:
            json.dump(faults.counts, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
