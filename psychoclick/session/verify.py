"""Does a session directory say the truth? :func:`verify` checks what its files promise.

* every file it opens lies inside the session directory, is no link and is a regular file,
  read bounded (:mod:`psychoclick.record.files`): a FIFO, ``/dev/zero`` or a link is a
  named problem, never a hang;
* ``session.json`` is read like data (:mod:`psychoclick.session.meta`): its keys have their
  types, and once complete every key a complete session states;
* ``protocol.yaml`` still has the recorded sha256, and its seed and participants are the
  session's;
* ``trials.csv`` has the data format's header, every row its hash in the chain
  (:mod:`psychoclick.record.chain`), the rows recorded at the last state change are still
  there unchanged, one row per (participant, trial_index), only the session's
  participants, each row the session's name and responder, and (a complete fixed design)
  exactly the planned number of rows;
* every row has its traces (``traces.parquet`` once complete, ``traces/`` parts before),
  and no trace lacks a row;
* a complete session has its recording (if one was asked for), and the sha256 of each file
  that ``session.json`` lists;
* a session marked running or finalizing whose lock no process holds was interrupted.

Problems are of two kinds: what ``--resume`` mends (a torn last row, a trial not yet run,
unmerged or missing traces, a missing recording, an interrupted run), and ``damage``: the
record was changed after it was written (a row, a hashed file, protocol.yaml,
session.json), which no command re-blesses: the advice is then to restore it from a backup.
Reads only, never raises, never hangs; ``psychoclick run --resume`` repairs what can be.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

from psychoclick.errors import ProtocolError, PsychoclickError, SessionError
from psychoclick.record import chain
from psychoclick.record.files import SMALL_FILE_BYTES, TRIALS_FILE_BYTES, Confined
from psychoclick.record.format import (
    FORMAT_COLUMNS,
    PROTOCOL_FILE,
    RECORDING_FILE,
    SESSION_FILE,
    TRACE_PARTS_DIR,
    TRACES_FILE,
    TRIALS_FILE,
)
from psychoclick.record.protocol import parse_protocol
from psychoclick.record.traces import open_traces
from psychoclick.session.meta import format_version, meta_problems, read_meta
from psychoclick.session.store import parse_rows, part_keys


def sha256_file(root: Confined, name: str) -> str:
    """The sha256 of a session's file, read confined, 1 MiB at a time."""
    h = hashlib.sha256()
    with root.open_read(name, max_bytes=None) as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclass(frozen=True, kw_only=True)
class Verification:
    """What :func:`verify` found: ``problems`` (empty if the session verifies), of which
    ``damage`` are changes to the record that no resume mends."""

    session_dir: Path
    status: str
    n_rows: int
    problems: tuple[str, ...]
    damage: tuple[str, ...] = ()
    #: recorded (participant, trial_index) whose traces are missing
    missing_traces: tuple[tuple[str, int], ...] = ()
    #: the data format the session was written in (None: session.json unreadable)
    format_version: int | None = None
    #: the pid of the process writing the session now (None: none is)
    writer: str | None = None
    #: facts worth saying that are no problem (an older format's limits)
    notes: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return not self.problems

    @property
    def advice(self) -> str | None:
        """What to do about the problems (None if there are none)."""
        if self.damage:
            return ("the record was changed after it was written: psychoclick will not resume "
                    "or re-hash it; restore the changed file(s) from a backup")
        if self.writer is not None:
            return f"being written by process {self.writer}: wait for it to finish"
        if self.problems:
            return f"repair with: psychoclick run --resume {self.session_dir}"
        return None


class _Findings:
    def __init__(self) -> None:
        self.problems: list[str] = []
        self.damage: list[str] = []
        self.notes: list[str] = []

    def mendable(self, text: str) -> None:
        self.problems.append(text)

    def changed(self, text: str) -> None:
        self.problems.append(text)
        self.damage.append(text)

    def guarded(self, what: str, check: Callable[[], None]) -> None:
        """Run one check; a damaged file it cannot even read is a named problem."""
        try:
            check()
        except (PsychoclickError, OSError, ValueError) as exc:
            self.changed(f"{what}: {_short(exc)}")


def _short(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= 300 else text[:297] + "..."


def verify(session_dir: str | Path, *, meta: dict | None = None) -> Verification:
    """Check a session directory (module docstring). Never raises for a damaged session:
    every problem is a line of ``problems``. ``meta``: check against this session.json
    content instead of the file's (the finalizer checks a session as it would be complete
    before it writes so)."""
    session_dir = Path(session_dir)
    try:
        root = Confined(session_dir)
    except SessionError as exc:
        return Verification(session_dir=session_dir, status="unreadable", n_rows=0,
                            problems=(str(exc),), damage=(str(exc),))
    with root:
        return _verify(root, meta)


def _verify(root: Confined, given_meta: dict | None) -> Verification:
    from psychoclick.session.lock import live_writer

    found = _Findings()
    session_dir = root.path
    try:
        meta = read_meta(root) if given_meta is None else given_meta
    except SessionError as exc:
        return Verification(session_dir=session_dir, status="unreadable", n_rows=0,
                            problems=(_short(exc),), damage=(_short(exc),))
    status = str(meta["status"])
    writer = None
    try:
        writer = None if given_meta is not None else live_writer(session_dir)
    except SessionError as exc:
        found.changed(_short(exc))

    # trials.csv: the header, the chain, the rows
    data = b""
    if root.exists(TRIALS_FILE):
        try:
            data = root.read_bytes(TRIALS_FILE, max_bytes=TRIALS_FILE_BYTES)
        except SessionError as exc:
            found.changed(_short(exc))
    header, rows = parse_rows(data, data.count(b"\n"))
    version = format_version(meta, header)
    if version >= 3:
        found.guarded(SESSION_FILE, lambda: _meta_rules(meta, status, found))
    check = chain.check(data) if version >= 3 else None
    if data and not data.endswith(b"\n"):
        rows = rows[:-1]  # a torn last line is no row
    if check is not None:
        _check_chain(check, meta, status, rows, found)
    elif data:
        found.notes.append(f"format {version}: written before the record's hash chain; its "
                           f"rows cannot be checked against edits")
        if not data.endswith(b"\n"):
            found.mendable(f"{TRIALS_FILE}: the last line is torn (a row cut while written)")
    if header is not None and tuple(header) != FORMAT_COLUMNS.get(version):
        found.changed(f"{TRIALS_FILE}: the header is not the data format's columns "
                      f"(format {version})")
    keys = _check_rows(rows, meta, version, found)

    # protocol.yaml
    found.guarded(PROTOCOL_FILE, lambda: _check_protocol(root, meta, found))

    # traces
    seen = set(keys)
    traces: set[tuple[str, int]] = set()

    def trace_keys() -> None:
        if root.exists(TRACES_FILE):
            with open_traces(root) as tf:
                traces.update(tf.keys())
        traces.update(part_keys(root))

    found.guarded("traces", trace_keys)
    missing = tuple(sorted(seen - traces))
    if missing:
        found.mendable(f"{len(missing)} recorded trial(s) have no traces, e.g. {list(missing[:3])}")
    orphans = sorted(traces - seen)
    if orphans and status == "complete":
        found.changed(f"{len(orphans)} trace(s) without a row in {TRIALS_FILE}, e.g. {orphans[:3]}")
    if status == "complete":
        found.guarded("files", lambda: _check_complete(root, meta, bool(seen), found))

    # the writer
    if status in ("running", "finalizing") and writer is None and given_meta is None:
        found.mendable(f"interrupted while {status}: no process holds the lock")
    return Verification(session_dir=session_dir, status=status, n_rows=len(keys),
                        problems=tuple(found.problems), damage=tuple(found.damage),
                        missing_traces=missing, format_version=version, writer=writer,
                        notes=tuple(found.notes))


def _meta_rules(meta: Mapping, status: str, found: _Findings) -> None:
    for problem in meta_problems(meta, complete=status == "complete"):
        found.changed(f"{SESSION_FILE}: {problem}")


def _check_chain(check: chain.ChainCheck, meta: Mapping, status: str, rows: list[dict],
                 found: _Findings) -> None:
    if check.first_bad is not None:
        row = rows[check.first_bad - 2] if check.first_bad - 2 < len(rows) else {}
        which = (f" ({row.get('participant')}, trial {row.get('trial_index')})"
                 if row.get("participant") else "")
        found.changed(f"{TRIALS_FILE} line {check.first_bad}{which}: the row does not match "
                      f"the record's hash chain (row_sha256): it was changed after it was "
                      f"written")
        return  # the rows after it cannot be checked, and the counts below follow from it
    if check.torn:
        found.mendable(f"{TRIALS_FILE}: the last line is torn (a row cut while written)")
    recorded = meta.get("trials_chain")
    if not isinstance(recorded, dict) or not isinstance(recorded.get("rows"), int):
        return  # session.json's own rules name it
    n = recorded["rows"]
    if not check.heads:  # no trials.csv yet (killed before its header), or emptied
        if n:
            found.changed(f"{SESSION_FILE} records {n} row(s) at its last state change; "
                          f"{TRIALS_FILE} is missing or empty")
        return
    if n > check.rows:
        found.changed(f"{SESSION_FILE} records {n} row(s) at its last state change; only "
                      f"{check.rows} of {TRIALS_FILE} verify: recorded rows were changed or "
                      f"removed")
    elif check.heads[n].hex() != recorded.get("head_sha256"):
        found.changed(f"{TRIALS_FILE}: its first {n} row(s) are not the ones recorded at the "
                      f"last state change (head hash differs from {SESSION_FILE})")
    elif status == "complete" and check.rows != n:
        found.changed(f"{TRIALS_FILE}: {check.rows - n} row(s) added after the session "
                      f"completed")


def _check_rows(rows: list[dict], meta: Mapping, version: int, found: _Findings
                ) -> list[tuple[str, int]]:
    keys: list[tuple[str, int]] = []
    for r in rows:
        try:
            keys.append((r["participant"], int(r["trial_index"])))
        except (KeyError, ValueError):
            keys.append((r.get("participant", ""), -1))
    seen: set[tuple[str, int]] = set()
    duplicates = sorted({k for k in keys if k in seen or seen.add(k)})
    if duplicates:
        found.changed(f"{TRIALS_FILE}: {len(duplicates)} duplicate (participant, trial_index) "
                      f"row(s), e.g. {duplicates[:3]}")
    ids = meta.get("participant_ids")
    if isinstance(ids, list):
        strangers = sorted({p for p, _ in keys} - set(map(str, ids)))
        if strangers:
            found.changed(f"{TRIALS_FILE}: rows of participant(s) {strangers[:5]} not in the "
                          f"session")
    if version >= 3:
        _check_row_values(rows, meta, found)
    planned = meta.get("n_trials_planned")
    if meta["status"] == "complete" and isinstance(planned, int) and len(seen) != planned:
        found.changed(f"{TRIALS_FILE}: {len(seen)} trials recorded, {planned} planned")
    return keys


def _check_row_values(rows: list[dict], meta: Mapping, found: _Findings) -> None:
    """Each row's session and responder are session.json's; what a responder leaves is
    consistent with it (the model gives P(yes) and presses no key, a person the reverse)."""
    name, responder = meta.get("session"), meta.get("responder")
    for number, r in enumerate(rows, start=2):
        if r.get("session") != name:
            found.changed(f"{TRIALS_FILE} line {number}: session {r.get('session')!r}, but "
                          f"{SESSION_FILE} names it {name!r}")
            return
        if r.get("responder") != responder:
            found.changed(f"{TRIALS_FILE} line {number}: answered by {r.get('responder')!r}, "
                          f"but {SESSION_FILE} says the responder is {responder!r}")
            return
        model = r.get("responder") == "model"
        if model != (r.get("p_yes", "") != "") or (model and r.get("response_key", "") != ""):
            found.changed(f"{TRIALS_FILE} line {number}: a {r.get('responder')} row with "
                          f"p_yes={r.get('p_yes')!r}, response_key={r.get('response_key')!r}")
            return


def _check_protocol(root: Confined, meta: Mapping, found: _Findings) -> None:
    if not root.exists(PROTOCOL_FILE):
        found.changed(f"{PROTOCOL_FILE} is missing")
        return
    data = root.read_bytes(PROTOCOL_FILE, max_bytes=SMALL_FILE_BYTES)
    if hashlib.sha256(data).hexdigest() != meta["protocol_sha256"]:
        found.changed(f"{PROTOCOL_FILE} does not match the sha256 in {SESSION_FILE} "
                      f"(it was changed after the session started)")
        return
    try:  # the resolved protocol's seed and participants, by the one reader of its facts
        recorded = parse_protocol(data, where=PROTOCOL_FILE)
    except ProtocolError as exc:
        found.changed(_short(exc))  # it names the file and the line
        return
    if not recorded.document:
        found.changed(f"{PROTOCOL_FILE}: not a protocol (an empty YAML file)")
        return
    seed, ids = recorded.seed, recorded.participant_ids
    if isinstance(seed, int) and not isinstance(seed, bool) and seed != meta["seed"]:
        found.changed(f"{SESSION_FILE}: seed {meta['seed']}, but {PROTOCOL_FILE} (the record "
                      f"the session ran) says {seed}")
    listed = meta.get("participant_ids")
    if ids is not None and isinstance(listed, list):
        unknown = [p for p in listed if p not in ids]
        if unknown:
            found.changed(f"{SESSION_FILE}: participant(s) {unknown[:5]} are not in "
                          f"{PROTOCOL_FILE}")


def _check_complete(root: Confined, meta: Mapping, any_rows: bool, found: _Findings) -> None:
    if not root.exists(TRACES_FILE) and any_rows:
        found.mendable(f"{TRACES_FILE} is missing")
    if root.exists(TRACE_PARTS_DIR):
        found.mendable(f"{TRACE_PARTS_DIR}/ still holds unmerged parts")
    recording = meta.get("recording", root.exists(RECORDING_FILE))
    if recording and not root.exists(RECORDING_FILE):
        found.mendable(f"{RECORDING_FILE} is missing")
    files = meta.get("files")
    if not isinstance(files, dict):
        return
    for name, digest in files.items():
        if not isinstance(name, str) or "/" in name or name in ("", ".", ".."):
            found.changed(f"{SESSION_FILE}: 'files' names {str(name)[:40]!r}, not a file of "
                          f"the session")
            continue
        if not root.exists(name):
            if name not in (TRACES_FILE, RECORDING_FILE):  # those two are named above
                found.changed(f"{name} is missing")
            continue
        if sha256_file(root, name) != digest:
            text = f"{name} does not match its sha256 in {SESSION_FILE}"
            if name == RECORDING_FILE:
                found.mendable(f"{text} (a derived file: --resume writes it again)")
            else:
                found.changed(f"{text} (changed after the session completed)")
