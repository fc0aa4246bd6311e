"""How the recording looks: the experimenter's blueprint, the per-entity styles and colours,
the static frames and axes of the 2D views, and their bounds.

Rerun's 2D views point y down; the data entities of the (d,q) planes and of the particle
plane (`FRAMES`) carry a ``Transform3D(scale=[1, -1, 1])`` so that q and w_B point up while
the stored values stay the data-format values. The bounds of the views come from the
traces' largest values, gathered trial by trial (`BoundsTracker`): a recording written as
the session runs sends its blueprint and axes once its last trial is logged.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache

import numpy as np
import pandas as pd
import rerun as rr
import rerun.blueprint as rrb

from psychoclick.record.format import SETPOINT_COLUMNS, VELOCITY_COLUMNS, VOLTAGE_COLUMNS
from psychoclick.viewer.slots import SESSION_TIME, SessionSlots

# Colours (RGB) chosen to read on both the dark and the light viewer theme.
_AXIS_COLORS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40)]  # Bd Bq Ld Lq
_SETPOINT_COLORS = [(128, 177, 212), (255, 187, 120), (152, 223, 138), (255, 152, 150)]
_FORCE_COLOR = (102, 194, 165)
_F1_COLOR = (252, 141, 98)
_F2_COLOR = (231, 41, 138)
_LATERAL_COLOR = (141, 160, 203)
_FRICTION_COLOR = (166, 216, 84)
_MODE_COLORS = [(31, 119, 180), (44, 160, 44)]  # bending, longitudinal
_AXES_COLOR = (120, 120, 120)

SENSE_COLORS = {1: (0, 170, 170), -1: (220, 60, 160), 0: (150, 150, 150)}
"""Colour of a particle path by its sense (`psychoclick.viewer.particles.rotation_sense`)."""
SENSE_LABELS = {1: "ccw", -1: "cw", 0: "line"}

# Rerun's 2D views are image-like (y down); this frame makes q and w_B point up.
Y_UP = rr.Transform3D(scale=[1.0, -1.0, 1.0])

#: the roots of the 2D views
PLANE_ROOTS: tuple[str, ...] = ("dq/velocity", "dq/voltage", "particle")
#: the entities drawn in the Y_UP frame: each plane's data (and, below them, its axes)
FRAMES: tuple[str, ...] = ("/dq/velocity/phasors", "/dq/voltage/phasors", "/particle/cycle")


@dataclass(frozen=True)
class Styles:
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
def styles() -> Styles:
    """The styles (built on first use: rerun converts them to Arrow once)."""
    return Styles(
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


@dataclass(frozen=True, kw_only=True)
class ViewBounds:
    """Half-widths of the 2D views and the time window of the time-series views.

    Attributes:
        u_max_m_s: largest |U| (velocity and set-point, either mode), m/s.
        v_max_v: largest |V|, V.
        w_max_um: largest surface-particle displacement, um.
        window_s: the time-series views show this much either side of the cursor, s.
    """

    u_max_m_s: float = 1.0
    v_max_v: float = 1.0
    w_max_um: float = 1.0
    window_s: float = 0.75


class BoundsTracker:
    """The `ViewBounds` of a session, fed one trial at a time (O(1) memory).

    |(d, q)| is bounded by hypot(max |d|, max |q|) of the two columns: enough for view
    bounds, and the maxima of a session are the maxima of its trials' maxima."""

    _COLUMNS = (*VELOCITY_COLUMNS, *SETPOINT_COLUMNS, *VOLTAGE_COLUMNS)

    def __init__(self) -> None:
        self._max = dict.fromkeys(self._COLUMNS, 0.0)
        self._traces = 0
        self._frequency_hz = math.inf
        self._duration_s = 0.0

    def add(
        self, trace: Mapping[str, np.ndarray] | None, drive_frequency_hz: float, duration_s: float
    ) -> None:
        """One trial: its trace columns (None without a trace), its drive frequency (NaN if
        unknown) and its slot's duration."""
        self._duration_s = max(self._duration_s, duration_s)
        if math.isfinite(drive_frequency_hz) and drive_frequency_hz > 0:
            self._frequency_hz = min(self._frequency_hz, drive_frequency_hz)
        if trace is None or len(trace["t_s"]) == 0:
            return
        self._traces += 1
        for c in self._COLUMNS:
            largest = float(np.abs(trace[c]).max())
            if not math.isfinite(largest):  # a NaN sample: the largest of the others
                finite = np.abs(trace[c])[np.isfinite(trace[c])]
                largest = float(finite.max()) if finite.size else 0.0
            self._max[c] = max(self._max[c], largest)

    def bounds(self) -> ViewBounds:
        window_s = 0.75 * (self._duration_s if self._duration_s > 0 else 1.0)
        if not self._traces:
            return ViewBounds(window_s=window_s)
        m = self._max

        def largest(d: str, q: str) -> float:
            return float(np.hypot(m[d], m[q]))

        # Every 4-vector is (Bd, Bq, Ld, Lq): [:2] is the bending mode, [2:] the longitudinal.
        u_b = largest(*VELOCITY_COLUMNS[:2])
        u_l = largest(*VELOCITY_COLUMNS[2:])
        u_max = max(u_b, u_l, largest(*SETPOINT_COLUMNS[:2]), largest(*SETPOINT_COLUMNS[2:]))
        v_max = max(largest(*VOLTAGE_COLUMNS[:2]), largest(*VOLTAGE_COLUMNS[2:]))
        # Without a drive frequency, the paper's 34.2 kHz: the bounds only need a scale.
        frequency = self._frequency_hz if math.isfinite(self._frequency_hz) else 34200.0
        w_max_um = max(u_b, u_l) / (2 * np.pi * frequency) * 1e6
        return ViewBounds(u_max_m_s=u_max or 1.0, v_max_v=v_max or 1.0,
                          w_max_um=w_max_um or 1.0, window_s=window_s)


def view_bounds(
    trials: pd.DataFrame, traces: pd.DataFrame, slots: SessionSlots | None = None
) -> ViewBounds:
    """The `ViewBounds` of whole tables (a replay): the traces' maxima, the trials' lowest
    drive frequency and the longest slot of ``slots`` (the whole session's)."""
    tracker = BoundsTracker()
    if not traces.empty:
        tracker.add({c: traces[c].to_numpy() for c in ("t_s", *BoundsTracker._COLUMNS)},
                    math.nan, 0.0)
    freq = pd.to_numeric(trials.get("drive_frequency_hz", pd.Series(dtype=float)), errors="coerce")
    for f in freq[np.isfinite(freq) & (freq > 0)].unique():
        tracker.add(None, float(f), 0.0)
    for s in (slots.by_trial.values() if slots else []):
        tracker.add(None, math.nan, s.duration_s)
    return tracker.bounds()


def make_blueprint(bounds: ViewBounds) -> rrb.Blueprint:
    """The experimenter's layout: traces on the left, phasors, particle and log on the right."""
    # On session_time the plots show about one trial around the cursor (and stay readable
    # with hundreds of trials).
    around_cursor = [
        rrb.VisibleTimeRange(
            SESSION_TIME,
            start=rrb.TimeRangeBoundary.cursor_relative(seconds=-bounds.window_s),
            end=rrb.TimeRangeBoundary.cursor_relative(seconds=bounds.window_s),
        )
    ]

    def series(origin: str, name: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(origin=origin, name=name, time_ranges=around_cursor)

    def plane(origin: str, name: str, half: float) -> rrb.Spatial2DView:
        view = rrb.VisualBounds2D(x_range=(-half, half), y_range=(-half, half))
        return rrb.Spatial2DView(origin=origin, name=name, visual_bounds=view)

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
            plane("/dq/velocity", "Velocity (d,q) [m/s]", 1.15 * bounds.u_max_m_s),
            plane("/dq/voltage", "Voltage (d,q) [V]", 1.15 * bounds.v_max_v),
        ),
        plane("/particle", "Surface particle w_L, w_B [um]", 1.3 * bounds.w_max_um),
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


def log_frames(rec: rr.RecordingStream) -> None:
    """The y-up frame of each plane's data entity (static)."""
    for path in FRAMES:
        rec.log(path, Y_UP, static=True)


def log_axes(rec: rr.RecordingStream, bounds: ViewBounds) -> None:
    """(d,q) and (w_L, w_B) axes of the three planes, sized by ``bounds`` (static)."""
    for root, half, names in (
        ("dq/velocity", bounds.u_max_m_s, ("d", "q")),
        ("dq/voltage", bounds.v_max_v, ("d", "q")),
        ("particle", bounds.w_max_um, ("w_L", "w_B")),
    ):
        h = 1.1 * half
        rec.log(f"/{root}/axes", Y_UP, static=True)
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
