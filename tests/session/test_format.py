"""The data format has one definition (psychoclick/record/format.py): a real session writes
exactly its columns, docs/data-format.md documents exactly them, and the report reads the
same reference statistics (issue 12)."""

import re
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq

from psychoclick.record import format as fmt
from psychoclick.session.runner import run_session

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "data-format.md"

SMALL = """name: fmt
seed: 3
participants: {count: 2}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
design: {repetitions: 1, practice: [C1]}
"""


def _doc_table(section: str) -> list[tuple[str, str, str]]:
    """(column, type, unit) rows of the table under the ``## `section` `` heading."""
    text = DOC.read_text()
    start = text.index(f"## `{section}`")
    end = text.find("\n## ", start + 1)
    rows = []
    for line in text[start:end if end > 0 else None].splitlines():
        m = re.match(r"^\| ([a-z_0-9]+) \| (str|int|float|bool) \| ([^|]+) \|", line)
        if m:
            rows.append((m.group(1), m.group(2), m.group(3).strip()))
    return rows


def _expected(columns) -> list[tuple[str, str, str]]:
    return [(c.name, c.kind, c.unit or "-") for c in columns]


def test_a_real_session_writes_exactly_the_format(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(SMALL)
    s = run_session(f, out=tmp_path / "out", progress=False)
    header = (s.path / fmt.TRIALS_FILE).read_text().splitlines()[0].split(",")
    assert header == list(fmt.TRIAL_COLUMN_NAMES)
    assert pq.read_schema(s.path / fmt.TRACES_FILE).names == list(fmt.TRACE_COLUMN_NAMES)
    names = {p.name for p in s.path.iterdir()}
    assert {fmt.PROTOCOL_FILE, fmt.SESSION_FILE, fmt.TRIALS_FILE, fmt.TRACES_FILE} <= names
    trials = pd.read_csv(s.path / fmt.TRIALS_FILE, keep_default_na=False)
    for c in fmt.columns_of_kind("bool"):
        assert set(trials[c].astype(str)) <= {fmt.TRUE_TEXT, fmt.FALSE_TEXT}
    for c in fmt.columns_of_kind("int"):
        # an empty cell is a value that does not apply (a 2IFC column in a yes/no session)
        cells = trials[c].astype(str).replace("nan", "")
        assert pd.api.types.is_integer_dtype(trials[c]) or all(
            v == "" or float(v).is_integer() for v in cells), c


def test_the_doc_documents_every_column_and_nothing_else():
    assert _doc_table(fmt.TRIALS_FILE) == _expected(fmt.TRIAL_COLUMNS)
    assert _doc_table(fmt.TRACES_FILE.split(" ")[0]) == _expected(fmt.TRACE_COLUMNS)
    text = DOC.read_text()
    for name in (fmt.PROTOCOL_FILE, fmt.SESSION_FILE, fmt.TRACE_PARTS_DIR, fmt.RECORDING_FILE,
                 fmt.PLATE_FILE, *fmt.REFERENCE_STATISTICS):
        assert f"`{name}" in text


def test_the_report_and_the_protocol_schema_read_the_same_reference_statistics():
    from analysis.table import TABLE1_COLUMNS
    from psychoclick.experiment.schema import ReferenceRow

    assert TABLE1_COLUMNS[1:] == fmt.REFERENCE_STATISTICS
    assert tuple(ReferenceRow.model_fields) == fmt.REFERENCE_STATISTICS
