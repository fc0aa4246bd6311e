"""Rerun recording of a psychoclick session (one ``.rrd`` per session).

The recording is written from the two session tables of ``docs/data-format.md``:
``trials.csv`` (one row per trial) and ``traces.parquet`` (10 kHz, one row per sample).
It opens in the Rerun Viewer (``rerun recording.rrd``) with a blueprint laid out for the
experimenter: force with the f1/f2 thresholds, the four (d,q) velocities with their
set-points, the four voltages, lateral force, friction coefficient, the event log, the (d,q)
phasors of velocity and voltage (paper Fig. 10) and the path of a surface particle.

This module writes a session and logs each trial; the pieces it assembles are:

* `psychoclick.viewer.slots`: the timelines ``trial_time``, ``session_time`` and ``trial``,
  and where each trial sits on them;
* `psychoclick.viewer.decimation`: which of the 10 kHz samples are logged (`RecordingOptions`);
* `psychoclick.viewer.particles`: the surface particle's path (paper eq. 5);
* `psychoclick.viewer.blueprint`: the layout, the styles and the y-up frames;
* `psychoclick.viewer.trials_table` and `psychoclick.viewer.events`: the trials table and
  the event log;
* `psychoclick.viewer.inputs`: the checks of the two input tables.

Entity paths
------------
Signal first, then participant and trial, so that each view of the blueprint selects one
signal with a subtree query (Rerun's query expressions only accept a trailing ``/**``)::

    /trials                                   AnyValues: the trials.csv row (+ trial_number),
                                              one row per trial at its start
    /session                                  TextDocument: session.json
    /force/{P}/trial_{i}/measured             Scalars [F_N]
    /force/{P}/trial_{i}/thresholds           Scalars [f1, f2] (two points: start and end)
    /velocity/{P}/trial_{i}/measured          Scalars [U_Bd, U_Bq, U_Ld, U_Lq] (m/s)
    /velocity/{P}/trial_{i}/setpoint          Scalars [ref_*] (change points, step interpolation)
    /voltage/{P}/trial_{i}                    Scalars [V_Bd, V_Bq, V_Ld, V_Lq] (V)
    /lateral_force/{P}/trial_{i}              Scalars [F_lat] (N)
    /friction/{P}/trial_{i}                   Scalars [mu]
    /events/{P}/trial_{i}                     TextLog: start, f1, f2, release, answer, flags
    /dq/velocity/{P}/trial_{i}                Arrows2D: U_B, U_L and their set-points (m/s)
    /dq/voltage/{P}/trial_{i}                 Arrows2D: V_B, V_L (V)
    /particle/{P}/trial_{i}/path              LineStrips2D: one carrier cycle, um
    /particle/{P}/trial_{i}/start             Arrows2D: direction of travel at theta = 0

``{P}`` is the participant id (escaped for Rerun), ``{i}`` the 0-based ``trial_index``,
zero-padded to three digits. The (d,q) planes and the particle plane are drawn y-up
(`psychoclick.viewer.blueprint`).
"""

from __future__ import annotations

import json
import math
import uuid
from collections.abc import Mapping
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import rerun as rr

from psychoclick.session.format import (
    SETPOINT_COLUMNS,
    TRACE_COLUMN_NAMES,
    VELOCITY_COLUMNS,
    VOLTAGE_COLUMNS,
)
from psychoclick.viewer.blueprint import (
    PLANE_ROOTS,
    SENSE_COLORS,
    SENSE_LABELS,
    log_static_frames,
    make_blueprint,
    styles,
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
    SessionSlots,
    TrialSlot,
    session_slots,
    time_columns,
    to_ns,
    trace_extents,
)
from psychoclick.viewer.trials_table import log_trials_table

#: the trace columns of one trial's samples (the keys are the groups)
_SAMPLE_COLUMNS = tuple(c for c in TRACE_COLUMN_NAMES if c not in ("participant", "trial_index"))


def entity_path(root: str, participant: str, trial_index: int, *leaf: str) -> str:
    """Entity path of one trial's data under ``root`` (e.g. ``force``), see module docstring."""
    parts = [root, rr.escape_entity_path_part(str(participant)), f"trial_{int(trial_index):03d}"]
    return "/" + "/".join([*parts, *leaf])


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
        recording_id: Rerun recording id; by default derived from the session name and
            the recorded trials, so the same input gives the same id.

    Returns:
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    trials = normalize_trials(trials)
    traces = normalize_traces(traces)
    if slots is None:
        slots = session_slots(trials, trace_extents(traces))
    if recording_id is None:
        recording_id = default_recording_id(trials, session_meta)
    rec = rr.RecordingStream(application_id, recording_id=recording_id)
    try:
        rec.save(path, default_blueprint=make_blueprint(trials, traces, slots))
        log_session(rec, trials, traces, session_meta=session_meta, options=options, slots=slots)
        rec.flush()
    finally:
        rec.disconnect()
    return path


def default_recording_id(trials: pd.DataFrame, session_meta: Mapping[str, Any]) -> str:
    """A recording id that depends only on the session name and the trials recorded.

    Two recordings with the same id would be merged by the viewer, so a replay of a
    selection gets another id than the full session.
    """
    session = str(session_meta.get("session") or first_value(trials, "session", "session"))
    keys = ",".join(f"{p}:{i}" for p, i in trial_keys(trials))
    return str(uuid.uuid5(uuid.NAMESPACE_URL, f"psychoclick/{session}/{keys}"))


def log_session(
    rec: rr.RecordingStream,
    trials: pd.DataFrame,
    traces: pd.DataFrame,
    *,
    session_meta: Mapping[str, Any],
    options: RecordingOptions | None = None,
    slots: SessionSlots | None = None,
) -> None:
    """Log a session into an open recording stream (file, gRPC server or viewer).

    Same arguments as `write_recording`. The caller owns the stream and its sinks; this
    turns off the stream's automatic ``log_time`` timeline (the data carry their own).
    """
    options = options or RecordingOptions()
    trials = normalize_trials(trials)
    traces = normalize_traces(traces)
    if slots is None:
        slots = session_slots(trials, trace_extents(traces))
    missing = [key for key in trial_keys(trials) if key not in slots]
    if missing:
        raise RecordingInputError(f"trials {missing[:5]} have no slot in the session numbering")

    # The data carry their own timelines; wall-clock log_time would be a fourth, useless one.
    rec.set_log_time_enabled(False)
    _log_session_meta(rec, trials, session_meta)
    log_static_frames(rec, trials, traces)
    log_trials_table(rec, trials, slots)

    columns = {c: traces[c].to_numpy() for c in _SAMPLE_COLUMNS}
    groups = traces.groupby(["participant", "trial_index"], sort=False).indices
    last_number = max((slots[key].number for key in trial_keys(trials)), default=-1)
    for row in trials.to_dict("records"):
        key = (row["participant"], int(row["trial_index"]))
        slot = slots[key]
        rows = groups.get(key)
        if rows is None or len(rows) == 0:
            trace = None
        else:
            # Traces are stored in time order; sort anyway, a merged file might not be.
            t = columns["t_s"][rows]
            if np.any(np.diff(t) < 0):
                rows = rows[np.argsort(t, kind="stable")]
            trace = {name: values[rows] for name, values in columns.items()}
        _log_trial(rec, row, trace, slot, options, clear=slot.number != last_number)


# --------------------------------------------------------------------------- internals


def _log_session_meta(
    rec: rr.RecordingStream, trials: pd.DataFrame, session_meta: Mapping[str, Any]
) -> None:
    name = str(session_meta.get("session") or first_value(trials, "session", "psychoclick session"))
    rec.send_recording_name(name)
    started = session_meta.get("started_utc")
    if isinstance(started, str):
        try:
            stamp = datetime.fromisoformat(started.replace("Z", "+00:00"))
        except ValueError:
            stamp = None
        if stamp is not None and stamp.tzinfo is not None:
            rec.send_recording_start_time_nanos(int(stamp.timestamp() * 1e9))
    flat = _flatten(session_meta)
    if flat:
        rec.send_property("session", rr.AnyValues(**flat))
    text = "```json\n" + json.dumps(session_meta, indent=2, default=str) + "\n```"
    rec.log("/session", rr.TextDocument(text, media_type="text/markdown"), static=True)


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


def _series(
    rec: rr.RecordingStream,
    path: str,
    indexes: list[rr.TimeColumn],
    values: np.ndarray,
    style: rr.SeriesLines,
) -> None:
    rec.log(path, style, static=True)
    rec.send_columns(path, indexes=indexes, columns=rr.Scalars.columns(scalars=values))


def _log_trial(
    rec: rr.RecordingStream,
    row: Mapping[str, Any],
    trace: Mapping[str, np.ndarray] | None,
    slot: TrialSlot,
    options: RecordingOptions,
    *,
    clear: bool,
) -> None:
    """One trial: its event log, and with a trace its time series, phasors and particle."""
    p, i = slot.participant, slot.trial_index
    times, texts, levels = event_log(row, slot)
    if trace is None:
        times.append(0.0)
        texts.append(f"{p} trial {i} (#{slot.number}): no traces in traces.parquet")
        levels.append("WARN")
    order = np.argsort(np.asarray(times), kind="stable")
    rec.send_columns(
        entity_path("events", p, i),
        indexes=time_columns(np.asarray(times)[order], slot, sequence=True),
        columns=rr.TextLog.columns(
            text=[texts[k] for k in order], level=[levels[k] for k in order]
        ),
    )
    if trace is None:
        return

    t = trace["t_s"]
    setpoints = np.column_stack([trace[c] for c in SETPOINT_COLUMNS])
    kept = kept_samples(
        t, setpoints, trace["state"], (as_float(row.get(c)) for c in EVENT_TIME_COLUMNS), options
    )
    dense, sparse = kept.dense, kept.sparse
    style = styles()
    at_dense = time_columns(t[dense], slot)

    # --- time series
    _series(
        rec, entity_path("force", p, i, "measured"), at_dense, trace["force_n"][dense], style.force
    )
    thresholds = np.asarray([[as_float(row.get("f1_n")), as_float(row.get("f2_n"))]] * 2)
    _series(
        rec,
        entity_path("force", p, i, "thresholds"),
        time_columns(np.asarray([t[0], t[-1]]), slot),
        thresholds,
        style.thresholds,
    )
    velocity = np.column_stack([trace[c][dense] for c in VELOCITY_COLUMNS])
    _series(rec, entity_path("velocity", p, i, "measured"), at_dense, velocity, style.velocity)
    _series(
        rec,
        entity_path("velocity", p, i, "setpoint"),
        time_columns(t[kept.steps], slot),
        setpoints[kept.steps],
        style.setpoint,
    )
    voltage = np.column_stack([trace[c][dense] for c in VOLTAGE_COLUMNS])
    _series(rec, entity_path("voltage", p, i), at_dense, voltage, style.voltage)
    _series(
        rec,
        entity_path("lateral_force", p, i),
        at_dense,
        trace["lateral_force_n"][dense],
        style.lateral,
    )
    _series(
        rec,
        entity_path("friction", p, i),
        at_dense,
        trace["friction_coefficient"][dense],
        style.friction,
    )

    # --- (d,q) phasors, paper Fig. 10: arrows from the origin per mode
    at_sparse = time_columns(t[sparse], slot)
    u_bd, u_bq, u_ld, u_lq = (trace[c][sparse] for c in VELOCITY_COLUMNS)
    r_bd, r_bq, r_ld, r_lq = (trace[c][sparse] for c in SETPOINT_COLUMNS)
    # (m, 4, 2): one batch of four arrows per instant.
    u_vectors = np.stack([u_bd, u_bq, u_ld, u_lq, r_bd, r_bq, r_ld, r_lq], axis=1).reshape(-1, 4, 2)
    path = entity_path("dq/velocity", p, i)
    rec.log(path, style.dq_velocity, static=True)
    rec.send_columns(path, indexes=at_sparse, columns=rr.Arrows2D.columns(vectors=u_vectors))
    # (m, 2, 2): V_B, V_L
    v_vectors = np.stack([trace[c][sparse] for c in VOLTAGE_COLUMNS], axis=1).reshape(-1, 2, 2)
    path = entity_path("dq/voltage", p, i)
    rec.log(path, style.dq_voltage, static=True)
    rec.send_columns(path, indexes=at_sparse, columns=rr.Arrows2D.columns(vectors=v_vectors))

    # --- surface particle: one carrier cycle per instant (psychoclick.viewer.particles)
    freq = as_float(row.get("drive_frequency_hz"))
    if math.isfinite(freq) and freq > 0:
        omega = 2.0 * np.pi * freq
        strips = particle_paths_um(u_ld, u_lq, u_bd, u_bq, omega, options.ellipse_segments)
        sense, idle = shown_sense(u_ld, u_lq, u_bd, u_bq)
        colors = np.asarray([SENSE_COLORS[s] for s in (-1, 0, 1)], dtype=np.uint8)[sense + 1]
        labels = ["" if off else SENSE_LABELS[s] for s, off in zip(sense, idle, strict=True)]
        rec.send_columns(
            entity_path("particle", p, i, "path"),
            indexes=at_sparse,
            # A 3D ndarray takes rerun's numpy fast path (a list of strips would not).
            columns=rr.LineStrips2D.columns(
                strips=strips.astype(np.float32), colors=colors, labels=labels
            ),
        )
        origins, vectors = start_arrows_um(u_ld, u_lq, u_bd, u_bq, omega)
        rec.send_columns(
            entity_path("particle", p, i, "start"),
            indexes=at_sparse,
            columns=rr.Arrows2D.columns(origins=origins, vectors=vectors, colors=colors),
        )
    else:
        rec.send_columns(
            entity_path("events", p, i),
            indexes=time_columns(np.asarray([0.0]), slot, sequence=True),
            columns=rr.TextLog.columns(
                text=[f"{p} trial {i}: no drive_frequency_hz, particle path not drawn"],
                level=["WARN"],
            ),
        )

    if clear:
        # Latest-at would keep showing this trial's last arrows and ellipse during the next
        # trials on session_time: clear them when the trial ends.
        end = np.asarray([slot.offset_s + slot.duration_s])
        for root in PLANE_ROOTS:
            rec.send_columns(
                entity_path(root, p, i),
                indexes=[
                    rr.TimeColumn(SESSION_TIME, duration=to_ns(end).astype("timedelta64[ns]"))
                ],
                columns=rr.Clear.columns(is_recursive=[True]),
            )
