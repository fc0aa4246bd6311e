"""``psychoclick validate`` and ``psychoclick run``: check a protocol, run a session."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TextIO

from psychoclick.errors import ProtocolError


def _cmd_validate(args: argparse.Namespace) -> int:
    from psychoclick.experiment.protocol import validate_file

    loaded, errors, warnings = validate_file(args.file)
    for line in errors + warnings:
        print(line, file=sys.stderr if line in errors else sys.stdout)
    if errors:
        print(f"{args.file}: {len(errors)} error(s), {len(warnings)} warning(s)", file=sys.stderr)
        return 1
    m = loaded.model
    n = m.participants.count or len(m.participants.ids or [])
    if m.design.adaptive:
        what = (f"adaptive on {m.design.adaptive.parameter} with "
                f"{len(m.design.adaptive.procedures)} interleaved procedure(s)")
    elif m.design.parametric:
        what = (f"{len(m.design.parametric.levels)} levels of {m.design.parametric.parameter} x "
                f"{m.design.repetitions} repetitions")
    else:
        what = f"{len(m.conditions)} conditions x {m.design.repetitions} repetitions"
    print(f"{args.file}: valid ({m.name}: {n} participants, {what}, {len(warnings)} warning(s))")
    return 0


class TerminalResponder:
    """A person answers each simulated press in the terminal.

    y / n: the answer; u: undo the last answer (that trial is asked again); p: pause until
    Enter; q: quit (the session is aborted and can be resumed with --resume)."""

    PROMPT = "felt a click? [y]es [n]o [u]ndo [p]ause [q]uit: "

    def __init__(self, stdin: TextIO = sys.stdin, stdout: TextIO = sys.stdout):
        self.stdin, self.stdout = stdin, stdout

    def _ask(self, prompt: str) -> str:
        self.stdout.write(prompt)
        self.stdout.flush()
        line = self.stdin.readline()
        if line == "":  # end of input: stop, resumable
            raise KeyboardInterrupt
        return line.strip().lower()

    def __call__(self, person, draw, result, i, n):
        self.stdout.write(f"\ntrial {i + 1}/{n}  participant {person.id}  "
                          f"{'(practice) ' if draw.planned.is_practice else ''}- press the plate\n")
        while True:
            a = self._ask(self.PROMPT)
            if a in ("y", "yes"):
                return True
            if a in ("n", "no"):
                return False
            if a in ("u", "undo"):
                return "undo"
            if a in ("p", "pause"):
                self._ask("paused - press Enter to continue ")
                continue
            if a in ("q", "quit"):
                raise KeyboardInterrupt
            self.stdout.write("please answer y, n, u, p or q\n")


def _cmd_run(args: argparse.Namespace) -> int:
    from psychoclick.experiment.protocol import validate_file
    from psychoclick.session.runner import run_session

    if args.resume is None:
        if args.protocol is None:
            print("psychoclick run: error: give PROTOCOL or --resume SESSION_DIR", file=sys.stderr)
            return 2
        loaded, errors, warnings = validate_file(args.protocol)
        for line in errors + warnings:
            print(line, file=sys.stderr)
        if errors:
            return 1
    ids = [p.strip() for p in args.participants.split(",")] if args.participants else None
    responder = TerminalResponder() if args.participant == "human" else None
    try:
        summary = run_session(args.protocol, out=args.out, seed=args.seed, participant_ids=ids,
                              responder=responder, responder_name=args.participant,
                              resume=args.resume, rerun=not args.no_rerun)
    except ProtocolError as exc:
        print(str(exc), file=sys.stderr)
        return 1
    if summary.status != "complete":
        print(f"session aborted; its data are kept. Resume with:\n"
              f"  psychoclick run --resume {summary.path}", file=sys.stderr)
        return 130
    _print_summary(summary)
    print(f"session: {summary.path}")
    if args.report:
        from analysis.report import main as report_main

        code = report_main([str(summary.path)])
        if code:
            return code
    if args.view:
        from psychoclick.viewer.replay import replay_main

        return replay_main([str(summary.path)])
    return 0


def _print_summary(summary) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"success per condition ({summary.n_trials} trials, practice excluded)")
    for col in ("condition", "median %", "std %", "mean %"):
        t.add_column(col, justify="right")
    for c, s in summary.table.items():
        t.add_row(c, f"{s['median']:.1f}", f"{s['std']:.2f}", f"{s['mean']:.1f}")
    Console().print(t)


def add_parser(sub) -> None:
    v = sub.add_parser("validate", help="check a protocol file (every error, with file:line)")
    v.add_argument("file")
    v.set_defaults(func=_cmd_validate)
    r = sub.add_parser("run", help="run a session of a protocol")
    r.add_argument("protocol", nargs="?", help="protocol YAML (not needed with --resume)")
    r.add_argument("--seed", type=int, default=None, help="default: the protocol's seed")
    r.add_argument("--out", default="sessions", type=Path)
    r.add_argument("--participants", help="comma-separated ids, e.g. P01,P03")
    r.add_argument("--participant", choices=("model", "human"), default="model",
                   help="who answers: the participant model, or a person at this terminal")
    r.add_argument("--resume", type=Path, help="finish an interrupted session")
    r.add_argument("--no-rerun", action="store_true", help="do not write recording.rrd")
    r.add_argument("--view", action="store_true", help="open the rerun viewer afterwards")
    r.add_argument("--report", action="store_true",
                   help="write the statistics report (SESSION/report) afterwards")
    r.set_defaults(func=_cmd_run)


def add_replay(sub) -> None:
    p = sub.add_parser("replay", help="look at a session's trials in the rerun viewer",
                       add_help=False)
    p.add_argument("rest", nargs=argparse.REMAINDER)
    p.set_defaults(func=lambda a: __import__("psychoclick.viewer.replay", fromlist=["replay_main"])
                   .replay_main(a.rest))


def add_report(sub) -> None:
    p = sub.add_parser("report", help="statistics report of one or more sessions", add_help=False)
    p.add_argument("rest", nargs=argparse.REMAINDER)
    p.set_defaults(func=lambda a: __import__("analysis.report", fromlist=["main"]).main(a.rest))
