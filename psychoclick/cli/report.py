"""``psychoclick report``: the statistics report of one or more sessions.

The report is the ``analysis`` package, which knows nothing of psychoclick; its command line
is :mod:`analysis.cli` (also ``python -m analysis``), which this module hands the arguments.
"""

from __future__ import annotations

import argparse

HELP = "statistics report of one or more sessions (Table 1, Figure 13, tests)"
EXAMPLES = """examples:
  psychoclick report sessions/paper-20250101T120000Z
  psychoclick report --out out/pooled --format md sessions/a sessions/b
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from analysis.cli import add_arguments as add_report_arguments

    add_report_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from analysis.cli import run as run_report
    from psychoclick.simulate.predictions import shipped_files

    # The model's predictions for the shipped protocols: the report shows one where the
    # session ran its protocol (analysis/prediction.py), and ignores the others.
    args.prediction = [*(args.prediction or []), *shipped_files()]
    return run_report(args)
