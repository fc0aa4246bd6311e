"""A session as an export reads it: its metadata, its ``trials.csv`` rows as the exact text
written (the export changes no value: no float re-formatting, no seed through a float), and
its traces one trial at a time.

The traces are read per trial from ``traces.parquet`` (row groups of whole trials, as
:func:`psychoclick.session.store.merge_traces` writes them): its index
(:func:`~psychoclick.session.store.trace_index`) says where each (participant, trial_index)
lies, the trials are read in file order, so each row group is decoded once, and the whole
file is never in memory.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa

from psychoclick.errors import SessionError
from psychoclick.record.traces import open_traces
from psychoclick.record.trials import read_trials
from psychoclick.session.meta import read_meta
from psychoclick.session.verify import verify


@dataclass(frozen=True, kw_only=True)
class Session:
    """One verified session: ``rows`` are trials.csv's rows (column -> text), in file order."""

    path: Path
    meta: dict
    header: tuple[str, ...]
    rows: tuple[dict[str, str], ...] = field(repr=False)

    @property
    def name(self) -> str:
        return str(self.meta["session"])

    @property
    def protocol_name(self) -> str:
        return str(self.meta.get("protocol_name") or self.name.rsplit("-", 1)[0])

    def participants(self) -> list[str]:
        """The participant ids with rows, in the order of session.json (then of the rows)."""
        seen = {r["participant"]: None for r in self.rows}
        listed = [str(p) for p in self.meta.get("participant_ids") or [] if str(p) in seen]
        return listed + [p for p in seen if p not in listed]

    def rows_of(self, participant: str) -> list[dict[str, str]]:
        return [r for r in self.rows if r["participant"] == participant]


def load_session(path: str | Path) -> Session:
    """The session at ``path``; a SessionError naming the first problem if it does not
    verify (``psychoclick verify`` lists them all)."""
    path = Path(path)
    check = verify(path)
    if not check.ok:
        more = f" (and {len(check.problems) - 1} more: psychoclick verify {path})" \
            if len(check.problems) > 1 else ""
        raise SessionError(f"{path}: does not verify: {check.problems[0]}{more}")
    meta = read_meta(path)
    if meta["status"] != "complete":
        raise SessionError(f"{path}: the session is {meta['status']}, not complete "
                           f"(finish it with: psychoclick run --resume {path})")
    frame = read_trials(path, as_text=True)  # every cell as written
    return Session(path=path, meta=meta, header=tuple(frame.columns),
                   rows=tuple(frame.to_dict("records")))


class TraceReader:
    """The traces of one session, one trial at a time (see the module docstring)."""

    def __init__(self, session: Session):
        self._traces = open_traces(session.path)

    def trial(self, participant: str, trial_index: int) -> pa.Table:
        """Every sample of one trial, in time order."""
        table = self._traces.read(participant, trial_index)
        return table.take(pa.compute.sort_indices(table, [("t_s", "ascending")]))

    def close(self) -> None:
        self._traces.close()
