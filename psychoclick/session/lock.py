"""One writer per session directory: an exclusive, advisory lock held by ``run`` and
``--resume`` for as long as they write.

The lock is ``flock(2)`` on ``<session>/.lock``, a file inside the session (nothing is
written outside it), holding the writer's pid so that a second process can say who holds
it. The kernel releases the lock when its holder exits, kill -9 included, so a crashed
session never stays locked and there is no stale-lock guessing: :func:`live_writer` tells a
session being written (the lock is held) from one whose writer died (it is not). The lock
file is opened without following a link (a ``.lock`` link planted in the session would
otherwise make psychoclick write the pid elsewhere) and must be a regular file. POSIX only
(fcntl); on another system the lock is refused loudly rather than silently skipped.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from types import TracebackType

from psychoclick.errors import SessionError

LOCK_FILE = ".lock"


class SessionLockedError(SessionError):
    """Another process writes this session."""


def _open(path: Path, flags: int) -> int:
    """The lock file, never through a link, and only if it is a regular file."""
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        if path.is_symlink():
            raise SessionError(f"{path}: a symbolic link; a session holds only regular "
                               f"files") from None
        raise SessionError(f"{path}: cannot open the session's lock ({exc.strerror})") from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise SessionError(f"{path}: not a regular file; a session holds only regular files")
    return fd


def live_writer(session_dir: Path) -> str | None:
    """The pid (as written) of the process that holds the session's lock now, or None if
    none does (no lock file, or its writer is gone). Reads only: a shared lock is tried
    and released at once."""
    import fcntl

    path = Path(session_dir) / LOCK_FILE
    if not path.exists() and not path.is_symlink():
        return None
    fd = _open(path, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return os.read(fd, 32).decode(errors="replace").strip() or "unknown"
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


class SessionLock:
    """``with SessionLock(session_dir):`` holds the directory's lock, or raises
    :class:`SessionLockedError` at once naming the holder's pid (never waits)."""

    def __init__(self, session_dir: Path):
        self.path = Path(session_dir) / LOCK_FILE
        self._fd: int | None = None

    def __enter__(self) -> SessionLock:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            raise SessionError("session locking needs a POSIX system (fcntl)") from None
        fd = _open(self.path, os.O_RDWR | os.O_CREAT)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 32).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise SessionLockedError(
                f"{self.path.parent}: the session is being written by process {holder} "
                f"(lock {self.path}); nothing was changed") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        os.fsync(fd)
        self._fd = fd
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._fd is not None:
            import fcntl

            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None
