"""A session directory's files, opened as untrusted input: inside, never a link, regular.

A session directory is the record of an experiment with people, and every file in it is
read as untrusted input (a careless copy, a hostile edit, a link planted to make psychoclick
write or delete elsewhere). :class:`Confined` is the one way psychoclick opens, writes,
renames and deletes a session's files (the store, verify, report, export and replay):

* every name is one path component, opened relative to the directory's file descriptor
  with ``O_NOFOLLOW``, so a symbolic link anywhere inside (``traces/``, ``.lock``,
  ``session.json.tmp``, ``trials.csv``) is refused, never followed; the directory itself
  is the one the caller named (it may be reached through links: ``sessions`` on another
  disk is common), and the descriptor pins it for as long as it is open;
* what is read must be a regular file (``fstat`` on the open descriptor, so no race with a
  rename): a FIFO, a device such as ``/dev/zero`` or a directory is refused at once, and
  opening never blocks (``O_NONBLOCK``: opening a FIFO for reading would wait forever for a
  writer);
* reads are bounded: a caller says how many bytes it accepts, and a larger file is refused
  before it is read;
* writes are atomic (temporary name created with ``O_EXCL``, fsync, rename, fsync of the
  directory), like SQLite's journal-then-rename and git's object files.

Every refusal is an :class:`UnsafeFileError` of one line naming the file and the rule. The
module is the base layer: it imports nothing of psychoclick but its errors.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path
from types import TracebackType
from typing import BinaryIO

from psychoclick.errors import SessionError

_READ = os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC
_DIR = os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC
#: what a session's small files may weigh: session.json, protocol.yaml, plate.yaml (the
#: protocol rule: 1 MiB); trials.csv holds at most 100000 rows of well under 2 kB
SMALL_FILE_BYTES = 1 << 20
TRIALS_FILE_BYTES = 256 << 20


class UnsafeFileError(SessionError):
    """A file of a session that psychoclick refuses to open, write or delete."""


def _kind(mode: int) -> str:
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "a regular file" if stat.S_ISREG(mode) else "a special file"


def _component(name: str) -> str:
    """``name`` if it is one plain path component (no separator, not . or ..)."""
    if not name or "/" in name or "\x00" in name or name in (".", ".."):
        raise UnsafeFileError(f"{name!r}: not a file name inside the session directory")
    return name


class Confined:
    """One directory, its entries opened relative to its descriptor (module docstring).

    ``Confined(path)`` opens an existing directory (``create=True``: makes it first).
    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, path: str | os.PathLike, *, create: bool = False,
                 _fd: int | None = None):
        self.path = Path(path)
        if _fd is not None:
            self._fd = _fd
            return
        if create:
            self.path.mkdir(parents=True, exist_ok=True)
        try:
            self._fd = os.open(self.path, _DIR)
        except FileNotFoundError:
            raise UnsafeFileError(f"{self.path}: no such directory") from None
        except NotADirectoryError:
            raise UnsafeFileError(f"{self.path}: not a directory") from None
        except OSError as exc:
            raise UnsafeFileError(f"{self.path}: cannot open ({exc.strerror})") from None

    # ------------------------------------------------------------------ life

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> Confined:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def __del__(self) -> None:  # a descriptor is never leaked by an exception path
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass

    def fileno(self) -> int:
        return self._fd

    def where(self, name: str) -> Path:
        """The path of an entry, for messages."""
        return self.path / name

    # ------------------------------------------------------------------ looking

    def lstat(self, name: str) -> os.stat_result | None:
        """The entry's own status (a link is not followed); None if there is none."""
        try:
            return os.lstat(_component(name), dir_fd=self._fd)
        except FileNotFoundError:
            return None

    def kind(self, name: str) -> str | None:
        """"a regular file", "a directory", "a symbolic link", ... or None if absent."""
        st = self.lstat(name)
        return None if st is None else _kind(st.st_mode)

    def is_file(self, name: str) -> bool:
        st = self.lstat(name)
        return st is not None and stat.S_ISREG(st.st_mode)

    def is_dir(self, name: str) -> bool:
        st = self.lstat(name)
        return st is not None and stat.S_ISDIR(st.st_mode)

    def exists(self, name: str) -> bool:
        return self.lstat(name) is not None

    def names(self) -> list[str]:
        """The entries' names, sorted."""
        return sorted(os.listdir(self._fd))

    def subdir(self, name: str, *, create: bool = False) -> Confined:
        """An entry that is a real directory (never a link to one), opened; ``create``:
        made if absent."""
        name = _component(name)
        if create:
            try:
                os.mkdir(name, 0o755, dir_fd=self._fd)
            except FileExistsError:
                pass
        try:
            fd = os.open(name, _DIR | os.O_NOFOLLOW, dir_fd=self._fd)
        except OSError as exc:
            st = self.lstat(name)
            what = "absent" if st is None else f"{_kind(st.st_mode)}, not a directory"
            raise UnsafeFileError(f"{self.where(name)}: {what}; a session holds only regular "
                                  f"files and directories") from exc
        return Confined(self.path / name, _fd=fd)

    # ------------------------------------------------------------------ reading

    def open_read(self, name: str, *, max_bytes: int | None) -> BinaryIO:
        """A regular file, open for reading; ``max_bytes``: refused if larger (None: any
        size, for the traces, which are read a row group at a time)."""
        name = _component(name)
        try:
            fd = os.open(name, _READ, dir_fd=self._fd)
        except FileNotFoundError:
            raise UnsafeFileError(f"{self.where(name)}: missing") from None
        except OSError as exc:
            st = self.lstat(name)
            if exc.errno == errno.ELOOP or (st is not None and stat.S_ISLNK(st.st_mode)):
                raise UnsafeFileError(f"{self.where(name)}: a symbolic link; a session "
                                      f"holds only regular files") from None
            raise UnsafeFileError(f"{self.where(name)}: cannot open ({exc.strerror})") from None
        try:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode):
                raise UnsafeFileError(f"{self.where(name)}: {_kind(st.st_mode)}, not a regular "
                                      f"file")
            if max_bytes is not None and st.st_size > max_bytes:
                raise UnsafeFileError(f"{self.where(name)}: {st.st_size} bytes, more than the "
                                      f"{max_bytes} this file may hold")
            os.set_blocking(fd, True)
            return os.fdopen(fd, "rb")
        except BaseException:
            os.close(fd)
            raise

    def read_bytes(self, name: str, *, max_bytes: int) -> bytes:
        with self.open_read(name, max_bytes=max_bytes) as fh:
            data = fh.read(max_bytes + 1)
        if len(data) > max_bytes:  # it grew while read
            raise UnsafeFileError(f"{self.where(name)}: more than the {max_bytes} bytes this "
                                  f"file may hold")
        return data

    def read_text(self, name: str, *, max_bytes: int) -> str:
        """UTF-8 text (a byte that is not: one line naming its offset)."""
        data = self.read_bytes(name, max_bytes=max_bytes)
        try:
            return data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise UnsafeFileError(f"{self.where(name)}: not UTF-8 text (byte {exc.start}: "
                                  f"{data[exc.start:exc.start + 1]!r})") from None

    # ------------------------------------------------------------------ writing

    def _create(self, name: str, flags: int) -> int:
        return os.open(name, flags | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644, dir_fd=self._fd)

    def write_atomic(self, name: str, data: bytes | str) -> None:
        """``name`` holds ``data``, or what it held before: never a part (a kill at any
        instant). The temporary ``name.tmp`` is created afresh (``O_EXCL``): a link or a
        file planted under that name is removed (unlinking a link removes the link only),
        never written through."""
        name = _component(name)
        tmp = f"{name}.tmp"
        payload = data.encode("utf-8") if isinstance(data, str) else data
        self.unlink(tmp, missing_ok=True)
        fd = self._create(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL)
        try:
            view = memoryview(payload)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        except BaseException:
            os.close(fd)
            self.unlink(tmp, missing_ok=True)
            raise
        os.close(fd)
        self.replace(tmp, name)

    def open_append(self, name: str) -> BinaryIO:
        """A regular file opened for appending (created if absent), unbuffered: the caller
        writes whole records and fsyncs them."""
        name = _component(name)
        try:
            fd = self._create(name, os.O_WRONLY | os.O_APPEND | os.O_CREAT)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise UnsafeFileError(f"{self.where(name)}: a symbolic link; a session holds "
                                      f"only regular files") from None
            raise
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            os.close(fd)
            raise UnsafeFileError(f"{self.where(name)}: {_kind(st.st_mode)}, not a regular file")
        return os.fdopen(fd, "ab", buffering=0)

    def open_new(self, name: str) -> BinaryIO:
        """A new regular file (an existing entry of that name is removed first, a link
        included: it is never written through), for a caller that renames it into place."""
        name = _component(name)
        self.unlink(name, missing_ok=True)
        return os.fdopen(self._create(name, os.O_WRONLY | os.O_CREAT | os.O_EXCL), "wb")

    def replace(self, src: str, dst: str) -> None:
        """Rename ``src`` to ``dst`` atomically (``dst`` replaced), then make it durable."""
        os.replace(_component(src), _component(dst), src_dir_fd=self._fd, dst_dir_fd=self._fd)
        self.fsync()

    def fsync(self) -> None:
        """The directory's entries durable (a rename survives a power loss)."""
        os.fsync(self._fd)

    # ------------------------------------------------------------------ deleting

    def unlink(self, name: str, *, missing_ok: bool = False) -> None:
        """Remove a file or a link (a link's target is never touched); a directory is
        refused."""
        name = _component(name)
        st = self.lstat(name)
        if st is None:
            if missing_ok:
                return
            raise UnsafeFileError(f"{self.where(name)}: missing")
        if stat.S_ISDIR(st.st_mode):
            raise UnsafeFileError(f"{self.where(name)}: a directory, not a file")
        try:
            os.unlink(name, dir_fd=self._fd)
        except FileNotFoundError:
            if not missing_ok:
                raise

    def rmdir(self, name: str) -> None:
        """Remove an empty sub-directory (never a link to one)."""
        name = _component(name)
        st = self.lstat(name)
        if st is None:
            return
        if not stat.S_ISDIR(st.st_mode):
            raise UnsafeFileError(f"{self.where(name)}: {_kind(st.st_mode)}, not a directory")
        os.rmdir(name, dir_fd=self._fd)

    def remove_tree(self, name: str) -> None:
        """Remove a sub-directory and everything in it, descending only into real
        directories (links inside are removed as links): a link never makes psychoclick
        delete what lies outside."""
        kind = self.kind(name)
        if kind is None:
            return
        if kind != "a directory":
            self.unlink(name)
            return
        with self.subdir(name) as sub:
            for entry in sub.names():
                if sub.is_dir(entry):
                    sub.remove_tree(entry)
                else:
                    sub.unlink(entry, missing_ok=True)
        self.rmdir(name)



def read_file(path: str | os.PathLike, *, max_bytes: int) -> bytes:
    """The bytes of one file of a session (or of a trials.csv given alone), by the rules of
    :class:`Confined`: no link, a regular file, at most ``max_bytes``."""
    path = Path(path)
    with Confined(path.parent) as root:
        return root.read_bytes(path.name, max_bytes=max_bytes)
