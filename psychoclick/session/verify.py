"""Does a session directory say the truth? :func:`verify` checks what its files promise:

* ``session.json`` is a JSON object with a seed, a known status and the record's sha256,
  and ``protocol.yaml`` still has that sha256;
* ``trials.csv`` has the data format's header, no torn line, one row per
  (participant, trial_index), only the session's participants, and (a complete fixed
  design) exactly the planned number of rows;
* every row has its traces (``traces.parquet`` once complete, ``traces/`` parts before),
  and no trace lacks a row;
* a complete session has its recording (if one was asked for), and the sha256 of each file
  that ``session.json`` lists.

Reads only; :func:`psychoclick.session.runner.run_session` with ``resume`` repairs what can
be repaired.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
from dataclasses import dataclass
from pathlib import Path

from psychoclick.errors import SessionError
from psychoclick.record.format import (
    PROTOCOL_FILE,
    RECORDING_FILE,
    SESSION_FILE,
    SESSION_STATUSES,
    TRACE_PARTS_DIR,
    TRACES_FILE,
    TRIAL_COLUMN_NAMES,
    TRIALS_FILE,
)

#: the keys session.json must have
REQUIRED_META = ("session", "seed", "status", "protocol_sha256")


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_meta(session_dir: Path) -> dict:
    """session.json as a dict, or a SessionError saying in one line what is wrong with it."""
    path = Path(session_dir) / SESSION_FILE
    if not path.is_file():
        raise SessionError(f"{session_dir}: not a session directory (no {SESSION_FILE})")
    try:
        meta = json.loads(path.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SessionError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise SessionError(f"{path}: must be a JSON object (got {type(meta).__name__})")
    missing = [k for k in REQUIRED_META if k not in meta]
    if missing:
        raise SessionError(f"{path}: missing {', '.join(missing)}")
    seed = meta["seed"]
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < 2**63:
        raise SessionError(f"{path}: 'seed' must be an integer in [0, 2^63) (got {seed!r})")
    if meta["status"] not in SESSION_STATUSES:
        raise SessionError(f"{path}: 'status' must be one of {SESSION_STATUSES} "
                           f"(got {str(meta['status'])[:40]!r})")
    return meta


@dataclass(frozen=True, kw_only=True)
class Verification:
    """What :func:`verify` found: ``problems`` (empty if the session verifies)."""

    session_dir: Path
    status: str
    n_rows: int
    problems: tuple[str, ...]
    #: recorded (participant, trial_index) whose traces are missing
    missing_traces: tuple[tuple[str, int], ...] = ()

    @property
    def ok(self) -> bool:
        return not self.problems


def trial_keys(session_dir: Path) -> tuple[list[str] | None, list[tuple[str, int]], bool]:
    """(header, keys of the complete rows in order, whether the last line is torn)."""
    path = Path(session_dir) / TRIALS_FILE
    if not path.exists():
        return None, [], False
    text = path.read_text()
    torn = bool(text) and not text.endswith("\n")
    rows = list(csv.reader(io.StringIO(text[: text.rfind("\n") + 1] if torn else text)))
    if not rows:
        return None, [], torn
    header = rows[0]
    if "participant" not in header or "trial_index" not in header:
        return header, [], torn
    ip, it = header.index("participant"), header.index("trial_index")
    keys = []
    for r in rows[1:]:
        if len(r) == len(header):
            try:
                keys.append((r[ip], int(r[it])))
            except ValueError:
                keys.append((r[ip], -1))
    return header, keys, torn


def trace_keys(session_dir: Path) -> set[tuple[str, int]]:
    """(participant, trial_index) of every stored trace: the merged file and the parts.
    The merged file's keys come from its footer (:func:`~psychoclick.session.store.
    trace_index`): checking a session costs the same whatever its length."""
    from psychoclick.session.store import parse_part_name, trace_index

    keys: set[tuple[str, int]] = set()
    merged = Path(session_dir) / TRACES_FILE
    if merged.exists():
        keys |= set(trace_index(merged))
    parts = Path(session_dir) / TRACE_PARTS_DIR
    if parts.is_dir():
        for p in parts.glob("*.arrow"):
            key = parse_part_name(p.name)
            if key is not None:
                keys.add(key)
    return keys


def verify(session_dir: str | Path, *, meta: dict | None = None) -> Verification:
    """Check a session directory (module docstring). Never raises for a damaged session:
    every problem is a line of ``problems``. ``meta``: check against this session.json
    content instead of the file's (the finalizer checks a session as it would be complete
    before it writes so)."""
    session_dir = Path(session_dir)
    problems: list[str] = []
    if meta is None:
        try:
            meta = read_meta(session_dir)
        except SessionError as exc:
            return Verification(session_dir=session_dir, status="unreadable", n_rows=0,
                                problems=(str(exc),))
    status = meta["status"]
    record = session_dir / PROTOCOL_FILE
    if not record.is_file():
        problems.append(f"{PROTOCOL_FILE} is missing")
    elif sha256_file(record) != meta["protocol_sha256"]:
        problems.append(f"{PROTOCOL_FILE} does not match the sha256 in {SESSION_FILE} "
                        f"(it was changed after the session started)")
    header, keys, torn = trial_keys(session_dir)
    if header is not None and header != list(TRIAL_COLUMN_NAMES):
        problems.append(f"{TRIALS_FILE}: the header is not the data format's columns")
    if torn:
        problems.append(f"{TRIALS_FILE}: the last line is torn (a row cut while written)")
    seen: set[tuple[str, int]] = set()
    duplicates = sorted({k for k in keys if k in seen or seen.add(k)})
    if duplicates:
        problems.append(f"{TRIALS_FILE}: {len(duplicates)} duplicate (participant, trial_index) "
                        f"row(s), e.g. {duplicates[:3]}")
    ids = meta.get("participant_ids")
    if isinstance(ids, list):
        strangers = sorted({p for p, _ in keys} - set(map(str, ids)))
        if strangers:
            problems.append(f"{TRIALS_FILE}: rows of participant(s) {strangers[:5]} not in the session")
    planned = meta.get("n_trials_planned")
    if status == "complete" and isinstance(planned, int) and len(seen) != planned:
        problems.append(f"{TRIALS_FILE}: {len(seen)} trials recorded, {planned} planned")
    traces = trace_keys(session_dir)
    missing = tuple(sorted(seen - traces))
    if missing:
        problems.append(f"{len(missing)} recorded trial(s) have no traces, e.g. {list(missing[:3])}")
    orphans = sorted(traces - seen)
    if orphans and status == "complete":
        problems.append(f"{len(orphans)} trace(s) without a row in {TRIALS_FILE}, e.g. {orphans[:3]}")
    if status == "complete":
        if not (session_dir / TRACES_FILE).exists() and seen:
            problems.append(f"{TRACES_FILE} is missing")
        if (session_dir / TRACE_PARTS_DIR).exists():
            problems.append(f"{TRACE_PARTS_DIR}/ still holds unmerged parts")
        if meta.get("recording", (session_dir / RECORDING_FILE).exists()) and \
                not (session_dir / RECORDING_FILE).exists():
            problems.append(f"{RECORDING_FILE} is missing")
        for name, digest in (meta.get("files") or {}).items():
            path = session_dir / name
            if not path.exists():
                problems.append(f"{name} is missing")
            elif sha256_file(path) != digest:
                problems.append(f"{name} does not match its sha256 in {SESSION_FILE}")
    return Verification(session_dir=session_dir, status=status, n_rows=len(keys),
                        problems=tuple(problems), missing_traces=missing)
