"""Reading a session's traces.parquet: its index of trials, and one trial at a time.

:func:`~psychoclick.session.store.merge_traces` writes row groups of several whole trials;
:func:`trace_index` finds each trial's rows from the key columns (a few percent of the file),
one row group at a time, and :class:`TraceFile` reads a trial's rows decoding each row
group once, so the whole file is never in memory. Every reader (verify, replay, export, the
recording, the one session reader) opens the file through :func:`open_traces`: confined to
the session directory (:mod:`psychoclick.record.files`), and a damaged file (truncated, not
Parquet, without the key columns) is one :class:`~psychoclick.errors.SessionError` line.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO, NamedTuple

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from psychoclick.errors import SessionError
from psychoclick.record.files import Confined
from psychoclick.record.format import TRACES_FILE

Source = str | Path | BinaryIO


class TracePiece(NamedTuple):
    """Where (part of) one trial's samples lie in a traces.parquet: ``length`` rows from
    ``start`` of row group ``row_group``, and their first and last ``t_s``."""

    row_group: int
    start: int
    length: int
    t_first_s: float
    t_last_s: float


def _name(source: Source) -> str:
    return str(getattr(source, "name", source))


def _parquet(source: Source, **options) -> pq.ParquetFile:
    try:
        return pq.ParquetFile(source, **options)
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise SessionError(f"{_name(source)}: not a readable Parquet file ({str(exc)[:120]})"
                           ) from None


def trace_index(source: Source) -> dict[tuple[str, int], list[TracePiece]]:
    """(participant, trial_index) -> its pieces in a traces.parquet, in file order.

    Each row group is read, its key and time columns only, one at a time, and its trials
    are the runs of equal keys. A row group whose footer statistics pin one trial (min = max
    of both key columns: the one-group-per-trial files psychoclick wrote before) is indexed
    from the footer alone. ``source``: a path or an open binary file."""
    names = _parquet(source).schema_arrow.names
    for needed in ("participant", "trial_index", "t_s"):
        if needed not in names:
            raise SessionError(f"{_name(source)}: no '{needed}' column (docs/data-format.md)")
    pf = _parquet(source, read_dictionary=["participant"])  # its runs from the codes
    cols = [names.index(c) for c in ("participant", "trial_index", "t_s")]
    index: dict[tuple[str, int], list[TracePiece]] = {}
    try:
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
    except (pa.ArrowException, OSError, ValueError, UnicodeDecodeError) as exc:
        raise SessionError(f"{_name(source)}: a row group cannot be read ({str(exc)[:120]})"
                           ) from None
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
        try:
            return pf.read_row_group(g, columns=columns)
        except (pa.ArrowException, OSError, ValueError) as exc:
            raise SessionError(f"traces: row group {g} cannot be read ({str(exc)[:120]})"
                               ) from None

    return read


def read_trace(read: Callable[[int], pa.Table], pieces: list[TracePiece]) -> pa.Table:
    """One trial's rows of a traces.parquet, from its :func:`trace_index` pieces, with
    ``read`` = :func:`row_group_reader` of the open file."""
    tables = [read(p.row_group).slice(p.start, p.length) for p in pieces]
    return tables[0] if len(tables) == 1 else pa.concat_tables(tables)


class TraceFile:
    """A traces.parquet open for reading trials: ``index`` (participant, trial_index) ->
    pieces, ``read(participant, trial_index)`` a trial's rows (``columns`` of them)."""

    def __init__(self, source: Source, columns: list[str] | None = None):
        self.name = _name(source)
        self._source = source
        self.index = trace_index(source)
        self._pf = _parquet(source)
        self.schema_names = tuple(self._pf.schema_arrow.names)
        missing = [c for c in columns or () if c not in self.schema_names]
        self._read = row_group_reader(self._pf, None if missing else columns)

    def keys(self) -> set[tuple[str, int]]:
        return set(self.index)

    def read(self, participant: str, trial_index: int) -> pa.Table:
        pieces = self.index.get((participant, int(trial_index)))
        if not pieces:
            raise SessionError(f"{self.name}: no trace for participant {participant} trial "
                               f"{trial_index}")
        return read_trace(self._read, pieces)

    def close(self) -> None:
        close = getattr(self._source, "close", None)
        if close is not None:
            close()

    def __enter__(self) -> TraceFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_traces(session_dir: str | Path | Confined, columns: list[str] | None = None
                ) -> TraceFile:
    """The session's traces.parquet, opened confined (a link or a special file in its place
    is refused); a SessionError line if it is missing or damaged."""
    root = session_dir if isinstance(session_dir, Confined) else Confined(session_dir)
    try:
        fh = root.open_read(TRACES_FILE, max_bytes=None)
    finally:
        if root is not session_dir:
            root.close()
    try:
        return TraceFile(fh, columns)
    except BaseException:
        fh.close()
        raise
