"""``psychoclick run``: run a session of a protocol, or resume an interrupted one."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from psychoclick.errors import ProtocolError

HELP = "run a session of a protocol (or resume an interrupted one)"
EXAMPLES = """examples:
  psychoclick run protocols/paper.yaml --participant human --report
  psychoclick run --resume sessions/paper-20250101T120000Z
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("protocol", nargs="?", metavar="PROTOCOL",
                        help="protocol YAML file (not needed with --resume)")
    parser.add_argument("--seed", type=int, default=None, metavar="N",
                        help="session seed (default: the protocol's seed)")
    parser.add_argument("--out", default=Path("sessions"), type=Path, metavar="DIR",
                        help="directory the session directory is created in "
                             "(default: %(default)s)")
    parser.add_argument("--participants", metavar="P01,P02",
                        help="comma-separated participant ids to run (default: all of the "
                             "protocol's)")
    parser.add_argument("--participant", choices=("model", "human"), default=None,
                        help="who answers: the participant model, or people at this "
                             "terminal, one after another, each with instructions, breaks "
                             "and a hand-over only the experimenter's key (Ctrl-E) passes; "
                             "watch it from a second terminal with psychoclick monitor "
                             "SESSION_DIR (default: model; with --resume, who answered the "
                             "session, from its record, which a resume cannot change)")
    parser.add_argument("--device", metavar="URL",
                        help="run on this device instead of the protocol's: serial:///dev/ttyACM0"
                             "?baudrate=N, socket://127.0.0.1:PORT (psychoclick emulate), or a "
                             "lab backend's URL (default: the protocol's device.backend)")
    parser.add_argument("--resume", type=Path, metavar="SESSION_DIR",
                        help="finish an interrupted session (default: start a new one)")
    parser.add_argument("--no-rerun", action="store_true",
                        help="do not write recording.rrd (default: write it)")
    parser.add_argument("--view", action="store_true",
                        help="open the rerun viewer afterwards (default: off)")
    parser.add_argument("--report", action="store_true",
                        help="write the statistics report (SESSION_DIR/report) afterwards "
                             "(default: off)")


def run(args: argparse.Namespace) -> int:
    from psychoclick.experiment.protocol import validate_file
    from psychoclick.session.responders import TerminalResponder
    from psychoclick.session.runner import run_session
    from psychoclick.viewer.recording import RerunRecording

    who = args.participant or "model"
    if args.resume is not None:
        who = _recorded_responder(args.resume, args.participant)
    loaded = None
    if args.resume is None:
        if args.protocol is None:
            print("psychoclick run: error: give PROTOCOL or --resume SESSION_DIR", file=sys.stderr)
            return 2
        loaded, errors, warnings = validate_file(args.protocol)
        for line in errors + warnings:
            print(line, file=sys.stderr)
        if errors:
            return 1
    ids = None
    if args.participants is not None:
        ids = [p.strip() for p in args.participants.split(",") if p.strip()]
        if not ids:
            print(f"psychoclick run: error: --participants {args.participants!r} names no "
                  f"participant", file=sys.stderr)
            return 2
    responder = TerminalResponder() if who == "human" else None
    try:
        # the protocol validated above is the one that runs (it is loaded once)
        summary = run_session(loaded if args.resume is None else args.protocol, out=args.out,
                              seed=args.seed, participant_ids=ids, responder=responder,
                              resume=args.resume,
                              recording=None if args.no_rerun else RerunRecording(),
                              device_url=args.device)
    except ProtocolError as exc:
        print(str(exc), file=sys.stderr)
        return 1
    if summary.status != "complete":
        print(f"session aborted; its data are kept. Resume with:\n"
              f"  psychoclick run --resume {summary.path}", file=sys.stderr)
        return 130
    _print_summary(summary)
    print(f"session: {summary.path}")
    # the follow-up commands run as if typed, with their own exit codes and messages
    from psychoclick.cli.main import main

    if args.report:
        code = main(["report", str(summary.path)])
        if code:
            return code
    if args.view:
        return main(["replay", str(summary.path)])
    return 0


def _recorded_responder(session_dir: Path, asked: str | None) -> str:
    """Who answers a resumed session: its record's responder (a person's session resumes
    as a person's). ``--participant`` may repeat it, not change it. Says so when the
    session resumes under other package versions than it started with."""
    from psychoclick.errors import SessionError
    from psychoclick.session.meta import read_meta, version_changes

    meta = read_meta(session_dir)
    recorded = str(meta.get("responder", "model"))
    if asked is not None and asked != recorded:
        raise SessionError(f"--participant {asked}: {session_dir} is answered by "
                           f"{'a person' if recorded == 'human' else 'the participant model'} "
                           f"(its responder is {recorded}); a resume cannot change who answers")
    changes = version_changes(meta)
    if changes:
        print(f"resuming under other versions than the session started with: "
              f"{'; '.join(changes)} (session.json records each run's)", file=sys.stderr)
    return recorded


def _print_summary(summary) -> None:
    from rich.console import Console
    from rich.table import Table

    counts = f"{summary.n_trials} trials"
    if summary.n_practice is not None:
        counts = (f"{summary.n_trials} trials recorded, {summary.n_practice} practice, "
                  f"{summary.n_trials - summary.n_practice} analysed")
    t = Table()
    for col in ("condition", "median %", "std %", "mean %"):
        t.add_column(col, justify="right")
    for c, s in summary.table.items():
        t.add_row(c, f"{s['median']:.1f}", f"{s['std']:.2f}", f"{s['mean']:.1f}")
    console = Console()
    # one line, not the table's title: rich wraps a title to the table's width
    console.print(f"success per condition ({counts})", soft_wrap=True)
    console.print(t)
