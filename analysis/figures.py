"""Figures: the paper's Figure 13 (success rate per condition) and psychometric functions.

Drawn with matplotlib's object API on an Agg canvas, never pyplot: no global figure state, no
interactive backend, safe in a test run or a server. Files are deterministic for identical
data (fixed SVG hash salt, no dates in the metadata), so a rerun does not show as a change.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from analysis.labels import parameter_label
from analysis.psychometric import PsychometricFit

_RC = {
    "svg.hashsalt": "psychoclick-report",
    "font.size": 9,
    "axes.spines.top": False,
    "axes.spines.right": False,
}
_BOX_COLOUR = "#4c72b0"
_POINT_COLOUR = "#333333"


@dataclass(frozen=True, kw_only=True)
class FigureFiles:
    """One figure written as PNG (for Markdown and print) and SVG (for the HTML report)."""

    name: str
    png: Path
    svg: Path


def _save(figure: Figure, out_dir: Path, name: str) -> FigureFiles:
    FigureCanvasAgg(figure)
    png, svg = out_dir / f"{name}.png", out_dir / f"{name}.svg"
    with mpl.rc_context(_RC):
        figure.savefig(png, dpi=150, metadata={"Software": None})
        figure.savefig(svg, metadata={"Date": None})
    return FigureFiles(name=name, png=png, svg=svg)


def figure13_order(
    conditions: Sequence[str], reference_order: Sequence[str] | None
) -> tuple[str, ...]:
    """The conditions left to right: the reference table's order when the protocol gives one.

    A protocol that reproduces a study carries its ``reference`` table in the study's own
    order (the paper's Table 1 runs C2, C1, C0), so the figure reads against the published
    one; the data's other conditions follow in protocol order. Without a reference: protocol
    order.
    """
    present = list(conditions)
    first = [c for c in (reference_order or ()) if c in present]
    return tuple(first + [c for c in present if c not in first])


def draw_figure13(
    rates: pd.DataFrame,
    conditions: Sequence[str],
    *,
    rng: np.random.Generator,
    reference_medians_pct: Mapping[str, float] | None = None,
    reference_label: str = "reference median",
) -> Figure:
    """Box plot of participants' success rates per condition, each participant a point.

    As the paper's Figure 13: whiskers at the minimum and maximum, box over the interquartile
    range, bar at the median. Points are jittered sideways only, so their heights stay exact,
    and drawn above the box, unclipped, so that a participant at 100 % shows on the box's edge
    rather than under it. ``reference_medians_pct`` (condition -> %) are drawn as diamonds.
    """
    with mpl.rc_context(_RC):
        figure = Figure(figsize=(4.8, 3.6), layout="constrained")
        axes = figure.add_subplot()
        data = [
            100 * rates.loc[rates["condition"] == c, "success_rate"].to_numpy(float)
            for c in conditions
        ]
        axes.boxplot(
            data,
            tick_labels=list(conditions),
            whis=(0, 100),
            showfliers=False,
            widths=0.5,
            patch_artist=True,
            boxprops={"facecolor": "#dbe4f0", "edgecolor": _BOX_COLOUR, "zorder": 1},
            whiskerprops={"color": _BOX_COLOUR, "zorder": 1},
            capprops={"color": _BOX_COLOUR, "zorder": 1},
            medianprops={"color": "#c44e52", "linewidth": 2, "zorder": 2},
        )
        for position, values in enumerate(data, start=1):
            jitter = rng.uniform(-0.18, 0.18, size=values.size)
            axes.scatter(
                position + jitter,
                values,
                s=16,
                color=_POINT_COLOUR,
                edgecolors="white",
                linewidths=0.5,
                alpha=0.85,
                zorder=5,
                clip_on=False,
            )
        handles = [
            Line2D(
                [],
                [],
                color=_POINT_COLOUR,
                marker="o",
                markersize=4,
                linewidth=0,
                label="participant",
            ),
            Line2D([], [], color="#c44e52", linewidth=2, label="median"),
        ]
        medians = reference_medians_pct or {}
        positions = [i for i, c in enumerate(conditions, start=1) if c in medians]
        if positions:
            axes.scatter(
                positions,
                [medians[conditions[i - 1]] for i in positions],
                marker="D",
                s=42,
                facecolors="none",
                edgecolors="#dd8452",
                linewidths=1.6,
                zorder=6,
                clip_on=False,
            )
            handles.append(
                Line2D(
                    [],
                    [],
                    marker="D",
                    markersize=6,
                    markerfacecolor="none",
                    markeredgecolor="#dd8452",
                    markeredgewidth=1.6,
                    linewidth=0,
                    label=reference_label,
                )
            )
        # Below the axes: inside, it would cover the points of a low-scoring condition.
        figure.legend(
            handles=handles,
            loc="outside lower center",
            ncols=len(handles),
            frameon=False,
            fontsize=7,
        )
        axes.set_ylim(-5, 105)
        axes.set_xlabel("Condition")
        axes.set_ylabel("Success rate (%)")
        axes.set_title("Success rate per condition (one point per participant)")
    return figure


def figure13(
    rates: pd.DataFrame,
    conditions: Sequence[str],
    out_dir: Path,
    *,
    rng: np.random.Generator,
    reference_medians_pct: Mapping[str, float] | None = None,
    reference_label: str = "reference median",
) -> FigureFiles:
    """:func:`draw_figure13`, written as figure13.png and figure13.svg into ``out_dir``."""
    figure = draw_figure13(
        rates,
        conditions,
        rng=rng,
        reference_medians_pct=reference_medians_pct,
        reference_label=reference_label,
    )
    return _save(figure, out_dir, "figure13")


@dataclass(frozen=True, kw_only=True)
class PsychometricPanel:
    """The data and fits of one stimulus condition and parameter."""

    condition: str
    parameter: str
    levels: np.ndarray  # distinct levels, pooled over participants
    proportion_yes: np.ndarray
    n_trials: np.ndarray
    pooled: PsychometricFit | None
    participants: Sequence[PsychometricFit]


def psychometric_figure(panels: Sequence[PsychometricPanel], out_dir: Path) -> FigureFiles:
    """One panel per condition: pooled data (area ~ trials), participant fits, pooled fit.

    The x axis is labelled from :mod:`analysis.labels` ("U_B (m/s)"), in level units whatever
    the fit's scale; a log-scale fit is drawn over positive levels only.
    """
    with mpl.rc_context(_RC):
        figure = Figure(figsize=(4.8 * len(panels), 3.6), layout="constrained")
        for index, panel in enumerate(panels):
            axes = figure.add_subplot(1, len(panels), index + 1)
            label = parameter_label(panel.parameter)
            span = panel.levels.max() - panel.levels.min()
            grid = np.linspace(
                panel.levels.min() - 0.05 * span, panel.levels.max() + 0.05 * span, 200
            )
            fits = [*panel.participants, *([panel.pooled] if panel.pooled is not None else [])]
            if any(fit.scale_axis == "log" for fit in fits):
                grid = grid[grid > 0]
            # Dashed: a participant whose data do not determine the slope or threshold, so the
            # drawn curve is one of many that fit as well (PsychometricFit.not_identified).
            labelled = False
            for fit in panel.participants:
                dashed = bool(fit.not_identified)
                axes.plot(
                    grid,
                    fit.predict(grid),
                    color="#999999",
                    linewidth=0.8,
                    alpha=0.6,
                    linestyle="--" if dashed else "-",
                    label="participant fit, not identified" if dashed and not labelled else None,
                )
                labelled |= dashed
            sizes = 120 * panel.n_trials / panel.n_trials.max()
            axes.scatter(panel.levels, panel.proportion_yes, s=sizes, color=_BOX_COLOUR, zorder=3)
            if panel.pooled is not None:
                fit = panel.pooled
                name = "pooled fit"
                if fit.not_identified:
                    name += f" ({' and '.join(fit.not_identified)} not identified)"
                axes.plot(grid, fit.predict(grid), color="#c44e52", linewidth=2, label=name)
                midpoint = float(fit.predict(fit.threshold)[0])
                low, high = fit.threshold_ci
                if np.isfinite(low) and np.isfinite(high):
                    axes.errorbar(
                        fit.threshold,
                        midpoint,
                        # A percentile interval need not contain the estimate: clip at 0.
                        xerr=[[max(fit.threshold - low, 0.0)], [max(high - fit.threshold, 0.0)]],
                        fmt="o",
                        color="#c44e52",
                        capsize=3,
                        label="threshold, 95 % CI",
                    )
                axes.legend(loc="lower right", frameon=False)
            axes.set_ylim(-0.03, 1.03)
            axes.set_xlabel(label.axis_label)
            axes.set_ylabel("P(yes)")
            axes.set_title(f"{panel.condition}: P(yes) vs {label.symbol}")
        return _save(figure, out_dir, "psychometric")
