"""The ``/trials`` entity: trials.csv typed by psychoclick.record.format."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from psychoclick.record.format import FALSE_TEXT, TRIAL_COLUMNS, TRUE_TEXT, trial_column
from psychoclick.viewer.recording import write_recording
from psychoclick.viewer.trials_table import TRIALS_ENTITY, column_kind, column_values

ARROW_TYPES = {"bool": pa.bool_(), "int": pa.int64(), "float": pa.float64(), "str": pa.string()}


def test_every_format_column_has_its_format_kind() -> None:
    for column in TRIAL_COLUMNS:
        assert column_kind(column.name) == column.kind, column.name
    # A column the format does not define is text, whatever its name looks like.
    assert column_kind("experimenter_note") == "str"
    assert column_kind("extra_force_n") == "str"


@pytest.mark.parametrize("column", TRIAL_COLUMNS, ids=lambda c: c.name)
def test_values_of_a_column_as_read_from_csv(column) -> None:
    """Text cells as read with dtype=str (the empty cell is NaN): typed by the column's kind."""
    cells = {"bool": [TRUE_TEXT, FALSE_TEXT, np.nan], "int": ["3", "-1", np.nan],
             "float": ["0.25", "1e-3", np.nan], "str": ["a", "001", np.nan]}[column.kind]  # fmt: skip
    values = column_values(pd.Series(cells, name=column.name, dtype=object))
    expected = {
        "bool": np.asarray([True, False, False]),
        "int": np.asarray([3, -1, -1], dtype=np.int64),  # missing -> -1
        "float": np.asarray([0.25, 1e-3, np.nan]),
        "str": ["a", "001", ""],
    }[column.kind]
    if column.kind == "str":
        assert values == expected
    else:
        assert values.dtype == expected.dtype
        np.testing.assert_array_equal(values, expected)


def test_recorded_trials_table_types(tables, tmp_path: Path) -> None:
    trials, traces, meta = tables
    trials = trials.assign(experimenter_note=["ok"] * len(trials))
    out = write_recording(tmp_path / "t.rrd", trials, traces, session_meta=meta)
    schemas = [
        c.to_record_batch().schema
        for c in RrdReader(out).stream().to_chunks()
        if c.entity_path == TRIALS_ENTITY
    ]
    fields = {f.name: f.type for schema in schemas for f in schema}
    for name in trials.columns:
        kind = trial_column(name).kind if name != "experimenter_note" else "str"
        assert fields[name] == pa.list_(ARROW_TYPES[kind]), name
    assert fields["trial_number"] == pa.list_(pa.int64())
