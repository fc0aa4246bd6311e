"""The export of sessions to a new directory: load (each must verify), then write one
format into the staging directory that becomes ``out``."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from psychoclick.errors import SessionError
from psychoclick.export.source import Session, load_session
from psychoclick.export.target import check_export_dir, staged

FORMATS = ("bids", "psychopy")


def load_sessions(paths: Sequence[str | Path]) -> list[Session]:
    """Each session (refused unless it verifies); the same session twice is refused."""
    sessions = [load_session(p) for p in paths]
    seen: dict[str, Path] = {}
    for s in sessions:
        if s.name in seen:
            raise SessionError(f"{s.path}: the session {s.name} is given twice "
                               f"(also {seen[s.name]})")
        seen[s.name] = s.path
    return sorted(sessions, key=lambda s: str(s.meta.get("started_utc", "")))


def export(paths: Sequence[str | Path], *, fmt: str, out: str | Path) -> tuple[Path, int]:
    """Export the sessions at ``paths`` as ``fmt`` into the new directory ``out``;
    returns ``out`` and the number of files written."""
    if fmt not in FORMATS:
        raise SessionError(f"--format: must be one of {', '.join(FORMATS)} (got {fmt})")
    check_export_dir(out)
    sessions = load_sessions(paths)
    with staged(out) as stage:
        if fmt == "psychopy":
            from psychoclick.export.psychopy import export_psychopy

            files = export_psychopy(sessions, stage)
        else:
            from psychoclick.export.bids import export_bids

            files = export_bids(sessions, stage)
    return Path(out), len(files)
