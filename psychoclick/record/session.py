"""A session directory read as data: session.json, trials.csv typed by the data format, and
its traces one trial at a time, in any format version.

:func:`read_record` is the one function under every reader of a session (the library's
:func:`psychoclick.read_session`, analysis/, export, replay, the recording): it reads each
file confined and bounded (:mod:`psychoclick.record.files`), gives every trials.csv column
its type from :mod:`psychoclick.record.format`, and brings a session of an older format to
the current columns (a column a version did not have is empty: NaN, <NA> or "", and
``responder`` is session.json's), so a reader handles one table whatever the version.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from psychoclick.errors import SessionError
from psychoclick.record.files import SMALL_FILE_BYTES, Confined
from psychoclick.record.format import (
    FORMAT_COLUMNS,
    FORMAT_VERSION,
    SESSION_FILE,
    TRIAL_COLUMN_NAMES,
    TRIALS_FILE,
)
from psychoclick.record.traces import TraceFile, open_traces
from psychoclick.record.trials import read_trials, typed


def session_json(root: Confined) -> dict[str, Any]:
    """session.json as an object ({} if the directory has none), read bounded."""
    if not root.exists(SESSION_FILE):
        return {}
    try:
        meta = json.loads(root.read_text(SESSION_FILE, max_bytes=SMALL_FILE_BYTES))
    except (json.JSONDecodeError, RecursionError) as exc:
        raise SessionError(f"{root.where(SESSION_FILE)}: not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise SessionError(f"{root.where(SESSION_FILE)}: must be a JSON object")
    return meta


def version_of(meta: dict, header: list[str]) -> int:
    """The format a session was written in: session.json's ``format_version``, else 2 if
    trials.csv has ``response_key`` (psychoclick before the hash chain), else 1."""
    v = meta.get("format_version")
    if isinstance(v, int) and not isinstance(v, bool):
        return v
    return 2 if "response_key" in header else 1


def current_columns(trials: pd.DataFrame, meta: dict, version: int) -> pd.DataFrame:
    """A text table with the current format's columns, in order: those its version lacked
    (or a table written by other software lacks) are empty, ``responder`` is session.json's
    (every session of formats 1 and 2 had one responder), ``valid`` True (every trial of
    theirs counted); columns the format does not know follow."""
    if list(trials.columns[:len(TRIAL_COLUMN_NAMES)]) == list(TRIAL_COLUMN_NAMES):
        return trials
    out = trials.copy()
    filled = {"responder": str(meta.get("responder", "")), "valid": "True"}
    for c in TRIAL_COLUMN_NAMES:
        if c not in out.columns:
            out[c] = filled.get(c, "")
    extra = [c for c in trials.columns if c not in TRIAL_COLUMN_NAMES]
    return out[[*TRIAL_COLUMN_NAMES, *extra]]


@dataclass(eq=False)
class SessionRecord:
    """One session as stored. ``trials``: every row of trials.csv, each column of the data
    format with its type (bool, Int64, float64, str); ``meta``: session.json;
    ``format_version``: the version the session was written in. :meth:`traces` reads one
    trial's 10 kHz traces (float32, as stored)."""

    path: Path
    meta: dict[str, Any]
    format_version: int
    trials: pd.DataFrame
    _traces: TraceFile | None = field(default=None, repr=False)

    def trace_file(self) -> TraceFile:
        """traces.parquet, opened once (confined) and kept for the trials read after."""
        if self._traces is None:
            self._traces = open_traces(self.path)
        return self._traces

    def traces(self, participant: str, trial_index: int) -> pd.DataFrame:
        """One trial's samples (docs/data-format.md's traces columns), in time order."""
        table = self.trace_file().read(str(participant), int(trial_index))
        return table.to_pandas().sort_values("t_s", kind="stable").reset_index(drop=True)

    def close(self) -> None:
        if self._traces is not None:
            self._traces.close()
            self._traces = None

    def __enter__(self) -> SessionRecord:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_record(path: str | Path, *, as_text: bool = False) -> SessionRecord:
    """A session directory (or the directory of a trials.csv given alone) as a
    :class:`SessionRecord`; ``as_text``: every cell as written (what an export copies).
    A SessionError line for a file that is missing, a link, special, too large or not the
    data format."""
    path = Path(path)
    directory, name = (path.parent, path.name) if path.suffix == ".csv" else (path, TRIALS_FILE)
    with Confined(directory) as root:
        meta = session_json(root)
        text = read_trials(root, as_text=True, name=name)
    version = version_of(meta, list(text.columns))
    if version not in FORMAT_COLUMNS:
        raise SessionError(f"{directory}: data format {version}, which this psychoclick does "
                           f"not know (it reads 1 to {FORMAT_VERSION}); update psychoclick")
    text = current_columns(text, meta, version)
    return SessionRecord(path=directory, meta=meta, format_version=version,
                         trials=text if as_text else typed(text))

