"""Reading a session's trials.csv: confined, bounded, as text or typed by the data format.

Every reader of trials.csv goes through :func:`read_trials`: the file is opened inside the
session directory, never through a link, and must be a regular file of at most
:data:`~psychoclick.record.files.TRIALS_FILE_BYTES` (:mod:`psychoclick.record.files`).
``as_text=True`` gives every cell as written (what the recording logs and an export copies);
otherwise each column gets its type from :mod:`psychoclick.record.format`.
"""

from __future__ import annotations

import io
from pathlib import Path

import pandas as pd

from psychoclick.errors import SessionError
from psychoclick.record.files import TRIALS_FILE_BYTES, Confined
from psychoclick.record.format import TRIALS_FILE, columns_of_kind


def trials_bytes(session_dir: str | Path | Confined, name: str = TRIALS_FILE) -> bytes:
    """trials.csv's bytes (or those of the table ``name`` in that directory), read confined
    and bounded."""
    if isinstance(session_dir, Confined):
        return session_dir.read_bytes(name, max_bytes=TRIALS_FILE_BYTES)
    with Confined(session_dir) as root:
        return root.read_bytes(name, max_bytes=TRIALS_FILE_BYTES)


def read_trials(session_dir: str | Path | Confined, *, as_text: bool = False,
                name: str = TRIALS_FILE) -> pd.DataFrame:
    """trials.csv as a DataFrame: every cell as text (``as_text``), or typed (booleans as
    bool, integers as Int64, floats as float64 with NaN for an empty cell, text as str).
    ``name``: another table of the data format in that directory (a trials.csv exported
    under another name)."""
    return parse_trials(trials_bytes(session_dir, name), as_text=as_text, where=name)


class TrialsFormatError(SessionError):
    """A trials table that is not CSV text (``kind``: "empty", "encoding" or "csv")."""

    def __init__(self, message: str, kind: str):
        super().__init__(message)
        self.kind = kind


def parse_trials(data: bytes, *, as_text: bool = False, where: str = TRIALS_FILE
                 ) -> pd.DataFrame:
    """The bytes of a trials table as a DataFrame (:func:`read_trials`): the one parser of
    trials.csv, for psychoclick's readers and analysis/ alike."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise TrialsFormatError(f"{where}: not UTF-8 text (byte {exc.start})", "encoding") from None
    if not text.strip():
        raise TrialsFormatError(f"{where}: empty", "empty")
    try:
        frame = pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False)
    except (pd.errors.ParserError, ValueError) as exc:
        raise TrialsFormatError(f"{where}: not a readable CSV table ({str(exc)[:120]})",
                                "csv") from None
    # a row cut short (a torn last line) leaves NaN in its missing fields
    frame = frame.fillna("")
    return frame if as_text else typed(frame)


def typed(frame: pd.DataFrame) -> pd.DataFrame:
    """A text table of trials.csv with each known column converted to its format type."""
    out = frame.copy()
    for c in columns_of_kind("bool") & set(out.columns):
        out[c] = out[c].str.lower() == "true"
    for c in sorted(columns_of_kind("int") & set(out.columns)):
        # through Python ints: a 63-bit seed must not pass through a double
        out[c] = pd.array([_int(v, c, i) for i, v in enumerate(out[c])], dtype="Int64")
    for c in sorted(columns_of_kind("float") & set(out.columns)):
        out[c] = pd.array([_float(v, c, i) for i, v in enumerate(out[c])], dtype="float64")
    return out


def _int(text: str, column: str, row: int) -> int | None:
    if text == "":
        return None
    try:
        return int(text)
    except ValueError:
        raise SessionError(f"{TRIALS_FILE}: row {row + 1}, column '{column}': not an integer "
                           f"(got {text[:40]!r})") from None


def _float(text: str, column: str, row: int) -> float:
    if text == "":
        return float("nan")
    try:
        return float(text)
    except ValueError:
        raise SessionError(f"{TRIALS_FILE}: row {row + 1}, column '{column}': not a number "
                           f"(got {text[:40]!r})") from None
