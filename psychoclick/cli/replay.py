"""``psychoclick replay SESSION_DIR``: look at a session, or some of its trials, in Rerun.

* no option: open the native viewer on the session's ``recording.rrd`` (or, if the runner
  did not write one, on a recording built from ``trials.csv`` and ``traces.parquet``);
* ``--trial N`` (repeatable) selects ``trial_index`` N of every selected participant,
  ``--participant P`` (repeatable) selects participants; both together select their
  intersection (:func:`psychoclick.viewer.replay.build_replay`);
* ``--save FILE.rrd`` writes the recording and opens nothing (open it with
  ``rerun FILE.rrd`` on a machine with a display);
* ``--web`` serves the recording (built from the tables, selection or not) over gRPC and
  the web viewer over HTTP on 127.0.0.1 (``--bind ADDR`` for another address, 0.0.0.0 for
  every interface), prints the URL and where it listens, and serves until Ctrl-C.

``--save`` and ``--web`` may be combined. Without a usable display (none configured, or
one that does not answer within seconds: :func:`psychoclick.viewer.display.display_problem`)
the native viewer cannot start (the SDK would wait for it forever), so the command says what
to do instead and exits with 2; it says the viewer opened only when it did. Every outcome
is one line. Exit codes: 0 done, 1 missing or unreadable session files, an unwritable
--save file, a viewer or web server that did not start, 2 usage (a bad option, unknown trial
or participant, no usable display). Tests pass ``environ`` and ``wait`` to :func:`run`
instead of a display and a Ctrl-C.
"""

from __future__ import annotations

import argparse
import ipaddress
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

# Literals, so that --help imports nothing (psychoclick.viewer.web has the same; a test
# checks that they agree).
DEFAULT_BIND = "127.0.0.1"
DEFAULT_WEB_PORT = 9090
DEFAULT_GRPC_PORT = 9876

INSTEAD = ("use --save FILE.rrd and open it with `rerun FILE.rrd` on a machine with a "
           "display, or --web to serve the web viewer on localhost.")
NO_DISPLAY_MESSAGE = (
    "psychoclick replay: no display here (neither DISPLAY nor WAYLAND_DISPLAY is set), so "
    f"the Rerun viewer cannot open; {INSTEAD}"
)


def _port(text: str) -> int:
    """A TCP port, 1 to 65535, as a usage error otherwise."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text[:40]!r}") from None
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"a port is 1 to 65535 (got {text[:40]})")
    return port


def _address(text: str) -> str:
    """An IP address to listen on (IPv4 or IPv6)."""
    try:
        return str(ipaddress.ip_address(text))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"not an IP address: {text[:40]!r} (e.g. 127.0.0.1, 0.0.0.0 for every interface)"
        ) from None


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
                        help="serve the web viewer (on --bind) and print its URL "
                             "(default: the native viewer)")
    parser.add_argument("--bind", type=_address, default=DEFAULT_BIND, metavar="ADDR",
                        help="IP address --web listens on; 0.0.0.0 opens it to the network "
                             "(default: %(default)s, this machine only)")
    parser.add_argument("--web-port", type=_port, default=DEFAULT_WEB_PORT, metavar="PORT",
                        help="HTTP port of the web viewer, 1-65535 (default: %(default)s)")
    parser.add_argument("--grpc-port", type=_port, default=DEFAULT_GRPC_PORT, metavar="PORT",
                        help="gRPC port the recording is served on, 1-65535 "
                             "(default: %(default)s)")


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
    from psychoclick.record.format import RECORDING_FILE
    from psychoclick.viewer import replay as viewer
    from psychoclick.viewer.inputs import RecordingInputError

    if args.save is not None and args.save.is_dir():
        return _fail(f"cannot write {args.save}: it is a directory (--save needs a file "
                     f"name, e.g. {args.save / 'replay.rrd'})", EXIT_SESSION_FILES)
    try:
        # The selection is checked first: it only needs trials.csv, and a wrong trial
        # number is worth reporting whatever the display situation.
        viewer.select_trials(viewer.read_trials(args.session_dir),
                             trial_indices=args.trials, participants=args.participants)
        native = args.save is None and not args.web
        if native and not viewer.has_display(environ):
            print(NO_DISPLAY_MESSAGE, file=sys.stderr)
            return EXIT_USAGE
        if native:
            problem = viewer.display_problem(environ)
            if problem is not None:
                return _fail(f"no usable display: {problem}, so the Rerun viewer cannot "
                             f"open; {INSTEAD}", EXIT_USAGE)
        existing = args.session_dir / RECORDING_FILE
        if native and not (args.trials or args.participants) and existing.is_file():
            viewer.open_in_viewer(existing)
            print(f"opened {existing} in the Rerun viewer")
            return EXIT_OK
        replay = viewer.build_replay(args.session_dir, trials=args.trials,
                                     participants=args.participants)
    except viewer.ReplayError as exc:
        return _fail(exc, EXIT_USAGE)
    except (SessionError, RecordingInputError, viewer.ViewerError) as exc:
        return _fail(exc, EXIT_SESSION_FILES)

    what = viewer.describe(replay)
    saved = None
    if args.save is not None:
        try:
            saved = replay.save(args.save)
        except (OSError, RuntimeError) as exc:  # rerun reports a file it cannot create
            return _fail(f"cannot write {args.save}: {exc}", EXIT_SESSION_FILES)
        print(f"wrote {saved} ({what}, {saved.stat().st_size / 1e6:.1f} MB)")
    try:
        if args.web:
            addresses = viewer.WebAddresses(bind=args.bind, web_port=args.web_port,
                                            grpc_port=args.grpc_port)
            viewer.serve_web(replay, addresses, what, wait or viewer.wait_for_interrupt,
                             saved=saved)
        elif args.save is None:
            viewer.spawn_viewer(replay)
            print(f"sent {what} to the Rerun viewer")
    except (viewer.ViewerError, viewer.WebServeError) as exc:
        return _fail(exc, EXIT_SESSION_FILES)
    return EXIT_OK


def _fail(message: object, code: int) -> int:
    """Say ``message`` on one line of stderr; return ``code``."""
    print(f"psychoclick replay: {' '.join(str(message).split())}", file=sys.stderr)
    return code
