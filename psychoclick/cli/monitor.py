"""``psychoclick monitor``: the experimenter's view of a running session, on a second terminal.

It reads the session's files as they grow (session.json, protocol.yaml, trials.csv) and
redraws every ``--interval`` seconds: each participant's trials against their plan, invalid
presses, success per condition, response times, where the session is now and its last
trials. It never writes: no file, no lock (it reads the session directory confined and
bounded, as every reader does; a torn last row is simply not shown yet). It ends when the
session completes, or on Ctrl-C.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "the experimenter's view of a running session on a second terminal (reads, never writes)"
EXAMPLES = """examples:
  psychoclick monitor sessions/paper-20250101T120000Z
  psychoclick monitor sessions/paper-20250101T120000Z --once
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("session", type=Path, metavar="SESSION_DIR",
                        help="the session directory (as psychoclick run prints it)")
    parser.add_argument("--interval", type=float, default=1.0, metavar="S",
                        help="seconds between refreshes, in [0.1, 60] (default: %(default)s)")
    parser.add_argument("--once", action="store_true",
                        help="print the view once and exit (default: refresh until the session "
                             "completes, or Ctrl-C)")


def run(args: argparse.Namespace) -> int:
    import time

    from psychoclick.errors import ParameterError
    from psychoclick.session.monitor import SessionWatch

    if not 0.1 <= args.interval <= 60:
        raise ParameterError(f"--interval must be in [0.1, 60] s (got {args.interval})")
    watch = SessionWatch(args.session)
    tty = sys.stdout.isatty()
    last = None
    try:
        while True:
            text = watch.view()
            if args.once:
                print(text)
                return 0
            if tty:
                sys.stdout.write("\x1b[H\x1b[2J\x1b[3J" + text + "\n")
                sys.stdout.flush()
            elif (watch.n_rows, watch.meta.get("status")) != last:  # a log: what changed
                print(text + "\n", flush=True)
            last = (watch.n_rows, watch.meta.get("status"))
            if watch.complete:
                return 0
            time.sleep(args.interval)
    except KeyboardInterrupt:
        return 0
