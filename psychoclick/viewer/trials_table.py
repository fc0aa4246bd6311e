"""The ``/trials`` entity: the trials.csv rows as typed AnyValues, one row per trial at its
start, for the viewer's dataframe view (walk it on the ``trial`` timeline)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
import rerun as rr

from psychoclick.record.format import trial_column
from psychoclick.viewer.inputs import trial_keys
from psychoclick.viewer.slots import (
    SESSION_TIME,
    TRIAL_SEQUENCE,
    TRIAL_TIME,
    SessionSlots,
    TrialSlot,
    to_ns,
)

TRIALS_ENTITY = "/trials"


def column_kind(name: str) -> str:
    """The type of the trials.csv column ``name``: its kind in `psychoclick.record.format`,
    "str" for a column the format does not define (text holds any value)."""
    try:
        return trial_column(name).kind
    except KeyError:
        return "str"


def column_values(series: pd.Series) -> np.ndarray | list[str]:
    """A trials.csv column as a typed array for AnyValues.

    The type follows the column's *name* (`column_kind`), never the values found: rerun
    registers one type per AnyValues field for the whole process, so a column that is
    empty in one session (text) and numeric in the next must not change type."""
    kind = column_kind(str(series.name))
    if kind == "bool":
        return series.astype(str).str.lower().isin(("true", "1")).to_numpy(dtype=bool)
    if kind == "int":
        # -1 for a missing integer: AnyValues has no null for an int64 column.
        return pd.to_numeric(series, errors="coerce").fillna(-1).to_numpy(dtype=np.int64)
    if kind == "float":
        return pd.to_numeric(series, errors="coerce").to_numpy(dtype=np.float64, na_value=np.nan)
    return ["" if pd.isna(v) else str(v) for v in series]


def log_trials_table(rec: rr.RecordingStream, trials: pd.DataFrame, slots: SessionSlots) -> None:
    """One ``/trials`` row per trial, at its start, on all three timelines, with the
    trial's ``trial_number`` (its row in the whole session's trials.csv)."""
    log_trial_rows(rec, trials, [slots[key] for key in trial_keys(trials)])


def log_trial_rows(rec: rr.RecordingStream, rows: pd.DataFrame, slots: Sequence[TrialSlot]) -> None:
    """`log_trials_table` for some rows and their slots (a recording written in chunks)."""
    offsets = to_ns([s.offset_s for s in slots])
    indexes = [
        rr.TimeColumn(TRIAL_SEQUENCE, sequence=[s.number for s in slots]),
        rr.TimeColumn(SESSION_TIME, duration=offsets.astype("timedelta64[ns]")),
        rr.TimeColumn(TRIAL_TIME, duration=np.zeros(len(slots), dtype="timedelta64[ns]")),
    ]
    values = {str(c): column_values(rows[c]) for c in rows.columns}
    values["trial_number"] = np.asarray([s.number for s in slots], dtype=np.int64)
    rec.send_columns(TRIALS_ENTITY, indexes=indexes, columns=rr.AnyValues.columns(**values))
