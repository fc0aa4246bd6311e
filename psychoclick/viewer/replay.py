"""A session, or some of its trials, in Rerun: read and select the trials, build the
recording, and show it (native viewer, ``.rrd`` file or web viewer on localhost).

* :func:`build_replay` reads a session directory (``trials.csv``, ``traces.parquet``,
  ``session.json``) and selects trials: ``trials`` (``trial_index`` values of every selected
  participant) and ``participants``; both together select their intersection. A selection
  is recorded from the stored traces, with the trial numbers and ``session_time`` of the
  full session (see `psychoclick.viewer.recording`); the whole session is recorded from its
  files one trial at a time (`psychoclick.viewer.recording.write_session_recording`);
* :meth:`Replay.save` writes the recording to a file and opens nothing;
* :func:`open_in_viewer` opens an existing ``.rrd`` in the native viewer, :func:`spawn_viewer`
  streams a replay to one; both raise :class:`ViewerError` when the viewer does not start,
  so that nobody is told it opened when it did not;
* :func:`serve_web` serves it with the web viewer on one address (127.0.0.1 by default,
  :mod:`psychoclick.viewer.web`) until ``wait`` returns.

Without a usable display the native viewer cannot start and the SDK would wait for it
forever: :func:`has_display` says whether one is configured, :func:`display_problem`
(:mod:`psychoclick.viewer.display`) whether it answers, in bounded time. Every wait here is
bounded; nothing reads a clock. The command line is :mod:`psychoclick.cli.replay`.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import rerun as rr

from psychoclick.errors import PsychoclickError, SessionError
from psychoclick.record.format import (
    RECORDING_FILE,
    SESSION_FILE,
    TRACE_COLUMN_NAMES,
    TRACES_FILE,
    TRIALS_FILE,
)
from psychoclick.record.traces import TracePiece, open_traces
from psychoclick.viewer.decimation import RecordingOptions
from psychoclick.viewer.display import display_problem, has_display
from psychoclick.viewer.inputs import normalize_trials
from psychoclick.viewer.recording import (
    default_recording_id,
    log_session,
    log_stored_session,
    session_trials,
    write_recording,
    write_session_recording,
)
from psychoclick.viewer.slots import SessionSlots, session_slots
from psychoclick.viewer.web import (
    WebAddresses,
    WebServeError,
    last_message,
    serve_rrd,
    web_viewer_url,
)

__all__ = [  # the display and web helpers are part of this module's interface
    "Replay", "ReplayError", "ViewerError", "WebAddresses", "WebServeError", "build_replay",
    "describe", "display_problem", "has_display", "open_in_viewer", "read_session_meta",
    "read_trials", "select_trials", "serve_web", "spawn_viewer", "wait_for_interrupt",
    "web_viewer_url",
]

#: a viewer still running this long after its start has opened (one that cannot open its
#: window exits within a second: "Failed to open connection to X server")
VIEWER_START_S = 2.0
#: streaming a selection to a spawned viewer; beyond this it is not listening
VIEWER_FLUSH_TIMEOUT_S = 120.0

# Text columns of trials.csv: read as text whatever they look like ("001" is a participant
# id, not the number 1), with empty cells as "".
class ReplayError(PsychoclickError, ValueError):
    """The replay selection names trials or participants the session does not have."""


class ViewerError(PsychoclickError, RuntimeError):
    """The native viewer did not start, or did not take the recording."""


@dataclass(frozen=True, eq=False)
class Replay:
    """A session, or a selection of its trials, ready to be recorded.

    Attributes:
        session_dir: the session directory.
        trials: the selected rows of ``trials.csv``, in run order.
        traces: the selected trials' rows of ``traces.parquet``; None for the whole
            session, which is read from its files one trial at a time.
        session_meta: ``session.json`` (empty if absent).
        slots: numbering and ``session_time`` of the whole session.
        selected: whether a selection was given (else this is the whole session).
        options: decimation of the recording.
    """

    session_dir: Path
    trials: pd.DataFrame
    traces: pd.DataFrame | None
    session_meta: Mapping[str, Any]
    slots: SessionSlots
    selected: bool
    options: RecordingOptions = field(default_factory=RecordingOptions)

    @property
    def recording_id(self) -> str:
        """Rerun recording id (a selection gets its own, so the viewer keeps both apart)."""
        return default_recording_id(self.trials, self.session_meta, selection=self.selected)

    @property
    def session_recording(self) -> Path | None:
        """The runner's ``recording.rrd`` of the whole session, if this is it and it exists."""
        path = self.session_dir / RECORDING_FILE
        return path if not self.selected and path.is_file() else None

    def save(self, path: Path) -> Path:
        """Write the recording to ``path`` (no viewer involved)."""
        if self.traces is None:
            return write_session_recording(path, self.session_dir,
                                           session_meta=self.session_meta, options=self.options)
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
        """Log the recording, blueprint included, into an open stream (viewer or gRPC
        server)."""
        if self.traces is None:
            meta = {"session": self.session_dir.name, **self.session_meta}
            log_stored_session(rec, self.session_dir, session_trials(self.session_dir),
                               session_meta=meta, options=self.options)
            return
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
    from psychoclick.record.session import read_record

    if not (Path(session_dir) / TRIALS_FILE).exists():
        raise SessionError(f"'{TRIALS_FILE}' not found in {session_dir}")
    # the one reader: confined (no link, no FIFO, bounded), every column typed by the data
    # format, an older format brought to the current columns
    return normalize_trials(read_record(session_dir).trials)


def read_session_meta(session_dir: Path) -> dict[str, Any]:
    """``session.json`` of a session, or ``{}`` if the session has none."""
    from psychoclick.record.files import SMALL_FILE_BYTES, Confined

    path = Path(session_dir) / SESSION_FILE
    with Confined(session_dir) as root:
        if not root.exists(SESSION_FILE):
            return {}
        text = root.read_text(SESSION_FILE, max_bytes=SMALL_FILE_BYTES)
    try:
        meta = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise SessionError(f"cannot read {path}: {exc}") from exc
    if not isinstance(meta, dict):
        raise SessionError(f"cannot read {path}: not a JSON object")
    return meta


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
    traces_path = session_dir / TRACES_FILE
    if not traces_path.exists() and not traces_path.is_symlink():
        raise SessionError(f"'{TRACES_FILE}' not found in {session_dir}")
    try:
        # The whole session's time axis from the file's index, so that a selection keeps
        # its session_time and trial numbers; then only the selected trials' samples.
        with open_traces(session_dir) as trace_file:
            extents = _extents(trace_file.index)
            traces = None
            if selected:
                keys = sorted({(str(p), int(i)) for p, i in
                               zip(chosen["participant"], chosen["trial_index"], strict=True)})
                tables = [trace_file.read(*k) for k in keys if k in trace_file.index]
                traces = (pa.concat_tables(tables).select(list(TRACE_COLUMN_NAMES)).to_pandas()
                          if tables else pd.DataFrame(columns=list(TRACE_COLUMN_NAMES)))
                traces = _only(traces, chosen)
    except (OSError, ValueError, KeyError) as exc:  # pyarrow raises ArrowInvalid (a ValueError)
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


def describe(replay: Replay) -> str:
    """What a replay shows, for messages: '3 trials of P01, P02'."""
    n = len(replay.trials)
    who = ", ".join(pd.unique(replay.trials["participant"]))
    return f"{n} trial{'s' if n != 1 else ''} of {who}"


def open_in_viewer(path: Path) -> None:
    """Start the native viewer on an .rrd file, detached from this process.

    Raises:
        ViewerError: the viewer failed within :data:`VIEWER_START_S` (its last message).
    """
    # Its messages go to an unlinked file: a pipe would break once we are gone.
    with tempfile.TemporaryFile() as log:
        process = subprocess.Popen(
            [*_viewer_command(), str(path)],
            start_new_session=True,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=log,
        )
        try:
            code = process.wait(timeout=VIEWER_START_S)
        except subprocess.TimeoutExpired:
            return  # still running: its window is open
        if code != 0:  # 0: handed the file to a viewer already running, and left
            raise ViewerError(f"the Rerun viewer did not open (exit {code}): {last_message(log)}")


def spawn_viewer(replay: Replay) -> None:
    """Start (or reuse, if one listens on the default port) a native viewer and stream to it.

    Raises:
        ViewerError: the viewer did not take the recording within
            :data:`VIEWER_FLUSH_TIMEOUT_S` (it did not start).
    """
    rec = rr.RecordingStream("psychoclick", recording_id=replay.recording_id)
    command = _viewer_command()
    try:
        rr.spawn(
            connect=True,
            recording=rec,
            executable_path=command[0] if len(command) == 1 else None,
        )
        replay.log_to(rec)
        try:
            rec.flush(timeout_sec=VIEWER_FLUSH_TIMEOUT_S)
        except RuntimeError as exc:  # what rerun raises when the flush times out
            raise ViewerError(f"the Rerun viewer did not take the recording within "
                              f"{VIEWER_FLUSH_TIMEOUT_S:g} s (did it start?)") from exc
    finally:
        rec.disconnect()


def wait_for_interrupt() -> None:
    """Block until Ctrl-C (how :func:`serve_web` serves by default)."""
    try:
        threading.Event().wait()
    except KeyboardInterrupt:
        pass


def serve_web(
    replay: Replay,
    addresses: WebAddresses,
    what: str,
    wait: Callable[[], None],
    *,
    saved: Path | None = None,
) -> None:
    """Serve ``replay`` (the recording file ``saved`` if it was just written, else a
    temporary one) with the web viewer at ``addresses``, print the URL and where it really
    listens, and keep serving until ``wait()`` returns.

    Raises:
        WebServeError: a port is taken, or the server did not start.
    """

    def announce(url: str) -> None:
        print(f"serving {what}: open {url} in a browser (listening on {addresses.listening}; "
              f"Ctrl-C to stop)", flush=True)

    if saved is not None:
        serve_rrd(saved, addresses, announce=announce, wait=wait)
        return
    with tempfile.TemporaryDirectory(prefix="psychoclick-replay-") as scratch:
        path = replay.save(Path(scratch) / "replay.rrd")
        serve_rrd(path, addresses, announce=announce, wait=wait)


# --------------------------------------------------------------------------- internals


def _extents(index: Mapping[tuple[str, int], Sequence[TracePiece]]) -> pd.DataFrame:
    """`psychoclick.viewer.slots.trace_extents` from a traces.parquet's index (its footer)."""
    keys = list(index)
    out = pd.DataFrame(
        {
            "t_first_s": [min(p.t_first_s for p in index[k]) for k in keys],
            "t_last_s": [max(p.t_last_s for p in index[k]) for k in keys],
            "n_samples": [sum(p.length for p in index[k]) for k in keys],
        },
        index=pd.MultiIndex.from_tuples(keys, names=["participant", "trial_index"])
        if keys else pd.MultiIndex.from_arrays([[], []], names=["participant", "trial_index"]),
    )
    return out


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


def _viewer_command() -> list[str]:
    """How to start the native viewer: the ``rerun`` entry point next to this Python.

    Launching psychoclick from a virtualenv without activating it leaves ``rerun`` off the
    PATH, where rerun's own spawn would look for it.
    """
    suffix = ".exe" if sys.platform.startswith("win") else ""
    script = Path(sys.executable).with_name(f"rerun{suffix}")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "rerun_cli"]
