"""`dreamer-drake link-status --lcm-url URL`: the live state of the hardware link,
printed every --interval seconds (or one JSON object per line with --json) from a
process that only listens; what it reports: hardware/link_monitor.py."""

import json
import math
import signal
import sys
import time

import lcm as lcm_module

from dreamer_drake.errors import UsageError
from dreamer_drake.hardware.hardware_interface import DEFAULT_LCM_URL
from dreamer_drake.hardware.link_monitor import LinkStats, format_report
from dreamer_drake.hardware.messages import COMMAND_CHANNEL, STATUS_CHANNEL
from dreamer_drake.hardware.session import Session, load_key


def add_arguments(parser):
    parser.add_argument("--lcm-url", default=None, metavar="URL",
                        help="LCM URL (default udpm://239.255.76.67:7667?ttl=0)")
    parser.add_argument("--status-channel", default=None, help="default DREAMER_STATUS")
    parser.add_argument("--command-channel", default=None, help="default DREAMER_COMMAND")
    parser.add_argument("--interval", type=float, default=1.0, help="report period (s)")
    parser.add_argument("--duration", type=float, default=0.0,
                        help="stop after this long (s; 0: until Ctrl-C)")
    parser.add_argument("--json", action="store_true", help="one JSON object per report")
    parser.add_argument("--key-file", default=None, metavar="PATH",
                        help="the link's pre-shared key, to check the messages' "
                        "authentication (default $DREAMER_LINK_KEY_FILE or $DREAMER_LINK_KEY)")


def main(args) -> int:
    if not (args.interval > 0 and math.isfinite(args.interval)):
        raise UsageError(f"--interval: must be > 0 s, got {args.interval}")
    if not (args.duration >= 0 and math.isfinite(args.duration)):
        raise UsageError(f"--duration: must be >= 0 s, got {args.duration}")
    try:
        key = load_key(args.key_file)
    except ValueError as e:
        raise UsageError(str(e)) from None
    url = args.lcm_url or DEFAULT_LCM_URL
    try:
        lc = lcm_module.LCM(url)
    except Exception as e:  # lcm raises a bare Exception for a bad provider
        raise UsageError(f"--lcm-url {url}: {e}") from None
    session = Session(key)
    print(f"[link-status] {session.Describe().split('; session')[0]}", file=sys.stderr,
          flush=True)
    stats = LinkStats(session.Verify if key is not None else None)
    lc.subscribe(args.status_channel or STATUS_CHANNEL,
                 lambda ch, data: stats.OnStatus(data, time.perf_counter()))
    lc.subscribe(args.command_channel or COMMAND_CHANNEL,
                 lambda ch, data: stats.OnCommand(data, time.perf_counter()))
    t0 = last = time.perf_counter()
    next_report = t0 + args.interval
    stop = _StopOnSignal()
    try:
        while not stop.requested:
            now = time.perf_counter()
            if args.duration and now - t0 >= args.duration:
                break
            if now >= next_report:
                r = stats.Report(now, now - last)
                last = now
                r["t"] = now - t0
                print(json.dumps(r) if args.json else format_report(now - t0, r), flush=True)
                next_report += args.interval
                if next_report < now:
                    next_report = now + args.interval
            try:
                lc.handle_timeout(max(1, int(1000 * (next_report - time.perf_counter()))))
            except OSError:  # a wait interrupted by a signal: its handler ran
                pass
    except KeyboardInterrupt:
        pass
    return 0


class _StopOnSignal:
    """SIGTERM / SIGINT end the loop at its next turn."""

    def __init__(self):
        self.requested = False
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._Handler)

    def _Handler(self, signum, frame):
        self.requested = True
