"""The two input tables of a recording, ``trials.csv`` and ``traces.parquet`` rows, checked
against the data format (`psychoclick.record.format`) and given their key types; and the
lenient readers of single trials.csv values that the event log and the slots share.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from psychoclick.errors import PsychoclickError
from psychoclick.record.format import TRACE_COLUMN_NAMES

REQUIRED_TRIAL_COLUMNS: tuple[str, ...] = ("participant", "trial_index", "f1_n", "f2_n")
"""Columns of ``trials.csv`` the recording cannot do without (the others are optional)."""

EVENT_TIME_COLUMNS: tuple[str, ...] = ("t_f1_s", "t_f2_s", "t_release_s")
"""Columns of ``trials.csv`` with the times of f1, f2 and the release (empty if never)."""


class RecordingInputError(PsychoclickError, ValueError):
    """The trials or traces table does not follow ``docs/data-format.md``."""


def check_columns(frame: pd.DataFrame, required: Sequence[str], name: str) -> None:
    """Raise `RecordingInputError` naming the columns of ``required`` that ``frame`` lacks."""
    missing = [c for c in required if c not in frame.columns]
    if missing:
        raise RecordingInputError(
            f"'{name}' is missing columns {missing} required by docs/data-format.md "
            f"(got {list(frame.columns)})"
        )


def normalize_trials(trials: pd.DataFrame) -> pd.DataFrame:
    """Check the trials table and give its key columns their contract types."""
    check_columns(trials, REQUIRED_TRIAL_COLUMNS, "trials")
    out = trials.reset_index(drop=True).copy()
    out["participant"] = out["participant"].astype(str)
    out["trial_index"] = out["trial_index"].astype(np.int64)
    return out


def normalize_traces(traces: pd.DataFrame) -> pd.DataFrame:
    """Check the traces table (every trace column) and give its key columns their types."""
    check_columns(traces, TRACE_COLUMN_NAMES, "traces")
    out = traces.reset_index(drop=True)
    # Only convert when needed: this runs on whole sessions (millions of rows).
    if not pd.api.types.is_string_dtype(out["participant"]) or out["trial_index"].dtype != np.int64:
        out = out.assign(
            participant=out["participant"].astype(str),
            trial_index=out["trial_index"].astype(np.int64),
        )
    return out


def trial_keys(trials: pd.DataFrame) -> list[tuple[str, int]]:
    """(participant, trial_index) of every row of a normalized trials table."""
    return list(zip(trials["participant"].tolist(), trials["trial_index"].tolist(), strict=True))


def as_float(value: Any) -> float:
    """A trials.csv number; NaN if it is missing or not a number (e.g. an empty t_f2_s)."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def truthy(value: Any) -> bool:
    """A trials.csv boolean (bool, numpy bool or "True"/"False" text); missing is False."""
    if isinstance(value, str):
        return value.strip().lower() in ("true", "1", "yes")
    return bool(value) if value is not None and not pd.isna(value) else False


def first_value(frame: pd.DataFrame, column: str, default: str) -> str:
    """The first row's ``column`` as text, or ``default`` if there is no such value."""
    if column in frame.columns and len(frame):
        return str(frame[column].iloc[0])
    return default
