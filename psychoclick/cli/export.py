"""``psychoclick export``: sessions as a BIDS dataset or PsychoPy-shaped CSVs."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "export sessions as a BIDS dataset (behaviour and physio traces) or PsychoPy CSVs"
EXAMPLES = """examples:
  psychoclick export sessions/paper-20250101T120000Z --out out/bids
  psychoclick export sessions/a sessions/b --format psychopy --out out/psychopy
"""
#: a literal copy of psychoclick.export.run.FORMATS (importing it would load pyarrow)
FORMATS = ("bids", "psychopy")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("sessions", nargs="+", type=Path, metavar="SESSION_DIR",
                        help="complete sessions that verify (psychoclick verify)")
    parser.add_argument("--format", choices=FORMATS, default="bids",
                        help="bids: a BIDS dataset; psychopy: one CSV per participant and "
                             "session (default %(default)s)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="a new (or empty) directory: an export is never written over "
                             "another")


def run(args: argparse.Namespace) -> int:
    from psychoclick.export.run import export

    out, n = export(args.sessions, fmt=args.format, out=args.out)
    print(f"{out}: {args.format} export of {len(args.sessions)} session(s), {n} file(s)")
    return 0
