"""A BIDS dataset of sessions (behavioural data with physio recordings).

Layout (``sub-<label>/[ses-<label>/]beh/``)::

    dataset_description.json  README  participants.tsv  participants.json
    sub-P01/sub-P01_scans.tsv (+ sessions.tsv when there are sessions)
    sub-P01/beh/sub-P01_task-paper_beh.tsv  .json             one row per trial
    sub-P01/beh/sub-P01_task-paper_recording-trial003_physio.tsv.gz  .json  one per trial

* the values of ``_beh.tsv`` are trials.csv's text unchanged, but the empty cell, which
  BIDS writes ``n/a``; every column is described in the JSON sidecar (Description, Units,
  Levels for booleans, the response and the conditions, Format) from
  :data:`psychoclick.record.format.TRIAL_COLUMNS`. ``seed`` is a 64-bit integer: its
  Format is ``string`` so that a reader keeps all its digits (a double holds 53 bits);
  a person's ``response_key`` (text) and ``rt_s`` (Units ``s``) are ``n/a`` for the
  participant model, which presses no key;
* labels (:mod:`.labels`): a participant id that is not alphanumeric is mapped, the
  mapping is ``participants.tsv``'s ``source_id``; the task is the protocol's name
  without its ``_``/``-``; when a participant has several sessions every subject gets a
  ``ses-`` level, labelled by the session directory's name, alphanumeric, recorded in
  ``sessions.tsv`` (``source_session``);
* ``scans.tsv`` lists each ``_beh.tsv`` with its session's start (acq_time), session
  directory and session seed (as a string, for the same reason);
* the traces: :mod:`.physio`.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import psychoclick
from psychoclick.export.labels import alphanumeric, labels
from psychoclick.export.physio import NA, write_physio
from psychoclick.export.source import Session, TraceReader
from psychoclick.export.target import output_file
from psychoclick.record.format import FALSE_TEXT, TRUE_TEXT, trial_column

BIDS_VERSION = "1.9.0"
#: BIDS column Format of each kind of psychoclick column
FORMATS = {"str": "string", "int": "integer", "float": "number", "bool": "string"}
STRING_COLUMNS = ("seed",)  # integers too wide for a double: read them as text
LEVELED = ("response", "condition")


def write_tsv(path: Path, header: list[str], rows: list[list[str]]) -> Path:
    """A BIDS TSV: tab-separated, one header line, ``n/a`` for an empty cell."""
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write("\t".join(header) + "\n")
        for r in rows:
            fh.write("\t".join(v if v != "" else NA for v in r) + "\n")
    return path


def write_json(path: Path, content: dict) -> Path:
    path.write_text(json.dumps(content, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
    return path


def column_sidecar(name: str, values: list[str]) -> dict:
    """A column's sidecar entry, from the data format's definition of the column."""
    c = trial_column(name)
    entry: dict = {"Description": c.meaning or c.name}
    if c.unit:
        entry["Units"] = c.unit
    entry["Format"] = "string" if name in STRING_COLUMNS else FORMATS[c.kind]
    if c.kind == "bool":
        entry["Levels"] = {TRUE_TEXT: f"true ({c.meaning})", FALSE_TEXT: "false"}
    elif name in LEVELED:
        entry["Levels"] = {v: f"{name} {v}" for v in sorted(set(values) - {""})}
    return entry


def beh_sidecar(session: Session, rows: list[dict[str, str]]) -> dict:
    return {
        "TaskName": session.protocol_name,
        "Description": f"psychoclick session {session.name}: one row per trial (trials.csv of "
                       f"the session, values unchanged; n/a where trials.csv is empty)",
        **{c: column_sidecar(c, [r[c] for r in rows]) for c in session.header},
    }


def acq_time(utc: str) -> str:
    """session.json's ISO time as BIDS acq_time (``YYYY-MM-DDThh:mm:ss[.ffffff]``)."""
    return utc.removesuffix("Z")


def export_bids(sessions: list[Session], stage: Path) -> list[Path]:
    """Write the dataset of ``sessions`` into ``stage``; returns the files written."""
    subjects = labels(p for s in sessions for p in s.participants())
    count = Counter(p for s in sessions for p in s.participants())
    with_sessions = any(n > 1 for n in count.values())
    ses_labels = labels(s.name for s in sessions)
    files = [_description(sessions, stage), _readme(stage, with_sessions)]
    files += _participants(subjects, stage)
    for participant, sub in subjects.items():
        mine = [s for s in sessions if participant in s.participants()]
        scans = []
        for s in mine:
            task = alphanumeric(s.protocol_name)
            ses = f"ses-{ses_labels[s.name]}" if with_sessions else ""
            where = f"sub-{sub}/{ses + '/' if ses else ''}beh"
            stem = "_".join(x for x in (f"sub-{sub}", ses, f"task-{task}") if x)
            beh = f"{where}/{stem}_beh.tsv"
            files += _beh(s, participant, stage, where, stem)
            scans.append((ses, [beh.split("/", 1)[1].removeprefix(ses + "/") if ses else
                                beh.split("/", 1)[1],
                                acq_time(str(s.meta["started_utc"])), s.name, str(s.meta["seed"])]))
        files += _scans(stage, sub, scans)
        if with_sessions:
            files.append(write_tsv(output_file(stage, f"sub-{sub}/sub-{sub}_sessions.tsv"),
                                   ["session_id", "acq_time", "source_session"],
                                   [[f"ses-{ses_labels[s.name]}", acq_time(str(s.meta["started_utc"])),
                                     s.name] for s in mine]))
    return files


def _beh(session: Session, participant: str, stage: Path, where: str, stem: str) -> list[Path]:
    rows = sorted(session.rows_of(participant), key=lambda r: int(r["trial_index"]))
    header = list(session.header)
    files = [write_tsv(output_file(stage, f"{where}/{stem}_beh.tsv"), header,
                       [[r[c] for c in header] for r in rows]),
             write_json(output_file(stage, f"{where}/{stem}_beh.json"), beh_sidecar(session, rows))]
    traces = TraceReader(session)
    width = max(3, len(str(max(int(r["trial_index"]) for r in rows))))
    for r in rows:
        i = int(r["trial_index"])
        trace = traces.trial(participant, i)
        # a 2IFC trial's two presses are two windows (docs/data-format.md): a recording each
        windows = [("", trace)]
        if r.get("second_interval_start_s", "") not in ("", NA):
            import pyarrow.compute as pc

            second = pc.greater_equal(trace["t_s"], float(r["second_interval_start_s"]))
            windows = [("interval1", trace.filter(pc.invert(second))),
                       ("interval2", trace.filter(second))]
        for label, window in windows:
            target = output_file(stage, f"{where}/{stem}_recording-trial{i:0{width}d}{label}"
                                        f"_physio.json")
            files += write_physio(window,
                                  target.with_name(target.name.removesuffix("_physio.json")),
                                  participant=participant, trial_index=i)
    return files


def _scans(stage: Path, sub: str, scans: list[tuple[str, list[str]]]) -> list[Path]:
    header = ["filename", "acq_time", "source_session", "session_seed"]
    out = []
    for ses in dict.fromkeys(s for s, _ in scans):
        base = f"sub-{sub}/{ses}/sub-{sub}_{ses}" if ses else f"sub-{sub}/sub-{sub}"
        out.append(write_tsv(output_file(stage, f"{base}_scans.tsv"), header,
                             [row for s, row in scans if s == ses]))
    return out


def _participants(subjects: dict[str, str], stage: Path) -> list[Path]:
    return [
        write_tsv(output_file(stage, "participants.tsv"), ["participant_id", "source_id"],
                  [[f"sub-{label}", pid] for pid, label in subjects.items()]),
        write_json(output_file(stage, "participants.json"), {
            "participant_id": {"Description": "BIDS subject label (alphanumeric)"},
            "source_id": {"Description": "the participant id in the psychoclick session "
                                         "(trials.csv's participant): sub-<label> maps back "
                                         "to it through this column"}}),
    ] + [write_json(output_file(stage, "scans.json"), {
        "acq_time": {"Description": "the session's start (session.json started_utc), UTC"},
        "source_session": {"Description": "the psychoclick session directory's name"},
        "session_seed": {"Description": "the session's seed (session.json seed)",
                         "Format": "string"}})]


def _description(sessions: list[Session], stage: Path) -> Path:
    names = list(dict.fromkeys(s.protocol_name for s in sessions))
    return write_json(output_file(stage, "dataset_description.json"), {
        "Name": f"psychoclick sessions: {', '.join(names)}",
        "BIDSVersion": BIDS_VERSION,
        "DatasetType": "raw",
        "GeneratedBy": [{"Name": "psychoclick", "Version": psychoclick.__version__,
                         "Description": "psychoclick export --format bids"}],
        "SourceDatasets": [{"URL": f"file:{s.name}"} for s in sessions],
    })


def _readme(stage: Path, with_sessions: bool) -> Path:
    path = output_file(stage, "README")
    path.write_text(__doc__.split("Layout", 1)[0].strip() + "\n\nExported by psychoclick "
                    f"{psychoclick.__version__} (psychoclick export --format bids)"
                    f"{'; one ses- level per session' if with_sessions else ''}.\n\n"
                    "Layout" + __doc__.split("Layout", 1)[1].replace(":mod:", "")
                    .replace(":data:", "").replace("`", ""), encoding="utf-8")
    return path
