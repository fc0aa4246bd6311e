"""``psychoclick replay SESSION_DIR``: look at a session, or some of its trials, in Rerun.

* no option: open the native viewer on the session's ``recording.rrd`` (or, if the runner
  did not write one, on a recording built from ``trials.csv`` and ``traces.parquet``);
* ``--trial N`` (repeatable) selects ``trial_index`` N of every selected participant,
  ``--participant P`` (repeatable) selects participants; both together select their
  intersection (:func:`psychoclick.viewer.replay.build_replay`);
* ``--save FILE.rrd`` writes the recording and opens nothing (open it with
  ``rerun FILE.rrd`` on a machine with a display);
* ``--web`` serves the recording (built from the tables, selection or not) over gRPC and
  the web viewer over HTTP on localhost, prints the URL, and serves until Ctrl-C.

``--save`` and ``--web`` may be combined. Without a display the native viewer cannot start
(it would stall), so the command says what to do instead and exits with 2. Exit codes:
0 done, 1 missing or unreadable session files (or an unwritable --save file), 2 usage
(unknown trial or participant, no display). Tests pass ``environ`` and ``wait`` to
:func:`run` instead of a display and a Ctrl-C.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Mapping
from pathlib import Path

HELP = "look at a session's trials in the rerun viewer"
EXAMPLES = """examples:
  psychoclick replay sessions/paper-20250101T120000Z --participant P03 --trial 12
  psychoclick replay sessions/paper-20250101T120000Z --trial 0 --save first.rrd --web
"""

EXIT_OK = 0
EXIT_SESSION_FILES = 1
EXIT_USAGE = 2

NO_DISPLAY_MESSAGE = (
    "psychoclick replay: no display here (neither DISPLAY nor WAYLAND_DISPLAY is set), so "
    "the Rerun viewer cannot open; use --save FILE.rrd and open it with `rerun FILE.rrd` "
    "on a machine with a display, or --web to serve the web viewer on localhost."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("session_dir", type=Path, metavar="SESSION_DIR",
                        help="session directory")
    parser.add_argument("--trial", dest="trials", type=int, action="append", metavar="N",
                        help="trial_index to replay, of every selected participant "
                             "(repeatable; default: all trials)")
    parser.add_argument("--participant", dest="participants", action="append", metavar="P",
                        help="participant to replay (repeatable; default: all participants)")
    parser.add_argument("--save", type=Path, metavar="FILE.rrd",
                        help="write the recording to this file and open no viewer "
                             "(default: open the viewer)")
    parser.add_argument("--web", action="store_true",
                        help="serve the web viewer on localhost and print its URL "
                             "(default: the native viewer)")
    parser.add_argument("--web-port", type=int, default=9090, metavar="PORT",
                        help="HTTP port of the web viewer (default: %(default)s)")
    parser.add_argument("--grpc-port", type=int, default=9876, metavar="PORT",
                        help="gRPC port the recording is served on (default: %(default)s)")


def run(
    args: argparse.Namespace,
    *,
    environ: Mapping[str, str] | None = None,
    wait: Callable[[], None] | None = None,
) -> int:
    """Replay as ``args`` says; ``environ`` is used to detect a display (default
    ``os.environ``), ``wait`` is called while serving ``--web`` (default: until Ctrl-C).
    Returns the exit code (see the module docstring)."""
    from psychoclick.errors import SessionError
    from psychoclick.session.format import RECORDING_FILE
    from psychoclick.viewer import replay as viewer
    from psychoclick.viewer.inputs import RecordingInputError

    try:
        # The selection is checked first: it only needs trials.csv, and a wrong trial
        # number is worth reporting whatever the display situation.
        viewer.select_trials(viewer.read_trials(args.session_dir),
                             trial_indices=args.trials, participants=args.participants)
        native = args.save is None and not args.web
        if native and not viewer.has_display(environ):
            print(NO_DISPLAY_MESSAGE, file=sys.stderr)
            return EXIT_USAGE
        existing = args.session_dir / RECORDING_FILE
        if native and not (args.trials or args.participants) and existing.is_file():
            viewer.open_in_viewer(existing)
            print(f"opened {existing} in the Rerun viewer")
            return EXIT_OK
        replay = viewer.build_replay(args.session_dir, trials=args.trials,
                                     participants=args.participants)
    except viewer.ReplayError as exc:
        print(f"psychoclick replay: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (SessionError, RecordingInputError) as exc:
        print(f"psychoclick replay: {exc}", file=sys.stderr)
        return EXIT_SESSION_FILES

    what = viewer.describe(replay)
    if args.save is not None:
        try:
            path = replay.save(args.save)
        except OSError as exc:
            print(f"psychoclick replay: cannot write {args.save}: {exc}", file=sys.stderr)
            return EXIT_SESSION_FILES
        print(f"wrote {path} ({what}, {path.stat().st_size / 1e6:.1f} MB)")
    if args.web:
        viewer.serve_web(replay, args.web_port, args.grpc_port, what,
                         wait or viewer.wait_for_interrupt)
    elif args.save is None:
        viewer.spawn_viewer(replay)
        print(f"sent {what} to the Rerun viewer")
    return EXIT_OK
