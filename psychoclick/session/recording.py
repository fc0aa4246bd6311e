"""Where a session's recording goes: a sink the caller hands to the runner.

The session layer stores trials; it knows no viewer. A :class:`Recording` (the rerun
viewer's is :class:`psychoclick.viewer.recording.RerunRecording`, which ``psychoclick run``
and :func:`psychoclick.run_session` hand in unless told not to) is given what the session
stored: each trial's row as trials.csv holds it and its stored traces, while the trials run
(:meth:`~Recording.start`, :meth:`~Recording.add`, :meth:`~Recording.finish`), or the whole
session from its files when a live recording cannot be (a resumed session, or one where an
undo takes a stored trial back: :meth:`~Recording.write_from_files`). It writes to the
temporary path the runner names, which the runner renames once complete.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class Recording(Protocol):
    """A session's recording, fed by the runner (module docstring)."""

    def start(self, path: Path, meta: Mapping[str, Any]) -> None:
        """Open a recording at ``path`` for trials that will come one by one."""

    def add(self, row: Mapping[str, str], trace: Any) -> None:
        """One stored trial: its trials.csv row (text, as written) and its traces (the
        pyarrow table stored in traces/)."""

    def finish(self, meta: Mapping[str, Any]) -> None:
        """Complete and close the live recording (session.json as it will be)."""

    def cancel(self) -> None:
        """Close a live recording that stopped early (it is not the session's)."""

    def write_from_files(self, path: Path, session_dir: Path, meta: Mapping[str, Any]) -> None:
        """Write the whole recording at ``path`` from the session's files, one trial read
        at a time."""
