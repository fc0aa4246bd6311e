"""The command line of the report (``psychoclick report``, ``python -m analysis``).

Light on purpose: building the parser imports only the standard library, so that
``psychoclick report --help`` does not load numpy, pandas, scipy, statsmodels or matplotlib;
:mod:`analysis.report` is imported when the report is made. The choices and defaults below
are those of :func:`analysis.report.report` and :data:`analysis.psychometric.SIGMOIDS`
(tests/analysis/test_cli.py checks that they agree).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

FORMATS = ("html", "md")
DEFAULT_BOOTSTRAP = 1000
DEFAULT_SEED = 0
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


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The report's arguments: session directories, then options, in any order."""
    parser.add_argument("session_dirs", nargs="+", type=Path, metavar="SESSION_DIR",
                        help="session directories to pool (or directories with a trials.csv)")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="output directory (default: the first SESSION_DIR/report)")
    parser.add_argument("--format", type=_formats, default=FORMATS, metavar="html,md",
                        help="documents to write (default: html,md); the tables, stats.json "
                             "and figures are always written")
    parser.add_argument("--bootstrap", type=int, default=DEFAULT_BOOTSTRAP, metavar="N",
                        help="bootstrap resamples for the intervals (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED, metavar="N",
                        help="seed of the bootstraps (default: %(default)s)")
    parser.add_argument("--sigmoid", choices=SIGMOIDS, default=DEFAULT_SIGMOID,
                        help="psychometric function for parametric protocols "
                             "(default: %(default)s)")


def run(args: argparse.Namespace) -> int:
    """Make the report; 0 when written, 1 (one-line message) when the input is invalid."""
    from analysis.errors import ReportError
    from analysis.report import report

    try:
        result = report(args.session_dirs, out=args.out, formats=args.format,
                        bootstrap=args.bootstrap, seed=args.seed, sigmoid=args.sigmoid)
    except ReportError as exc:
        print(f"psychoclick report: error: {exc}", file=sys.stderr)
        return 1
    print(f"report written to {result.out_dir}")
    for name in result.files:
        print(f"  {name}")
    return 0


def build_parser(prog: str = "psychoclick report") -> argparse.ArgumentParser:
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
