"""The track of each adaptive procedure: level against trial, one panel per participant.

Drawn from the procedure's entry of ``stats.json`` (:func:`analysis.adaptive.analyse_adaptive`),
so the figure shows exactly the numbers the report prints. Filled markers are 'yes', open ones
'no'; a staircase's reversals are ringed, and the estimate is a dashed line with its interval
shaded. Matplotlib's object API on an Agg canvas, as :mod:`analysis.figures`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from analysis.figures import _RC, FigureFiles, _save

_COLUMNS = 5
_LINE = "#4c72b0"
_REVERSAL = "#c44e52"


def draw_tracks(procedure: Mapping[str, Any]) -> Figure:
    """The figure of one procedure entry (not saved: tests read its structure)."""
    tracks = procedure["tracks"]
    n = max(len(tracks), 1)
    columns = min(_COLUMNS, n)
    rows = math.ceil(n / columns)
    with mpl.rc_context(_RC):
        figure = Figure(figsize=(2.3 * columns + 0.6, 2.0 * rows + 0.7), layout="constrained")
        grid = figure.subplots(rows, columns, sharex=True, sharey=True, squeeze=False)
        for axes in grid.flat[len(tracks) :]:
            axes.set_visible(False)
        for axes, track in zip(grid.flat, tracks, strict=False):
            levels = np.asarray(track["levels"], dtype=float)
            yes = np.asarray(track["responses"], dtype=bool)
            trial = np.arange(1, levels.size + 1)
            axes.plot(trial, levels, color=_LINE, linewidth=0.8, zorder=2)
            axes.scatter(trial[yes], levels[yes], s=12, color=_LINE, zorder=3, label="yes")
            axes.scatter(
                trial[~yes],
                levels[~yes],
                s=12,
                facecolors="white",
                edgecolors=_LINE,
                linewidths=0.8,
                zorder=3,
                label="no",
            )
            reversals = np.asarray(track.get("reversal_indices", []), dtype=int)
            if reversals.size:
                axes.scatter(
                    trial[reversals],
                    levels[reversals],
                    s=55,
                    facecolors="none",
                    edgecolors=_REVERSAL,
                    linewidths=1.0,
                    zorder=4,
                    label="reversal",
                )
            threshold = track["threshold"]
            if threshold is not None and math.isfinite(threshold):
                axes.axhline(
                    threshold,
                    color=_REVERSAL,
                    linestyle="--",
                    linewidth=1.0,
                    zorder=1,
                    label="estimate",
                )
                low, high = track["ci_low"], track["ci_high"]
                if low is not None and high is not None and math.isfinite(low + high):
                    axes.axhspan(low, high, color=_REVERSAL, alpha=0.12, linewidth=0, zorder=0)
            axes.set_title(f"{track['participant']}", fontsize=8)
        for axes in grid[-1, :]:
            axes.set_xlabel(f"{procedure['name']} trial")
        for axes in grid[:, 0]:
            axes.set_ylabel(procedure.get("parameter_label") or procedure["parameter"])
        if procedure.get("scale") == "log10":
            # The procedure steps in log10 units: a log axis shows its steps evenly.
            for axes in grid.flat:
                axes.set_yscale("log")
        # Proxies: a participant's panel need not show every kind (no reversal yet).
        handles = [
            Line2D([], [], color=_LINE, marker="o", markersize=4, linewidth=0.8, label="yes"),
            Line2D(
                [],
                [],
                color=_LINE,
                marker="o",
                markersize=4,
                markerfacecolor="white",
                linewidth=0.8,
                label="no",
            ),
        ]
        if procedure["method"] == "staircase":
            handles.append(
                Line2D(
                    [],
                    [],
                    color=_REVERSAL,
                    marker="o",
                    markersize=7,
                    markerfacecolor="none",
                    linewidth=0,
                    label="reversal",
                )
            )
        handles.append(
            Line2D(
                [], [], color=_REVERSAL, linestyle="--", linewidth=1.0, label="estimate, 95 % CI"
            )
        )
        figure.legend(
            handles=handles,
            loc="outside lower center",
            ncols=len(handles),
            frameon=False,
            fontsize=8,
        )
        figure.suptitle(f"{_title(procedure)}: level per trial", fontsize=9)
    return figure


def _title(procedure: Mapping[str, Any]) -> str:
    name, method = procedure["name"], procedure["method"]
    return name if name == method else f"{name} ({method})"


def track_figure(procedure: Mapping[str, Any], out_dir: Path) -> FigureFiles:
    return _save(draw_tracks(procedure), out_dir, procedure["figure"])
