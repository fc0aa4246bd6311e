"""merge_traces's row groups (psychoclick.session.store): whole consecutive trials, a trial
never split across two groups, and the same rows as the parts it merges, in order."""

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from psychoclick.record.files import Confined
from psychoclick.record.format import TRACE_PARTS_DIR, TRACES_FILE
from psychoclick.record.traces import trial_runs
from psychoclick.session import store
from psychoclick.session.store import merge_traces, whole_trial_groups


def _part(pid: str, index: int, n: int) -> pa.Table:
    return pa.table({
        "participant": pa.DictionaryArray.from_arrays(pa.array(np.zeros(n, dtype=np.int32)),
                                                      pa.array([pid])),
        "trial_index": pa.array(np.full(n, index, dtype=np.int32)),
        "t_s": pa.array((np.arange(n) * 1e-4).astype(np.float32)),
        "force_n": pa.array(np.arange(n, dtype=np.float32) + index)})


def test_whole_trial_groups_close_once_they_reach_the_row_count() -> None:
    tables = [pa.table({"x": np.arange(n)}) for n in (10, 20, 5, 30, 1, 2)]
    groups = list(whole_trial_groups(tables, 25))
    assert [g.num_rows for g in groups] == [30, 35, 3]
    assert list(whole_trial_groups([], 25)) == []


def test_merged_row_groups_hold_whole_trials(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(store, "ROW_GROUP_ROWS", 25)
    parts_dir = tmp_path / TRACE_PARTS_DIR
    parts_dir.mkdir()
    trials = [("P01", i, 7 + 3 * i) for i in range(5)] + [("P02", i, 12) for i in range(4)]
    for pid, i, n in trials:
        with Confined(parts_dir) as parts:
            store.write_part(parts, _part(pid, i, n), pid, i)
    with Confined(tmp_path) as root:
        merge_traces(root)
    pf = pq.ParquetFile(tmp_path / TRACES_FILE)
    groups = [pf.read_row_group(g) for g in range(pf.num_row_groups)]
    keys = [[key for key, _, _ in trial_runs(g)] for g in groups]
    # every trial in exactly one group, in order; every group but the last full
    assert [k for ks in keys for k in ks] == [(p, i) for p, i, _ in trials]
    assert len(groups) > 2 and all(g.num_rows >= 25 for g in groups[:-1])
    expected = pa.concat_tables([_part(p, i, n).cast(pf.schema_arrow) for p, i, n in trials])
    assert pq.read_table(tmp_path / TRACES_FILE).equals(expected)
