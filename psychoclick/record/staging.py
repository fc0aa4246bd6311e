"""A directory written as a whole (a report, an export): never half-written under its name.

:func:`staged_directory` fills a hidden staging directory next to ``out`` (the same file
system, so the final rename is atomic) and renames it onto ``out`` once every file is
written; a ``out`` that held an earlier result of the same kind is moved aside first and
removed after. A command killed at any instant leaves ``out`` as it was (or, killed between
the two renames, absent, its earlier content moved aside), plus its staging directory.

Leftovers are recognised: every staging directory holds a ``.writer`` file locked
(``flock``) by the process that writes it, so the next run removes the staging directories
of ``out`` whose writer is gone (a live one is left alone) and says which. Removal never
follows a link (:meth:`~psychoclick.record.files.Confined.remove_tree`).
"""

from __future__ import annotations

import fcntl
import os
import secrets
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from psychoclick.errors import OutputPathError
from psychoclick.record.files import Confined

WRITER_FILE = ".writer"


def _prefix(out: Path, kind: str) -> str:
    return f".{out.name}.{kind}-"


def clean_leftovers(out: Path, kind: str) -> list[str]:
    """Remove the staging directories of ``out`` left by killed runs (their ``.writer``
    lock is free); returns their names."""
    parent = out.absolute().parent
    if not parent.is_dir():
        return []
    removed = []
    with Confined(parent) as root:
        for name in root.names():
            if not name.startswith(_prefix(out, kind)) or not root.is_dir(name):
                continue
            if _writer_alive(root, name):
                continue
            root.remove_tree(name)
            removed.append(name)
    return removed


def _writer_alive(root: Confined, name: str) -> bool:
    with root.subdir(name) as sub:
        if not sub.is_file(WRITER_FILE):
            return False
        fd = os.open(WRITER_FILE, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC, dir_fd=sub.fileno())
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        finally:
            os.close(fd)
    return False


@contextmanager
def staged_directory(out: str | Path, kind: str, *,
                     replaceable: Callable[[Path], bool] = lambda p: False,
                     on_cleaned: Callable[[list[str]], None] | None = None) -> Iterator[Path]:
    """Yields the staging directory; on a normal exit it becomes ``out``. ``out`` must be
    absent, empty, or (``replaceable(out)``) an earlier result to replace; a link is
    refused. On an exception the staging directory is removed and ``out`` is untouched."""
    out = Path(out)
    if out.is_symlink():
        raise OutputPathError(f"{out}: a symbolic link; give a real directory")
    if out.exists() and not out.is_dir():
        raise OutputPathError(f"{out}: exists and is not a directory")
    parent = out.absolute().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(f"{out}: cannot create the {kind} directory "
                              f"({exc.strerror}: {exc.filename})") from None
    cleaned = clean_leftovers(out, kind)
    if cleaned and on_cleaned is not None:
        on_cleaned(cleaned)
    name = f"{_prefix(out, kind)}{os.getpid()}-{secrets.token_hex(4)}"
    stage = parent / name
    stage.mkdir()
    lock = os.open(stage / WRITER_FILE, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW
                   | os.O_CLOEXEC, 0o644)
    fcntl.flock(lock, fcntl.LOCK_EX)
    try:
        yield stage
        if out.exists():
            if any(out.iterdir()) and not replaceable(out):
                raise OutputPathError(f"{out}: exists and is not empty; it is never written over "
                                      f"(choose a new directory)")
            aside = parent / f"{_prefix(out, kind)}old-{os.getpid()}-{secrets.token_hex(4)}"
            os.rename(out, aside)  # killed from here on: the next run cleans it (no writer)
            os.rename(stage, out)
            with Confined(parent) as root:
                root.remove_tree(aside.name)
        else:
            os.rename(stage, out)
        os.unlink(out / WRITER_FILE)
    finally:
        fcntl.flock(lock, fcntl.LOCK_UN)
        os.close(lock)
        if stage.exists():
            with Confined(parent) as root:
                root.remove_tree(name)

