"""Where an export is written: a new directory, filled in a hidden staging directory next
to it and renamed into place once every file is written.

An export is never written over another: ``--out`` must not exist or be an empty
directory. The staging directory lies in the same parent so that the final rename is
atomic; an export that fails removes its staging directory and leaves ``--out`` as it was.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from psychoclick.errors import OutputPathError
from psychoclick.outputs import check_out_dir, inside
from psychoclick.record.staging import staged_directory


def check_export_dir(out: str | Path) -> Path:
    """``out`` if an export may be written there: a new or empty directory."""
    out = check_out_dir(out)
    if out.is_dir() and any(out.iterdir()):
        raise OutputPathError(f"--out {out}: exists and is not empty; an export is never "
                              f"written over another (choose a new directory)")
    return out


@contextmanager
def staged(out: str | Path) -> Iterator[Path]:
    """Yields the staging directory; on a normal exit it becomes ``out``
    (:func:`psychoclick.record.staging.staged_directory`: what a killed export left is
    removed first, and said)."""
    import sys

    out = check_export_dir(out)

    def said(names: list[str]) -> None:
        print(f"psychoclick export: removed what killed exports left: {', '.join(names)}",
              file=sys.stderr)

    with staged_directory(out, "export", on_cleaned=said) as stage:
        yield stage


def output_file(stage: Path, relative: str) -> Path:
    """``stage / relative``, checked to lie inside the staging directory, parents made."""
    path = inside(stage, stage / relative)
    path.parent.mkdir(parents=True, exist_ok=True)
    return path
