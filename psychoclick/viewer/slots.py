"""Where each trial of a session sits on the recording's three timelines.

Timelines
---------
``trial_time`` (duration)
    ``t_s``, time from the start of the trial. Every trial starts at 0, so on this timeline
    the trials are overlaid (useful for comparing them, or for a replay of one trial).
``session_time`` (duration)
    cumulative time: trial ``k`` starts where trial ``k - 1`` ended (sum of the previous
    trials' trace durations, in ``trials.csv`` order, i.e. the order they were run). Use it
    to play the session back; the time-series views show a window around the time cursor.
``trial`` (sequence)
    the global trial number (row number in ``trials.csv``, practice included). Only the
    per-trial rows carry it (``/trials`` and ``/events``): step through it with the arrow
    keys to walk the trials table and the event log trial by trial. The dense traces are
    not on it, because a sequence timeline would stack a whole trial onto one x value.

A replay of selected trials (``psychoclick replay --trial``) keeps the numbers and the
``session_time`` of the full session, so both recordings agree: the slots are computed from
the whole session and passed to the recording of the selection.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
import rerun as rr

from psychoclick.viewer.inputs import EVENT_TIME_COLUMNS, as_float, check_columns

TRIAL_TIME = "trial_time"
SESSION_TIME = "session_time"
TRIAL_SEQUENCE = "trial"


@dataclass(frozen=True)
class TrialSlot:
    """Where a trial sits in the session.

    Attributes:
        participant: participant id.
        trial_index: 0-based index within the participant's run.
        number: global trial number (row of ``trials.csv``), the ``trial`` timeline.
        offset_s: ``session_time`` of the trial's ``t_s = 0``, s.
        duration_s: length of the trial's trace (or its last event if later), s.
    """

    participant: str
    trial_index: int
    number: int
    offset_s: float
    duration_s: float


@dataclass(frozen=True)
class SessionSlots:
    """The `TrialSlot` of every trial of a session, keyed by (participant, trial_index)."""

    by_trial: Mapping[tuple[str, int], TrialSlot] = field(default_factory=dict)

    def __getitem__(self, key: tuple[str, int]) -> TrialSlot:
        return self.by_trial[key]

    def __contains__(self, key: object) -> bool:
        return key in self.by_trial


def trace_extents(traces: pd.DataFrame) -> pd.DataFrame:
    """Per-trial first/last ``t_s`` and sample count of a traces table.

    Returns a frame indexed by (participant, trial_index) with columns ``t_first_s``,
    ``t_last_s`` and ``n_samples``. Cheap enough to run on the three columns of a whole
    session's ``traces.parquet``.
    """
    if traces.empty:
        index = pd.MultiIndex.from_arrays([[], []], names=["participant", "trial_index"])
        return pd.DataFrame({"t_first_s": [], "t_last_s": [], "n_samples": []}, index=index)
    keys = [traces["participant"].astype(str), traces["trial_index"].astype(np.int64)]
    grouped = traces["t_s"].groupby(keys, sort=False)
    out = pd.DataFrame(
        {"t_first_s": grouped.min(), "t_last_s": grouped.max(), "n_samples": grouped.size()}
    )
    out.index.names = ["participant", "trial_index"]
    return out


def session_slots(trials: pd.DataFrame, extents: pd.DataFrame) -> SessionSlots:
    """Number the trials in ``trials.csv`` order and lay them end to end on ``session_time``.

    Args:
        trials: the session's whole trials table (its row order is the run order).
        extents: `trace_extents` of the session's traces (all trials, not a selection).
    """
    check_columns(trials, ("participant", "trial_index"), "trials")
    clock = SlotClock()
    events = [c for c in EVENT_TIME_COLUMNS if c in trials.columns]
    for row in trials.itertuples(index=False):
        key = (str(row.participant), int(row.trial_index))
        extent = None
        if key in extents.index:
            ext = extents.loc[key]
            extent = (float(ext["t_first_s"]), float(ext["t_last_s"]), int(ext["n_samples"]))
        clock.next(key, extent, [getattr(row, c) for c in events])
    return SessionSlots(clock.slots)


class SlotClock:
    """Lays trials end to end as they come (the recording of a running session): the
    `TrialSlot` of each trial from its trace's extent alone, so that a session streamed
    trial by trial gets the slots `session_slots` computes from its files."""

    def __init__(self) -> None:
        self.slots: dict[tuple[str, int], TrialSlot] = {}
        self._number = 0
        self._offset_s = 0.0

    def next(
        self,
        key: tuple[str, int],
        extent: tuple[float, float, int] | None,
        event_times: Sequence[Any] = (),
    ) -> TrialSlot:
        """The slot of the next trial. ``extent``: (first t_s, last t_s, samples) of its
        trace, None without one; ``event_times``: its f1, f2, release times (s, or empty)."""
        duration = 0.0
        if extent is not None:
            t_first, t_last, n = extent
            # One more sample period, so that the next trial starts where this one ends.
            period = (t_last - t_first) / (n - 1) if n > 1 else 0.0
            duration = t_last + period
        for value in event_times:
            t = as_float(value)
            if math.isfinite(t):
                duration = max(duration, t)
        slot = TrialSlot(key[0], key[1], self._number, self._offset_s, duration)
        self.slots[key] = slot
        self._number += 1
        self._offset_s += duration
        return slot


def to_ns(seconds: npt.ArrayLike) -> np.ndarray:
    """Seconds to integer nanoseconds, rounded (TimeColumn would truncate 0.3e-3 s)."""
    return np.round(np.asarray(seconds, dtype=np.float64) * 1e9).astype(np.int64)


def time_columns(
    t_s: np.ndarray, slot: TrialSlot, *, sequence: bool = False
) -> list[rr.TimeColumn]:
    """The ``trial_time`` and ``session_time`` of a trial's times ``t_s`` (s from its start),
    and with ``sequence`` its number on the ``trial`` timeline."""
    t_ns = to_ns(t_s)
    columns = [
        rr.TimeColumn(TRIAL_TIME, duration=t_ns.astype("timedelta64[ns]")),
        rr.TimeColumn(
            SESSION_TIME, duration=(t_ns + to_ns(slot.offset_s)).astype("timedelta64[ns]")
        ),
    ]
    if sequence:
        columns.append(rr.TimeColumn(TRIAL_SEQUENCE, sequence=np.full(len(t_ns), slot.number)))
    return columns
