"""The session store: how a session directory is written, crash-safe (docs/data-format.md).

* every file is opened inside the session directory, never through a link, and must be a
  regular file (:class:`~psychoclick.record.files.Confined`);
* every state change of ``session.json`` is atomic (temp file, fsync, rename);
* ``trials.csv`` rows are appended, each sealed by the record's hash chain
  (:mod:`psychoclick.record.chain`) and fsync'ed in one write, so a kill loses at most the
  row being written (a torn last line, never recorded: dropped on resume), and no row is
  ever re-hashed once written;
* a trial's traces go to their own Arrow file in ``traces/`` (temp name, then rename)
  *before* its row, so a row always has its traces; they are merged into
  ``traces.parquet`` (zstd, byte-stream-split floats, row groups of whole trials) when the
  session completes.

File names and columns come from :mod:`psychoclick.record.format`.
"""

from __future__ import annotations

import csv
import datetime as dt
import io
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from psychoclick.errors import SessionError
from psychoclick.record import chain
from psychoclick.record.files import TRIALS_FILE_BYTES, Confined, UnsafeFileError
from psychoclick.record.format import (
    SETPOINT_COLUMNS,
    TRACE_AFTER_S,
    TRACE_BEFORE_S,
    TRACE_FLOATS,
    TRACE_PARTS_DIR,
    TRACES_FILE,
    TRIAL_COLUMN_NAMES,
    TRIALS_FILE,
    VELOCITY_COLUMNS,
    VOLTAGE_COLUMNS,
)
from psychoclick.record.traces import trial_runs

#: traces.parquet's row groups hold whole consecutive trials, closed once they reach this many
#: rows (about 3 of the paper's trials). Not one per trial: a ParquetWriter keeps every row
#: group's metadata until it closes (~35 kB a group of 19 columns), so the merge of a
#: 1,320-trial session held 35 MB more than a 330-trial one's (issue 15); not many more,
#: since the merge holds a group's trials at once (2^17 rows: 42 MB for any session,
#: 2^15: 18 MB for 330 trials, 28 MB for 1,320), and a trial's read decodes its group.
ROW_GROUP_ROWS = 2**15


def utc_now() -> str:
    return dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def csv_value(v):
    """How trials.csv writes a value (booleans True/False, floats by repr)."""
    if isinstance(v, bool | np.bool_):
        return "True" if v else "False"
    if isinstance(v, float | np.floating):
        return repr(float(v))
    return v

def csv_line(values: list) -> bytes:
    """One CSV line (no newline) of the values as trials.csv writes them. A cell holding a
    line break would split the row for the hash chain's line reader: a bug, refused."""
    cells = [csv_value(v) for v in values]
    for c in cells:
        if isinstance(c, str) and ("\n" in c or "\r" in c):
            raise SessionError(f"{TRIALS_FILE}: a cell holds a line break ({c[:40]!r})")
    buf = io.StringIO()
    csv.writer(buf, lineterminator="").writerow(cells)
    return buf.getvalue().encode("utf-8")


HEADER_LINE = csv_line(list(TRIAL_COLUMN_NAMES)) + b"\n"


@dataclass(frozen=True, kw_only=True)
class Record:
    """trials.csv as found: its chain check, and the (participant, trial_index) of the rows
    that verify, in order."""

    check: chain.ChainCheck
    keys: tuple[tuple[str, int], ...]
    rows: tuple[dict[str, str], ...]

    @property
    def done(self) -> set[tuple[str, int]]:
        return set(self.keys)


def parse_rows(data: bytes, n_rows: int) -> tuple[list[str] | None, list[dict[str, str]]]:
    """(header, the first ``n_rows`` rows as column -> text) of trials.csv's bytes."""
    reader = csv.reader(io.StringIO(data.decode("utf-8", errors="replace")))
    header = next(reader, None)
    if header is None:
        return None, []
    rows = []
    for r in reader:
        if len(rows) >= n_rows:
            break
        rows.append(dict(zip(header, r, strict=False)))
    return header, rows


def read_record(root: Confined) -> Record:
    """trials.csv of a session, its chain checked (no repair; :func:`drop_torn_row` drops a
    torn last line)."""
    if not root.exists(TRIALS_FILE):
        return Record(check=chain.check(b""), keys=(), rows=())
    data = root.read_bytes(TRIALS_FILE, max_bytes=TRIALS_FILE_BYTES)
    check = chain.check(data)
    _, rows = parse_rows(data, check.rows)
    keys = []
    for r in rows:
        try:
            keys.append((r["participant"], int(r["trial_index"])))
        except (KeyError, ValueError):
            keys.append((r.get("participant", ""), -1))
    return Record(check=check, keys=tuple(keys), rows=tuple(rows))


def drop_torn_row(root: Confined) -> None:
    """A last line without its newline was cut while written: it was never recorded (its
    hash never reached the disk whole), and is dropped."""
    data = root.read_bytes(TRIALS_FILE, max_bytes=TRIALS_FILE_BYTES)
    if data and not data.endswith(b"\n"):
        root.write_atomic(TRIALS_FILE, data[: data.rfind(b"\n") + 1])


class TrialWriter:
    """Appends rows to trials.csv, each sealed by the hash chain and fsync'ed with it.

    ``record``: the verified rows already there (None or empty: a new file, its header
    written first). The columns are the data format's, in order."""

    def __init__(self, root: Confined, record: Record | None = None):
        self.root = root
        heads = list(record.check.heads) if record is not None else []
        self._fh = root.open_append(TRIALS_FILE)
        if not heads:
            self._emit(HEADER_LINE)
            heads = [chain.genesis(HEADER_LINE)]
        self._heads = heads

    @property
    def rows(self) -> int:
        return len(self._heads) - 1

    def chain_record(self) -> dict:
        """What session.json keeps of the chain now (:func:`psychoclick.record.chain.record`)."""
        return {"rows": self.rows, "head_sha256": self._heads[-1].hex()}

    def write(self, row: dict) -> str:
        """Append ``row`` (every column but ``row_sha256``); returns its ``row_sha256``."""
        values = [row.get(c, "") for c in TRIAL_COLUMN_NAMES[:-1]]
        line, digest = chain.sealed_line(self._heads[-1], csv_line(values) + b",")
        self._emit(line)
        self._heads.append(digest)
        return digest.hex()

    def _emit(self, line: bytes) -> None:
        view = memoryview(line)
        while view:
            view = view[self._fh.write(view):]
        os.fsync(self._fh.fileno())

    def drop_last(self) -> None:
        """Remove the row this writer wrote last (an undo), rewriting the file atomically."""
        if len(self._heads) < 2:
            raise SessionError(f"{TRIALS_FILE}: no row of this run to take back")
        self._fh.close()
        data = self.root.read_bytes(TRIALS_FILE, max_bytes=TRIALS_FILE_BYTES)
        cut = data[:-1].rfind(b"\n") + 1
        self.root.write_atomic(TRIALS_FILE, data[:cut])
        self._heads.pop()
        self._fh = self.root.open_append(TRIALS_FILE)

    def close(self) -> None:
        self._fh.close()


def trace_table(result, participant: str, trial_index: int, *, offset_s: float = 0.0
                ) -> pa.Table:
    """The stored window of a trial's traces, from 20 ms before f1 to 50 ms after the
    release, as float32 (7 significant digits, far beyond what the sensors resolve). A
    two-interval trial (:class:`~psychoclick.experiment.intervals.TwoIntervalResult`) stores
    each press's window, the second's ``t_s`` from ``second_start_s`` on: the trial's two
    presses end to end on its time (docs/data-format.md)."""
    if hasattr(result, "intervals"):
        return pa.concat_tables([
            trace_table(r, participant, trial_index, offset_s=result.offset_s(k))
            for k, r in enumerate(result.intervals, start=1)])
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
              pa.array((np.arange(k0, k1) * period + offset_s).astype(np.float32)),
              pa.array(result.state[sl].astype(np.int8))]
    arrays += [pa.array(cols[c].astype(np.float32)) for c in TRACE_FLOATS]
    names = ["participant", "trial_index", "t_s", "state", *TRACE_FLOATS]  # format.TRACE_COLUMNS
    return pa.Table.from_arrays(arrays, names=names)


def write_part(parts: Confined, table: pa.Table, pid: str, trial_index: int) -> None:
    """A trial's traces as its part file in ``traces/``: an Arrow IPC file, uncompressed
    (quick to write while the session runs; :func:`merge_traces` compresses them once at
    the end), written to a temporary name and renamed."""
    import pyarrow.feather as feather

    name = part_name(pid, trial_index)
    with parts.open_new(f"{name}.tmp") as fh:
        feather.write_feather(table, fh, compression="uncompressed")
        fh.flush()
        os.fsync(fh.fileno())
    parts.replace(f"{name}.tmp", name)


def part_name(pid: str, trial_index: int) -> str:
    """The file name of a trial's trace part. ``pid`` follows the identifier rule (no path
    separator, no dot), and :class:`Confined` takes one path component only."""
    return f"{pid}_{int(trial_index):05d}.arrow"


def parse_part_name(name: str) -> tuple[str, int] | None:
    """(participant, trial_index) of a part file name, None if it is not one."""
    if not name.endswith(".arrow"):
        return None
    pid, sep, idx = name.removesuffix(".arrow").rpartition("_")
    if not sep or not pid or not idx.isdigit():
        return None
    return pid, int(idx)


def part_keys(root: Confined) -> set[tuple[str, int]]:
    """(participant, trial_index) of the trace parts in ``traces/`` (none if absent); a
    part that is not a regular file (a link planted there) is an UnsafeFileError."""
    if not root.exists(TRACE_PARTS_DIR):
        return set()
    keys = set()
    with root.subdir(TRACE_PARTS_DIR) as parts:
        for name in parts.names():
            key = parse_part_name(name)
            if key is None:
                continue
            if not parts.is_file(name):
                raise UnsafeFileError(f"{parts.where(name)}: {parts.kind(name)}, not a regular "
                                      f"file")
            keys.add(key)
    return keys


def merge_traces(root: Confined) -> bool:
    """traces/*.arrow (and a traces.parquet a killed merge or a repair left) ->
    traces.parquet (zstd, byte-stream-split floats: ~2x smaller), ordered by participant
    and trial, in row groups of whole trials (:func:`whole_trial_groups`). It streams: one
    row group in memory at a time, whatever the session's length. Written to a temporary
    name and renamed, then the parts removed: a kill at any instant leaves either the parts
    or the merged file holding every trace, and running it again finishes the job. Returns
    whether traces.parquet exists."""
    import heapq

    import pyarrow.feather as feather

    has_parts = root.exists(TRACE_PARTS_DIR)
    if has_parts:
        with root.subdir(TRACE_PARTS_DIR) as parts:
            names = {parse_part_name(n): n for n in parts.names()}
            names.pop(None, None)
            if names:
                _merge(root, parts, names, feather, heapq)
            for n in parts.names():
                parts.unlink(n)
        root.rmdir(TRACE_PARTS_DIR)
    return root.is_file(TRACES_FILE)


def _merge(root: Confined, parts: Confined, names: dict, feather, heapq) -> None:
    def from_parts():
        for key in sorted(names):
            with parts.open_read(names[key], max_bytes=None) as fh:
                table = feather.read_table(fh)
            yield key, table.set_column(0, "participant", table["participant"].cast(pa.string()))

    sources = [from_parts()]
    merged = root.open_read(TRACES_FILE, max_bytes=None) if root.exists(TRACES_FILE) else None
    if merged is not None:
        sources.append(_merged_trials(merged, skip=set(names)))
    tmp = f"{TRACES_FILE}.tmp"
    writer = None
    try:
        with root.open_new(tmp) as out:
            trials = (table for _, table in heapq.merge(*sources, key=lambda kv: kv[0]))
            for table in whole_trial_groups(trials, ROW_GROUP_ROWS):
                if writer is None:
                    writer = pq.ParquetWriter(out, table.schema, compression="zstd",
                                              use_dictionary=["participant"],
                                              use_byte_stream_split=["t_s", *TRACE_FLOATS])
                writer.write_table(table, row_group_size=max(table.num_rows, 1))
            if writer is not None:
                writer.close()
                writer = None
            out.flush()
            os.fsync(out.fileno())
    finally:
        if writer is not None:
            writer.close()
        if merged is not None:
            merged.close()
    root.replace(tmp, TRACES_FILE)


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


def _merged_trials(source, skip: set):
    """(key, table) of each trial of a merged traces file, in its order, but ``skip``."""
    pf = pq.ParquetFile(source)
    for g in range(pf.num_row_groups):
        table = pf.read_row_group(g)
        for key, start, stop in trial_runs(table):
            if key not in skip:
                yield key, table.slice(start, stop - start)


def new_session_dir(out: Path, name: str) -> tuple[Path, Path]:
    """(a hidden staging directory to write the session's first files into, the session's
    final path). :func:`publish_session_dir` renames the one to the other, so that a
    session directory never exists without its protocol.yaml and session.json. A directory
    that cannot be written (read-only, no permission, full) is one SessionError line, with
    nothing created."""
    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SessionError(f"{out}: cannot create the sessions directory ({exc.strerror})"
                           ) from None
    for k in range(1000):
        final = out / (f"{name}-{stamp}" if k == 0 else f"{name}-{stamp}-{k}")
        staging = out / f".{final.name}.creating"
        if final.exists() or final.is_symlink():
            continue
        try:
            staging.mkdir()
            return staging, final
        except FileExistsError:
            continue
        except OSError as exc:
            raise SessionError(f"{out}: cannot create a session directory there "
                               f"({exc.strerror})") from None
    raise SessionError(f"{out}: cannot create a new session directory for {name!r}")


def publish_session_dir(staging: Path, final: Path) -> Path:
    """Rename the staging directory to its final name (atomic; refuses to overwrite)."""
    try:
        final.mkdir()  # claims the name; rename onto an empty directory replaces it
    except FileExistsError:
        raise SessionError(f"{final}: exists already; a session directory is never overwritten") from None
    os.replace(staging, final)
    return final
