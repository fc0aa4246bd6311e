"""psychoclick: psychophysics experiments on a simulated ultrasonic haptic button.

The command line is one table, :data:`COMMANDS`: each command is a module
``psychoclick.cli.<name>`` with ``HELP``, ``EXAMPLES``, ``add_arguments(parser)`` and
``run(args) -> int``. Those modules import only the standard library at module level, and
this one imports none of them until a command is chosen, so ``psychoclick --help`` costs no
numpy, scipy, pandas or numba, and ``psychoclick CMD --help`` imports ``psychoclick.cli.CMD``
alone.

Exit codes: 0 done, 1 invalid input (one line ``psychoclick CMD: error: ...``, never a
traceback), 2 usage, 130 interrupted (Ctrl-C).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import ModuleType

from psychoclick.errors import PsychoclickError

EXIT_OK = 0
EXIT_INVALID_INPUT = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for a Ctrl-C


@dataclass(frozen=True, kw_only=True)
class Command:
    """One sub-command: its name, the module that implements it, its one-line help."""

    name: str
    module: str
    help: str


#: every command, in the order of the README's table. ``help`` is the module's ``HELP``
#: (tests/cli checks they agree): repeated here so that listing the commands imports none.
COMMANDS: tuple[Command, ...] = (
    Command(name="run", module="psychoclick.cli.run",
            help="run a session of a protocol (or resume an interrupted one)"),
    Command(name="monitor", module="psychoclick.cli.monitor",
            help="the experimenter's view of a running session on a second terminal (reads, "
                 "never writes)"),
    Command(name="init", module="psychoclick.cli.init",
            help="write a commented protocol to start a new study (paper, constant-stimuli or "
                 "staircase design)"),
    Command(name="validate", module="psychoclick.cli.validate",
            help="check a protocol file (every error, with file:line)"),
    Command(name="verify", module="psychoclick.cli.verify",
            help="check a session directory: rows, unique keys, one trace per row, recording, hashes"),
    Command(name="report", module="psychoclick.cli.report",
            help="statistics report of one or more sessions (Table 1, Figure 13, tests)"),
    Command(name="export", module="psychoclick.cli.export",
            help="export sessions as a BIDS dataset (behaviour and physio traces) or PsychoPy CSVs"),
    Command(name="replay", module="psychoclick.cli.replay",
            help="look at a session's trials in the rerun viewer"),
    Command(name="replicate", module="psychoclick.cli.replicate",
            help="simulate N replications of a protocol: distributions of the statistics "
                 "and power of the test"),
    Command(name="power", module="psychoclick.cli.power",
            help="power of the report's tests (or a threshold's precision) against the "
                 "number of participants, over a grid of protocol fields"),
    Command(name="calibrate", module="psychoclick.cli.calibrate",
            help="fit (or --check) the participant population on Table 1"),
    Command(name="press", module="psychoclick.cli.press",
            help="simulate one press on the device: trace, events and figure"),
    Command(name="control", module="psychoclick.cli.control",
            help="reproduce the paper's control experiments (Figs. 6-11)"),
    Command(name="identify", module="psychoclick.cli.identify",
            help="system identification by frequency sweep and circle fits (paper Fig. 5); "
                 "writes a plate file"),
    Command(name="emulate", module="psychoclick.cli.emulate",
            help="be the device: the simulated plate behind the wire protocol, on TCP or a pty"),
    Command(name="device", module="psychoclick.cli.device",
            help="ask a device (hardware or psychoclick emulate) who it is: its hello"),
    Command(name="warmup", module="psychoclick.cli.warmup",
            help="compile the simulation for these protocols now (numba caches it), not in "
                 "their first run"),
)

_BY_NAME = {c.name: c for c in COMMANDS}

#: the end of ``psychoclick --help``: a study from start to report, as a command module's
#: EXAMPLES (tests/cli/test_main.py parses and runs them the same way)
EXAMPLES = """examples:
  psychoclick init my_study --out my_study.yaml
  psychoclick run my_study.yaml --participant human --report
"""
EPILOG = "psychoclick COMMAND --help: the options and examples of one command\n\n" + EXAMPLES


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the line breaks of a command's EXAMPLES epilog; wraps the option help."""


def command(name: str) -> Command:
    """The command ``name`` (KeyError if there is none)."""
    return _BY_NAME[name]


def load(name: str) -> ModuleType:
    """Import the module of command ``name``."""
    return importlib.import_module(command(name).module)


def fill_parser(parser: argparse.ArgumentParser, module: ModuleType) -> None:
    """Give ``parser`` the command's options, description and examples."""
    parser.description = module.HELP
    parser.epilog = module.EXAMPLES
    parser.formatter_class = HelpFormatter
    module.add_arguments(parser)
    parser.set_defaults(run=module.run)


def command_parser(name: str) -> argparse.ArgumentParser:
    """The parser of one command on its own (``prog`` ``psychoclick NAME``)."""
    parser = argparse.ArgumentParser(prog=f"psychoclick {name}")
    fill_parser(parser, load(name))
    return parser


def build_parser(chosen: str | None = None) -> argparse.ArgumentParser:
    """The ``psychoclick`` parser. Every command is listed; only ``chosen`` (if any) is
    imported and given its options, which is all a command line can use."""
    import psychoclick

    parser = argparse.ArgumentParser(prog="psychoclick", description=__doc__.splitlines()[0],
                                     epilog=EPILOG, formatter_class=HelpFormatter)
    parser.add_argument("--version", action="version",
                        version=f"psychoclick {psychoclick.__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for c in COMMANDS:
        p = sub.add_parser(c.name, help=c.help, description=c.help)
        if c.name == chosen:
            fill_parser(p, load(c.name))
    return parser


def _chosen(argv: Sequence[str]) -> str | None:
    """The command named on the command line: the first word that is not an option (the
    top-level options, --help and --version, take no value)."""
    for word in argv:
        if not word.startswith("-"):
            return word if word in _BY_NAME else None
    return None


#: glibc's mallopt parameter for the number of malloc arenas (malloc.h's M_ARENA_MAX)
M_ARENA_MAX = -8
#: the arenas a process keeps: the main thread's and one for all others
MALLOC_ARENAS = 2


def limit_malloc_arenas(environ: Mapping[str, str] | None = None) -> bool:
    """Let glibc's malloc keep at most :data:`MALLOC_ARENAS` arenas (True if set). Each
    thread otherwise gets its own (up to 8 per core), and memory freed into one is reused by
    that thread only: the simulation's batch threads, pyarrow's readers and the main thread
    each kept their own free pages, so every phase of a session (the trials, the merge, the
    check) grew the process on top of the last one's, and a 40-participant session peaked
    1.12x the paper study's (1.04x with two arenas, no slower; issue 15). Not Linux, no
    mallopt, or ``MALLOC_ARENA_MAX`` set by the user (glibc read it already): left alone."""
    import ctypes
    import ctypes.util

    environ = os.environ if environ is None else environ
    if "MALLOC_ARENA_MAX" in environ or not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    return bool(mallopt(M_ARENA_MAX, MALLOC_ARENAS))


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``psychoclick``; ``argv`` is what follows it (default ``sys.argv[1:]``).
    Returns the exit code instead of raising SystemExit, for callers and tests."""
    argv = list(sys.argv[1:] if argv is None else argv)
    # A session's memory must not grow with its length (issue 15). pyarrow's default
    # allocator (mimalloc) keeps the pages of every freed trace batch, which made a
    # 40-participant session peak 1.15x the paper study's; the system allocator returns
    # them (1.05x). Read once when pyarrow loads, so set it before any command imports it;
    # a user's own setting wins.
    os.environ.setdefault("ARROW_DEFAULT_MEMORY_POOL", "system")
    limit_malloc_arenas()
    try:
        args = build_parser(_chosen(argv)).parse_args(argv)
    except SystemExit as exc:  # --help, --version (0) or a usage error (2)
        if exc.code is None:
            return EXIT_OK
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    try:
        return int(args.run(args) or EXIT_OK)
    except PsychoclickError as exc:
        print(f"psychoclick {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_INVALID_INPUT
    except OSError as exc:  # a full disk, a read-only file system, a refused permission
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"psychoclick {args.command}: error: {where}{exc.strerror or exc}",
              file=sys.stderr)
        return EXIT_INVALID_INPUT
    except KeyboardInterrupt:
        print(f"psychoclick {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
