"""One writer per session directory: an exclusive, advisory lock held by ``run`` and
``--resume`` for as long as they write.

The lock is ``flock(2)`` on ``<session>/.lock``, a file inside the session (nothing is
written outside it), holding the writer's pid so that a second process can say who holds
it. The kernel releases the lock when its holder exits, kill -9 included, so a crashed
session never stays locked and there is no stale-lock guessing. POSIX only (fcntl); on
another system the lock is refused loudly rather than silently skipped.
"""

from __future__ import annotations

import os
from pathlib import Path
from types import TracebackType

from psychoclick.errors import SessionError

LOCK_FILE = ".lock"


class SessionLockedError(SessionError):
    """Another process writes this session."""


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
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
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
