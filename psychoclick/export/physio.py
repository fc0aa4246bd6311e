"""The 10 kHz traces as BIDS physio files: one ``_recording-trialNNN_physio.tsv.gz`` (and
its JSON) per trial, next to the participant's ``_beh.tsv``.

Why this layout: a BIDS physio file is a continuous recording at one sampling frequency,
and a session's traces are windows (20 ms before f1 to 50 ms after the release), one per
trial, with gaps between them. Concatenating them would fake a continuous recording, so each
window is its own recording; the ``recording`` entity (alphanumeric) names the trial, whose
row in ``_beh.tsv`` has the same ``trial_index``. ``StartTime`` is the window's first sample
in seconds from the trial start (the time origin of ``t_f1_s``, ``t_release_s``... in the
row). The columns are the traces' columns but the two the file name carries (participant,
trial_index), values as stored (float32 in their shortest decimal form), ``t_s`` kept so
that no data change; the JSON gives each column's description and unit from
:data:`psychoclick.record.format.TRACE_COLUMNS`.
"""

from __future__ import annotations

import gzip
import io
import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv

from psychoclick.errors import SessionError
from psychoclick.record.format import TRACE_COLUMNS

#: the columns a physio file's name carries instead
KEY_COLUMNS = ("participant", "trial_index")
COLUMNS = tuple(c for c in TRACE_COLUMNS if c.name not in KEY_COLUMNS)
NA = "n/a"


def recording_label(trial_index: int, width: int) -> str:
    return f"trial{trial_index:0{width}d}"


def sampling_frequency_hz(t_s: np.ndarray) -> float:
    """The sampling frequency of a window's times; refused if they are not evenly spaced
    (a physio file has one rate). The tolerance is float32's resolution at the largest time
    (t_s is stored as float32)."""
    if len(t_s) < 2:
        raise SessionError("a trace of fewer than 2 samples has no sampling frequency")
    t = t_s.astype(np.float64)
    dt = np.diff(t)
    # from the whole span: one float32 step is off by up to its rounding (~1e-8 s of 1e-4)
    fs = float(round((len(t) - 1) / (t[-1] - t[0])))
    tolerance = 4 * float(np.spacing(np.float32(np.max(np.abs(t_s)))))
    if np.max(np.abs(dt - 1.0 / fs)) > tolerance:
        raise SessionError(f"trace times are not evenly spaced at {fs:g} Hz")
    return fs


def _missing(column: pa.ChunkedArray) -> bool:
    if column.null_count:
        return True
    return pa.types.is_floating(column.type) and bool(pc.any(pc.is_nan(column)).as_py())


def _text(column: pa.ChunkedArray) -> pa.ChunkedArray:
    """A column as its shortest decimal text; NaN and null as n/a (BIDS' missing value)."""
    text = pc.cast(column, pa.string())
    if pa.types.is_floating(column.type):
        text = pc.if_else(pc.is_nan(column), NA, text)
    return pc.fill_null(text, NA)


def physio_tsv_gz(trace: pa.Table) -> bytes:
    """The physio file's bytes: tab-separated, no header (BIDS: the columns are in the
    JSON), gzip with no time stamp so the same trace gives the same bytes; level 1: the
    export's time was mostly zlib at level 6, for files 13 % smaller."""
    table = trace.select([c.name for c in COLUMNS])
    if any(_missing(table[c]) for c in table.column_names):  # only then the slower text cast
        table = pa.table({c: _text(table[c]) for c in table.column_names})
    buffer = io.BytesIO()
    pacsv.write_csv(table, buffer, pacsv.WriteOptions(include_header=False, delimiter="\t",
                                                      quoting_style="none"))
    return gzip.compress(buffer.getvalue(), compresslevel=1, mtime=0)


def physio_sidecar(trace: pa.Table, *, participant: str, trial_index: int) -> dict:
    t_s = trace["t_s"].to_numpy()
    sidecar = {
        "Description": f"10 kHz trace of trial {trial_index} of participant {participant} "
                       f"(its row in the _beh.tsv has this trial_index): from 20 ms before "
                       f"f1 to 50 ms after the release; times from the trial start",
        "SamplingFrequency": sampling_frequency_hz(t_s),
        "StartTime": float(str(np.float32(t_s[0]))),  # float32 shortest decimal, as stored
        "Columns": [c.name for c in COLUMNS],
    }
    for c in COLUMNS:
        sidecar[c.name] = {"Description": c.meaning, **({"Units": c.unit} if c.unit else {})}
    return sidecar


def write_physio(trace: pa.Table, stem: Path, *, participant: str, trial_index: int) -> list[Path]:
    """``<stem>_physio.tsv.gz`` and ``<stem>_physio.json``; returns both."""
    data = stem.with_name(stem.name + "_physio.tsv.gz")
    side = stem.with_name(stem.name + "_physio.json")
    side.write_text(json.dumps(physio_sidecar(trace, participant=participant,
                                              trial_index=trial_index), indent=2) + "\n")
    data.write_bytes(physio_tsv_gz(trace))
    return [data, side]
