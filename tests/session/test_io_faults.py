"""I/O faults are one line and resumable (issue 23 item 5): a full disk (a small tmpfs), a
file system turned read-only (a bind mount remounted ro), a refused permission (EACCES) and
an I/O error (EIO) in the middle of a session, a report and an export. Each gives one line,
loses no recorded trial, marks the session aborted (or, on a read-only file system where
nothing can be written, leaves it reading as interrupted), writes nothing half-done, and the
session resumes to the uninterrupted run's files once the fault is gone.

The full disk and a read-only ``--out`` are real (a tmpfs, as root: CI runs as root;
skipped elsewhere). A file system turned read-only mid-run cannot be made for real (the
kernel refuses a remount while the session holds files open for writing), so EROFS, EACCES,
EIO and ENOSPC are also injected (:class:`Faults`) into the system calls psychoclick makes
on the session's files, after a number of them, as the kernel returns them.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pandas as pd
import pytest
from support import FUZZ

from psychoclick.errors import SessionError
from psychoclick.record.format import seed_columns
from psychoclick.session.runner import run_session
from psychoclick.session.verify import verify

SMALL = """name: small
seed: 11
participants: {count: 3}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
  C2: {bending_on: f2}
design: {repetitions: 2, order: random, practice: [C1]}
"""
KIND = "I/O faults"


def _can_mount() -> bool:
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    probe = Path("/tmp") / f"psychoclick-mount-probe-{os.getpid()}"
    probe.mkdir(exist_ok=True)
    try:
        ok = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(probe)],
                            capture_output=True).returncode == 0
        if ok:
            subprocess.run(["umount", str(probe)], capture_output=True)
        return ok
    finally:
        probe.rmdir()


needs_mount = pytest.mark.skipif(not _can_mount(), reason="mounting a tmpfs needs root")


@pytest.fixture(scope="module")
def protocol(tmp_path_factory) -> Path:
    f = tmp_path_factory.mktemp("faults") / "small.yaml"
    f.write_text(SMALL)
    return f


@pytest.fixture(scope="module")
def reference(protocol, tmp_path_factory) -> Path:
    return run_session(protocol, out=tmp_path_factory.mktemp("ref"),
                       progress=False).path


def _trials(session: Path) -> pd.DataFrame:
    df = pd.read_csv(session / "trials.csv", keep_default_na=False, dtype=str)
    return df[seed_columns(df.columns)]


def _rows(session: Path) -> list[str]:
    path = session / "trials.csv"
    return path.read_text().splitlines()[1:] if path.exists() else []


def _status(session: Path) -> str:
    return json.loads((session / "session.json").read_text())["status"]


def _mount(*args: str) -> None:
    subprocess.run(["mount", *args], check=True, capture_output=True)


@contextmanager
def tmpfs(where: Path, size: str) -> Iterator[Path]:
    where.mkdir(parents=True, exist_ok=True)
    _mount("-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where))
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


def _after(count: int, action) -> callable:
    seen = {"n": 0}

    def on_trial(i, n):
        seen["n"] += 1
        if seen["n"] == count:
            action()

    return on_trial


def _resume_equals(session: Path, reference: Path) -> None:
    s = run_session(None, resume=session, progress=False)
    assert s.status == "complete" and verify(session).ok, verify(session).problems
    pd.testing.assert_frame_equal(_trials(session), _trials(reference))


# ---------------------------------------------------------------- real faults: mounts


@needs_mount
def test_a_full_disk_is_one_line_the_session_aborted_and_resumable(protocol, reference,
                                                                   tmp_path):
    disk = tmp_path / "disk"
    with tmpfs(disk, "2m"):
        with pytest.raises(SessionError) as caught:
            run_session(protocol, out=disk, progress=False)
        FUZZ.tried(KIND, "one-line error")
        message = str(caught.value)
        assert "\n" not in message and "No space left on device" in message, message
        assert "psychoclick run --resume" in message
        (session,) = disk.glob("small-*")
        recorded = _rows(session)
        assert _status(session) == "aborted"
        assert recorded, "the disk filled before the first trial"
        _mount("-o", "remount,size=64m", str(disk))  # the fault is gone
        _resume_equals(session, reference)
        kept = _rows(session)[:len(recorded)]
        FUZZ.lost(sum(a != b for a, b in zip(recorded, kept, strict=True)), KIND)
        assert kept == recorded


@needs_mount
def test_a_read_only_out_creates_nothing(protocol, tmp_path):
    disk = tmp_path / "ro-out"
    with tmpfs(disk, "1m"):
        _mount("-o", "remount,ro", str(disk))
        with pytest.raises(SessionError, match="Read-only file system") as caught:
            run_session(protocol, out=disk / "sessions", progress=False)
        FUZZ.tried(KIND, "one-line error")
        assert "\n" not in str(caught.value)
        assert list(disk.iterdir()) == []


@needs_mount
def test_a_report_and_an_export_on_a_full_disk_leave_nothing_half_written(reference,
                                                                          tmp_path):
    from psychoclick.cli.main import main

    disk = tmp_path / "small-disk"
    with tmpfs(disk, "24k"):
        for args in (["export", str(reference), "--out", str(disk / "export")],
                     ["report", str(reference), "--out", str(disk / "report")]):
            code = main(args)
            FUZZ.tried(KIND, "one-line error" if code == 1 else "traceback")
            assert code == 1
            assert [p.name for p in disk.iterdir()] == [], list(disk.iterdir())


# ---------------------------------------------------------------- injected faults


class Faults:
    """Fail the system calls psychoclick makes on files under ``root`` with ``code``, from
    the ``after``-th one on (as a disk that stops taking writes does): ``os.open`` that
    creates, ``os.write``, ``os.fsync``, ``os.replace``/``os.rename``. A descriptor's path is
    read from /proc/self/fd."""

    CALLS = ("open", "write", "fsync", "replace", "rename", "pwrite", "ftruncate")

    def __init__(self, monkeypatch, root: Path, code: int, after: int, calls=CALLS):
        self.root, self.code, self.after, self.count = str(root.resolve()), code, after, 0
        self.armed = False
        for name in calls:
            monkeypatch.setattr(os, name, self._wrap(name, getattr(os, name)))

    def _path(self, name: str, args, kwargs) -> str:
        try:
            if name in ("write", "fsync", "pwrite", "ftruncate"):
                return os.readlink(f"/proc/self/fd/{args[0]}")
            target, dir_fd = args[0], kwargs.get("dir_fd", kwargs.get("src_dir_fd"))
            if isinstance(target, int):
                return os.readlink(f"/proc/self/fd/{target}")
            base = os.readlink(f"/proc/self/fd/{dir_fd}") if dir_fd is not None else ""
            return os.path.join(base, os.fsdecode(target))
        except (OSError, IndexError, TypeError):
            return ""

    def _wrap(self, name: str, real):
        def call(*args, **kwargs):
            # an open that creates an entry (a file already there opens as before)
            writes = name != "open" or (len(args) > 1 and args[1] & os.O_CREAT)
            if self.armed and writes and self._path(name, args, kwargs).startswith(self.root):
                self.count += 1
                if self.count >= self.after:
                    raise OSError(self.code, os.strerror(self.code))
            return real(*args, **kwargs)

        return call


#: how each fault shows: a directory made read-only refuses new files and renames, not
#: writes to a file already there; a full disk refuses new blocks (a rewrite in place of
#: session.json keeps its own); a failing disk refuses everything, session.json included
FAULTS = {
    "EACCES": (errno.EACCES, ("open", "replace", "rename"), "aborted"),
    "ENOSPC": (errno.ENOSPC, ("write", "fsync"), "aborted"),
    "EIO": (errno.EIO, Faults.CALLS, "running"),
    "EROFS": (errno.EROFS, Faults.CALLS, "running"),
}


@pytest.mark.parametrize("fault,after", [("EACCES", 1), ("EACCES", 40), ("ENOSPC", 30),
                                         ("EIO", 15), ("EIO", 60), ("EROFS", 20)])
def test_an_injected_fault_mid_run_is_one_line_and_resumable(protocol, reference, tmp_path,
                                                             monkeypatch, fault, after):
    code, calls, status = FAULTS[fault]
    out = tmp_path / "out"
    out.mkdir()
    faults = Faults(monkeypatch, out, code, after, calls)

    def arm():
        faults.armed = True

    with pytest.raises(SessionError) as caught:
        run_session(protocol, out=out, progress=False, on_trial=_after(3, arm))
    FUZZ.tried(KIND, "one-line error")
    message = str(caught.value)
    assert "\n" not in message and os.strerror(code) in message, message
    monkeypatch.undo()  # the fault is gone
    (session,) = out.glob("small-*")
    # marked aborted (atomically, or in place when no new file can be made), or, when
    # nothing can be written at all, left reading as interrupted: both resume the same
    assert _status(session) == status
    if status == "running":
        assert any("interrupted" in p for p in verify(session).problems)
    recorded = _rows(session)
    _resume_equals(session, reference)
    kept = _rows(session)[:len(recorded)]
    FUZZ.lost(sum(a != b for a, b in zip(recorded, kept, strict=True)), KIND)
    assert kept == recorded
