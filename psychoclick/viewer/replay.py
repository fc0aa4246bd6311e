"""``psychoclick replay SESSION_DIR``: look at a session, or some of its trials, in Rerun.

::

    psychoclick replay SESSION_DIR [--trial N ...] [--participant P ...]
                       [--save FILE.rrd] [--web [--web-port 9090] [--grpc-port 9876]]

* no option: open the native viewer on the session's ``recording.rrd`` (or, if the runner
  did not write one, on a recording built from ``trials.csv`` and ``traces.parquet``);
* ``--trial N`` (repeatable) selects ``trial_index`` N of every selected participant,
  ``--participant P`` (repeatable) selects participants; both together select their
  intersection. The selection is recorded from the stored traces, with the trial numbers
  and ``session_time`` of the full session (see `psychoclick.viewer.recording`);
* ``--save FILE.rrd`` writes the recording and opens nothing (open it with
  ``rerun FILE.rrd`` on a machine with a display);
* ``--web`` serves the recording (built from the tables, selection or not) over gRPC and
  the web viewer over HTTP on localhost, prints the URL, and serves until Ctrl-C.

``--save`` and ``--web`` may be combined. Nothing here reads a clock or sleeps; tests pass
``environ`` and ``wait`` to `replay_main` instead of a display and a Ctrl-C.

Without a display (Linux with neither ``DISPLAY`` nor ``WAYLAND_DISPLAY``) the native viewer
cannot start (it would stall), so the command says what to do instead and exits with 2.
Exit codes: 0 done, 1 missing or unreadable session files (or an unwritable --save
file), 2 usage (unknown trial or participant, no display).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import urllib.parse
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
import rerun as rr
import rerun.blueprint as rrb

from psychoclick.errors import PsychoclickError, SessionError
from psychoclick.viewer.recording import (
    RECORDING_FILENAME,
    TRACE_COLUMNS,
    RecordingInputError,
    RecordingOptions,
    SessionSlots,
    default_recording_id,
    log_session,
    make_blueprint,
    normalize_trials,
    session_slots,
    trace_extents,
    write_recording,
)

TRIALS_FILENAME = "trials.csv"
TRACES_FILENAME = "traces.parquet"
SESSION_FILENAME = "session.json"

EXIT_OK = 0
EXIT_SESSION_FILES = 1
EXIT_USAGE = 2

NO_DISPLAY_MESSAGE = (
    "psychoclick replay: no display here (neither DISPLAY nor WAYLAND_DISPLAY is set), so "
    "the Rerun viewer cannot open; use --save FILE.rrd and open it with `rerun FILE.rrd` "
    "on a machine with a display, or --web to serve the web viewer on localhost."
)

# Text columns of trials.csv: read as text whatever they look like ("001" is a participant
# id, not the number 1), with empty cells as "".
_TEXT_COLUMNS = ("session", "participant", "condition", "response", "flags", "stimulus_parameter")


class ReplayError(PsychoclickError, ValueError):
    """The replay selection names trials or participants the session does not have."""


@dataclass(frozen=True, eq=False)
class Replay:
    """A session, or a selection of its trials, ready to be recorded.

    Attributes:
        session_dir: the session directory.
        trials: the selected rows of ``trials.csv``, in run order.
        traces: the selected trials' rows of ``traces.parquet``.
        session_meta: ``session.json`` (empty if absent).
        slots: numbering and ``session_time`` of the whole session.
        selected: whether a selection was given (else this is the whole session).
        options: decimation of the recording.
    """

    session_dir: Path
    trials: pd.DataFrame
    traces: pd.DataFrame
    session_meta: Mapping[str, Any]
    slots: SessionSlots
    selected: bool
    options: RecordingOptions = field(default_factory=RecordingOptions)

    @property
    def recording_id(self) -> str:
        """Rerun recording id (a selection gets its own, so the viewer keeps both apart)."""
        return default_recording_id(self.trials, self.session_meta)

    @property
    def session_recording(self) -> Path | None:
        """The runner's ``recording.rrd`` of the whole session, if this is it and it exists."""
        path = self.session_dir / RECORDING_FILENAME
        return path if not self.selected and path.is_file() else None

    def blueprint(self) -> rrb.Blueprint:
        """The experimenter's layout, bounds fitted to these trials."""
        return make_blueprint(self.trials, self.traces, self.slots)

    def save(self, path: Path) -> Path:
        """Write the recording to ``path`` (no viewer involved)."""
        return write_recording(
            path,
            self.trials,
            self.traces,
            session_meta=dict(self.session_meta),
            options=self.options,
            slots=self.slots,
            recording_id=self.recording_id,
        )

    def log_to(self, rec: rr.RecordingStream) -> None:
        """Log the recording into an open stream (viewer or gRPC server)."""
        log_session(
            rec,
            self.trials,
            self.traces,
            session_meta=self.session_meta,
            options=self.options,
            slots=self.slots,
        )


def read_trials(session_dir: Path) -> pd.DataFrame:
    """``trials.csv`` of a session, with the contract's text columns as text."""
    path = Path(session_dir) / TRIALS_FILENAME
    if not path.is_file():
        raise SessionError(f"'{TRIALS_FILENAME}' not found in {session_dir}")
    try:
        trials = pd.read_csv(path, dtype={c: str for c in _TEXT_COLUMNS})
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise SessionError(f"cannot read {path}: {exc}") from exc
    for column in _TEXT_COLUMNS:
        if column in trials.columns:
            trials[column] = trials[column].fillna("")
    return normalize_trials(trials)


def read_session_meta(session_dir: Path) -> dict[str, Any]:
    """``session.json`` of a session, or ``{}`` if the session has none."""
    path = Path(session_dir) / SESSION_FILENAME
    if not path.is_file():
        return {}
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SessionError(f"cannot read {path}: {exc}") from exc


def select_trials(
    trials: pd.DataFrame,
    *,
    trial_indices: Sequence[int] | None = None,
    participants: Sequence[str] | None = None,
) -> pd.DataFrame:
    """The rows of ``trials`` in the selection (all rows if nothing is selected).

    Raises:
        ReplayError: a participant or trial index does not exist, listing what exists.
    """
    known = list(pd.unique(trials["participant"]))
    if participants:
        unknown = [p for p in participants if p not in known]
        if unknown:
            raise ReplayError(
                f"unknown participant {_quoted(unknown)}: the session has {_quoted(known)}"
            )
        rows = trials[trials["participant"].isin(list(participants))]
    else:
        rows = trials
    if trial_indices:
        present = set(rows["trial_index"].tolist())
        unknown_trials = [i for i in trial_indices if i not in present]
        if unknown_trials:
            scope = f"participant {_quoted(participants)}" if participants else "the session"
            have = "; ".join(
                f"{p}: {_ranges(sorted(g['trial_index'].tolist()))}"
                for p, g in rows.groupby("participant", sort=False)
            )
            raise ReplayError(
                f"unknown trial_index {', '.join(map(str, unknown_trials))} for {scope} "
                f"(trial indices: {have or 'none'})"
            )
        rows = rows[rows["trial_index"].isin(list(trial_indices))]
    return rows


def build_replay(
    session_dir: Path,
    *,
    trials: list[int] | None = None,
    participants: list[str] | None = None,
    options: RecordingOptions | None = None,
) -> Replay:
    """Read a session directory and select the trials to replay.

    Args:
        session_dir: a session directory (``trials.csv``, ``traces.parquet``, ``session.json``).
        trials: ``trial_index`` values to keep (of every selected participant); None = all.
        participants: participant ids to keep; None = all.
        options: decimation of the recording.

    Raises:
        ReplayError: unknown trial or participant (the message lists what exists).
        SessionError: a session file is missing or unreadable.
    """
    session_dir = Path(session_dir)
    all_trials = read_trials(session_dir)
    chosen = select_trials(all_trials, trial_indices=trials, participants=participants)
    selected = bool(trials) or bool(participants)
    traces_path = session_dir / TRACES_FILENAME
    if not traces_path.is_file():
        raise SessionError(f"'{TRACES_FILENAME}' not found in {session_dir}")
    try:
        if selected:
            # Read only the selected trials' samples, but the whole session's time axis,
            # so that the selection keeps its session_time and trial numbers.
            extents = trace_extents(
                pd.read_parquet(traces_path, columns=["participant", "trial_index", "t_s"])
            )
            filters = [
                ("participant", "in", sorted(set(chosen["participant"]))),
                ("trial_index", "in", sorted({int(i) for i in chosen["trial_index"]})),
            ]
            traces = pd.read_parquet(traces_path, columns=list(TRACE_COLUMNS), filters=filters)
            traces = _only(traces, chosen)
        else:
            traces = pd.read_parquet(traces_path, columns=list(TRACE_COLUMNS))
            extents = trace_extents(traces)
    except (OSError, ValueError) as exc:  # pyarrow raises ArrowInvalid (a ValueError)
        raise SessionError(f"cannot read {traces_path}: {exc}") from exc
    return Replay(
        session_dir=session_dir,
        trials=chosen.reset_index(drop=True),
        traces=traces,
        session_meta=read_session_meta(session_dir),
        slots=session_slots(all_trials, extents),
        selected=selected,
        options=options or RecordingOptions(),
    )


def has_display(environ: Mapping[str, str] | None = None, platform: str | None = None) -> bool:
    """Whether a native viewer window can open (on Linux: an X11 or Wayland display)."""
    environ = os.environ if environ is None else environ
    platform = sys.platform if platform is None else platform
    if platform.startswith(("darwin", "win32", "cygwin")):
        return True
    return bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


def web_viewer_url(grpc_uri: str, web_port: int) -> str:
    """URL of the local web viewer connected to the gRPC server at ``grpc_uri``."""
    return f"http://localhost:{web_port}/?url={urllib.parse.quote(grpc_uri, safe=':/')}"


def make_parser() -> argparse.ArgumentParser:
    """The ``psychoclick replay`` argument parser."""
    parser = argparse.ArgumentParser(
        prog="psychoclick replay",
        description="Open a session, or some of its trials, in the Rerun viewer.",
    )
    parser.add_argument("session_dir", type=Path, metavar="SESSION_DIR")
    parser.add_argument(
        "--trial",
        dest="trials",
        type=int,
        action="append",
        metavar="N",
        help="trial_index to replay (repeatable; of every selected participant)",
    )
    parser.add_argument(
        "--participant",
        dest="participants",
        action="append",
        metavar="P",
        help="participant to replay (repeatable)",
    )
    parser.add_argument(
        "--save", type=Path, metavar="FILE.rrd", help="write the recording, open no viewer"
    )
    parser.add_argument(
        "--web", action="store_true", help="serve the web viewer on localhost and print its URL"
    )
    parser.add_argument("--web-port", type=int, default=9090, help="web viewer port (9090)")
    parser.add_argument("--grpc-port", type=int, default=9876, help="gRPC data port (9876)")
    return parser


def replay_main(
    argv: Sequence[str] | None = None,
    *,
    environ: Mapping[str, str] | None = None,
    wait: Callable[[], None] | None = None,
) -> int:
    """Run ``psychoclick replay``; ``argv`` is what follows ``replay`` on the command line.

    Args:
        argv: arguments (default ``sys.argv[1:]``).
        environ: environment used to detect a display (default ``os.environ``).
        wait: called while serving ``--web``; by default blocks until Ctrl-C.

    Returns:
        The exit code (see the module docstring).
    """
    args = make_parser().parse_args(argv)
    try:
        # The selection is checked first: it only needs trials.csv, and a wrong trial
        # number is worth reporting whatever the display situation.
        select_trials(
            read_trials(args.session_dir),
            trial_indices=args.trials,
            participants=args.participants,
        )
        native = args.save is None and not args.web
        if native and not has_display(environ):
            print(NO_DISPLAY_MESSAGE, file=sys.stderr)
            return EXIT_USAGE
        existing = args.session_dir / RECORDING_FILENAME
        if native and not (args.trials or args.participants) and existing.is_file():
            _open_in_viewer(existing)
            print(f"opened {existing} in the Rerun viewer")
            return EXIT_OK
        replay = build_replay(args.session_dir, trials=args.trials, participants=args.participants)
    except ReplayError as exc:
        print(f"psychoclick replay: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (SessionError, RecordingInputError) as exc:
        print(f"psychoclick replay: {exc}", file=sys.stderr)
        return EXIT_SESSION_FILES

    what = _describe(replay)
    if args.save is not None:
        try:
            path = replay.save(args.save)
        except OSError as exc:
            print(f"psychoclick replay: cannot write {args.save}: {exc}", file=sys.stderr)
            return EXIT_SESSION_FILES
        print(f"wrote {path} ({what}, {path.stat().st_size / 1e6:.1f} MB)")
    if args.web:
        _serve_web(replay, args.web_port, args.grpc_port, what, wait or _wait_for_interrupt)
    elif args.save is None:
        _spawn_viewer(replay)
        print(f"sent {what} to the Rerun viewer")
    return EXIT_OK


# --------------------------------------------------------------------------- internals


def _only(traces: pd.DataFrame, trials: pd.DataFrame) -> pd.DataFrame:
    """Rows of ``traces`` whose (participant, trial_index) is a row of ``trials``.

    The parquet filter selects participants x indices, a superset of the selected pairs.
    """
    wanted = pd.MultiIndex.from_arrays(
        [trials["participant"].astype(str), trials["trial_index"].astype("int64")]
    )
    have = pd.MultiIndex.from_arrays(
        [traces["participant"].astype(str), traces["trial_index"].astype("int64")]
    )
    return traces[have.isin(wanted)].reset_index(drop=True)


def _quoted(values: Sequence[str] | None) -> str:
    return ", ".join(f"'{v}'" for v in (values or []))


def _ranges(values: Sequence[int]) -> str:
    """[0, 1, 2, 5, 7, 8] -> '0-2, 5, 7-8'."""
    parts: list[str] = []
    start = prev = None
    for v in values:
        if start is None:
            start = prev = v
        elif v == prev + 1:
            prev = v
        else:
            parts.append(f"{start}-{prev}" if prev != start else f"{start}")
            start = prev = v
    if start is not None:
        parts.append(f"{start}-{prev}" if prev != start else f"{start}")
    return ", ".join(parts)


def _describe(replay: Replay) -> str:
    n = len(replay.trials)
    who = ", ".join(pd.unique(replay.trials["participant"]))
    return f"{n} trial{'s' if n != 1 else ''} of {who}"


def _viewer_command() -> list[str]:
    """How to start the native viewer: the ``rerun`` entry point next to this Python.

    Launching psychoclick from a virtualenv without activating it leaves ``rerun`` off the
    PATH, where rerun's own spawn would look for it.
    """
    suffix = ".exe" if sys.platform.startswith("win") else ""
    script = Path(sys.executable).with_name(f"rerun{suffix}")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "rerun_cli"]


def _open_in_viewer(path: Path) -> None:
    """Start the native viewer on an .rrd file, detached from this process."""
    subprocess.Popen(
        [*_viewer_command(), str(path)],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def _spawn_viewer(replay: Replay) -> None:
    """Start (or reuse, if one listens on the default port) a native viewer and stream to it."""
    rec = rr.RecordingStream("psychoclick", recording_id=replay.recording_id)
    command = _viewer_command()
    try:
        rr.spawn(
            connect=True,
            recording=rec,
            default_blueprint=replay.blueprint(),
            executable_path=command[0] if len(command) == 1 else None,
        )
        replay.log_to(rec)
        rec.flush()
    finally:
        rec.disconnect()


def _wait_for_interrupt() -> None:
    try:
        threading.Event().wait()
    except KeyboardInterrupt:
        pass


def _serve_web(
    replay: Replay, web_port: int, grpc_port: int, what: str, wait: Callable[[], None]
) -> None:
    rec = rr.RecordingStream("psychoclick", recording_id=replay.recording_id)
    try:
        # The gRPC server buffers everything logged, so a browser opened later sees it all.
        uri = rec.serve_grpc(
            grpc_port=grpc_port, default_blueprint=replay.blueprint(), server_memory_limit="4GiB"
        )
        rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=uri)
        replay.log_to(rec)
        rec.flush()
        print(
            f"serving {what}: open {web_viewer_url(uri, web_port)} in a browser (Ctrl-C to stop)",
            flush=True,
        )
        wait()
    finally:
        rec.disconnect()
