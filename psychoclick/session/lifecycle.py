"""A session's life cycle after its trials: finalizing, then complete only once every file
verifies; and the repairs a resume can make.

States (``session.json``, each write atomic): ``running`` -> ``finalizing`` -> ``complete``,
or ``aborted``. Finalizing merges the trace parts (:func:`~psychoclick.session.store.
merge_traces`, restartable), completes the recording (logged live into a temporary file
while the trials ran, :func:`open_live_recording`, or written now from the files, one trial
at a time) and renames it, records the sha256 of the data files, and verifies the
directory; only then is ``complete`` written.
A kill at any instant therefore leaves a session that verifies as complete, or one that
``--resume`` finishes with the same files an uninterrupted run writes.

A trace missing for a recorded trial is recomputed from the trial's seed (trials are
deterministic) and kept only if the recomputed trial has the recorded row's physical
values (events, peak force, tactile features); otherwise the repair stops and names them.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import pandas as pd

from psychoclick.errors import SessionError
from psychoclick.record.format import (
    FEATURE_COLUMNS,
    RECORDING_FILE,
    SESSION_FILE,
    TRACE_PARTS_DIR,
    TRACES_FILE,
    TRIALS_FILE,
)
from psychoclick.session.store import (
    csv_value,
    inside,
    merge_traces,
    part_name,
    trace_table,
    utc_now,
    write_atomic,
    write_part_atomic,
)
from psychoclick.session.verify import sha256_file, verify

#: the row values a recomputed trial must reproduce exactly (they depend only on the seed)
PHYSICAL_COLUMNS: tuple[str, ...] = ("t_f1_s", "t_f2_s", "t_release_s", "flags", "peak_force_n",
                                     *(c.name for c in FEATURE_COLUMNS))


def write_meta(session_dir: Path, meta: Mapping) -> None:
    write_atomic(Path(session_dir) / SESSION_FILE, json.dumps(meta, indent=2) + "\n")


def finalize(session_dir: Path, meta: dict, *, rerun: bool, recorder=None) -> pd.DataFrame:
    """Merge, record, hash, verify, then mark complete (module docstring). ``recorder``:
    the live recording of the session's trials (:func:`open_live_recording`), closed here.
    Returns the trials table. Raises SessionError (status left ``finalizing``) if the files
    do not verify."""
    meta["status"] = "finalizing"
    meta["recording"] = bool(rerun)
    write_meta(session_dir, meta)
    merge_traces(session_dir)
    trials = pd.read_csv(session_dir / TRIALS_FILE, keep_default_na=False)
    if rerun:
        write_recording_atomic(session_dir, meta, recorder)
    files = [TRIALS_FILE, TRACES_FILE] + ([RECORDING_FILE] if rerun else [])
    meta["files"] = {name: sha256_file(session_dir / name) for name in files
                     if (session_dir / name).exists()}
    check = verify(session_dir, meta={**meta, "status": "complete"})
    if not check.ok:
        raise SessionError(f"{session_dir}: the session does not verify: {'; '.join(check.problems)}")
    meta["status"] = "complete"
    meta["ended_utc"] = utc_now()
    write_meta(session_dir, meta)
    return trials


def _partial_recording(session_dir: Path) -> Path:
    return Path(session_dir) / f".{RECORDING_FILE}.partial.rrd"


def open_live_recording(session_dir: Path, meta: Mapping):
    """A :class:`~psychoclick.viewer.recording.SessionRecorder` logging into the session's
    temporary recording file, for the runner to feed trial by trial."""
    from psychoclick.viewer.recording import SessionRecorder, default_recording_id, open_recording

    rec = open_recording(_partial_recording(session_dir),
                         default_recording_id(pd.DataFrame(), meta))
    return SessionRecorder(rec, session_meta=meta)


def write_recording_atomic(session_dir: Path, meta: Mapping, recorder=None) -> Path:
    """The rerun recording, completed in (or, without ``recorder``, written from the files
    to) a temporary file and renamed: a kill mid-way never leaves a short recording under
    the real name."""
    from psychoclick.viewer.recording import close_recording, write_session_recording

    tmp = _partial_recording(session_dir)
    if recorder is None:
        write_session_recording(tmp, session_dir, session_meta=dict(meta))
    else:
        try:
            recorder.finish(dict(meta))
        finally:
            close_recording(recorder.rec)
    final = session_dir / RECORDING_FILE
    os.replace(tmp, final)
    return final


def recompute_traces(session_dir: Path, missing: Sequence[tuple[str, int]], redo) -> None:
    """Write the trace parts of ``missing`` (participant, trial_index) trials again.
    ``redo(pid, trial_index)`` returns (TrialResult, the trials.csv row it would write);
    a trial whose recomputed physical values differ from its recorded row is not written,
    and the repair fails naming every such trial."""
    rows = pd.read_csv(session_dir / TRIALS_FILE, keep_default_na=False, dtype=str)
    recorded = {(r["participant"], int(r["trial_index"])): r for r in rows.to_dict("records")}
    part_dir = session_dir / TRACE_PARTS_DIR
    part_dir.mkdir(exist_ok=True)
    differ = []
    for pid, index in missing:
        result, row = redo(pid, index)
        want = recorded[(pid, index)]
        if any(str(csv_value(row[c])) != want[c] for c in PHYSICAL_COLUMNS):
            differ.append((pid, index))
            continue
        write_part_atomic(trace_table(result, pid, index),
                          inside(session_dir, part_dir / part_name(pid, index)))
    if differ:
        raise SessionError(f"{session_dir}: {len(differ)} missing trace(s) cannot be recomputed "
                           f"(the recomputed trial differs from its row): {differ[:10]}")
