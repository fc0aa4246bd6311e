"""The command line of the report (``psychoclick report``, ``python -m analysis``).

Light on purpose: building the parser imports only the standard library, so that
``psychoclick report --help`` does not load numpy, pandas, scipy, statsmodels or matplotlib;
:mod:`analysis.report` is imported when the report is made. The choices and defaults below
are those of :func:`analysis.report.report` and :data:`analysis.psychometric.SIGMOIDS`
(tests/analysis/test_cli.py checks that they agree).

Every outcome is one line on stderr: an invalid input is ``psychoclick report: error: ...``
(exit 1), a bad option a usage error (exit 2), and each data warning
(:class:`~analysis.errors.ReportWarning`) ``psychoclick report: warning: ...``.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

FORMATS = ("html", "md")
DEFAULT_BOOTSTRAP = 1000
MAX_BOOTSTRAP = 100_000
DEFAULT_SEED = 0
PROG = "psychoclick report"
SIGMOIDS = ("normal", "logistic", "weibull")
DEFAULT_SIGMOID = "normal"

DESCRIPTION = ("Statistics report of one or more session directories (pooled), or of any "
               "directory holding a trials.csv with columns participant, condition, response.")


def _formats(text: str) -> tuple[str, ...]:
    chosen = tuple(part.strip() for part in text.split(",") if part.strip())
    unknown = [f for f in chosen if f not in FORMATS]
    if unknown:
        raise argparse.ArgumentTypeError(
            f"unknown format(s) {', '.join(unknown)} (choose from {', '.join(FORMATS)})"
        )
    return chosen


def _int_in(low: int, high: int | None) -> Callable[[str], int]:
    """An argparse type: an integer in [low, high] (no upper bound if ``high`` is None)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text[:40]!r}") from None
        if value < low or (high is not None and value > high):
            allowed = f"from {low} to {high}" if high is not None else f">= {low}"
            raise argparse.ArgumentTypeError(f"must be {allowed} (got {text[:40]})")
        return value

    return parse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The report's arguments: session directories, then options, in any order."""
    parser.add_argument("session_dirs", nargs="+", type=Path, metavar="SESSION_DIR",
                        help="session directories to pool (or directories with a trials.csv)")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="output directory (default: the first SESSION_DIR/report)")
    parser.add_argument("--format", type=_formats, default=FORMATS, metavar="html,md",
                        help="documents to write (default: html,md); the tables, stats.json "
                             "and figures are always written")
    parser.add_argument("--bootstrap", type=_int_in(1, MAX_BOOTSTRAP), default=DEFAULT_BOOTSTRAP,
                        metavar="N", help=f"bootstrap resamples for the intervals, 1 to "
                                          f"{MAX_BOOTSTRAP} (default: %(default)s)")
    parser.add_argument("--seed", type=_int_in(0, None), default=DEFAULT_SEED, metavar="N",
                        help="seed of the bootstraps, >= 0 (default: %(default)s)")
    parser.add_argument("--sigmoid", choices=SIGMOIDS, default=DEFAULT_SIGMOID,
                        help="psychometric function for parametric protocols "
                             "(default: %(default)s)")
    parser.add_argument("--prediction", action="append", type=Path, default=None,
                        metavar="FILE",
                        help="a model prediction (psychoclick-prediction JSON) to place the "
                             "session's Table 1 in when its protocol matches (repeatable; "
                             "default: none, and psychoclick report adds the shipped ones)")
    parser.add_argument("--allow-repeated-seeds", action="store_true",
                        help="pool sources whose trials have the same seeds (the same session "
                             "run twice: their presses are the same, and would count twice; "
                             "default: refused)")


def run(args: argparse.Namespace) -> int:
    """Make the report; 0 when written, 1 (one-line message) when the input is invalid."""
    from analysis.errors import ReportError, ReportWarning
    from analysis.report import report

    with warnings.catch_warnings():  # restores showwarning when done
        warnings.showwarning = _one_line_warnings(ReportWarning, warnings.showwarning)
        try:
            result = report(args.session_dirs, out=args.out, formats=args.format,
                            bootstrap=args.bootstrap, seed=args.seed, sigmoid=args.sigmoid,
                            predictions=getattr(args, "prediction", None) or (),
                            allow_repeated_seeds=args.allow_repeated_seeds)
        except ReportError as exc:
            print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
            return 1
    print(f"report written to {result.out_dir}")
    for name in result.files:
        print(f"  {name}")
    return 0


def _one_line(message: object) -> str:
    return " ".join(str(message).split())


def _one_line_warnings(category: type[Warning], show: Callable[..., None]) -> Callable[..., None]:
    """A ``warnings.showwarning`` printing ``category`` as one line (no file:line, no source
    line: the message names the file), and any other warning as ``show`` does."""

    def show_warning(message: Warning | str, kind: type[Warning], filename: str, lineno: int,
                     file: TextIO | None = None, line: str | None = None, **_: Any) -> None:
        if issubclass(kind, category):
            print(f"{PROG}: warning: {_one_line(message)}", file=file or sys.stderr)
        else:
            show(message, kind, filename, lineno, file, line)

    return show_warning


def build_parser(prog: str = PROG) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description=DESCRIPTION)
    add_arguments(parser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``) and make the report; returns the exit
    status (0, 1 invalid input, 2 usage) instead of raising SystemExit."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2)
        if exc.code is None:
            return 0
        return exc.code if isinstance(exc.code, int) else 2
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
