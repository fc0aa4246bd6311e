"""``psychoclick verify``: does a session directory say the truth?"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "check a session directory: rows, unique keys, one trace per row, recording, hashes"
EXAMPLES = """examples:
  psychoclick verify sessions/paper-20250101T120000Z
  psychoclick verify sessions/*/
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("sessions", nargs="+", type=Path, metavar="SESSION_DIR",
                        help="session directories to check")


def run(args: argparse.Namespace) -> int:
    """0 if every session verifies; 1 (and each problem on its own line) otherwise."""
    from psychoclick.session.verify import verify

    bad = 0
    for session in args.sessions:
        check = verify(session)
        notes = "".join(f"; {n}" for n in check.notes)
        if check.ok:
            writer = f", being written by process {check.writer}" if check.writer else ""
            print(f"{session}: verifies ({check.status}, {check.n_rows} trial(s){writer}{notes})")
            continue
        bad += 1
        for problem in check.problems:
            print(f"{session}: {problem}", file=sys.stderr)
        if check.advice:
            # never a command that would bless a change: a damaged record gets none
            print(f"{session}: {check.advice}", file=sys.stderr)
    return 1 if bad else 0
