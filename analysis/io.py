"""Loading session directories (or bare ``trials.csv`` files) into one table of analysed trials.

The contract is ``docs/data-format.md``. Only ``participant``, ``condition`` and ``response`` are
required, so that data recorded outside psychoclick can be analysed the same way; every other
column is used when present. A response is yes or no, also written y/n, 1/0 or true/false, in
any case. Rows are dropped for four reasons only, each counted: practice trials
(``is_practice`` true), invalid presses (``valid`` false: the press never reached f1, or
the protocol's rule; a design may have presented their trials again), rows without a
participant or condition, and rows whose response is none of those. The last two are
announced with a :class:`ReportWarning`.

A two-interval (2IFC) trial (``stimulus_interval`` given) answers ``1`` or ``2``: its
``response_yes`` is "named the stimulus interval", so that its success is a correct answer
(chance 50 %), and it is no catch trial (the reference interval is the blank). The design
of each source (2IFC and its reference, blocks, counterbalancing, catch placement, repeats,
confidence ratings: protocol.yaml) is read into :attr:`SessionSource.design`.

Nothing is counted twice (:mod:`analysis.integrity`): a session given twice, two identical
files, or a (session, participant, trial_index) recorded twice are a :class:`ReportError`. A
session whose ``session.json`` says ``complete`` but whose files do not verify (rows missing,
a torn last line, no ``traces.parquet``) is analysed with a :class:`ReportWarning` saying
what is wrong. Every value a message shows is cut (:mod:`analysis.text`).
"""

from __future__ import annotations

import hashlib
import json
import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from analysis.errors import ReportError, ReportWarning
from analysis.integrity import (
    check_distinct_contents,
    check_distinct_sources,
    check_repeated_seeds,
    check_unique_trials,
    describe_problems,
    session_problems,
    trial_keys,
    trial_seeds,
    trials_path,
)
from analysis.text import cut, shown
from psychoclick.errors import PsychoclickError
from psychoclick.record.files import SMALL_FILE_BYTES, TRIALS_FILE_BYTES
from psychoclick.record.protocol import parse_protocol

# Names of psychoclick.record.format, copied (analysis imports nothing of psychoclick;
# tests/analysis/test_integrity.py checks that they agree).
PROTOCOL_FILE = "protocol.yaml"
SESSION_FILE = "session.json"

REQUIRED_COLUMNS = ("participant", "condition", "response")
# Columns read when present; everything else (traces, wall clock, tactile features) is ignored.
_OPTIONAL_COLUMNS = (
    "session",
    "trial_index",
    "block",
    "is_practice",
    "is_catch",
    "stimulus_parameter",
    "stimulus_level",
    "procedure",
    "rt_s",
    # each trial's device seed: two sources sharing them are one session run twice
    "seed",
    "valid",
    "stimulus_interval",
    "block_name",
    "counterbalance_row",
    "confidence",
    "repeat_of",
)
_USED_COLUMNS = frozenset(REQUIRED_COLUMNS + _OPTIONAL_COLUMNS)

_TRUE = frozenset({"true", "1", "yes", "y", "t"})
_FALSE = frozenset({"false", "0", "no", "n", "f"})
# The spellings of a response (compared lower-case): psychoclick writes yes / no, other
# software and hand-kept sheets write the rest.
YES_RESPONSES = frozenset({"yes", "y", "1", "true"})
NO_RESPONSES = frozenset({"no", "n", "0", "false"})

# How a condition was classified as catch or stimulus, in order of precedence.
CATCH_FROM_COLUMN = "is_catch column"
CATCH_FROM_PROTOCOL = "protocol.yaml conditions.NAME.catch"
CATCH_DEFAULT = "default (C0 is the catch condition)"
DEFAULT_CATCH_CONDITION = "C0"


@dataclass(frozen=True, kw_only=True)
class Reference:
    """A table to compare Table 1 against, from a protocol's ``reference`` block."""

    source: str
    table: Mapping[str, Mapping[str, float]]
    path: Path


@dataclass(frozen=True, kw_only=True)
class SessionSource:
    """One input directory: what was read from it and what was dropped."""

    directory: Path
    trials_csv: Path
    trials_sha256: str
    protocol_yaml: Path | None
    protocol_sha256: str | None
    protocol_name: str | None
    seed: Any
    session_json: Mapping[str, Any] | None
    n_rows: int
    n_practice: int
    n_missing_id: int
    n_unreadable_response: int
    n_analysed: int
    catch_sources: tuple[str, ...]
    #: why a session that says it is complete does not verify (empty if it does, or does not say)
    problems: tuple[str, ...] = ()
    #: invalid presses (``valid`` false) dropped, and how many trials were presented again
    n_invalid: int = 0
    n_repeats: int = 0
    #: the design as the protocol states it (empty without a protocol.yaml): task,
    #: reference, blocks, block_order, counterbalance, catch, repeat_invalid, confidence
    design: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, kw_only=True)
class Dataset:
    """The analysed trials of one or more pooled sources.

    ``trials`` has one row per analysed trial with columns ``source`` (index into ``sources``),
    ``session``, ``participant``, ``condition``, ``is_catch``, ``response_yes``, ``success``
    (``yes`` on a stimulus trial, ``no`` on a catch trial), ``repetition`` (0-based count of
    the participant's earlier trials of that condition, in recording order: the matching key
    for within-subject tests), ``stimulus_parameter`` (``""`` if none), ``stimulus_level``
    (NaN if none), ``procedure`` (the adaptive procedure that chose the level, ``""`` if
    none), ``rt_s`` (a person's response time in s, NaN if none) and ``task`` (``yes_no``, or
    ``2ifc`` for a two-interval trial, whose guess rate is 0.5). Rows keep the recording
    order of their source.
    """

    trials: pd.DataFrame
    sources: tuple[SessionSource, ...]
    conditions: tuple[str, ...]
    catch_conditions: tuple[str, ...]
    participants: tuple[str, ...]
    reference: Reference | None

    @property
    def n_rows(self) -> int:
        return sum(s.n_rows for s in self.sources)

    @property
    def n_practice(self) -> int:
        return sum(s.n_practice for s in self.sources)

    @property
    def n_missing_id(self) -> int:
        return sum(s.n_missing_id for s in self.sources)

    @property
    def n_unreadable_response(self) -> int:
        return sum(s.n_unreadable_response for s in self.sources)

    @property
    def n_invalid(self) -> int:
        return sum(s.n_invalid for s in self.sources)


@dataclass(frozen=True, kw_only=True)
class _Protocol:
    path: Path
    sha256: str
    name: str | None
    seed: Any
    catch: Mapping[str, bool]
    condition_order: tuple[str, ...]
    reference: Reference | None
    design: Mapping[str, Any] = field(default_factory=dict)


# A number in a name: digits with an optional decimal part, and a sign right after the "@"
# of a parametric level ("C1@-90"), where a minus cannot be part of the name.
_NUMBER = re.compile(r"((?<=@)-?\d+(?:\.\d+)?|\d+(?:\.\d+)?)")


def natural_key(text: str) -> tuple[Any, ...]:
    """Sort key putting ``P2`` before ``P10``, ``C2`` before ``C10`` and ``C1@0.05`` before
    ``C1@0.1`` (numbers compare by value; split() alternates text and number)."""
    return tuple(
        float(part) if index % 2 else part for index, part in enumerate(_NUMBER.split(text))
    )


def load_sessions(paths: Sequence[Path | str], *, allow_repeated_seeds: bool = False) -> Dataset:
    """Read and pool the sources in ``paths`` (session directories or ``trials.csv`` files).

    Participants with the same id in different sources are the same person (e.g. several days
    of one study) and are pooled. Raises :class:`ReportError` naming the file for a missing,
    empty or malformed input, and for one counted twice (module docstring); two sources
    with the same trial seeds too, unless ``allow_repeated_seeds`` (then a warning says so).
    """
    if not paths:
        raise ReportError("no session directory given: pass at least one SESSION_DIR")
    check_distinct_sources([Path(p) for p in paths])
    sources: list[SessionSource] = []
    frames: list[pd.DataFrame] = []
    keys: list[pd.DataFrame] = []
    seeds: list[frozenset[str]] = []
    protocols: list[_Protocol] = []
    for index, path in enumerate(paths):
        source, frame, protocol, source_keys, source_seeds = _load_source(Path(path), index)
        sources.append(source)
        frames.append(frame)
        keys.append(source_keys)
        seeds.append(source_seeds)
        if protocol is not None:
            protocols.append(protocol)
    given = [trials_path(Path(p)) for p in paths]
    check_distinct_contents(given, [s.trials_sha256 for s in sources])
    check_unique_trials(keys, given)
    for note in check_repeated_seeds(seeds, given, allow=allow_repeated_seeds):
        warnings.warn(note, ReportWarning, stacklevel=2)
    # After the checks above: a session counted twice is an error, whatever else it lacks.
    for source in sources:
        if source.problems:
            warnings.warn(
                describe_problems(source.directory, source.problems), ReportWarning, stacklevel=2
            )

    trials = pd.concat(frames, ignore_index=True)
    if trials.empty:
        names = ", ".join(str(s.trials_csv) for s in sources)
        raise ReportError(f"no analysable trials in {names} (all practice, or no valid response)")

    _check_catch_consistency(trials, sources)
    # The k-th presentation of a condition to a participant, in recording order, pairs with
    # the k-th presentation of every other condition (Cochran's Q and McNemar blocks).
    trials["repetition"] = trials.groupby(["participant", "condition"], sort=False).cumcount()

    conditions = _condition_order(trials["condition"].unique(), protocols)
    catch_by_condition = trials.groupby("condition", sort=False)["is_catch"].first()
    catch_conditions = tuple(c for c in conditions if bool(catch_by_condition[c]))
    participants = tuple(sorted(trials["participant"].unique(), key=natural_key))
    return Dataset(
        trials=trials,
        sources=tuple(sources),
        conditions=conditions,
        catch_conditions=catch_conditions,
        participants=participants,
        reference=_first_reference(protocols),
    )


def _load_source(
    path: Path, index: int
) -> tuple[SessionSource, pd.DataFrame, _Protocol | None, pd.DataFrame, frozenset[str]]:
    """One source: what was read, its analysed trials, its protocol, its trial keys and
    its trial seeds."""
    trials_csv = trials_path(path)
    directory = trials_csv.parent
    if not directory.exists():
        raise ReportError(f"{directory}: session directory does not exist")
    if not _present(trials_csv):
        raise ReportError(f"{trials_csv}: file not found (every session directory needs one)")

    data = read_input(trials_csv, max_bytes=TRIALS_FILE_BYTES)
    raw = _read_trials_csv(trials_csv, data)
    protocol = _read_protocol(directory / PROTOCOL_FILE)
    session_json = _read_session_json(directory / SESSION_FILE)
    digest = hashlib.sha256(data).hexdigest()  # of the bytes analysed
    problems = session_problems(session_json, trials_csv, n_rows=len(raw), trials_sha256=digest)
    frame, counts, catch_sources = _clean_trials(raw, trials_csv, protocol, directory.name)
    frame.insert(0, "source", index)

    name = (session_json or {}).get("protocol_name") or (protocol.name if protocol else None)
    seed = (session_json or {}).get("seed", protocol.seed if protocol else None)
    source = SessionSource(
        design=protocol.design if protocol else {},
        directory=directory.resolve(),
        trials_csv=trials_csv.resolve(),
        trials_sha256=digest,
        protocol_yaml=protocol.path.resolve() if protocol else None,
        protocol_sha256=protocol.sha256 if protocol else None,
        protocol_name=name,
        seed=seed,
        session_json=session_json,
        n_rows=len(raw),
        n_analysed=len(frame),
        catch_sources=catch_sources,
        problems=tuple(problems),
        **counts,
    )
    return source, frame, protocol, trial_keys(raw, directory.name), trial_seeds(raw)


def _read_trials_csv(path: Path, data: bytes) -> pd.DataFrame:
    from psychoclick.record.trials import TrialsFormatError, parse_trials

    try:
        # Everything as text: ids like "007" must not become 7, and flags are parsed below.
        raw = parse_trials(data, as_text=True, where=str(path))
    except TrialsFormatError as exc:
        if exc.kind == "empty":
            raise ReportError(f"{path}: file is empty (no header, no trials)") from None
        raise ReportError(f"{path}: not a readable CSV file ({cut(exc, 200)})") from None
    raw.columns = [c.strip() for c in raw.columns]
    raw = raw[[c for c in raw.columns if c in _USED_COLUMNS]]
    missing = [c for c in REQUIRED_COLUMNS if c not in raw.columns]
    if missing:
        raise ReportError(
            f"{path}: missing required column(s) {', '.join(missing)} "
            f"(needs at least {', '.join(REQUIRED_COLUMNS)})"
        )
    if raw.empty:
        raise ReportError(f"{path}: has a header but no trial rows")
    return raw


def _parse_bool(column: pd.Series, name: str, path: Path) -> pd.Series:
    """``True``/``False`` per row, ``pd.NA`` where empty; anything else is an error."""
    text = column.str.strip().str.lower()
    is_true, is_false, is_empty = text.isin(_TRUE), text.isin(_FALSE), text == ""
    bad = ~(is_true | is_false | is_empty)
    if bad.any():
        row = int(np.flatnonzero(bad.to_numpy())[0])
        raise ReportError(
            f"{path}: column '{name}' must be true or false "
            f"(got {shown(column.iloc[row])} on line {row + 2})"
        )
    parsed = pd.Series(pd.NA, index=column.index, dtype="boolean")
    parsed[is_true] = True
    parsed[is_false] = False
    return parsed


def _clean_trials(
    raw: pd.DataFrame, path: Path, protocol: _Protocol | None, directory_name: str
) -> tuple[pd.DataFrame, dict[str, int], tuple[str, ...]]:
    n_rows = len(raw)
    if "is_practice" in raw:
        practice = _parse_bool(raw["is_practice"], "is_practice", path).fillna(False)
        raw = raw.loc[~practice.to_numpy(dtype=bool)]
    n_practice = n_rows - len(raw)
    n_repeats = int((raw["repeat_of"].str.strip() != "").sum()) if "repeat_of" in raw else 0
    n_invalid = 0
    if "valid" in raw:
        valid = _parse_bool(raw["valid"], "valid", path).fillna(True)
        n_invalid = int((~valid.to_numpy(dtype=bool)).sum())
        raw = raw.loc[valid.to_numpy(dtype=bool)]

    participant = raw["participant"].str.strip()
    condition = raw["condition"].str.strip()
    has_id = (participant != "") & (condition != "")
    n_missing_id = int((~has_id).sum())
    if n_missing_id:
        warnings.warn(
            f"{path}: dropped {n_missing_id} trial(s) without a participant or condition",
            ReportWarning,
            stacklevel=4,
        )

    response = raw["response"].str.strip().str.lower()
    is_yes = response.isin(YES_RESPONSES)
    readable = is_yes | response.isin(NO_RESPONSES)
    two = (raw["stimulus_interval"].str.strip() != "") if "stimulus_interval" in raw else None
    if two is not None and two.any():
        # a 2IFC answer names an interval: "yes" is naming the stimulus's
        interval = raw["stimulus_interval"].str.strip()
        is_yes = is_yes.where(~two, response == interval)
        readable = readable.where(~two, response.isin({"1", "2"}))
    unreadable = has_id & ~readable
    n_unreadable = int(unreadable.sum())
    if n_unreadable:
        examples = sorted({shown(v) for v in raw.loc[unreadable, "response"].iloc[:200]})[:3]
        warnings.warn(
            f"{path}: dropped {n_unreadable} of {int(has_id.sum())} analysed trial(s) with an "
            f"unreadable or missing response (expected yes/no, y/n, 1/0 or true/false; found "
            f"{', '.join(examples)})",
            ReportWarning,
            stacklevel=4,
        )
    keep = (has_id & readable).to_numpy(dtype=bool)
    raw, participant, condition, is_yes = (
        s.loc[keep] for s in (raw, participant, condition, is_yes)
    )

    is_catch, catch_sources = _resolve_catch(raw, condition, path, protocol)
    task = np.full(len(raw), "yes_no", dtype=object)
    if "stimulus_interval" in raw:
        two_rows = (raw["stimulus_interval"].str.strip() != "").to_numpy(dtype=bool)
        task[two_rows] = "2ifc"
        is_catch = is_catch & ~two_rows  # the blank is every 2IFC trial's other interval
    response_yes = is_yes.to_numpy(dtype=bool)
    session = (
        raw["session"].str.strip()
        if "session" in raw
        else pd.Series(directory_name, index=raw.index)
    )
    if "stimulus_parameter" in raw:
        parameter = raw["stimulus_parameter"].str.strip().to_numpy(dtype=object)
    else:
        parameter = np.full(len(raw), "", dtype=object)
    if "stimulus_level" in raw:
        level = pd.to_numeric(raw["stimulus_level"].str.strip(), errors="coerce").to_numpy(float)
    else:
        level = np.full(len(raw), np.nan)
    if "procedure" in raw:
        procedure = raw["procedure"].str.strip().to_numpy(dtype=object)
    else:
        procedure = np.full(len(raw), "", dtype=object)
    # A person's response time (s); empty for the participant model, which presses no key.
    if "rt_s" in raw:
        rt = pd.to_numeric(raw["rt_s"].str.strip(), errors="coerce").to_numpy(float)
    else:
        rt = np.full(len(raw), np.nan)

    frame = pd.DataFrame(
        {
            "session": session.replace("", directory_name).to_numpy(dtype=object),
            "participant": participant.to_numpy(dtype=object),
            "condition": condition.to_numpy(dtype=object),
            "is_catch": is_catch,
            "response_yes": response_yes,
            "success": response_yes != is_catch,
            "stimulus_parameter": parameter,
            "stimulus_level": level,
            "procedure": procedure,
            "rt_s": rt,
            "task": task,
        }
    )
    counts = {
        "n_invalid": n_invalid,
        "n_repeats": n_repeats,
        "n_practice": n_practice,
        "n_missing_id": n_missing_id,
        "n_unreadable_response": n_unreadable,
    }
    if frame.empty:
        warnings.warn(f"{path}: no analysable trials in this source", ReportWarning, stacklevel=4)
    return frame, counts, catch_sources


def _resolve_catch(
    raw: pd.DataFrame, condition: pd.Series, path: Path, protocol: _Protocol | None
) -> tuple[np.ndarray, tuple[str, ...]]:
    """Per-row catch flag: the ``is_catch`` column, else the protocol, else ``C0`` is catch."""
    n = len(raw)
    resolved = np.zeros(n, dtype=bool)
    decided = np.zeros(n, dtype=bool)
    used: list[str] = []
    if "is_catch" in raw:
        column = _parse_bool(raw["is_catch"], "is_catch", path)
        known = column.notna().to_numpy()
        resolved[known] = column[known].to_numpy(dtype=bool)
        decided |= known
        if known.any():
            used.append(CATCH_FROM_COLUMN)
    if protocol is not None and protocol.catch and not decided.all():
        from_protocol = condition.map(protocol.catch)
        known = from_protocol.notna().to_numpy() & ~decided
        resolved[known] = from_protocol[known].to_numpy(dtype=bool)
        decided |= known
        if known.any():
            used.append(CATCH_FROM_PROTOCOL)
    if not decided.all():
        rest = ~decided
        resolved[rest] = (condition == DEFAULT_CATCH_CONDITION).to_numpy()[rest]
        used.append(CATCH_DEFAULT)
    return resolved, tuple(used)


def _check_catch_consistency(trials: pd.DataFrame, sources: Sequence[SessionSource]) -> None:
    """A condition is either a catch or a stimulus condition; mixed flags are an input error."""
    per_condition = trials.groupby("condition", sort=False)["is_catch"].agg(["sum", "size"])
    mixed = per_condition[
        (per_condition["sum"] > 0) & (per_condition["sum"] < per_condition["size"])
    ]
    if not mixed.empty:
        name = mixed.index[0]
        n_catch, n_all = int(mixed.loc[name, "sum"]), int(mixed.loc[name, "size"])
        files = ", ".join(str(s.trials_csv) for s in sources)
        raise ReportError(
            f"condition {shown(name)} mixes catch and stimulus trials ({n_catch} of {n_all} flagged "
            f"is_catch) in {files}: a condition must be one or the other"
        )


def _condition_order(present: Sequence[str], protocols: Sequence[_Protocol]) -> tuple[str, ...]:
    """Protocol order first (as the experimenter listed them), then the rest naturally sorted.

    A parametric level ``C1@0.05`` takes the place of its condition ``C1`` in the protocol's
    order, the levels in numeric order."""
    present_set = set(present)
    listed: list[str] = []
    for protocol in protocols:
        listed += [c for c in protocol.condition_order if c not in listed]
    rank = {name: index for index, name in enumerate(listed)}

    def key(name: str) -> tuple[Any, ...]:
        base = name.split("@")[0]
        return (rank.get(name, rank.get(base, len(rank))), natural_key(name))

    return tuple(sorted(present_set, key=key))


def _first_reference(protocols: Sequence[_Protocol]) -> Reference | None:
    references = [p.reference for p in protocols if p.reference is not None]
    if not references:
        return None
    first = references[0]
    for other in references[1:]:
        if dict(other.table) != dict(first.table):
            warnings.warn(
                f"{other.path}: its reference table differs from {first.path}'s; "
                f"the report compares against the first",
                ReportWarning,
                stacklevel=3,
            )
    return first


def read_input(path: Path, *, max_bytes: int) -> bytes:
    """A session file's bytes, read as untrusted input (psychoclick.record.files): inside its
    directory, not a link, a regular file (a FIFO or a device never blocks the report), at
    most ``max_bytes``; every refusal a ReportError line."""
    from psychoclick.record.files import read_file

    try:
        return read_file(path, max_bytes=max_bytes)
    except PsychoclickError as exc:
        raise ReportError(str(exc)) from None
    except OSError as exc:
        raise ReportError(f"{path}: cannot read ({exc.strerror})") from None


def _present(path: Path) -> bool:
    """An entry of that name exists (a link or a FIFO too: refused when read, never skipped)."""
    return path.exists() or path.is_symlink()


def _read_protocol(path: Path) -> _Protocol | None:
    """The facts of a session's protocol.yaml, by psychoclick's one reader of them
    (:mod:`psychoclick.record.protocol`); its refusals are ReportError lines."""
    if not _present(path):
        return None
    data = read_input(path, max_bytes=SMALL_FILE_BYTES)
    try:
        recorded = parse_protocol(data, where=str(path))
    except PsychoclickError as exc:
        raise ReportError(str(exc)) from None
    reference = recorded.reference
    return _Protocol(
        design=_design_of(recorded.document),
        path=path,
        sha256=recorded.sha256,
        name=recorded.name,
        seed=recorded.seed,
        catch=recorded.catch,
        condition_order=recorded.conditions,
        reference=None
        if reference is None
        else Reference(source=reference.source, table=reference.table, path=path),
    )


def _design_of(document: Mapping[str, Any]) -> dict[str, Any]:
    """What the report says about a protocol's design, from its (resolved) protocol.yaml:
    only the keys it finds, as written."""
    out: dict[str, Any] = {}
    response = document.get("response")
    if isinstance(response, str):
        response = {"task": response}
    if isinstance(response, Mapping):
        out |= {k: response[k] for k in ("task", "reference", "confidence")
                if response.get(k) is not None}
    design = document.get("design")
    if isinstance(design, Mapping):
        out |= {k: design[k] for k in ("blocks", "block_order", "counterbalance", "catch",
                                       "repeat_invalid", "invalid_if")
                if design.get(k) not in (None, False)}
    return out


def _read_session_json(path: Path) -> dict[str, Any] | None:
    if not _present(path):
        return None
    try:
        document = json.loads(read_input(path, max_bytes=SMALL_FILE_BYTES).decode("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise ReportError(f"{path}: not a readable JSON file ({cut(exc, 200)})") from None
    if not isinstance(document, dict):
        raise ReportError(f"{path}: must hold a JSON object (got {type(document).__name__})")
    # The seed is the provenance of every number a session holds: a session.json without
    # one is not a session record.
    if "seed" not in document:
        raise ReportError(f"{path}: has no 'seed' (a session.json records the session's seed)")
    seed = document["seed"]
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ReportError(f"{path}: 'seed' must be a non-negative integer (got {shown(seed)})")
    return document
