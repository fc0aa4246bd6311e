"""Where a command may write: its ``--out`` directory and nothing outside it.

A command checks its output directory before any work (an ``--out`` that names an existing
file fails at once, not after a simulation) and every file it writes before the first
write, so an error leaves nothing half-written. A path is compared after
:meth:`~pathlib.Path.resolve`: a symbolic link left in ``--out`` that points elsewhere, or a
name with ``..`` in it, cannot make a command write outside the directory it was given.
Standard library only: the command modules use it before they import numpy.
"""

from __future__ import annotations

from pathlib import Path

from psychoclick.errors import OutputPathError


def check_out_dir(out_dir: str | Path) -> Path:
    """``out_dir`` as a Path if a directory can be created there (or is one); raises
    :class:`OutputPathError` for an empty path, an existing non-directory, or an ancestor
    that is not a directory. Creates nothing."""
    if str(out_dir) == "":
        raise OutputPathError("--out: the output directory is an empty path")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputPathError(f"--out {out}: exists and is not a directory")
    # the nearest existing ancestor must be a directory, or mkdir would fail half-way
    for parent in out.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputPathError(f"--out {out}: {parent} is not a directory")
            break
    return out


def make_out_dir(out_dir: str | Path) -> Path:
    """:func:`check_out_dir`, then create the directory (and its parents)."""
    out = check_out_dir(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(f"--out {out}: cannot create the directory ({exc.strerror})") from exc
    return out


def inside(out_dir: str | Path, path: str | Path) -> Path:
    """``path`` unchanged if, resolved, it lies inside the resolved ``out_dir`` and is not
    an existing directory (it is a file about to be written); raises
    :class:`OutputPathError` naming the path otherwise."""
    path = Path(path)
    root = Path(out_dir).resolve()
    where = path.resolve()
    if not where.is_relative_to(root) or where == root:
        raise OutputPathError(f"{path}: resolves to {where}, outside the output directory "
                              f"{root}; nothing written")
    if where.is_dir():
        raise OutputPathError(f"{path}: is a directory, not a file to write; nothing written")
    return path


def output_files(out_dir: str | Path, *names: str) -> list[Path]:
    """``out_dir / name`` for each name: the directory checked by :func:`check_out_dir` and
    every file by :func:`inside`, so the caller can write them all or fail before the
    first."""
    out = check_out_dir(out_dir)
    return [inside(out, out / name) for name in names]
