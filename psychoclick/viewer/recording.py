"""Rerun recording of a psychoclick session (one ``.rrd`` per session).

The recording is written from the two session tables of ``docs/data-format.md``:
``trials.csv`` (one row per trial) and ``traces.parquet`` (10 kHz, one row per sample).
It opens in the Rerun Viewer (``rerun recording.rrd``) with a blueprint laid out for the
experimenter: force with the f1/f2 thresholds, the four (d,q) velocities with their
set-points, the four voltages, lateral force, friction coefficient, the event log, the (d,q)
phasors of velocity and voltage (paper Fig. 10) and the path of a surface particle.

Timelines
---------
``trial_time`` (duration)
    ``t_s``, time from the start of the trial. Every trial starts at 0, so on this timeline
    the trials are overlaid (useful for comparing them, or for a replay of one trial).
``session_time`` (duration)
    cumulative time: trial ``k`` starts where trial ``k - 1`` ended (sum of the previous
    trials' trace durations, in ``trials.csv`` order, i.e. the order they were run). Use it
    to play the session back; the time-series views show a window around the time cursor.
``trial`` (sequence)
    the global trial number (row number in ``trials.csv``, practice included). Only the
    per-trial rows carry it (``/trials`` and ``/events``): step through it with the arrow
    keys to walk the trials table and the event log trial by trial. The dense traces are
    not on it, because a sequence timeline would stack a whole trial onto one x value.

A replay of selected trials (``psychoclick replay --trial``) keeps the numbers and the
``session_time`` of the full session, so both recordings agree.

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
zero-padded to three digits. Rerun's 2D views point y down; the (d,q) planes and the
particle plane carry a ``Transform3D(scale=[1, -1, 1])`` on ``/{root}/{P}`` so that q and
w_B point up while the stored values stay the data-format values.

Surface particle (paper eq. 5, phasor convention of ``docs/data-format.md``)
--------------------------------------------------------------------------
With x(t) = X_d sin(wt) + X_q cos(wt) and displacement W = U / w, one carrier cycle at an
instant is, for theta in [0, 2 pi)::

    w_L(theta) = (U_Ld sin(theta) + U_Lq cos(theta)) / w      (x axis, in-plane motion)
    w_B(theta) = (U_Bd sin(theta) + U_Bq cos(theta)) / w      (y axis, normal motion)

The path is drawn with w_L horizontal and w_B vertical, as the particle moves on the plate.
Reversing U_Bq (the click) keeps the shape of the ellipse and reverses its sense, so the
strip is coloured by its sense (the sign of U_Lq U_Bd - U_Ld U_Bq: > 0 is counter-clockwise,
< 0 clockwise, ~0 a straight segment, e.g. bending only) and an arrow at theta = 0 shows the
direction of travel.

Decimation (why not all of 10 kHz)
----------------------------------
A Rerun row costs about 36 bytes of row id, list offsets and the two timestamps on top of
8 bytes per float64 value, per entity, and noisy floats do not compress: the measured
signals at 10 kHz make ~2 MB per one-second trial (~600 MB per 300 trials, measured with
``benchmarks/recording.py --full-rate``) against a budget of ~80 MB. 10 kHz only adds
information during the control transients (2-6 ms after a set-point step, where the
voltage spikes) and the plots are a few hundred pixels wide, so (``RecordingOptions``):

* scalar traces: every sample within ``[-transient_before_s, +transient_after_s]`` of each
  transient (a set-point change or a state change, i.e. f1, f2, release), every
  ``base_period_s`` (2.5 ms) elsewhere, plus the last sample. Logged values are the parquet
  values at those samples, unchanged.
* set-points: only the samples where they change (plus the first and last), drawn with
  step interpolation: this reproduces the 10 kHz step signal exactly.
* (d,q) arrows and particle path: every ``spatial_transient_period_s`` (1 ms) within the
  transient windows, every ``spatial_period_s`` (20 ms) elsewhere, where they do not move.
* f1 / f2: two points per trial (constant lines).

With the defaults a one-second trial takes ~230 kB (~70 MB and ~4 s for 300 trials on
2 cores, ``benchmarks/recording.py``). ``RecordingOptions(base_period_s=0)`` logs the
scalar traces at full rate (~9x larger).
"""

from __future__ import annotations

import json
import math
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import rerun as rr
import rerun.blueprint as rrb

from psychoclick.errors import ParameterError, PsychoclickError

RECORDING_FILENAME = "recording.rrd"
"""Name of the session recording inside a session directory."""

TRIAL_TIME = "trial_time"
SESSION_TIME = "session_time"
TRIAL_SEQUENCE = "trial"

TRACE_COLUMNS: tuple[str, ...] = (
    "participant",
    "trial_index",
    "t_s",
    "force_n",
    "state",
    "ref_bd_m_s",
    "ref_bq_m_s",
    "ref_ld_m_s",
    "ref_lq_m_s",
    "u_bd_m_s",
    "u_bq_m_s",
    "u_ld_m_s",
    "u_lq_m_s",
    "v_bd_v",
    "v_bq_v",
    "v_ld_v",
    "v_lq_v",
    "friction_coefficient",
    "lateral_force_n",
)
"""Columns of ``traces.parquet`` the recording reads (data-format contract)."""

TRIAL_COLUMNS: tuple[str, ...] = ("participant", "trial_index", "f1_n", "f2_n")
"""Columns of ``trials.csv`` the recording cannot do without."""

VELOCITY_COLUMNS = ("u_bd_m_s", "u_bq_m_s", "u_ld_m_s", "u_lq_m_s")
SETPOINT_COLUMNS = ("ref_bd_m_s", "ref_bq_m_s", "ref_ld_m_s", "ref_lq_m_s")
VOLTAGE_COLUMNS = ("v_bd_v", "v_bq_v", "v_ld_v", "v_lq_v")

# Colours (RGB) chosen to read on both the dark and the light viewer theme.
_AXIS_COLORS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40)]  # Bd Bq Ld Lq
_SETPOINT_COLORS = [(128, 177, 212), (255, 187, 120), (152, 223, 138), (255, 152, 150)]
_FORCE_COLOR = (102, 194, 165)
_F1_COLOR = (252, 141, 98)
_F2_COLOR = (231, 41, 138)
_LATERAL_COLOR = (141, 160, 203)
_FRICTION_COLOR = (166, 216, 84)
_MODE_COLORS = [(31, 119, 180), (44, 160, 44)]  # bending, longitudinal
_SENSE_COLORS = {1: (0, 170, 170), -1: (220, 60, 160), 0: (150, 150, 150)}
_SENSE_LABELS = {1: "ccw", -1: "cw", 0: "line"}
_AXES_COLOR = (120, 120, 120)

# Rerun's 2D views are image-like (y down); this frame makes q and w_B point up.
_Y_UP = rr.Transform3D(scale=[1.0, -1.0, 1.0])


class RecordingInputError(PsychoclickError, ValueError):
    """The trials or traces table does not follow ``docs/data-format.md``."""


@dataclass(frozen=True, kw_only=True)
class RecordingOptions:
    """What of the 10 kHz traces goes into the recording (see the module docstring).

    Attributes:
        base_period_s: period of the scalar traces outside transients, s; 0 = every sample.
        transient_before_s: full-rate window before a transient, s.
        transient_after_s: full-rate window after a transient, s (covers the 2-6 ms
            closed-loop response and its voltage spike).
        spatial_transient_period_s: period of arrows and particle paths in the windows, s.
        spatial_period_s: period of arrows and particle paths elsewhere, s.
        ellipse_segments: segments of the particle path over one carrier cycle.
    """

    base_period_s: float = 0.0025
    transient_before_s: float = 0.001
    transient_after_s: float = 0.010
    spatial_transient_period_s: float = 0.001
    spatial_period_s: float = 0.020
    ellipse_segments: int = 32

    def __post_init__(self) -> None:
        for name in ("base_period_s", "transient_before_s", "transient_after_s"):
            value = getattr(self, name)
            if not value >= 0.0:
                raise ParameterError(f"'{name}' must be >= 0 (got {name}={value})")
        for name in ("spatial_transient_period_s", "spatial_period_s"):
            value = getattr(self, name)
            if not value > 0.0:
                raise ParameterError(f"'{name}' must be > 0 (got {name}={value})")
        if self.ellipse_segments < 8:
            raise ParameterError(
                f"'ellipse_segments' must be >= 8 (got ellipse_segments={self.ellipse_segments})"
            )


@dataclass(frozen=True)
class TrialSlot:
    """Where a trial sits in the session.

    Attributes:
        participant: participant id.
        trial_index: 0-based index within the participant's run.
        number: global trial number (row of ``trials.csv``), the ``trial`` timeline.
        offset_s: ``session_time`` of the trial's ``t_s = 0``, s.
        duration_s: length of the trial's trace (or its last event if later), s.
    """

    participant: str
    trial_index: int
    number: int
    offset_s: float
    duration_s: float


@dataclass(frozen=True)
class SessionSlots:
    """The `TrialSlot` of every trial of a session, keyed by (participant, trial_index)."""

    by_trial: Mapping[tuple[str, int], TrialSlot] = field(default_factory=dict)

    def __getitem__(self, key: tuple[str, int]) -> TrialSlot:
        return self.by_trial[key]

    def __contains__(self, key: object) -> bool:
        return key in self.by_trial


def entity_path(root: str, participant: str, trial_index: int, *leaf: str) -> str:
    """Entity path of one trial's data under ``root`` (e.g. ``force``), see module docstring."""
    parts = [root, rr.escape_entity_path_part(str(participant)), f"trial_{int(trial_index):03d}"]
    return "/" + "/".join([*parts, *leaf])


def trace_extents(traces: pd.DataFrame) -> pd.DataFrame:
    """Per-trial first/last ``t_s`` and sample count of a traces table.

    Returns a frame indexed by (participant, trial_index) with columns ``t_first_s``,
    ``t_last_s`` and ``n_samples``. Cheap enough to run on the three columns of a whole
    session's ``traces.parquet``.
    """
    if traces.empty:
        index = pd.MultiIndex.from_arrays([[], []], names=["participant", "trial_index"])
        return pd.DataFrame({"t_first_s": [], "t_last_s": [], "n_samples": []}, index=index)
    keys = [traces["participant"].astype(str), traces["trial_index"].astype(np.int64)]
    grouped = traces["t_s"].groupby(keys, sort=False)
    out = pd.DataFrame(
        {"t_first_s": grouped.min(), "t_last_s": grouped.max(), "n_samples": grouped.size()}
    )
    out.index.names = ["participant", "trial_index"]
    return out


def session_slots(trials: pd.DataFrame, extents: pd.DataFrame) -> SessionSlots:
    """Number the trials in ``trials.csv`` order and lay them end to end on ``session_time``.

    Args:
        trials: the session's whole trials table (its row order is the run order).
        extents: `trace_extents` of the session's traces (all trials, not a selection).
    """
    _check_columns(trials, ("participant", "trial_index"), "trials")
    slots: dict[tuple[str, int], TrialSlot] = {}
    offset = 0.0
    events = [c for c in ("t_f1_s", "t_f2_s", "t_release_s") if c in trials.columns]
    for number, row in enumerate(trials.itertuples(index=False)):
        key = (str(row.participant), int(row.trial_index))
        duration = 0.0
        if key in extents.index:
            ext = extents.loc[key]
            n = int(ext["n_samples"])
            t_last = float(ext["t_last_s"])
            # One more sample period, so that the next trial starts where this one ends.
            period = (t_last - float(ext["t_first_s"])) / (n - 1) if n > 1 else 0.0
            duration = t_last + period
        for col in events:
            value = _float(getattr(row, col))
            if math.isfinite(value):
                duration = max(duration, value)
        slots[key] = TrialSlot(key[0], key[1], number, offset, duration)
        offset += duration
    return SessionSlots(slots)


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
    session = str(session_meta.get("session") or _first(trials, "session", "session"))
    keys = ",".join(f"{p}:{i}" for p, i in _keys(trials))
    return str(uuid.uuid5(uuid.NAMESPACE_URL, f"psychoclick/{session}/{keys}"))


def normalize_trials(trials: pd.DataFrame) -> pd.DataFrame:
    """Check the trials table and give its key columns their contract types."""
    _check_columns(trials, TRIAL_COLUMNS, "trials")
    out = trials.reset_index(drop=True).copy()
    out["participant"] = out["participant"].astype(str)
    out["trial_index"] = out["trial_index"].astype(np.int64)
    return out


def normalize_traces(traces: pd.DataFrame) -> pd.DataFrame:
    """Check the traces table and give its key columns their contract types."""
    _check_columns(traces, TRACE_COLUMNS, "traces")
    out = traces.reset_index(drop=True)
    # Only convert when needed: this runs on whole sessions (millions of rows).
    if not pd.api.types.is_string_dtype(out["participant"]) or out["trial_index"].dtype != np.int64:
        out = out.assign(
            participant=out["participant"].astype(str),
            trial_index=out["trial_index"].astype(np.int64),
        )
    return out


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
    missing = [key for key in _keys(trials) if key not in slots]
    if missing:
        raise RecordingInputError(f"trials {missing[:5]} have no slot in the session numbering")

    # The data carry their own timelines; wall-clock log_time would be a fourth, useless one.
    rec.set_log_time_enabled(False)
    _log_session_meta(rec, trials, session_meta)
    _log_static_frames(rec, trials, traces)
    _log_trials_table(rec, trials, slots)

    columns = {c: traces[c].to_numpy() for c in TRACE_COLUMNS[2:]}
    groups = traces.groupby(["participant", "trial_index"], sort=False).indices
    last_number = max((slots[key].number for key in _keys(trials)), default=-1)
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


def make_blueprint(
    trials: pd.DataFrame, traces: pd.DataFrame, slots: SessionSlots | None = None
) -> rrb.Blueprint:
    """The experimenter's layout: traces on the left, phasors, particle and log on the right."""
    durations = [s.duration_s for s in (slots.by_trial.values() if slots else [])]
    window_s = 0.75 * (max(durations) if durations else 1.0)
    # On session_time the plots show about one trial around the cursor (and stay readable
    # with hundreds of trials); on trial_time they show everything (trials overlaid).
    around_cursor = [
        rrb.VisibleTimeRange(
            SESSION_TIME,
            start=rrb.TimeRangeBoundary.cursor_relative(seconds=-window_s),
            end=rrb.TimeRangeBoundary.cursor_relative(seconds=window_s),
        )
    ]

    def series(origin: str, name: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(origin=origin, name=name, time_ranges=around_cursor)

    u_max, v_max, w_max_um = _spatial_extents(trials, traces)

    def plane(origin: str, name: str, half: float) -> rrb.Spatial2DView:
        bounds = rrb.VisualBounds2D(x_range=(-half, half), y_range=(-half, half))
        return rrb.Spatial2DView(origin=origin, name=name, visual_bounds=bounds)

    traces_column = rrb.Vertical(
        series("/force", "Normal force F_N, f1, f2 [N]"),
        series("/velocity", "Velocities U_d, U_q and set-points [m/s]"),
        series("/voltage", "Voltages V_d, V_q [V]"),
        rrb.Horizontal(
            series("/lateral_force", "Lateral force [N]"),
            series("/friction", "Friction coefficient"),
        ),
        row_shares=[1.0, 1.3, 1.0, 0.8],
    )
    right_column = rrb.Vertical(
        rrb.Horizontal(
            plane("/dq/velocity", "Velocity (d,q) [m/s]", 1.15 * u_max),
            plane("/dq/voltage", "Voltage (d,q) [V]", 1.15 * v_max),
        ),
        plane("/particle", "Surface particle w_L, w_B [um]", 1.3 * w_max_um),
        rrb.Tabs(
            rrb.TextLogView(origin="/events", name="Events"),
            rrb.DataframeView(origin="/trials", name="Trials"),
            rrb.TextDocumentView(origin="/session", name="Session"),
        ),
        row_shares=[1.0, 1.0, 1.0],
    )
    return rrb.Blueprint(
        rrb.Horizontal(traces_column, right_column, column_shares=[3.0, 2.0]),
        rrb.TimePanel(timeline=SESSION_TIME, play_state="paused"),
        collapse_panels=False,
    )


def transient_starts(
    setpoints: np.ndarray, state: np.ndarray, event_rows: Sequence[int] = ()
) -> np.ndarray:
    """Sample indices where a transient starts: a set-point or state change, or an event.

    Args:
        setpoints: (n, k) set-points of one trial.
        state: (n,) click state of one trial.
        event_rows: further sample indices (events of the trials table).
    """
    changed = np.any(np.diff(setpoints, axis=0) != 0.0, axis=1) | (np.diff(state) != 0)
    starts = np.flatnonzero(changed) + 1
    n = len(state)
    extra = np.asarray([r for r in event_rows if 0 <= r < n], dtype=np.int64)
    return np.unique(np.concatenate([starts, extra]))


def window_mask(n: int, starts: np.ndarray, before: int, after: int) -> np.ndarray:
    """Boolean mask of the samples within ``[start - before, start + after]`` of any start."""
    # Difference array: +1 where a window opens, -1 after it closes; the cumulative sum is
    # the number of open windows (an O(n) union of possibly overlapping windows).
    edges = np.zeros(n + 1, dtype=np.int64)
    np.add.at(edges, np.clip(starts - before, 0, n), 1)
    np.add.at(edges, np.clip(starts + after + 1, 0, n), -1)
    return np.cumsum(edges[:n]) > 0


def decimate(n: int, in_window: np.ndarray, window_every: int, every: int) -> np.ndarray:
    """Indices kept: every ``window_every``-th sample in windows, every ``every``-th elsewhere.

    The last sample is always kept, so that a decimated trace ends where the trace ends.
    """
    k = np.arange(n)
    keep = (in_window & (k % window_every == 0)) | (k % every == 0)
    if n:
        keep[-1] = True
    return np.flatnonzero(keep)


def change_points(values: np.ndarray) -> np.ndarray:
    """Indices of the first sample, every change of any column, and the last sample.

    Drawn with step interpolation (hold until the next point) these reproduce a
    piecewise-constant signal sample for sample.
    """
    n = len(values)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    changed = np.flatnonzero(np.any(np.diff(values, axis=0) != 0.0, axis=1)) + 1
    return np.unique(np.concatenate([[0], changed, [n - 1]]))


def particle_paths_um(
    u_ld: np.ndarray,
    u_lq: np.ndarray,
    u_bd: np.ndarray,
    u_bq: np.ndarray,
    omega_rad_s: float,
    segments: int,
) -> np.ndarray:
    """Closed path of a surface particle over one carrier cycle, per instant, in um.

    Returns an (m, segments + 1, 2) array of (w_L, w_B) points for theta = 2 pi j / segments,
    j = 0..segments (the last point repeats the first to close the curve); see the module
    docstring for the formula (paper eq. 5, W = U / w).
    """
    theta = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    sin, cos = np.sin(theta), np.cos(theta)
    scale = 1e6 / omega_rad_s  # velocity amplitude (m/s) -> displacement (um)
    w_l = (np.outer(u_ld, sin) + np.outer(u_lq, cos)) * scale
    w_b = (np.outer(u_bd, sin) + np.outer(u_bq, cos)) * scale
    return np.stack([w_l, w_b], axis=-1)


def rotation_sense(
    u_ld: np.ndarray, u_lq: np.ndarray, u_bd: np.ndarray, u_bq: np.ndarray
) -> np.ndarray:
    """+1 counter-clockwise, -1 clockwise, 0 straight path, in the (w_L right, w_B up) plane.

    The signed area of the path is pi (U_Lq U_Bd - U_Ld U_Bq) / w^2. A path whose area is
    below 5 % of that of the circle of the same energy is called a straight segment.
    """
    cross = u_lq * u_bd - u_ld * u_bq
    energy = 0.5 * (u_ld**2 + u_lq**2 + u_bd**2 + u_bq**2)
    sense = np.sign(cross).astype(np.int64)
    sense[np.abs(cross) <= 0.05 * energy] = 0
    return sense


# --------------------------------------------------------------------------- internals


def _check_columns(frame: pd.DataFrame, required: Sequence[str], name: str) -> None:
    missing = [c for c in required if c not in frame.columns]
    if missing:
        raise RecordingInputError(
            f"'{name}' is missing columns {missing} required by docs/data-format.md "
            f"(got {list(frame.columns)})"
        )


def _keys(trials: pd.DataFrame) -> list[tuple[str, int]]:
    """(participant, trial_index) of every row of a normalized trials table."""
    return list(zip(trials["participant"].tolist(), trials["trial_index"].tolist(), strict=True))


def _truthy(value: Any) -> bool:
    """A trials.csv boolean (bool, numpy bool or "True"/"False" text); missing is False."""
    if isinstance(value, str):
        return value.strip().lower() in ("true", "1", "yes")
    return bool(value) if value is not None and not pd.isna(value) else False


def _float(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _first(frame: pd.DataFrame, column: str, default: str) -> str:
    if column in frame.columns and len(frame):
        return str(frame[column].iloc[0])
    return default


def _ns(seconds: np.ndarray | float) -> np.ndarray:
    """Seconds to integer nanoseconds, rounded (TimeColumn would truncate 0.3e-3 s)."""
    return np.round(np.asarray(seconds, dtype=np.float64) * 1e9).astype(np.int64)


def _times(t_s: np.ndarray, slot: TrialSlot, *, sequence: bool = False) -> list[rr.TimeColumn]:
    t_ns = _ns(t_s)
    columns = [
        rr.TimeColumn(TRIAL_TIME, duration=t_ns.astype("timedelta64[ns]")),
        rr.TimeColumn(SESSION_TIME, duration=(t_ns + _ns(slot.offset_s)).astype("timedelta64[ns]")),
    ]
    if sequence:
        columns.append(rr.TimeColumn(TRIAL_SEQUENCE, sequence=np.full(len(t_ns), slot.number)))
    return columns


@dataclass(frozen=True)
class _Styles:
    """Static per-entity styles, converted to Arrow once and logged for every trial."""

    force: rr.SeriesLines
    thresholds: rr.SeriesLines
    velocity: rr.SeriesLines
    setpoint: rr.SeriesLines
    voltage: rr.SeriesLines
    lateral: rr.SeriesLines
    friction: rr.SeriesLines
    dq_velocity: rr.Arrows2D
    dq_voltage: rr.Arrows2D


@cache
def _styles() -> _Styles:
    return _Styles(
        force=rr.SeriesLines(names="F_N", colors=[_FORCE_COLOR], widths=1.5),
        thresholds=rr.SeriesLines(names=["f1", "f2"], colors=[_F1_COLOR, _F2_COLOR], widths=1.0),
        velocity=rr.SeriesLines(
            names=["U_Bd", "U_Bq", "U_Ld", "U_Lq"], colors=_AXIS_COLORS, widths=1.5
        ),
        setpoint=rr.SeriesLines(
            names=["U_Bd*", "U_Bq*", "U_Ld*", "U_Lq*"],
            colors=_SETPOINT_COLORS,
            widths=1.0,
            # Set-points are logged at their change points only: hold, then jump.
            interpolation_mode="StepAfter",
        ),
        voltage=rr.SeriesLines(
            names=["V_Bd", "V_Bq", "V_Ld", "V_Lq"], colors=_AXIS_COLORS, widths=1.5
        ),
        lateral=rr.SeriesLines(names="F_lat", colors=[_LATERAL_COLOR], widths=1.5),
        friction=rr.SeriesLines(names="mu", colors=[_FRICTION_COLOR], widths=1.5),
        dq_velocity=rr.Arrows2D.from_fields(
            colors=[*_MODE_COLORS, _SETPOINT_COLORS[0], _SETPOINT_COLORS[2]],
            labels=["U_B", "U_L", "U_B*", "U_L*"],
            radii=[-2.0, -2.0, -1.0, -1.0],  # UI points: measured bold, set-point thin
        ),
        dq_voltage=rr.Arrows2D.from_fields(
            colors=_MODE_COLORS, labels=["V_B", "V_L"], radii=[-2.0, -2.0]
        ),
    )


def _series(
    rec: rr.RecordingStream,
    path: str,
    indexes: list[rr.TimeColumn],
    values: np.ndarray,
    style: rr.SeriesLines,
) -> None:
    rec.log(path, style, static=True)
    rec.send_columns(path, indexes=indexes, columns=rr.Scalars.columns(scalars=values))


def _log_session_meta(
    rec: rr.RecordingStream, trials: pd.DataFrame, session_meta: Mapping[str, Any]
) -> None:
    name = str(session_meta.get("session") or _first(trials, "session", "psychoclick session"))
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


def _log_static_frames(rec: rr.RecordingStream, trials: pd.DataFrame, traces: pd.DataFrame) -> None:
    """Y-up frames per participant, and (d,q) / (w_L, w_B) axes for orientation."""
    u_max, v_max, w_max_um = _spatial_extents(trials, traces)
    for participant in pd.unique(trials["participant"]):
        part = rr.escape_entity_path_part(str(participant))
        for root in ("dq/velocity", "dq/voltage", "particle"):
            rec.log(f"/{root}/{part}", _Y_UP, static=True)
    for root, half, names in (
        ("dq/velocity", u_max, ("d", "q")),
        ("dq/voltage", v_max, ("d", "q")),
        ("particle", w_max_um, ("w_L", "w_B")),
    ):
        h = 1.1 * half
        rec.log(f"/{root}/axes", _Y_UP, static=True)
        rec.log(
            f"/{root}/axes",
            rr.Arrows2D(
                origins=[[-h, 0.0], [0.0, -h]],
                vectors=[[2 * h, 0.0], [0.0, 2 * h]],
                colors=[_AXES_COLOR, _AXES_COLOR],
                radii=-0.5,  # negative radii are UI points: a hairline at any zoom
            ),
            static=True,
        )
        # Arrow labels sit mid-arrow (at the origin here): name the axes at their tips.
        rec.log(
            f"/{root}/axes/names",
            rr.Points2D(
                [[1.05 * h, 0.0], [0.0, 1.05 * h]],
                labels=list(names),
                colors=[_AXES_COLOR, _AXES_COLOR],
                radii=-1.0,
                show_labels=True,
            ),
            static=True,
        )


def _spatial_extents(trials: pd.DataFrame, traces: pd.DataFrame) -> tuple[float, float, float]:
    """Largest |U| (m/s), |V| (V) and displacement (um) of the traces, for the view bounds."""
    if traces.empty:
        return 1.0, 1.0, 1.0

    def largest(d: str, q: str) -> float:
        # An upper bound of max |(d, q)| from the two column maxima: enough for view bounds,
        # and it avoids a 3M-row hypot (this runs on whole sessions).
        return float(np.hypot(np.nanmax(np.abs(traces[d])), np.nanmax(np.abs(traces[q]))))

    u_b = largest("u_bd_m_s", "u_bq_m_s")
    u_l = largest("u_ld_m_s", "u_lq_m_s")
    u_max = float(max(u_b, u_l, largest(*SETPOINT_COLUMNS[:2]), largest(*SETPOINT_COLUMNS[2:])))
    v_max = float(max(largest("v_bd_v", "v_bq_v"), largest("v_ld_v", "v_lq_v")))
    freq = pd.to_numeric(trials.get("drive_frequency_hz", pd.Series(dtype=float)), errors="coerce")
    freq = freq[np.isfinite(freq) & (freq > 0)]
    omega = 2 * np.pi * (float(freq.min()) if len(freq) else 34200.0)
    w_max_um = float(max(u_b, u_l)) / omega * 1e6
    return u_max or 1.0, v_max or 1.0, w_max_um or 1.0


_INT_COLUMNS = {"trial_index", "block", "seed"}
_BOOL_COLUMNS = {"is_practice", "is_catch", "correct"}
_FLOAT_SUFFIXES = ("_n", "_s", "_m_s", "_hz", "_deg", "_pct", "_n_s", "_v")
_FLOAT_COLUMNS = {"stimulus_level", "p_yes", "friction_drop", "max_friction_drop"}


def _column_values(series: pd.Series) -> np.ndarray | list[str]:
    """A trials.csv column as a typed array for AnyValues.

    The type follows the column's *name* (docs/data-format.md), never the values found:
    rerun registers one type per AnyValues field for the whole process, so a column that
    is empty in one session (text) and numeric in the next must not change type."""
    name = str(series.name)
    if name in _BOOL_COLUMNS:
        return series.astype(str).str.lower().isin(("true", "1")).to_numpy(dtype=bool)
    if name in _INT_COLUMNS:
        return pd.to_numeric(series, errors="coerce").fillna(-1).to_numpy(dtype=np.int64)
    if name in _FLOAT_COLUMNS or name.endswith(_FLOAT_SUFFIXES):
        return pd.to_numeric(series, errors="coerce").to_numpy(dtype=np.float64, na_value=np.nan)
    return ["" if pd.isna(v) else str(v) for v in series]


def _log_trials_table(rec: rr.RecordingStream, trials: pd.DataFrame, slots: SessionSlots) -> None:
    """One ``/trials`` row per trial, at its start, on all three timelines."""
    keyed = [slots[key] for key in _keys(trials)]
    offsets = _ns([s.offset_s for s in keyed])
    indexes = [
        rr.TimeColumn(TRIAL_SEQUENCE, sequence=[s.number for s in keyed]),
        rr.TimeColumn(SESSION_TIME, duration=offsets.astype("timedelta64[ns]")),
        rr.TimeColumn(TRIAL_TIME, duration=np.zeros(len(keyed), dtype="timedelta64[ns]")),
    ]
    values = {str(c): _column_values(trials[c]) for c in trials.columns}
    values["trial_number"] = np.asarray([s.number for s in keyed], dtype=np.int64)
    rec.send_columns("/trials", indexes=indexes, columns=rr.AnyValues.columns(**values))


def _event_log(row: Mapping[str, Any], slot: TrialSlot) -> tuple[list[float], list[str], list[str]]:
    """(times, texts, levels) of one trial's events."""

    def num(name: str) -> float:
        return _float(row.get(name))

    def text(name: str) -> str:
        value = row.get(name)
        return (
            "" if value is None or (isinstance(value, float) and math.isnan(value)) else str(value)
        )

    tags = [
        t
        for t, on in (("practice", row.get("is_practice")), ("catch", row.get("is_catch")))
        if _truthy(on)
    ]
    head = f"{slot.participant} trial {slot.trial_index} (#{slot.number})"
    condition = text("condition")
    block = text("block")
    stimulus = ""
    if text("stimulus_parameter"):
        stimulus = f", {text('stimulus_parameter')}={num('stimulus_level'):g}"
    times = [0.0]
    texts = [
        f"{head} start: condition {condition or '?'}, block {block or '?'}"
        f"{' [' + ', '.join(tags) + ']' if tags else ''}; f1={num('f1_n'):.3g} N, "
        f"f2={num('f2_n'):.3g} N, U_B={num('u_b_m_s'):.3g} m/s, U_L={num('u_l_m_s'):.3g} m/s, "
        f"phase={num('ellipse_phase_deg'):.3g} deg, {num('drive_frequency_hz'):.6g} Hz{stimulus}"
    ]
    levels = ["INFO"]
    for column, label in (
        ("t_f1_s", "f1 reached"),
        ("t_f2_s", "f2 reached"),
        ("t_release_s", "release"),
    ):
        t = num(column)
        if math.isfinite(t):
            threshold = {"t_f1_s": "f1_n", "t_f2_s": "f2_n"}.get(column)
            suffix = f" ({num(threshold):.3g} N)" if threshold else ""
            times.append(t)
            texts.append(f"{head} {label}{suffix}")
            levels.append("INFO")
    end = max(slot.duration_s, max(times))
    response = text("response")
    if response:
        correct = row.get("correct")
        verdict = (
            ""
            if correct is None or pd.isna(correct)
            else (" (correct)" if _truthy(correct) else " (incorrect)")
        )
        p_yes = num("p_yes")
        model = f", model P(yes)={p_yes:.3f}" if math.isfinite(p_yes) else ""
        times.append(end)
        texts.append(f"{head} answer: {response}{verdict}{model}")
        levels.append("INFO")
    flags = text("flags")
    if flags:
        times.append(end)
        texts.append(f"{head} flags: {flags.replace(';', ', ')}")
        levels.append("WARN")
    return times, texts, levels


def _log_trial(
    rec: rr.RecordingStream,
    row: Mapping[str, Any],
    trace: Mapping[str, np.ndarray] | None,
    slot: TrialSlot,
    options: RecordingOptions,
    *,
    clear: bool,
) -> None:
    p, i = slot.participant, slot.trial_index
    times, texts, levels = _event_log(row, slot)
    if trace is None:
        times.append(0.0)
        texts.append(f"{p} trial {i} (#{slot.number}): no traces in traces.parquet")
        levels.append("WARN")
    order = np.argsort(np.asarray(times), kind="stable")
    rec.send_columns(
        entity_path("events", p, i),
        indexes=_times(np.asarray(times)[order], slot, sequence=True),
        columns=rr.TextLog.columns(
            text=[texts[k] for k in order], level=[levels[k] for k in order]
        ),
    )
    if trace is None:
        return

    t = trace["t_s"]
    n = len(t)
    period = float(np.median(np.diff(t))) if n > 1 else 1e-4
    samples = lambda seconds: max(int(round(seconds / period)), 0)  # noqa: E731

    setpoints = np.column_stack([trace[c] for c in SETPOINT_COLUMNS])
    event_rows = [
        int(np.searchsorted(t, value))
        for value in (_float(row.get(c)) for c in ("t_f1_s", "t_f2_s", "t_release_s"))
        if math.isfinite(value)
    ]
    starts = transient_starts(setpoints, trace["state"], event_rows)
    in_window = window_mask(
        n, starts, samples(options.transient_before_s), samples(options.transient_after_s)
    )
    dense = decimate(n, in_window, 1, max(samples(options.base_period_s), 1))
    sparse = decimate(
        n,
        in_window,
        max(samples(options.spatial_transient_period_s), 1),
        max(samples(options.spatial_period_s), 1),
    )
    styles = _styles()
    at_dense = _times(t[dense], slot)

    # --- time series
    _series(
        rec, entity_path("force", p, i, "measured"), at_dense, trace["force_n"][dense], styles.force
    )
    thresholds = np.asarray([[_float(row.get("f1_n")), _float(row.get("f2_n"))]] * 2)
    _series(
        rec,
        entity_path("force", p, i, "thresholds"),
        _times(np.asarray([t[0], t[-1]]), slot),
        thresholds,
        styles.thresholds,
    )
    velocity = np.column_stack([trace[c][dense] for c in VELOCITY_COLUMNS])
    _series(rec, entity_path("velocity", p, i, "measured"), at_dense, velocity, styles.velocity)
    steps = change_points(setpoints)
    _series(
        rec,
        entity_path("velocity", p, i, "setpoint"),
        _times(t[steps], slot),
        setpoints[steps],
        styles.setpoint,
    )
    voltage = np.column_stack([trace[c][dense] for c in VOLTAGE_COLUMNS])
    _series(rec, entity_path("voltage", p, i), at_dense, voltage, styles.voltage)
    _series(
        rec,
        entity_path("lateral_force", p, i),
        at_dense,
        trace["lateral_force_n"][dense],
        styles.lateral,
    )
    _series(
        rec,
        entity_path("friction", p, i),
        at_dense,
        trace["friction_coefficient"][dense],
        styles.friction,
    )

    # --- (d,q) phasors, paper Fig. 10: arrows from the origin per mode
    at_sparse = _times(t[sparse], slot)
    u_bd, u_bq, u_ld, u_lq = (trace[c][sparse] for c in VELOCITY_COLUMNS)
    r_bd, r_bq, r_ld, r_lq = (trace[c][sparse] for c in SETPOINT_COLUMNS)
    # (m, 4, 2): one batch of four arrows per instant.
    u_vectors = np.stack([u_bd, u_bq, u_ld, u_lq, r_bd, r_bq, r_ld, r_lq], axis=1).reshape(-1, 4, 2)
    path = entity_path("dq/velocity", p, i)
    rec.log(path, styles.dq_velocity, static=True)
    rec.send_columns(path, indexes=at_sparse, columns=rr.Arrows2D.columns(vectors=u_vectors))
    # (m, 2, 2): V_B, V_L
    v_vectors = np.stack([trace[c][sparse] for c in VOLTAGE_COLUMNS], axis=1).reshape(-1, 2, 2)
    path = entity_path("dq/voltage", p, i)
    rec.log(path, styles.dq_voltage, static=True)
    rec.send_columns(path, indexes=at_sparse, columns=rr.Arrows2D.columns(vectors=v_vectors))

    # --- surface particle: one carrier cycle per instant (module docstring)
    freq = _float(row.get("drive_frequency_hz"))
    if math.isfinite(freq) and freq > 0:
        omega = 2.0 * np.pi * freq
        strips = particle_paths_um(u_ld, u_lq, u_bd, u_bq, omega, options.ellipse_segments)
        sense = rotation_sense(u_ld, u_lq, u_bd, u_bq)
        # With the vibration off the "path" is measurement noise around the origin: grey,
        # and no sense label.
        amplitude = np.sqrt(u_ld**2 + u_lq**2 + u_bd**2 + u_bq**2)
        idle = amplitude < 0.05 * (amplitude.max() if len(amplitude) else 0.0)
        sense[idle] = 0
        colors = np.asarray([_SENSE_COLORS[s] for s in (-1, 0, 1)], dtype=np.uint8)[sense + 1]
        labels = ["" if off else _SENSE_LABELS[s] for s, off in zip(sense, idle, strict=True)]
        rec.send_columns(
            entity_path("particle", p, i, "path"),
            indexes=at_sparse,
            # A 3D ndarray takes rerun's numpy fast path (a list of strips would not).
            columns=rr.LineStrips2D.columns(
                strips=strips.astype(np.float32), colors=colors, labels=labels
            ),
        )
        # d/dtheta at theta = 0 is (U_Ld, U_Bd)/w: half of it is a visible direction arrow.
        scale = 1e6 / omega
        rec.send_columns(
            entity_path("particle", p, i, "start"),
            indexes=at_sparse,
            columns=rr.Arrows2D.columns(
                origins=np.column_stack([u_lq, u_bq]) * scale,
                vectors=0.5 * np.column_stack([u_ld, u_bd]) * scale,
                colors=colors,
            ),
        )
    else:
        rec.send_columns(
            entity_path("events", p, i),
            indexes=_times(np.asarray([0.0]), slot, sequence=True),
            columns=rr.TextLog.columns(
                text=[f"{p} trial {i}: no drive_frequency_hz, particle path not drawn"],
                level=["WARN"],
            ),
        )

    if clear:
        # Latest-at would keep showing this trial's last arrows and ellipse during the next
        # trials on session_time: clear them when the trial ends.
        end = np.asarray([slot.offset_s + slot.duration_s])
        for root in ("dq/velocity", "dq/voltage", "particle"):
            rec.send_columns(
                entity_path(root, p, i),
                indexes=[rr.TimeColumn(SESSION_TIME, duration=_ns(end).astype("timedelta64[ns]"))],
                columns=rr.Clear.columns(is_recursive=[True]),
            )
