"""The session store: how a session directory is written, crash-safe (docs/data-format.md).

* every state change of ``session.json`` is atomic (temp file, fsync, rename);
* ``trials.csv`` rows are appended, flushed and fsync'ed one by one, so a kill loses at
  most the row being written (a torn last line, dropped on resume);
* a trial's traces go to their own Arrow file in ``traces/`` (temp name, then rename)
  *before* its row, so a row always has its traces; they are merged into
  ``traces.parquet`` (zstd, byte-stream-split floats, row groups of whole trials) when the
  session completes.

File names and columns come from :mod:`psychoclick.record.format`.
"""

from __future__ import annotations

import csv
import datetime as dt
import functools
import io
import os
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from psychoclick.errors import SessionError
from psychoclick.record.format import (
    SETPOINT_COLUMNS,
    TRACE_AFTER_S,
    TRACE_BEFORE_S,
    TRACE_FLOATS,
    TRACE_PARTS_DIR,
    TRACES_FILE,
    TRIALS_FILE,
    VELOCITY_COLUMNS,
    VOLTAGE_COLUMNS,
)

#: traces.parquet's row groups hold whole consecutive trials, closed once they reach this many
#: rows (about 3 of the paper's trials). Not one per trial: a ParquetWriter keeps every row
#: group's metadata until it closes (~35 kB a group of 19 columns), so the merge of a
#: 1,320-trial session held 35 MB more than a 330-trial one's (issue 15); not many more,
#: since the merge holds a group's trials at once (2^17 rows: 42 MB for any session,
#: 2^15: 18 MB for 330 trials, 28 MB for 1,320), and a trial's read decodes its group.
ROW_GROUP_ROWS = 2**15


def utc_now() -> str:
    return dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that a reader sees the old or the new file, never a
    part of either (a kill at any instant included)."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


class TrialWriter:
    """Appends rows to trials.csv, each flushed and fsync'ed (crash safety)."""

    def __init__(self, path: Path, columns: list[str] | None):
        self.path = path
        self.columns = columns
        self._fh = open(path, "a", newline="")  # noqa: SIM115 - closed in close()

    def write(self, row: dict) -> None:
        if self.columns is None:
            self.columns = list(row)
            self._emit(self.columns)
        self._emit([csv_value(row.get(c, "")) for c in self.columns])

    def _emit(self, values: list) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(values)
        self._fh.write(buf.getvalue())
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def drop_last(self) -> None:
        """Remove the last row (undo), rewriting the file atomically."""
        self._fh.close()
        lines = self.path.read_text().splitlines(keepends=True)
        write_atomic(self.path, "".join(lines[:-1]))
        self._fh = open(self.path, "a", newline="")  # noqa: SIM115

    def close(self) -> None:
        self._fh.close()


def csv_value(v):
    """How trials.csv writes a value (booleans True/False, floats by repr)."""
    if isinstance(v, bool | np.bool_):
        return "True" if v else "False"
    if isinstance(v, float | np.floating):
        return repr(float(v))
    return v


def trace_table(result, participant: str, trial_index: int) -> pa.Table:
    """The stored window of a trial's traces, from 20 ms before f1 to 50 ms after the
    release, as float32 (7 significant digits, far beyond what the sensors resolve)."""
    ev = result.events
    n = result.force_n.size
    period = result.sample_period_s
    k0 = 0 if ev.t_f1_s is None else max(int(round((ev.t_f1_s - TRACE_BEFORE_S) / period)), 0)
    k1 = n if ev.t_release_s is None else min(int(round((ev.t_release_s + TRACE_AFTER_S) / period)) + 1, n)
    sl = slice(k0, k1)
    cols = {
        "force_n": result.force_n[sl],
        **{c: result.setpoints_m_s[sl, j] for j, c in enumerate(SETPOINT_COLUMNS)},
        **{c: result.u_m_s[sl, j] for j, c in enumerate(VELOCITY_COLUMNS)},
        **{c: result.v_v[sl, j] for j, c in enumerate(VOLTAGE_COLUMNS)},
        "friction_coefficient": result.friction_coefficient[sl],
        "lateral_force_n": result.lateral_force_n[sl],
    }
    m = k1 - k0
    arrays = [pa.DictionaryArray.from_arrays(pa.array(np.zeros(m, dtype=np.int32)),
                                             pa.array([participant])),
              pa.array(np.full(m, trial_index, dtype=np.int32)),
              pa.array((np.arange(k0, k1) * period).astype(np.float32)),
              pa.array(result.state[sl].astype(np.int8))]
    arrays += [pa.array(cols[c].astype(np.float32)) for c in TRACE_FLOATS]
    names = ["participant", "trial_index", "t_s", "state", *TRACE_FLOATS]  # format.TRACE_COLUMNS
    return pa.Table.from_arrays(arrays, names=names)


def write_part_atomic(table: pa.Table, path: Path) -> None:
    """Per-trial parts are Arrow IPC files, uncompressed: quick to write while the session
    runs; :func:`merge_traces` compresses them once at the end."""
    import pyarrow.feather as feather

    tmp = path.with_name(path.name + ".tmp")
    feather.write_feather(table, tmp, compression="uncompressed")
    os.replace(tmp, path)


def part_name(pid: str, trial_index: int) -> str:
    """The file name of a trial's trace part. ``pid`` follows the identifier rule (no path
    separator, no dot), which :func:`inside` enforces again where the file is written."""
    return f"{pid}_{int(trial_index):05d}.arrow"


def parse_part_name(name: str) -> tuple[str, int] | None:
    """(participant, trial_index) of a part file name, None if it is not one."""
    if not name.endswith(".arrow"):
        return None
    pid, sep, idx = name.removesuffix(".arrow").rpartition("_")
    if not sep or not pid or not idx.isdigit():
        return None
    return pid, int(idx)


def inside(directory: Path, path: Path) -> Path:
    """``path`` resolved, if it lies inside ``directory``; a SessionError otherwise (a
    participant id that is a path must never make the session write elsewhere)."""
    resolved = Path(path).resolve()
    if not resolved.is_relative_to(Path(directory).resolve()):
        raise SessionError(f"{path}: refusing to write outside the session directory {directory}")
    return resolved


def merge_traces(session_dir: Path) -> Path | None:
    """traces/*.arrow (and a traces.parquet a killed merge or a repair left) ->
    traces.parquet (zstd, byte-stream-split floats: ~2x smaller), ordered by participant
    and trial, in row groups of whole trials (:func:`whole_trial_groups`). It streams: one
    row group in memory at a time, whatever the session's length. Written to a temporary
    name and renamed, then the parts removed: a kill at any instant leaves either the parts
    or the merged file holding every trace, and running it again finishes the job."""
    import heapq

    import pyarrow.feather as feather

    part_dir = session_dir / TRACE_PARTS_DIR
    parts = {parse_part_name(p.name): p for p in sorted(part_dir.glob("*.arrow"))} \
        if part_dir.is_dir() else {}
    parts.pop(None, None)
    out = session_dir / TRACES_FILE
    if parts:
        def from_parts():
            for key in sorted(parts):
                table = feather.read_table(parts[key])
                yield key, table.set_column(0, "participant", table["participant"].cast(pa.string()))

        sources = [from_parts()]
        if out.exists():
            sources.append(_merged_trials(out, skip=set(parts)))
        tmp = out.with_name(out.name + ".tmp")
        writer = None
        try:
            trials = (table for _, table in heapq.merge(*sources, key=lambda kv: kv[0]))
            for table in whole_trial_groups(trials, ROW_GROUP_ROWS):
                if writer is None:
                    writer = pq.ParquetWriter(tmp, table.schema, compression="zstd",
                                              use_dictionary=["participant"],
                                              use_byte_stream_split=["t_s", *TRACE_FLOATS])
                writer.write_table(table, row_group_size=max(table.num_rows, 1))
        finally:
            if writer is not None:
                writer.close()
        os.replace(tmp, out)
    if part_dir.is_dir():
        for p in part_dir.iterdir():
            p.unlink()
        part_dir.rmdir()
    return out if out.exists() else None


def whole_trial_groups(trials: Iterable[pa.Table], rows: int) -> Iterator[pa.Table]:
    """The trial tables ``trials``, in order, gathered into tables of at least ``rows`` rows
    (the last one may have fewer), each of whole trials: a trial never spans two row
    groups, so reading one costs one row group, and the index of a group's trials is its
    key columns' runs. Holds one group's trials at a time."""
    pending: list[pa.Table] = []
    count = 0
    for table in trials:
        pending.append(table)
        count += table.num_rows
        if count >= rows:
            yield pa.concat_tables(pending)
            pending, count = [], 0
    if pending:
        yield pa.concat_tables(pending)


def _merged_trials(path: Path, skip: set):
    """(key, table) of each trial of a merged traces file, in its order, but ``skip``."""
    pf = pq.ParquetFile(path)
    for g in range(pf.num_row_groups):
        table = pf.read_row_group(g)
        for key, start, stop in trial_runs(table):
            if key not in skip:
                yield key, table.slice(start, stop - start)


def new_session_dir(out: Path, name: str) -> tuple[Path, Path]:
    """(a hidden staging directory to write the session's first files into, the session's
    final path). :func:`publish_session_dir` renames the one to the other, so that a
    session directory never exists without its protocol.yaml and session.json."""
    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    out.mkdir(parents=True, exist_ok=True)
    for k in range(1000):
        final = out / (f"{name}-{stamp}" if k == 0 else f"{name}-{stamp}-{k}")
        staging = out / f".{final.name}.creating"
        if final.exists():
            continue
        try:
            staging.mkdir()
            return staging, final
        except FileExistsError:
            continue
    raise SessionError(f"{out}: cannot create a new session directory for {name!r}")


def publish_session_dir(staging: Path, final: Path) -> Path:
    """Rename the staging directory to its final name (atomic; refuses to overwrite)."""
    try:
        final.mkdir()  # claims the name; rename onto an empty directory replaces it
    except FileExistsError:
        raise SessionError(f"{final}: exists already; a session directory is never overwritten") from None
    os.replace(staging, final)
    return final


def read_done(session_dir: Path) -> tuple[list[str] | None, set[tuple[str, int]]]:
    """Columns and completed (participant, trial_index) of trials.csv, dropping a torn line."""
    path = session_dir / TRIALS_FILE
    if not path.exists():
        return None, set()
    text = path.read_text()
    if text and not text.endswith("\n"):
        # the process died while writing the last row: it was not recorded
        text = text[: text.rfind("\n") + 1]
        write_atomic(path, text)
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        return None, set()
    header = rows[0]
    ip, it = header.index("participant"), header.index("trial_index")
    return header, {(r[ip], int(r[it])) for r in rows[1:] if len(r) == len(header)}


def rows_count(path: Path) -> int:
    return max(len(path.read_text().splitlines()) - 1, 0) if path.exists() else 0




class TracePiece(NamedTuple):
    """Where (part of) one trial's samples lie in a traces.parquet: ``length`` rows from
    ``start`` of row group ``row_group``, and their first and last ``t_s``."""

    row_group: int
    start: int
    length: int
    t_first_s: float
    t_last_s: float


def trace_index(path: Path) -> dict[tuple[str, int], list[TracePiece]]:
    """(participant, trial_index) -> its pieces in a traces.parquet, in file order.

    :func:`merge_traces` writes row groups of several whole trials: each is read, its key
    and time columns only (a few percent of the file), one row group at a time, and its
    trials are the runs of equal keys. A row group whose footer statistics pin one trial
    (min = max of both key columns: the one-group-per-trial files psychoclick wrote before)
    is indexed from the footer alone."""
    names = pq.read_schema(path).names
    for needed in ("participant", "trial_index", "t_s"):
        if needed not in names:
            raise SessionError(f"{path}: no '{needed}' column (docs/data-format.md)")
    pf = pq.ParquetFile(path, read_dictionary=["participant"])  # its runs from the codes
    cols = [names.index(c) for c in ("participant", "trial_index", "t_s")]
    index: dict[tuple[str, int], list[TracePiece]] = {}
    for g in range(pf.num_row_groups):
        meta = pf.metadata.row_group(g)
        if meta.num_rows == 0:
            continue
        stats = [meta.column(c).statistics for c in cols]
        if all(s is not None and s.has_min_max for s in stats) and \
                stats[0].min == stats[0].max and stats[1].min == stats[1].max:
            pid = stats[0].min
            key = (pid.decode() if isinstance(pid, bytes) else str(pid), int(stats[1].min))
            index.setdefault(key, []).append(
                TracePiece(g, 0, meta.num_rows, float(stats[2].min), float(stats[2].max)))
            continue
        table = pf.read_row_group(g, columns=["participant", "trial_index", "t_s"])
        t = table["t_s"].to_numpy()
        for key, start, stop in trial_runs(table):
            index.setdefault(key, []).append(TracePiece(
                g, start, stop - start, float(t[start:stop].min()), float(t[start:stop].max())))
    return index


def trial_runs(table: pa.Table) -> list[tuple[tuple[str, int], int, int]]:
    """((participant, trial_index), start, stop) of each run of rows of one trial in a
    traces table, in order; computed on arrays (a row group holds ~10^5 rows)."""
    import pyarrow.compute as pc

    if table.num_rows == 0:
        return []
    pids = table["participant"].combine_chunks()
    # codes as read (ParquetFile(read_dictionary=...)), else encoded here
    codes = pids if pa.types.is_dictionary(pids.type) else pc.dictionary_encode(pids)
    who = codes.indices.to_numpy(zero_copy_only=False)
    # an Array's to_numpy, not the ChunkedArray's: that one took 30 ms per 32k int32 values
    idx = table["trial_index"].combine_chunks().to_numpy(zero_copy_only=False)
    cut = np.flatnonzero((who[1:] != who[:-1]) | (idx[1:] != idx[:-1])) + 1
    starts = [0, *cut.tolist()]
    stops = [*cut.tolist(), table.num_rows]
    names = codes.dictionary.to_pylist()
    return [((str(names[who[a]]), int(idx[a])), a, b) for a, b in zip(starts, stops, strict=True)]


def row_group_reader(pf: pq.ParquetFile, columns: list[str] | None = None
                     ) -> Callable[[int], pa.Table]:
    """``read(g)``: row group ``g`` of an open traces.parquet (``columns`` of it), keeping the
    last one read: a group holds several trials, and readers go through them in file order,
    so each group is decoded once (and one group is in memory at a time)."""
    @functools.lru_cache(maxsize=1)
    def read(g: int) -> pa.Table:
        return pf.read_row_group(g, columns=columns)

    return read


def read_trace(read: Callable[[int], pa.Table], pieces: list[TracePiece]) -> pa.Table:
    """One trial's rows of a traces.parquet, from its :func:`trace_index` pieces, with
    ``read`` = :func:`row_group_reader` of the open file."""
    tables = [read(p.row_group).slice(p.start, p.length) for p in pieces]
    return tables[0] if len(tables) == 1 else pa.concat_tables(tables)
