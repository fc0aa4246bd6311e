"""Is the input what it claims to be? Checks made before anything is counted.

* :func:`check_distinct_sources`: a session passed twice (``DIR DIR``, ``DIR DIR/``, a
  symlink, ``DIR DIR/trials.csv``) would count every trial twice: refused;
* :func:`check_distinct_contents`: two sources with byte-identical ``trials.csv`` are one
  session copied: refused;
* :func:`check_unique_trials`: a (session, participant, trial_index) recorded twice, in one
  file or across files, is refused, naming how many and the first few;
* :func:`check_repeated_seeds`: two sources whose trials carry the same device seeds (the
  ``seed`` column: each trial's own seed, drawn from the session's seed tree) are the same
  session run twice, whatever the session names: refused unless asked for
  (``--allow-repeated-seeds``), since the second run repeats the first one's presses;
* :func:`session_problems`: a session whose ``session.json`` says ``complete`` promises
  every planned row and its traces; what breaks that promise is listed (the caller warns).

Only ``trials.csv`` and ``session.json`` are read here, plus a few bytes of
``traces.parquet``: the report does not need the traces, only the fact that they exist.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from analysis.errors import ReportError
from analysis.text import cut, shown

TRIALS_FILE = "trials.csv"
TRACES_FILE = "traces.parquet"
COMPLETE = "complete"
"""The ``status`` of a finished session (psychoclick.record.format.SESSION_STATUSES)."""

#: a trial's identity: one row of trials.csv per key
TRIAL_KEY = ("session", "participant", "trial_index")
#: duplicates named in the message
EXAMPLES = 3

_PARQUET_MAGIC = b"PAR1"


def trials_path(path: Path) -> Path:
    """The ``trials.csv`` a source argument stands for (the file, or DIR/trials.csv)."""
    return path if path.is_file() else path / TRIALS_FILE


def check_distinct_sources(paths: Sequence[Path]) -> None:
    """Refuse a source given twice, however it is spelled (resolved, symlinks followed)."""
    first: dict[Path, Path] = {}
    for path in paths:
        real = trials_path(path).resolve()
        if real in first:
            same = (
                f"{path} is given twice"
                if str(first[real]) == str(path)
                else f"{first[real]} and {path} are the same session (both are {real})"
            )
            raise ReportError(
                f"{same}: pooling it twice would count every trial twice; pass each session once"
            )
        first[real] = path


def check_distinct_contents(trials_csvs: Sequence[Path], digests: Sequence[str]) -> None:
    """Refuse two sources whose trials.csv are byte-identical (a session and its copy)."""
    first: dict[str, Path] = {}
    for path, digest in zip(trials_csvs, digests, strict=True):
        if digest in first:
            raise ReportError(
                f"{first[digest]} and {path} are identical (sha256 {digest[:12]}...): "
                f"the same session twice would count every trial twice; pass it once"
            )
        first[digest] = path


def trial_keys(raw: pd.DataFrame, directory_name: str) -> pd.DataFrame:
    """(session, participant, trial_index, line) of every row of a raw trials.csv that has a
    participant and a trial_index; empty without a ``trial_index`` column (data recorded
    outside psychoclick need not number their trials). ``session`` defaults to the
    directory's name, as psychoclick writes it."""
    if "trial_index" not in raw:
        return pd.DataFrame(columns=[*TRIAL_KEY, "line"])
    session = raw["session"].str.strip() if "session" in raw else pd.Series("", index=raw.index)
    keys = pd.DataFrame(
        {
            "session": session.replace("", directory_name),
            "participant": raw["participant"].str.strip(),
            "trial_index": raw["trial_index"].str.strip(),
            # raw's index is the data row (0-based); line 1 is the header
            "line": raw.index.to_numpy() + 2,
        }
    )
    return keys[(keys["participant"] != "") & (keys["trial_index"] != "")]


def trial_seeds(raw: pd.DataFrame) -> frozenset[str]:
    """The non-empty trial seeds of a raw trials.csv (empty without a ``seed`` column)."""
    if "seed" not in raw:
        return frozenset()
    seeds = raw["seed"].str.strip()
    return frozenset(seeds[seeds != ""])


def check_repeated_seeds(seeds: Sequence[frozenset[str]], trials_csvs: Sequence[Path], *,
                         allow: bool = False) -> list[str]:
    """Refuse two sources that share trial seeds (module docstring), naming both; with
    ``allow``, return one note per such pair instead."""
    notes = []
    for i, j in itertools.combinations(range(len(seeds)), 2):
        shared = seeds[i] & seeds[j]
        if not shared:
            continue
        what = (f"{trials_csvs[i]} and {trials_csvs[j]} share {len(shared)} trial seed(s) "
                f"(of {len(seeds[i])} and {len(seeds[j])})")
        if not allow:
            raise ReportError(
                f"{what}: the same session run twice repeats its presses, and pooling them "
                f"would count each twice; pass one of them, or --allow-repeated-seeds to "
                f"pool them anyway"
            )
        notes.append(f"{what}: pooled as asked (--allow-repeated-seeds); the trials with the "
                     f"same seeds are the same presses, counted twice")
    return notes


def check_unique_trials(keys: Sequence[pd.DataFrame], trials_csvs: Sequence[Path]) -> None:
    """Refuse repeated (session, participant, trial_index) rows over all sources."""
    frames = [k.assign(source=i) for i, k in enumerate(keys) if not k.empty]
    if not frames:
        return
    pooled = pd.concat(frames, ignore_index=True)
    repeated = pooled[pooled.duplicated(list(TRIAL_KEY), keep="first")]
    if repeated.empty:
        return
    examples = [
        f"({', '.join(shown(row[c]) for c in TRIAL_KEY)}) on {trials_csvs[row['source']]} "
        f"line {row['line']}"
        for _, row in repeated.head(EXAMPLES).iterrows()
    ]
    more = f" and {len(repeated) - EXAMPLES} more" if len(repeated) > EXAMPLES else ""
    raise ReportError(
        f"{len(repeated)} duplicate trial row(s), repeating a (session, participant, "
        f"trial_index) read before: {'; '.join(examples)}{more}; a trial is counted once, "
        f"so remove the repeated rows"
    )


def session_problems(
    session_json: Mapping[str, Any] | None, trials_csv: Path, *, n_rows: int, trials_sha256: str
) -> list[str]:
    """What a ``complete`` session lacks: rows (not ``n_trials_planned`` of them), a torn
    last line, ``traces.parquet``, a ``trials.csv`` with the sha256 that session.json's
    ``files`` gives it (when it gives one); empty for any other status, or without
    session.json. ``n_rows``: the rows read from ``trials_csv`` (a torn line counts)."""
    if session_json is None or session_json.get("status") != COMPLETE:
        return []
    problems = []
    torn = _torn(trials_csv)
    complete_rows = n_rows - 1 if torn else n_rows
    planned = session_json.get("n_trials_planned")
    # Adaptive designs plan no count (null): nothing to compare.
    if isinstance(planned, int) and not isinstance(planned, bool) and complete_rows != planned:
        problems.append(f"{TRIALS_FILE} has {complete_rows} complete row(s) of {planned} planned")
    if torn:
        problems.append(f"the last line of {TRIALS_FILE} is torn (no newline at its end)")
    files = session_json.get("files")
    recorded = files.get(TRIALS_FILE) if isinstance(files, Mapping) else None
    if isinstance(recorded, str) and recorded != trials_sha256:
        problems.append(f"{TRIALS_FILE} is not the file session.json's sha256 describes "
                        f"(changed after the session ended)")
    traces = trials_csv.parent / TRACES_FILE
    if not traces.is_file():
        problems.append(f"{TRACES_FILE} is missing")
    elif not _looks_like_parquet(traces):
        problems.append(f"{TRACES_FILE} is not a whole Parquet file (cut short?)")
    return problems


def describe_problems(directory: Path, problems: Sequence[str]) -> str:
    """The one-line warning for :func:`session_problems`."""
    return (
        f"{directory}: session.json says {COMPLETE!r} but the session does not verify: "
        f"{'; '.join(cut(p, 200) for p in problems)}; the report analyses what is there"
    )


def _torn(path: Path) -> bool:
    """Whether the file's last byte is not a newline (the runner ends every row with one)."""
    with path.open("rb") as handle:
        if handle.seek(0, 2) == 0:
            return False
        handle.seek(-1, 2)
        return handle.read(1) != b"\n"


def _looks_like_parquet(path: Path) -> bool:
    """A Parquet file starts and ends with b"PAR1" (its footer is written last)."""
    size = path.stat().st_size
    if size < 2 * len(_PARQUET_MAGIC):
        return False
    with path.open("rb") as handle:
        head = handle.read(len(_PARQUET_MAGIC))
        handle.seek(-len(_PARQUET_MAGIC), 2)
        return head == _PARQUET_MAGIC and handle.read(len(_PARQUET_MAGIC)) == _PARQUET_MAGIC
