"""The index of a traces.parquet (psychoclick.record.traces.trace_index): by reading the key
columns of the row groups of whole trials the runner writes (or of any other layout), from
the footer alone for the one-row-group-per-trial files psychoclick wrote before."""

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from psychoclick.errors import SessionError
from psychoclick.record.traces import read_trace, row_group_reader, trace_index


def _trial(pid: str, index: int, n: int, t0: float = 0.0) -> pa.Table:
    t = (t0 + np.arange(n) * 1e-4).astype(np.float32)
    return pa.table({"participant": pa.array([pid] * n), "trial_index": pa.array(
        np.full(n, index, dtype=np.int32)), "t_s": t, "force_n": np.arange(n, dtype=np.float32)})


def _truth(table: pa.Table) -> dict:
    df = table.to_pandas()
    g = df.groupby(["participant", "trial_index"])["t_s"]
    return {(p, int(i)): (float(lo), float(hi), int(n)) for (p, i), lo, hi, n in
            zip(g.min().index, g.min(), g.max(), g.size(), strict=True)}


def _flat(index: dict) -> dict:
    return {k: (min(p.t_first_s for p in v), max(p.t_last_s for p in v), sum(p.length for p in v))
            for k, v in index.items()}


def test_one_row_group_per_trial_is_indexed_from_the_footer(tmp_path: Path, monkeypatch) -> None:
    trials = [_trial("P01", 0, 30), _trial("P01", 1, 50, 0.01), _trial("P10", 0, 20)]
    path = tmp_path / "traces.parquet"
    with pq.ParquetWriter(path, trials[0].schema) as writer:
        for t in trials:
            writer.write_table(t, row_group_size=t.num_rows)
    # no row group is read: the footer says it all
    monkeypatch.setattr(pq.ParquetFile, "read_row_group", lambda *a, **k: pytest.fail("read"))
    index = trace_index(path)
    assert _flat(index) == _truth(pa.concat_tables(trials))
    assert [p.row_group for p in index[("P01", 1)]] == [1]


def test_other_layouts_are_read_one_row_group_at_a_time(tmp_path: Path) -> None:
    # several trials in one row group, and a trial split over two row groups
    table = pa.concat_tables([_trial("P01", 0, 30), _trial("P01", 1, 50, 0.02),
                              _trial("P02", 3, 25)])
    path = tmp_path / "traces.parquet"
    pq.write_table(table, path, row_group_size=40)
    index = trace_index(path)
    assert _flat(index) == _truth(table)
    assert len(index[("P01", 1)]) == 2
    got = read_trace(row_group_reader(pq.ParquetFile(path), ["t_s", "force_n"]), index[("P01", 1)])
    np.testing.assert_array_equal(got["force_n"].to_numpy(), np.arange(50, dtype=np.float32))


def test_a_file_without_the_key_columns_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / "traces.parquet"
    pq.write_table(pa.table({"t_s": [0.0]}), path)
    with pytest.raises(SessionError, match="no 'participant' column"):
        trace_index(path)


def test_row_groups_of_whole_trials_are_indexed_and_read(tmp_path: Path) -> None:
    # what merge_traces writes: several trials to a group, a trial never split; the first
    # group's last trial ends where the second group begins
    trials = [_trial("P01", 0, 30), _trial("P01", 1, 50, 0.01), _trial("P01", 2, 20),
              _trial("P02", 0, 40, 0.3), _trial("P02", 1, 10)]
    path = tmp_path / "traces.parquet"
    with pq.ParquetWriter(path, trials[0].schema) as writer:
        for group in (trials[:3], trials[3:]):
            table = pa.concat_tables(group)
            writer.write_table(table, row_group_size=table.num_rows)
    index = trace_index(path)
    assert _flat(index) == _truth(pa.concat_tables(trials))
    assert index[("P01", 2)] == [(0, 80, 20, 0.0, pytest.approx(19e-4))]
    assert [(p.row_group, p.start) for p in index[("P02", 0)]] == [(1, 0)]
    read = row_group_reader(pq.ParquetFile(path))
    for t in trials:
        key = (t["participant"][0].as_py(), t["trial_index"][0].as_py())
        assert read_trace(read, index[key]).equals(t)


def test_each_row_group_is_read_once_in_file_order(tmp_path: Path, monkeypatch) -> None:
    trials = [_trial("P01", i, 10 + i) for i in range(6)]
    path = tmp_path / "traces.parquet"
    pq.write_table(pa.concat_tables(trials), path, row_group_size=10 ** 6)
    index = trace_index(path)
    reads = []
    real = pq.ParquetFile.read_row_group
    monkeypatch.setattr(pq.ParquetFile, "read_row_group",
                        lambda self, g, **k: reads.append(g) or real(self, g, **k))
    read = row_group_reader(pq.ParquetFile(path))
    for i in range(6):
        assert read_trace(read, index[("P01", i)]).num_rows == 10 + i
    assert reads == [0]
