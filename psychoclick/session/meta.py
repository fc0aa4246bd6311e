"""session.json: what a session says about itself, read and checked like data.

A session's ``session.json`` is written by psychoclick at each state change (atomically)
and read back as untrusted input: a file is bounded, must be a JSON object, and every key
a session relies on has a type and a rule (:func:`meta_problems`). Once a session is
complete its seed, protocol hash, participants, planned trials, responder, the hash chain's
head and the ``files`` hashes are required; :mod:`psychoclick.session.verify` cross-checks
them with protocol.yaml and the files.

Each run of a session (the start, then every ``--resume``) appends to ``runs`` the package
versions, platform and time it ran with, so a session finished under other versions says
so (:func:`version_changes`).
"""

from __future__ import annotations

import json
import platform
import re
import sys
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path

from psychoclick.errors import SessionError
from psychoclick.record.files import SMALL_FILE_BYTES, Confined, UnsafeFileError
from psychoclick.record.format import (
    FORMAT_VERSION,
    RESPONDERS,
    SESSION_FILE,
    SESSION_STATUSES,
    TRACES_FILE,
    TRIALS_FILE,
)
from psychoclick.seeds import SEED_LIMIT, SEED_RULE

#: the keys a session.json has in every state, and once it is complete
REQUIRED = ("session", "seed", "status", "protocol_sha256")
REQUIRED_COMPLETE = ("format_version", "responder", "participant_ids", "n_trials_planned",
                     "trials_chain", "files", "recording")
_SHA256 = re.compile(r"[0-9a-f]{64}")
_PACKAGES = ("psychoclick", "numpy", "scipy", "pandas", "numba", "rerun-sdk", "pydantic",
             "statsmodels", "pyarrow")


def seed_problem(seed: object) -> str | None:
    """Why ``seed`` is not a session seed (None if it is one)."""
    if not isinstance(seed, int) or isinstance(seed, bool):
        return f"must be an integer (got {str(seed)[:40]!r})"
    if not 0 <= seed < SEED_LIMIT:
        return f"must be {SEED_RULE} (got {seed})"
    return None


def versions() -> dict[str, str]:
    """The Python and package versions this process runs with."""
    out = {"python": sys.version.split()[0]}
    for pkg in _PACKAGES:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def run_entry(kind: str, started_utc: str) -> dict:
    """One element of session.json's ``runs``: a start or a resume, and what it ran with."""
    return {"kind": kind, "started_utc": started_utc, "versions": versions(),
            "platform": platform.platform()}


def version_changes(meta: Mapping) -> list[str]:
    """What differs between this process and the session's first run: "numpy 2.4.6 ->
    2.4.7", one per package, and the platform."""
    runs = meta.get("runs") if isinstance(meta.get("runs"), list) else []
    first = runs[0] if runs and isinstance(runs[0], dict) else meta
    before = first.get("versions") if isinstance(first.get("versions"), dict) else {}
    now = versions()
    changes = [f"{k} {before[k]} -> {v}" for k, v in now.items() if k in before and before[k] != v]
    if first.get("platform") and first["platform"] != platform.platform():
        changes.append(f"platform {first['platform']} -> {platform.platform()}")
    return changes


def read_meta(session_dir: str | Path | Confined) -> dict:
    """session.json as a dict whose required keys have the right types, or a SessionError
    saying in one line what is wrong (a link, a FIFO, too large, not UTF-8, not JSON, nested
    too deep, a key missing or of the wrong type)."""
    root = session_dir if isinstance(session_dir, Confined) else None
    path = (root.path if root else Path(session_dir)) / SESSION_FILE
    try:
        if root is None:
            with Confined(session_dir) as opened:
                text = _read(opened, path)
        else:
            text = _read(root, path)
    except UnsafeFileError as exc:
        raise SessionError(str(exc)) from None
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SessionError(f"{path}: not valid JSON ({exc})") from None
    except RecursionError:
        raise SessionError(f"{path}: not valid JSON (nested too deep)") from None
    if not isinstance(meta, dict):
        raise SessionError(f"{path}: must be a JSON object (got {type(meta).__name__})")
    problems = meta_problems(meta, complete=False)
    if problems:
        raise SessionError(f"{path}: {problems[0]}")
    return meta


def _read(root: Confined, path: Path) -> str:
    if not root.exists(SESSION_FILE):
        raise SessionError(f"{root.path}: not a session directory (no {SESSION_FILE})")
    return root.read_text(SESSION_FILE, max_bytes=SMALL_FILE_BYTES)


def meta_problems(meta: Mapping, *, complete: bool) -> list[str]:
    """Every rule session.json's content breaks, one line each (``complete``: also the
    keys a complete session must have)."""
    problems = [f"missing '{k}'" for k in REQUIRED if k not in meta]
    if problems:
        return problems
    if (why := seed_problem(meta["seed"])) is not None:
        problems.append(f"'seed' {why}")
    if meta["status"] not in SESSION_STATUSES:
        problems.append(f"'status' must be one of {SESSION_STATUSES} "
                        f"(got {str(meta['status'])[:40]!r})")
    if not isinstance(meta["session"], str) or not meta["session"]:
        problems.append(f"'session' must be a non-empty string (got {str(meta['session'])[:40]!r})")
    if not _is_sha(meta["protocol_sha256"]):
        problems.append(f"'protocol_sha256' must be a sha256 (got {str(meta['protocol_sha256'])[:70]!r})")
    if complete:
        problems += [f"missing '{k}' (a complete session states it)" for k in REQUIRED_COMPLETE
                     if k not in meta]
    checks = {
        "format_version": lambda v: isinstance(v, int) and not isinstance(v, bool)
        and 3 <= v <= FORMAT_VERSION,
        "responder": lambda v: v in RESPONDERS,
        "participant_ids": lambda v: isinstance(v, list) and bool(v)
        and all(isinstance(p, str) and p for p in v) and len(set(v)) == len(v),
        "n_trials_planned": lambda v: v is None or (isinstance(v, int)
                                                    and not isinstance(v, bool) and v >= 0),
        "trials_chain": lambda v: isinstance(v, dict) and isinstance(v.get("rows"), int)
        and not isinstance(v.get("rows"), bool) and v["rows"] >= 0
        and _is_sha(v.get("head_sha256")),
        "files": lambda v: isinstance(v, dict) and all(isinstance(k, str) and _is_sha(d)
                                                        for k, d in v.items()),
        "recording": lambda v: isinstance(v, bool),
        "runs": lambda v: isinstance(v, list) and all(isinstance(r, dict) for r in v),
    }
    rules = {"format_version": f"an integer in [3, {FORMAT_VERSION}]",
             "responder": f"one of {RESPONDERS}",
             "participant_ids": "a list of distinct participant ids",
             "n_trials_planned": "an integer >= 0 (null for an adaptive design)",
             "trials_chain": "{rows: int >= 0, head_sha256: sha256}",
             "files": "a mapping of file name -> sha256",
             "recording": "true or false",
             "runs": "a list of objects"}
    for key, ok in checks.items():
        if key in meta and not ok(meta[key]):
            problems.append(f"'{key}' must be {rules[key]} (got {json.dumps(meta[key])[:60]})")
    if complete and isinstance(meta.get("files"), dict):
        needed = [TRIALS_FILE, TRACES_FILE]
        problems += [f"'files' lacks {n} (a complete session records its sha256)"
                     for n in needed if n not in meta["files"]]
    return problems


def _is_sha(value: object) -> bool:
    return isinstance(value, str) and _SHA256.fullmatch(value) is not None


def write_meta(root: Confined, meta: Mapping) -> None:
    """session.json, atomically."""
    root.write_atomic(SESSION_FILE, json.dumps(meta, indent=2) + "\n")


def rewrite_meta_in_place(root: Confined, meta: Mapping) -> None:
    """session.json rewritten in its own blocks, for when no new file can be made (a full
    disk, a directory that turned read-only): not atomic, so only the last resort of an
    abort after an I/O fault."""
    import os

    data = (json.dumps(meta, indent=2) + "\n").encode("utf-8")
    fd = os.open(SESSION_FILE, os.O_RDWR | os.O_NOFOLLOW | os.O_CLOEXEC, dir_fd=root.fileno())
    try:
        os.pwrite(fd, data, 0)
        os.ftruncate(fd, len(data))
        os.fsync(fd)
    finally:
        os.close(fd)


def format_version(meta: Mapping, header: list[str] | None) -> int:
    """The data format a session was written in: session.json's ``format_version``, else 2
    if trials.csv has ``response_key`` (psychoclick before the hash chain), else 1."""
    v = meta.get("format_version")
    if isinstance(v, int) and not isinstance(v, bool):
        return v
    return 2 if header is not None and "response_key" in header else 1
