"""PsychoPy-shaped CSVs: one file per participant and session, in the columns an
``ExperimentHandler`` writes (``data.ExperimentHandler.saveAsWideText``).

PsychoPy writes one row per trial: first each loop's counters (``<loop>.thisRepN`` the
repetition, ``.thisTrialN`` the trial within it, ``.thisN`` the trial within the loop,
``.thisIndex`` the row of the conditions file), then the condition's parameters, then each
component's data (a keyboard ``key_resp``: ``.keys``, ``.corr``, ``.rt``), then the
``extraInfo`` of the experiment (``participant``, ``session``, ``date``, ``expName``). The
practice is its own loop ``practice`` (its counters are empty on the main trials' rows, and
the other way round), as a PsychoPy experiment with a practice loop writes it.

Mapping: ``key_resp.keys`` is the key the person answered with (trials.csv's
``response_key``, as typed); a row without one (the participant model's) gets the key a
person answers that response with (``y`` / ``n``), so that a PsychoPy analysis of keys reads
every row. ``key_resp.rt`` is ``rt_s`` in seconds, as PsychoPy's keyboard records it (empty
for the model, which has no response time); ``key_resp.corr`` 1 / 0; ``date`` is the
session's start in PsychoPy's ``getDateStr`` format. Every trials.csv column follows as
written (same text, same name: the 64-bit ``seed`` keeps every digit, see
docs/data-format.md on reading it). The file is named like PsychoPy's
``<participant>_<expName>_<date>.csv``.
"""

from __future__ import annotations

import csv
from datetime import datetime
from pathlib import Path

from psychoclick.errors import SessionError
from psychoclick.export.source import Session
from psychoclick.export.target import output_file
from psychoclick.record.files import SMALL_FILE_BYTES, read_file
from psychoclick.record.format import PROTOCOL_FILE, TRUE_TEXT
from psychoclick.record.protocol import parse_protocol

LOOPS = ("practice", "trials")
COUNTERS = ("thisRepN", "thisTrialN", "thisN", "thisIndex")
KEYBOARD = ("key_resp.keys", "key_resp.corr", "key_resp.rt")
EXTRA_INFO = ("participant", "session", "date", "expName")
#: the key for each response of a row that records none (psychoclick's terminal responder
#: answers with y / n)
KEYS = {"yes": "y", "no": "n"}


def psychopy_date(utc: str) -> str:
    """An ISO time (``2026-12-16T04:23:28.031569Z``) as PsychoPy's ``data.getDateStr()``
    writes one: ``2026-12-16_04h23.28.031``."""
    t = datetime.fromisoformat(utc.replace("Z", "+00:00"))
    return t.strftime("%Y-%m-%d_%Hh%M.%S.%f")[:-3]


def condition_order(session: Session) -> list[str]:
    """The conditions in the protocol's order (PsychoPy's conditions-file rows), then any
    other condition of the rows (a parametric level) in order of first appearance."""
    path = session.path / PROTOCOL_FILE
    data = read_file(path, max_bytes=SMALL_FILE_BYTES)
    listed = list(parse_protocol(data, where=str(path)).conditions)
    seen = [r["condition"] for r in session.rows]
    return list(dict.fromkeys([*listed, *seen]))


def header(session: Session) -> list[str]:
    counters = [f"{loop}.{c}" for loop in LOOPS for c in COUNTERS]
    own = [*counters, "condition", *KEYBOARD, *EXTRA_INFO]
    return [*counters, "condition", *KEYBOARD, *EXTRA_INFO,
            *(c for c in session.header if c not in own)]


def participant_rows(session: Session, participant: str) -> list[dict[str, str]]:
    """The PsychoPy rows of one participant, in trial order."""
    index = {c: i for i, c in enumerate(condition_order(session))}
    date = psychopy_date(str(session.meta["started_utc"]))
    rows = sorted(session.rows_of(participant), key=lambda r: int(r["trial_index"]))
    n = dict.fromkeys(LOOPS, 0)
    in_rep: dict[tuple[str, str], int] = {}
    out = []
    for r in rows:
        loop = "practice" if r["is_practice"] == TRUE_TEXT else "trials"
        rep = "0" if loop == "practice" else r["block"]
        k = in_rep.get((loop, rep), 0)
        row = {f"{other}.{c}": "" for other in LOOPS for c in COUNTERS}
        row.update({f"{loop}.thisRepN": rep, f"{loop}.thisTrialN": str(k),
                    f"{loop}.thisN": str(n[loop]), f"{loop}.thisIndex": str(index[r["condition"]])})
        in_rep[(loop, rep)] = k + 1
        n[loop] += 1
        row.update(r)
        row.update({"key_resp.keys": r.get("response_key") or KEYS.get(r["response"], r["response"]),
                    "key_resp.corr": "" if r["correct"] == "" else
                    ("1" if r["correct"] == TRUE_TEXT else "0"),
                    "key_resp.rt": r.get("rt_s", ""), "date": date,
                    "expName": session.protocol_name})
        out.append(row)
    return out


def file_name(session: Session, participant: str) -> str:
    return f"{participant}_{session.protocol_name}_{psychopy_date(str(session.meta['started_utc']))}.csv"


def export_psychopy(sessions: list[Session], stage: Path) -> list[Path]:
    """Write every participant's CSV of every session into ``stage``; returns the files."""
    written = []
    for session in sessions:
        columns = header(session)
        for participant in session.participants():
            path = output_file(stage, file_name(session, participant))
            if path.exists():
                raise SessionError(f"{path.name}: two sessions of {participant} started "
                                   f"in the same millisecond")
            with open(path, "w", newline="", encoding="utf-8") as fh:
                w = csv.DictWriter(fh, fieldnames=columns, lineterminator="\n")
                w.writeheader()
                w.writerows(participant_rows(session, participant))
            written.append(path)
    return written
