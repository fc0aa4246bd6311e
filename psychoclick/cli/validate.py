"""``psychoclick validate``: check a protocol file and report every problem at once."""

from __future__ import annotations

import argparse
import sys

HELP = "check a protocol file (every error, with file:line)"
EXAMPLES = """examples:
  psychoclick validate protocols/paper.yaml
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE", help="protocol YAML file")


def run(args: argparse.Namespace) -> int:
    """0 if the protocol is valid (warnings are printed), 1 with every error otherwise."""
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
        what = f"{len(loaded.design.conditions)} conditions x {m.design.repetitions} repetitions"
    tools = []
    if loaded.design.blocked:
        tools.append(f"{len(loaded.design.block_list())} blocks"
                     + (", counterbalanced" if m.design.counterbalance else ""))
    if loaded.design.catch is not None:
        tools.append(f"catch trials at random ({loaded.design.catch.rate:g})")
    if loaded.design.max_repeats:
        tools.append("invalid presses repeated")
    if not m.design.adaptive:
        tools.append(f"{loaded.design.n_trials()} trials each")
    if m.response.task == "2ifc":
        tools.append(f"2IFC against {loaded.study().reference_condition}")
    if m.response.confidence:
        tools.append(f"confidence {m.response.confidence}")
    what += "".join(f", {t}" for t in tools)
    print(f"{args.file}: valid ({m.name}: {n} participants, {what}, {len(warnings)} warning(s))")
    return 0
