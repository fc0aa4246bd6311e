"""Rerun recording of a psychoclick session (one ``.rrd`` per session).

The recording shows the two session tables of ``docs/data-format.md``: ``trials.csv`` (one
row per trial) and ``traces.parquet`` (10 kHz, one row per sample). It opens in the Rerun
Viewer (``rerun recording.rrd``) with a blueprint laid out for the experimenter: force with
the f1/f2 thresholds, the four (d,q) velocities with their set-points, the four voltages,
lateral force, friction coefficient, the event log, the (d,q) phasors of velocity and
voltage (paper Fig. 10) and the path of a surface particle.

It is written trial by trial (:class:`SessionRecorder`): the runner hands it each trial as
the trial is stored, and it sends a chunk per entity every ``trials_per_chunk`` trials, so
a session's recording never sits in memory and is complete when its last trial is. The
same recorder writes a recording from the files (:func:`write_session_recording`, one trial
read at a time) and from tables already in memory (:func:`write_recording`, a replay).

This module assembles:

* `psychoclick.viewer.slots`: the timelines ``trial_time``, ``session_time`` and ``trial``,
  and where each trial sits on them;
* `psychoclick.viewer.decimation`: which of the 10 kHz samples are logged (`RecordingOptions`);
* `psychoclick.viewer.particles`: the surface particle's path (paper eq. 5);
* `psychoclick.viewer.blueprint`: the layout, the styles, the y-up frames and the bounds;
* `psychoclick.viewer.trials_table` and `psychoclick.viewer.events`: the trials table and
  the event log;
* `psychoclick.viewer.inputs`: the checks of the two input tables.

Entity paths
------------
One entity per quantity; the trials follow one another on ``session_time`` (each trial's
slot, `psychoclick.viewer.slots`), so a trial is picked by its time, not its path (the
event log and the trials table carry the ``trial`` and ``trial_time`` timelines as well;
clicking a row puts the cursor on its trial)::

    /trials                     AnyValues: the trials.csv row (+ trial_number), one row per
                                trial at its start
    /session                    TextDocument: session.json
    /events                     TextLog: start, f1, f2, release, answer, flags of each trial
    /force/measured             Scalars [F_N]
    /force/thresholds           Scalars [f1, f2] (two points per trial: start and end)
    /velocity/measured          Scalars [U_Bd, U_Bq, U_Ld, U_Lq] (m/s)
    /velocity/setpoint          Scalars [ref_*] (change points, step interpolation)
    /voltage                    Scalars [V_Bd, V_Bq, V_Ld, V_Lq] (V)
    /lateral_force              Scalars [F_t: push + released shear] (N)
    /friction                   Scalars [mu]
    /dq/velocity/phasors        Arrows2D: U_B, U_L and their set-points (m/s)
    /dq/voltage/phasors         Arrows2D: V_B, V_L (V)
    /particle/cycle/path        LineStrips2D: one carrier cycle, um
    /particle/cycle/start       Arrows2D: direction of travel at theta = 0

The data of the time series and the planes are on ``session_time`` only: with every trial
in one entity, a ``trial_time`` axis would draw all trials as one line. The (d,q) planes and
the particle plane are drawn y-up (`psychoclick.viewer.blueprint`).
"""

from __future__ import annotations

import json
import math
import uuid
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import rerun as rr

from psychoclick.record.format import (
    SETPOINT_COLUMNS,
    TRACE_COLUMN_NAMES,
    TRACES_FILE,
    VELOCITY_COLUMNS,
    VOLTAGE_COLUMNS,
)
from psychoclick.viewer.blueprint import (
    SENSE_COLORS,
    SENSE_LABELS,
    BoundsTracker,
    ViewBounds,
    log_axes,
    log_frames,
    make_blueprint,
    styles,
    view_bounds,
)
from psychoclick.viewer.decimation import RecordingOptions, kept_samples
from psychoclick.viewer.events import event_log
from psychoclick.viewer.inputs import (
    EVENT_TIME_COLUMNS,
    RecordingInputError,
    as_float,
    first_value,
    normalize_traces,
    normalize_trials,
    trial_keys,
)
from psychoclick.viewer.particles import particle_paths_um, shown_sense, start_arrows_um
from psychoclick.viewer.slots import (
    SESSION_TIME,
    TRIAL_SEQUENCE,
    TRIAL_TIME,
    SessionSlots,
    SlotClock,
    TrialSlot,
    session_slots,
    to_ns,
    trace_extents,
)
from psychoclick.viewer.trials_table import log_trial_rows

#: the trace columns of one trial's samples (the keys are the groups)
SAMPLE_COLUMNS = tuple(c for c in TRACE_COLUMN_NAMES if c not in ("participant", "trial_index"))

EVENTS = "/events"
SESSION = "/session"
FORCE = "/force/measured"
THRESHOLDS = "/force/thresholds"
VELOCITY = "/velocity/measured"
SETPOINT = "/velocity/setpoint"
VOLTAGE = "/voltage"
LATERAL_FORCE = "/lateral_force"
FRICTION = "/friction"
DQ_VELOCITY = "/dq/velocity/phasors"
DQ_VOLTAGE = "/dq/voltage/phasors"
PARTICLE = "/particle/cycle"
PARTICLE_PATH = "/particle/cycle/path"
PARTICLE_START = "/particle/cycle/start"
#: what stays on screen until the next trial replaces it (latest-at), cleared by a trial
#: that has none of its own
PLANES: tuple[str, ...] = (DQ_VELOCITY, DQ_VOLTAGE, PARTICLE)

#: trials per chunk: fewer, larger chunks (each costs its schema and row ids in the file)
TRIALS_PER_CHUNK = 16
#: trials.csv rows per /trials chunk: a row is small, but sending it costs per column (one
#: AnyValues field each, some 70): every 16 trials this was a quarter of the recording's
#: cost. 128 rows are about 0.5 MB.
ROWS_PER_CHUNK = 128


def default_recording_id(
    trials: pd.DataFrame, session_meta: Mapping[str, Any], *, selection: bool = False
) -> str:
    """A recording id that depends only on the session name (and, for a ``selection``,
    the trials recorded).

    Two recordings with the same id would be merged by the viewer, so a replay of a
    selection gets another id than the full session; the full session's id is known
    before its first trial (the runner records as it runs).
    """
    session = str(session_meta.get("session") or first_value(trials, "session", "session"))
    if not selection:
        return str(uuid.uuid5(uuid.NAMESPACE_URL, f"psychoclick/{session}"))
    keys = ",".join(f"{p}:{i}" for p, i in trial_keys(trials))
    return str(uuid.uuid5(uuid.NAMESPACE_URL, f"psychoclick/{session}/{keys}"))


def open_recording(path: Path, recording_id: str, application_id: str = "psychoclick"
                   ) -> rr.RecordingStream:
    """A recording stream saving to ``path`` (parent directories created); the caller
    flushes and disconnects it (:func:`close_recording`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(application_id, recording_id=recording_id)
    rec.save(path)
    return rec


def close_recording(rec: rr.RecordingStream) -> None:
    rec.flush()
    rec.disconnect()


class SessionRecorder:
    """Logs a session's trials into an open recording stream as they come.

    ``add`` takes one trial (its trials.csv row and its stored trace); every
    ``trials_per_chunk`` trials one chunk per entity is sent, and the trials' arrays are
    dropped (the small trials.csv rows wait for `ROWS_PER_CHUNK` of them). ``finish``
    sends what is left, then ``session.json``, the axes and the blueprint, whose bounds
    (`psychoclick.viewer.blueprint.BoundsTracker`) are known only once every trial is seen.
    The stream's automatic ``log_time`` is turned off: the data carry their own timelines.
    """

    def __init__(
        self,
        rec: rr.RecordingStream,
        *,
        session_meta: Mapping[str, Any],
        options: RecordingOptions | None = None,
        trials_per_chunk: int = TRIALS_PER_CHUNK,
    ) -> None:
        if trials_per_chunk < 1:
            raise ValueError(f"'trials_per_chunk' must be >= 1 (got {trials_per_chunk})")
        self.rec = rec
        self.options = options or RecordingOptions()
        self.trials_per_chunk = trials_per_chunk
        self.bounds = BoundsTracker()
        self.clock = SlotClock()
        self._rows: list[Mapping[str, Any]] = []
        self._slots: list[TrialSlot] = []
        # (entity, what): a Clear and the data it clears go to one entity in two chunks
        self._chunks: dict[tuple[str, str], _Chunk] = defaultdict(_Chunk)
        self.n_trials = 0
        rec.set_log_time_enabled(False)
        self._log_start(session_meta)

    # ------------------------------------------------------------------ interface

    def add(
        self,
        row: Mapping[str, Any],
        trace: Mapping[str, np.ndarray] | None,
        slot: TrialSlot | None = None,
    ) -> TrialSlot:
        """One trial: its row (trials.csv values, as text or typed) and its trace columns
        (`SAMPLE_COLUMNS`, None without a trace). ``slot``: where it sits in the session,
        by default the next slot after the trials added so far."""
        if trace is not None and len(trace["t_s"]) == 0:
            trace = None
        if trace is not None:
            t = np.asarray(trace["t_s"])
            if np.any(np.diff(t) < 0):  # traces are stored in time order; a merged file might not be
                order = np.argsort(t, kind="stable")
                trace = {name: np.asarray(values)[order] for name, values in trace.items()}
        key = (str(row["participant"]), int(row["trial_index"]))
        if slot is None:
            extent = None
            if trace is not None:
                t = trace["t_s"]
                extent = (float(t[0]), float(t[-1]), len(t))
            slot = self.clock.next(key, extent, [row.get(c) for c in EVENT_TIME_COLUMNS])
        self.bounds.add(trace, as_float(row.get("drive_frequency_hz")), slot.duration_s)
        self._rows.append(row)
        self._slots.append(slot)
        self._trial(row, trace, slot)
        self.n_trials += 1
        if self.n_trials % self.trials_per_chunk == 0:
            self.flush(rows=len(self._rows) >= ROWS_PER_CHUNK)
        return slot

    def flush(self, *, rows: bool = True) -> None:
        """Send the trials added since the last flush (one chunk per entity), and with
        ``rows`` their trials.csv rows (else those wait for a later flush)."""
        if rows and self._rows:
            log_trial_rows(self.rec, pd.DataFrame(list(self._rows)), self._slots)
            self._rows, self._slots = [], []
        for (path, _), chunk in self._chunks.items():
            chunk.send(self.rec, path)
        self._chunks = defaultdict(_Chunk)

    def finish(
        self, session_meta: Mapping[str, Any], *, bounds: ViewBounds | None = None,
        blueprint: bool = True,
    ) -> ViewBounds:
        """Send the rest, ``session.json``, the axes and (``blueprint``) the layout, with
        ``bounds`` or those of the trials added. Returns the bounds used."""
        self.flush()
        bounds = bounds or self.bounds.bounds()
        self._log_meta(session_meta)
        log_axes(self.rec, bounds)
        if blueprint:
            self.rec.send_blueprint(make_blueprint(bounds))
        return bounds

    # ------------------------------------------------------------------ internals

    def _log_start(self, meta: Mapping[str, Any]) -> None:
        name = str(meta.get("session") or "psychoclick session")
        self.rec.send_recording_name(name)
        started = meta.get("started_utc")
        if isinstance(started, str):
            try:
                stamp = datetime.fromisoformat(started.replace("Z", "+00:00"))
            except ValueError:
                stamp = None
            if stamp is not None and stamp.tzinfo is not None:
                self.rec.send_recording_start_time_nanos(int(stamp.timestamp() * 1e9))
        log_frames(self.rec)
        style = styles()
        for path, value in ((FORCE, style.force), (THRESHOLDS, style.thresholds),
                            (VELOCITY, style.velocity), (SETPOINT, style.setpoint),
                            (VOLTAGE, style.voltage), (LATERAL_FORCE, style.lateral),
                            (FRICTION, style.friction), (DQ_VELOCITY, style.dq_velocity),
                            (DQ_VOLTAGE, style.dq_voltage)):
            self.rec.log(path, value, static=True)

    def _log_meta(self, meta: Mapping[str, Any]) -> None:
        flat = _flatten(meta)
        if flat:
            self.rec.send_property("session", rr.AnyValues(**flat))
        text = "```json\n" + json.dumps(dict(meta), indent=2, default=str) + "\n```"
        self.rec.log(SESSION, rr.TextDocument(text, media_type="text/markdown"), static=True)

    def _trial(self, row: Mapping[str, Any], trace: Mapping[str, np.ndarray] | None,
               slot: TrialSlot) -> None:
        """One trial's rows into the chunks: events, and with a trace its time series,
        phasors and particle path."""
        p, i = slot.participant, slot.trial_index
        times, texts, levels = event_log(row, slot)
        if trace is None:
            times.append(0.0)
            texts.append(f"{p} trial {i} (#{slot.number}): no traces in traces.parquet")
            levels.append("WARN")
        freq = as_float(row.get("drive_frequency_hz"))
        drawn = math.isfinite(freq) and freq > 0
        if trace is not None and not drawn:
            times.append(0.0)
            texts.append(f"{p} trial {i}: no drive_frequency_hz, particle path not drawn")
            levels.append("WARN")
        order = np.argsort(np.asarray(times), kind="stable")
        t_events = np.asarray(times)[order]
        self._chunks[EVENTS, "text"].add(
            _times(t_events, slot, trial=True),
            text=[texts[k] for k in order], level=[levels[k] for k in order])
        start = _times(np.zeros(1), slot)
        if trace is None:
            # Latest-at would keep showing the previous trial's arrows and ellipse here.
            for path in PLANES:
                self._chunks[path, "clear"].add(start, clear=[True])
            return
        if not drawn:
            self._chunks[PARTICLE, "clear"].add(start, clear=[True])

        t = trace["t_s"]
        setpoints = np.column_stack([trace[c] for c in SETPOINT_COLUMNS])
        kept = kept_samples(t, setpoints, trace["state"],
                            (as_float(row.get(c)) for c in EVENT_TIME_COLUMNS), self.options)
        dense, sparse = kept.dense, kept.sparse
        at_dense = _times(t[dense], slot)

        # --- time series
        chunks = self._chunks
        chunks[FORCE, "data"].add(at_dense, scalars=trace["force_n"][dense])
        thresholds = np.asarray([[as_float(row.get("f1_n")), as_float(row.get("f2_n"))]] * 2)
        chunks[THRESHOLDS, "data"].add(_times(np.asarray([t[0], t[-1]]), slot), scalars=thresholds)
        chunks[VELOCITY, "data"].add(
            at_dense, scalars=np.column_stack([trace[c][dense] for c in VELOCITY_COLUMNS]))
        chunks[SETPOINT, "data"].add(_times(t[kept.steps], slot), scalars=setpoints[kept.steps])
        chunks[VOLTAGE, "data"].add(
            at_dense, scalars=np.column_stack([trace[c][dense] for c in VOLTAGE_COLUMNS]))
        chunks[LATERAL_FORCE, "data"].add(at_dense, scalars=trace["lateral_force_n"][dense])
        chunks[FRICTION, "data"].add(at_dense, scalars=trace["friction_coefficient"][dense])

        # --- (d,q) phasors, paper Fig. 10: arrows from the origin per mode
        at_sparse = _times(t[sparse], slot)
        u_bd, u_bq, u_ld, u_lq = (trace[c][sparse] for c in VELOCITY_COLUMNS)
        r_bd, r_bq, r_ld, r_lq = (trace[c][sparse] for c in SETPOINT_COLUMNS)
        # (m, 4, 2): one batch of four arrows per instant.
        u_vectors = np.stack([u_bd, u_bq, u_ld, u_lq, r_bd, r_bq, r_ld, r_lq],
                             axis=1).reshape(-1, 4, 2)
        chunks[DQ_VELOCITY, "data"].add(at_sparse, vectors=u_vectors.astype(np.float32))
        # (m, 2, 2): V_B, V_L
        v_vectors = np.stack([trace[c][sparse] for c in VOLTAGE_COLUMNS], axis=1).reshape(-1, 2, 2)
        chunks[DQ_VOLTAGE, "data"].add(at_sparse, vectors=v_vectors.astype(np.float32))

        # --- surface particle: one carrier cycle per instant (psychoclick.viewer.particles)
        if drawn:
            u_ld, u_lq, u_bd, u_bq = (np.asarray(a, dtype=np.float64) for a in (u_ld, u_lq, u_bd, u_bq))
            omega = 2.0 * np.pi * freq
            strips = particle_paths_um(u_ld, u_lq, u_bd, u_bq, omega, self.options.ellipse_segments)
            sense, idle = shown_sense(u_ld, u_lq, u_bd, u_bq)
            colors = np.asarray([SENSE_COLORS[s] for s in (-1, 0, 1)], dtype=np.uint8)[sense + 1]
            labels = ["" if off else SENSE_LABELS[s] for s, off in zip(sense, idle, strict=True)]
            chunks[PARTICLE_PATH, "data"].add(at_sparse, strips=strips.astype(np.float32), colors=colors,
                                      labels=labels)
            origins, vectors = start_arrows_um(u_ld, u_lq, u_bd, u_bq, omega)
            chunks[PARTICLE_START, "data"].add(at_sparse, origins=origins.astype(np.float32),
                                       vectors=vectors.astype(np.float32), colors=colors)


class _Chunk:
    """The rows of one entity gathered over a few trials: time arrays per timeline and
    component values, sent as one ``send_columns`` call."""

    def __init__(self) -> None:
        self.times: dict[str, list[np.ndarray]] = defaultdict(list)
        self.values: dict[str, list] = defaultdict(list)

    def add(self, times: Mapping[str, np.ndarray], **values: Any) -> None:
        for name, t in times.items():
            self.times[name].append(t)
        for name, v in values.items():
            self.values[name].append(v)

    def send(self, rec: rr.RecordingStream, path: str) -> None:
        if not self.times:
            return
        indexes = []
        for name, parts in self.times.items():
            t = np.concatenate(parts)
            if name == TRIAL_SEQUENCE:
                indexes.append(rr.TimeColumn(name, sequence=t))
            else:
                indexes.append(rr.TimeColumn(name, duration=t.astype("timedelta64[ns]")))
        values = {k: _joined(v) for k, v in self.values.items()}
        rec.send_columns(path, indexes=indexes, columns=_COLUMNS[_kind(path, values)](values))


def _joined(parts: list) -> Any:
    if isinstance(parts[0], list):
        return [x for part in parts for x in part]
    return np.concatenate(parts)


def _kind(path: str, values: Mapping[str, Any]) -> str:
    if "clear" in values:
        return "clear"
    if path == EVENTS:
        return "text"
    if "scalars" in values:
        return "scalars"
    if "strips" in values:
        return "strips"
    return "arrows"


_COLUMNS: dict[str, Callable[[Mapping[str, Any]], Any]] = {
    "clear": lambda v: rr.Clear.columns(is_recursive=v["clear"]),
    "text": lambda v: rr.TextLog.columns(text=v["text"], level=v["level"]),
    "scalars": lambda v: rr.Scalars.columns(scalars=v["scalars"]),
    # A 3D ndarray takes rerun's numpy fast path (a list of strips would not).
    "strips": lambda v: rr.LineStrips2D.columns(strips=v["strips"], colors=v["colors"],
                                                labels=v["labels"]),
    "arrows": lambda v: rr.Arrows2D.columns(**v),
}


def _times(t_s: np.ndarray, slot: TrialSlot, *, trial: bool = False) -> dict[str, np.ndarray]:
    """``session_time`` (ns) of a trial's times ``t_s`` (s from its start); with ``trial``
    also ``trial_time`` and the ``trial`` number (the per-trial rows)."""
    t_ns = to_ns(t_s)
    out = {SESSION_TIME: t_ns + to_ns(slot.offset_s)}
    if trial:
        out[TRIAL_TIME] = t_ns
        out[TRIAL_SEQUENCE] = np.full(len(t_ns), slot.number, dtype=np.int64)
    return out


def _flatten(meta: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested session.json -> {"versions.numpy": "2.4", ...} of scalars (lists as text)."""
    flat: dict[str, Any] = {}
    for key, value in meta.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(_flatten(value, prefix=f"{name}."))
        elif isinstance(value, bool | int | float | str):
            flat[name] = value
        elif value is not None:
            flat[name] = json.dumps(value, default=str)
    return flat


# ------------------------------------------------------------------- whole recordings


def write_recording(
    path: Path,
    trials: pd.DataFrame,
    traces: pd.DataFrame,
    *,
    session_meta: dict,
    application_id: str = "psychoclick",
    options: RecordingOptions | None = None,
    slots: SessionSlots | None = None,
    recording_id: str | None = None,
) -> Path:
    """Write the Rerun recording of a session (or of some of its trials) to ``path``.

    Args:
        path: the ``.rrd`` file to write (parent directories are created).
        trials: rows of ``trials.csv`` to record, in run order.
        traces: rows of ``traces.parquet`` (may hold more trials than ``trials``; only the
            trials listed in ``trials`` are recorded).
        session_meta: the content of ``session.json`` (may be empty).
        application_id: Rerun application id (the blueprint is stored per application).
        options: decimation, see `RecordingOptions`.
        slots: numbering and ``session_time`` offsets of the whole session, when ``trials``
            is a selection; by default computed from ``trials`` and ``traces``.
        recording_id: Rerun recording id; by default derived from the session name.

    Returns:
        ``path``.
    """
    trials = normalize_trials(trials)
    if recording_id is None:
        recording_id = default_recording_id(trials, session_meta)
    rec = open_recording(path, recording_id, application_id)
    try:
        log_session(rec, trials, traces, session_meta=session_meta, options=options, slots=slots)
    finally:
        close_recording(rec)
    return Path(path)


def log_session(
    rec: rr.RecordingStream,
    trials: pd.DataFrame,
    traces: pd.DataFrame,
    *,
    session_meta: Mapping[str, Any],
    options: RecordingOptions | None = None,
    slots: SessionSlots | None = None,
    blueprint: bool = True,
) -> None:
    """Log a session from its tables into an open recording stream (file, gRPC server or
    viewer), blueprint included unless ``blueprint`` is False.

    Same arguments as `write_recording`. The caller owns the stream and its sinks.
    """
    trials = normalize_trials(trials)
    traces = normalize_traces(traces)
    if slots is None:
        slots = session_slots(trials, trace_extents(traces))
    missing = [key for key in trial_keys(trials) if key not in slots]
    if missing:
        raise RecordingInputError(f"trials {missing[:5]} have no slot in the session numbering")
    meta = {"session": first_value(trials, "session", "psychoclick session"), **session_meta}
    recorder = SessionRecorder(rec, session_meta=meta, options=options)
    columns = {c: traces[c].to_numpy() for c in SAMPLE_COLUMNS}
    groups = traces.groupby(["participant", "trial_index"], sort=False).indices
    for row in trials.to_dict("records"):
        key = (row["participant"], int(row["trial_index"]))
        rows = groups.get(key)
        trace = None if rows is None else {name: v[rows] for name, v in columns.items()}
        recorder.add(row, trace, slots[key])
    recorder.finish(session_meta, bounds=view_bounds(trials, traces, slots), blueprint=blueprint)


def session_trials(session_dir: Path) -> pd.DataFrame:
    """trials.csv as text, as the runner wrote it (what the recording of the files logs)."""
    from psychoclick.record.trials import read_trials

    return read_trials(session_dir, as_text=True)


def stored_trials(session_dir: Path, trials: pd.DataFrame
                  ) -> Iterable[tuple[dict, dict[str, np.ndarray] | None]]:
    """(row, trace columns or None) of each row of ``trials``, in order, one trial read
    from the session's traces.parquet at a time."""
    from psychoclick.record.traces import open_traces

    path = Path(session_dir) / TRACES_FILE
    with open_traces(session_dir, list(SAMPLE_COLUMNS)) as traces:
        missing = [c for c in SAMPLE_COLUMNS if c not in traces.schema_names]
        if missing:
            raise RecordingInputError(f"'{path}' is missing columns {missing} required by "
                                      f"docs/data-format.md")
        for row in trials.to_dict("records"):
            key = (str(row["participant"]), int(row["trial_index"]))
            if key not in traces.index:
                yield row, None
                continue
            table = traces.read(*key)
            yield row, {c: table[c].to_numpy() for c in SAMPLE_COLUMNS}


def write_session_recording(
    path: Path,
    session_dir: Path,
    *,
    session_meta: Mapping[str, Any],
    options: RecordingOptions | None = None,
    application_id: str = "psychoclick",
) -> Path:
    """The recording of a whole session from its files, one trial in memory at a time
    (a resumed session, or a replay of a session whose recording is missing)."""
    trials = session_trials(session_dir)
    meta = {"session": Path(session_dir).name, **session_meta}
    rec = open_recording(path, default_recording_id(trials, meta), application_id)
    try:
        log_stored_session(rec, session_dir, trials, session_meta=meta, options=options)
    finally:
        close_recording(rec)
    return Path(path)


def log_stored_session(
    rec: rr.RecordingStream,
    session_dir: Path,
    trials: pd.DataFrame,
    *,
    session_meta: Mapping[str, Any],
    options: RecordingOptions | None = None,
) -> None:
    """Log a whole session from its files into an open stream, one trial at a time."""
    recorder = SessionRecorder(rec, session_meta=session_meta, options=options)
    for row, trace in stored_trials(session_dir, trials):
        recorder.add(row, trace)
    recorder.finish(session_meta)


def trace_columns(table: Any) -> dict[str, np.ndarray]:
    """The `SAMPLE_COLUMNS` of one trial's stored trace (a pyarrow table, as
    `psychoclick.session.store.trace_table` builds it) as arrays."""
    return {c: table[c].to_numpy() for c in SAMPLE_COLUMNS}



class RerunRecording:
    """The rerun recording of a session, as the session runner feeds it
    (:class:`psychoclick.session.recording.Recording`): live while the trials run, or from
    the files."""

    def __init__(self, options: RecordingOptions | None = None) -> None:
        self.options = options
        self._recorder: SessionRecorder | None = None

    def start(self, path: Path, meta: Mapping[str, Any]) -> None:
        rec = open_recording(path, default_recording_id(pd.DataFrame(), meta))
        self._recorder = SessionRecorder(rec, session_meta=meta, options=self.options)

    def add(self, row: Mapping[str, str], trace: Any) -> None:
        self._recorder.add(dict(row), trace_columns(trace))

    def finish(self, meta: Mapping[str, Any]) -> None:
        recorder, self._recorder = self._recorder, None
        try:
            recorder.finish(dict(meta))
        finally:
            close_recording(recorder.rec)

    def cancel(self) -> None:
        if self._recorder is not None:
            self._recorder.rec.disconnect()
            self._recorder = None

    def write_from_files(self, path: Path, session_dir: Path, meta: Mapping[str, Any]) -> None:
        write_session_recording(path, session_dir, session_meta=dict(meta), options=self.options)
