"""How the recording looks: the experimenter's blueprint, the per-entity styles and colours,
and the static frames and axes of the 2D views.

Rerun's 2D views point y down; the (d,q) planes and the particle plane carry a
``Transform3D(scale=[1, -1, 1])`` on ``/{root}/{P}`` so that q and w_B point up while the
stored values stay the data-format values.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
import pandas as pd
import rerun as rr
import rerun.blueprint as rrb

from psychoclick.session.format import SETPOINT_COLUMNS, VELOCITY_COLUMNS, VOLTAGE_COLUMNS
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

#: the roots of the 2D views, each drawn in the Y_UP frame
PLANE_ROOTS: tuple[str, ...] = ("dq/velocity", "dq/voltage", "particle")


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

    u_max, v_max, w_max_um = spatial_extents(trials, traces)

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


def log_static_frames(rec: rr.RecordingStream, trials: pd.DataFrame, traces: pd.DataFrame) -> None:
    """Y-up frames per participant, and (d,q) / (w_L, w_B) axes for orientation."""
    u_max, v_max, w_max_um = spatial_extents(trials, traces)
    for participant in pd.unique(trials["participant"]):
        part = rr.escape_entity_path_part(str(participant))
        for root in PLANE_ROOTS:
            rec.log(f"/{root}/{part}", Y_UP, static=True)
    for root, half, names in (
        ("dq/velocity", u_max, ("d", "q")),
        ("dq/voltage", v_max, ("d", "q")),
        ("particle", w_max_um, ("w_L", "w_B")),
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


def spatial_extents(trials: pd.DataFrame, traces: pd.DataFrame) -> tuple[float, float, float]:
    """Largest |U| (m/s), |V| (V) and displacement (um) of the traces, for the view bounds."""
    if traces.empty:
        return 1.0, 1.0, 1.0

    def largest(d: str, q: str) -> float:
        # An upper bound of max |(d, q)| from the two column maxima: enough for view bounds,
        # and it avoids a 3M-row hypot (this runs on whole sessions).
        return float(np.hypot(np.nanmax(np.abs(traces[d])), np.nanmax(np.abs(traces[q]))))

    # Every 4-vector is (Bd, Bq, Ld, Lq): [:2] is the bending mode, [2:] the longitudinal.
    u_b = largest(*VELOCITY_COLUMNS[:2])
    u_l = largest(*VELOCITY_COLUMNS[2:])
    u_max = float(max(u_b, u_l, largest(*SETPOINT_COLUMNS[:2]), largest(*SETPOINT_COLUMNS[2:])))
    v_max = float(max(largest(*VOLTAGE_COLUMNS[:2]), largest(*VOLTAGE_COLUMNS[2:])))
    freq = pd.to_numeric(trials.get("drive_frequency_hz", pd.Series(dtype=float)), errors="coerce")
    freq = freq[np.isfinite(freq) & (freq > 0)]
    # Without a drive frequency, the paper's 34.2 kHz: the bounds only need a scale.
    omega = 2 * np.pi * (float(freq.min()) if len(freq) else 34200.0)
    w_max_um = float(max(u_b, u_l)) / omega * 1e6
    return u_max or 1.0, v_max or 1.0, w_max_um or 1.0
