"""The trials on the recording's timelines (psychoclick.viewer.slots)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from psychoclick.viewer.inputs import RecordingInputError
from psychoclick.viewer.slots import (
    SESSION_TIME,
    TRIAL_SEQUENCE,
    TRIAL_TIME,
    session_slots,
    time_columns,
    trace_extents,
)


def _traces(lengths: dict[tuple[str, int], int]) -> pd.DataFrame:
    return pd.concat(
        [
            pd.DataFrame({"participant": p, "trial_index": i, "t_s": np.arange(n) * 1e-4})
            for (p, i), n in lengths.items()
        ],
        ignore_index=True,
    )


def test_trials_are_laid_end_to_end_in_run_order() -> None:
    traces = _traces({("P01", 0): 100, ("P02", 0): 300, ("P01", 1): 200})
    trials = pd.DataFrame(
        {
            "participant": ["P02", "P01", "P01", "P03"],  # run order, not sorted
            "trial_index": [0, 1, 0, 0],
            # P01 trial 0 released after its trace ended; P03 has no trace at all.
            "t_release_s": [np.nan, 0.01, 0.05, 0.002],
        }
    )
    slots = session_slots(trials, trace_extents(traces))
    assert [slots[k].number for k in [("P02", 0), ("P01", 1), ("P01", 0), ("P03", 0)]] == [
        0, 1, 2, 3,
    ]  # fmt: skip
    # A trace of n samples lasts n sample periods; an event after it extends the slot.
    np.testing.assert_allclose(
        [slots[k].duration_s for k in [("P02", 0), ("P01", 1), ("P01", 0), ("P03", 0)]],
        [0.03, 0.02, 0.05, 0.002],
    )
    np.testing.assert_allclose(
        [slots[k].offset_s for k in [("P02", 0), ("P01", 1), ("P01", 0), ("P03", 0)]],
        [0.0, 0.03, 0.05, 0.10],
    )
    assert ("P09", 0) not in slots


def test_extents_of_no_traces_and_missing_keys() -> None:
    empty = trace_extents(pd.DataFrame({"participant": [], "trial_index": [], "t_s": []}))
    assert len(empty) == 0 and list(empty.columns) == ["t_first_s", "t_last_s", "n_samples"]
    with pytest.raises(RecordingInputError, match="trial_index"):
        session_slots(pd.DataFrame({"participant": ["P01"]}), empty)


def test_time_columns_round_to_nanoseconds() -> None:
    slot = session_slots(
        pd.DataFrame({"participant": ["P01", "P01"], "trial_index": [0, 1]}),
        trace_extents(_traces({("P01", 0): 3, ("P01", 1): 3})),
    )[("P01", 1)]
    columns = time_columns(np.asarray([0.0, 0.0157]), slot, sequence=True)
    names = [c.timeline_name() for c in columns]
    assert names == [TRIAL_TIME, SESSION_TIME, TRIAL_SEQUENCE]
    trial_ns = columns[0].as_arrow_array().cast("int64").to_pylist()
    session_ns = columns[1].as_arrow_array().cast("int64").to_pylist()
    # 0.0157 s * 1e9 is 15699999.999999998 ns: rounded, not cut to 15699999.
    assert trial_ns == [0, 15_700_000]
    assert session_ns == [300_000, 16_000_000]
    assert columns[2].as_arrow_array().to_pylist() == [1, 1]
