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

from collections.abc import Mapping, Sequence

import pandas as pd

from psychoclick.errors import SessionError
from psychoclick.record.files import Confined
from psychoclick.record.format import (
    PHYSICAL_COLUMNS,
    RECORDING_FILE,
    TRACE_PARTS_DIR,
    TRACES_FILE,
    TRIALS_FILE,
)
from psychoclick.record.trials import read_trials
from psychoclick.session.meta import write_meta
from psychoclick.session.recording import Recording
from psychoclick.session.store import (
    TrialWriter,
    csv_value,
    merge_traces,
    trace_table,
    utc_now,
    write_part,
)
from psychoclick.session.verify import sha256_file, verify


def finalize(root: Confined, meta: dict, writer: TrialWriter, *,
             recording: Recording | None, live: bool) -> pd.DataFrame:
    """Merge, record, hash, verify, then mark complete (module docstring). ``recording``:
    where the recording goes (None: none); ``live``: it was fed the trials as they ran
    (:func:`start_live_recording`), else it is written from the files now. Returns the
    trials table (text). Raises SessionError (status left ``finalizing``) if the files do
    not verify."""
    meta["status"] = "finalizing"
    meta["recording"] = recording is not None
    meta["trials_chain"] = writer.chain_record()
    write_meta(root, meta)
    merge_traces(root)
    trials = read_trials(root, as_text=True)
    if recording is not None:
        write_recording_atomic(root, meta, recording, live=live)
    files = [TRIALS_FILE, TRACES_FILE] + ([RECORDING_FILE] if recording is not None else [])
    meta["files"] = {name: sha256_file(root, name) for name in files if root.exists(name)}
    check = verify(root.path, meta={**meta, "status": "complete"})
    if not check.ok:
        raise SessionError(f"{root.path}: the session does not verify: {'; '.join(check.problems)}")
    meta["status"] = "complete"
    meta["ended_utc"] = utc_now()
    write_meta(root, meta)
    return trials


#: the recording while it is written, renamed to recording.rrd once complete
PARTIAL_RECORDING = f".{RECORDING_FILE}.partial.rrd"


def start_live_recording(root: Confined, meta: Mapping, recording: Recording) -> None:
    """Open the recording into the session's temporary recording file, for the runner to
    feed trial by trial."""
    root.unlink(PARTIAL_RECORDING, missing_ok=True)  # a link planted there is not written through
    recording.start(root.where(PARTIAL_RECORDING), meta)


def write_recording_atomic(root: Confined, meta: Mapping, recording: Recording, *,
                           live: bool) -> None:
    """The recording, completed in (or, not ``live``, written from the files to) a
    temporary file and renamed: a kill mid-way never leaves a short recording under the
    real name."""
    if live:
        recording.finish(dict(meta))
    else:
        root.unlink(PARTIAL_RECORDING, missing_ok=True)
        recording.write_from_files(root.where(PARTIAL_RECORDING), root.path, dict(meta))
    if root.kind(PARTIAL_RECORDING) != "a regular file":
        raise SessionError(f"{root.where(PARTIAL_RECORDING)}: the recording was not written as "
                           f"a regular file")
    root.replace(PARTIAL_RECORDING, RECORDING_FILE)


def recompute_traces(root: Confined, missing: Sequence[tuple[str, int]], redo) -> None:
    """Write the trace parts of ``missing`` (participant, trial_index) trials again.
    ``redo(pid, trial_index)`` returns (TrialResult, the trials.csv row it would write);
    a trial whose recomputed physical values differ from its recorded row is not written,
    and the repair fails naming every such trial."""
    rows = read_trials(root, as_text=True)
    recorded = {(r["participant"], int(r["trial_index"])): r for r in rows.to_dict("records")}
    differ = []
    with root.subdir(TRACE_PARTS_DIR, create=True) as parts:
        for pid, index in missing:
            result, row = redo(pid, index)
            want = recorded[(pid, index)]
            if any(str(csv_value(row[c])) != want[c] for c in PHYSICAL_COLUMNS):
                differ.append((pid, index))
                continue
            write_part(parts, trace_table(result, pid, index), pid, index)
    if differ:
        raise SessionError(f"{root.path}: {len(differ)} missing trace(s) cannot be recomputed "
                           f"(the recomputed trial differs from its row): {differ[:10]}")
