"""Power analysis before recruiting anyone: how many participants a study needs, and which
stimulus (f2 - f1, U_B, repetitions...) makes its effect detectable (issue 16).

A *grid* is the cartesian product of protocol fields and values
(``stimulus.f2_n=0.5,0.7,1.0``); every grid point is the protocol with those overrides,
resolved and checked like a ``--set``. Each grid point is replicated R times with the
participant model, replication r from ``replicate_seed(seed, r)`` for every grid point
(common random numbers: the grid values are compared on the same simulated people and
presses). A replication simulates the largest participant count; the study with N
participants is its first N (participant i is drawn from its position in the list,
:mod:`psychoclick.experiment.study`), so the power curve over N is nested, as a real study
recruiting more people would be.

Fixed designs (the paper's, constant stimuli). Per replication and N, every pair of
stimulus conditions gets the report's tests: the primary one, the GLMM's likelihood-ratio
test (:func:`analysis.mixed_model.condition_tests`: the random structure chosen as the
report chooses it, then the pair's test, Holm over the pairs), the Wilcoxon signed-rank test
on the participants' success rates (:func:`analysis.stats.signed_rank_test`) and, for a
balanced design, the per-presentation exact McNemar test (descriptive in the report; its
power is written for comparison), each Holm-corrected over the pairs of stimulus
conditions the report compares. The power of a comparison is the fraction of replications
whose Holm-adjusted p-value is below alpha, i.e. the chance that the report of a real study
will call the difference significant; its Clopper-Pearson interval says how precise R
replications make it. The effect size is the report's matched-pairs rank-biserial r (and
the mean difference of success rates, in points).

Adaptive designs. The threshold's precision against N: per procedure, the half-width of the
95 % t interval of the participants' mean threshold estimate
(:func:`analysis.stats.mean_t_interval`), relative to that mean, across replications.

Everything that simulates runs in chunks on an executor (:mod:`psychoclick.simulate.executors`),
so the tables are bit-identical on every executor.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from psychoclick.errors import ParameterError, require
from psychoclick.experiment.study import Study
from psychoclick.outputs import make_out_dir, output_files
from psychoclick.simulate.pair_tests import (
    CONFIDENCE,
    clopper_pearson,
    concat,
    is_balanced,
    pair_tests,
    report_pairs,
)
from psychoclick.simulate.pool import map_chunks, resolve
from psychoclick.simulate.power_grid import grid_label
from psychoclick.simulate.replicate import with_participants
from psychoclick.simulate.summary import quantiles

#: what a fixed design's analysis writes, and an adaptive design's
POWER_FILES = ("power.csv", "power.png", "power.svg", "summary.json")
PRECISION_FILES = ("precision.csv", "precision.png", "precision.svg", "summary.json")
#: replications per chunk at most: a chunk of the largest study stays a few seconds
MAX_CHUNK = 25
#: the primary test's name in power.csv
GLMM_TEST = "GLMM likelihood ratio"


# --- settings ---------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class PowerSettings:
    """``participants``: the counts N (sorted, each >= 2); ``replicates``: R per grid
    point; ``alpha``: the significance level of the Holm-adjusted p-values;
    ``target_power``: the power the summary asks the smallest N for; ``target_precision``:
    for adaptive designs, the 95 % interval's half-width relative to the threshold."""

    participants: tuple[int, ...]
    replicates: int
    seed: int
    alpha: float = 0.05
    target_power: float = 0.8
    target_precision: float = 0.1

    def __post_init__(self) -> None:
        n = self.participants
        require(len(n) >= 1 and all(k >= 2 for k in n) and list(n) == sorted(set(n)),
                f"'participants' must be increasing counts >= 2 (got participants={list(n)})")
        require(self.replicates >= 1, f"'replicates' must be >= 1 (got {self.replicates})")
        require(0 < self.alpha < 1, f"'alpha' must be in (0, 1) (got alpha={self.alpha})")
        require(0 < self.target_power < 1,
                f"'target_power' must be in (0, 1) (got target_power={self.target_power})")
        require(self.target_precision > 0,
                f"'target_precision' must be > 0 (got {self.target_precision})")

    @property
    def max_participants(self) -> int:
        return self.participants[-1]


def chunk_bounds(replicates: int, parallelism: int) -> list[tuple[int, int]]:
    """(start, count) of the chunks of one grid point: about four per worker, at most
    :data:`MAX_CHUNK` replications each (the table does not depend on it)."""
    size = min(max(math.ceil(replicates / (4 * max(parallelism, 1))), 1), MAX_CHUNK)
    return [(r, min(size, replicates - r)) for r in range(0, replicates, size)]


@dataclass(frozen=True, kw_only=True)
class PowerResult:
    """``table``: the rows of power.csv (or precision.csv); ``summary``: summary.json;
    ``kind``: "power" (fixed designs) or "precision" (adaptive)."""

    table: pd.DataFrame
    summary: dict
    kind: str

    @property
    def files(self) -> tuple[str, ...]:
        return POWER_FILES if self.kind == "power" else PRECISION_FILES

    def write(self, out: str | Path) -> list[Path]:
        """The table (CSV), its figure (PNG and SVG) and the summary (JSON) in ``out``;
        every path checked to lie in ``out`` before the first is written."""
        csv, png, svg, js = output_files(out, *self.files)
        make_out_dir(out)
        self.table.to_csv(csv, index=False)
        fig = figure(self)
        try:
            fig.savefig(png, dpi=110)
            fig.savefig(svg)
        finally:
            import matplotlib.pyplot as plt

            plt.close(fig)
        js.write_text(json.dumps(self.summary, indent=2) + "\n")
        return [csv, png, svg, js]


def power(grid: Sequence[tuple[Mapping[str, object], Study]], settings: PowerSettings, *,
          executor=None, progress: Callable[[int], None] | None = None) -> PowerResult:
    """The power analysis of a grid of studies (:func:`load_grid`) on ``executor`` (a spec
    or an open executor; default in this process). ``progress(n)`` as replications
    complete (``replicates`` per grid point)."""
    require(len(grid) >= 1, "the grid must have at least one point")
    if grid[0][1].adaptive is not None:
        return _precision(grid, settings, executor=executor, progress=progress)
    executor = resolve(executor, None)
    n_max = settings.max_participants
    studies, balanced, compared = [], [], []
    for point, study in grid:
        family, pairs = report_pairs(study)
        if not pairs:
            raise ParameterError(f"{study.name} ({grid_label(point)}): power compares pairs "
                                 f"of non-catch conditions, and the study has fewer than two "
                                 f"(conditions: {list(study.conditions)})")
        studies.append(with_participants(study, n_max))
        balanced.append(is_balanced(study))
        compared.append(pairs)
    bounds = chunk_bounds(settings.replicates, executor.parallelism)
    chunks = [(st, settings.seed, r, n, settings.participants, bal)
              for st, bal in zip(studies, balanced, strict=True) for r, n in bounds]
    parts = map_chunks(pair_tests, chunks, executor=executor,
                       sizes=[n for _ in studies for _, n in bounds], progress=progress)
    axes = list(grid[0][0])
    rows = []
    for g, ((point, _), bal, pairs) in enumerate(zip(grid, balanced, compared, strict=True)):
        tests = concat(parts[g * len(bounds):(g + 1) * len(bounds)])
        p_holm, p_raw = tests.glmm_p_holm, tests.glmm_p
        for j, n in enumerate(settings.participants):
            for q, (a, b) in enumerate(pairs):
                hits = int(np.sum(p_holm[:, j, q] < settings.alpha))
                low, high = clopper_pearson(hits, settings.replicates)
                wilcoxon = int(np.sum(tests.wilcoxon_p_holm[:, j, q] < settings.alpha))
                w_low, w_high = clopper_pearson(wilcoxon, settings.replicates)
                effect = tests.rank_biserial[:, j, q]
                diff = tests.mean_difference_pct[:, j, q]
                rows.append({
                    "grid": grid_label(point), **point, "participants": n,
                    "condition_a": a, "condition_b": b, "test": GLMM_TEST,
                    "alpha": settings.alpha, "replicates": settings.replicates,
                    "significant": hits, "power": hits / settings.replicates,
                    "power_ci_low": low, "power_ci_high": high,
                    "power_unadjusted": float(np.mean(p_raw[:, j, q] < settings.alpha)),
                    "glmm_slopes_share": float(np.mean(tests.glmm_slopes[:, j])),
                    "power_wilcoxon": wilcoxon / settings.replicates,
                    "power_wilcoxon_ci_low": w_low, "power_wilcoxon_ci_high": w_high,
                    "power_mcnemar": (float(np.mean(tests.mcnemar_p_holm[:, j, q]
                                                    < settings.alpha)) if bal else np.nan),
                    "p_holm_q50": float(np.median(p_holm[:, j, q])),
                    "rank_biserial_mean": float(effect.mean()),
                    **quantiles(effect, prefix="rank_biserial_"),
                    "mean_difference_pct_mean": float(diff.mean()),
                    **quantiles(diff, prefix="mean_difference_pct_"),
                })
    table = pd.DataFrame(rows)
    results = []
    for (label, a, b), g in table.groupby(["grid", "condition_a", "condition_b"], sort=False):
        reached = g[g["power"] >= settings.target_power]
        confident = g[g["power_ci_low"] >= settings.target_power]
        first = reached.iloc[0] if len(reached) else None
        by_wilcoxon = g[g["power_wilcoxon"] >= settings.target_power]
        smallest = settings.participants[0]
        results.append({
            "grid": label, **{k: _plain(g[k].iloc[0]) for k in axes},
            "condition_a": a, "condition_b": b, "test": g["test"].iloc[0],
            # the smallest N tried already reaching the target says only N <= it
            "smallest_n": None if first is None else int(first["participants"]),
            "smallest_n_at_most": first is not None and int(first["participants"]) == smallest,
            "smallest_n_wilcoxon": (int(by_wilcoxon.iloc[0]["participants"])
                                    if len(by_wilcoxon) else None),
            "smallest_n_wilcoxon_at_most": (len(by_wilcoxon) > 0 and int(
                by_wilcoxon.iloc[0]["participants"]) == smallest),
            "power_at_smallest_n": None if first is None else float(first["power"]),
            "power_ci_at_smallest_n": (None if first is None else
                                       [float(first["power_ci_low"]),
                                        float(first["power_ci_high"])]),
            "smallest_n_ci_low_reaching_target": (int(confident.iloc[0]["participants"])
                                                  if len(confident) else None),
            "power_at_largest_n": float(g["power"].iloc[-1]),
        })
    summary = {
        "study": grid[0][1].name, "design": "fixed", "replicates": settings.replicates,
        "seed": settings.seed, "participants": list(settings.participants),
        "alpha": settings.alpha, "target_power": settings.target_power,
        "grid": {k: [_plain(v) for v in dict.fromkeys(p[k] for p, _ in grid)] for k in axes},
        "method": ("power: fraction of replications whose Holm-adjusted p of the report's "
                   "primary test (the GLMM's likelihood-ratio test of the pair, random "
                   "condition effects kept where the report keeps them; Holm over the pairs "
                   "of stimulus conditions) is below alpha; power_wilcoxon: the same for the "
                   "Wilcoxon signed-rank test on success rates; Clopper-Pearson 95 % "
                   "intervals; the N-participant study is the first N of each replication"),
        "results": results,
    }
    return PowerResult(table=table, summary=summary, kind="power")


def _plain(v):
    return v.item() if isinstance(v, np.generic) else v


# --- adaptive designs: the threshold's precision ----------------------------------------


def _precision(grid, settings: PowerSettings, *, executor, progress) -> PowerResult:
    from analysis.stats import mean_t_interval
    from psychoclick.simulate.adaptive_replicate import predict

    axes = list(grid[0][0])
    rows = []
    for point, study in grid:
        pred = predict(study, settings.replicates, settings.seed,
                       participants_per_replicate=settings.max_participants,
                       executor=executor, progress=progress)
        t = pred.table
        ids = sorted(t["participant"].unique())  # P01, P02, ...: positions in the list
        for n in settings.participants:
            first = t[t["participant"].isin(ids[:n])]
            for name, g in first.groupby("procedure", sort=True):
                means, halves, relative, errors, missing = [], [], [], [], 0
                for _, rep in g.groupby("replicate", sort=True):
                    est = pd.to_numeric(rep["estimate"], errors="coerce").to_numpy(float)
                    true = pd.to_numeric(rep["true_threshold"], errors="coerce").to_numpy(float)
                    missing += int(np.isnan(est).sum())
                    m = mean_t_interval(est, CONFIDENCE)
                    half = (m.high - m.low) / 2
                    means.append(m.mean)
                    halves.append(half)
                    relative.append(half / m.mean if m.mean > 0 else np.nan)
                    errors.append(m.mean - np.nanmean(true) if np.isfinite(true).any()
                                  else np.nan)
                rel = np.array(relative)
                finite = rel[np.isfinite(rel)]
                within = int(np.sum(finite <= settings.target_precision))
                low, high = clopper_pearson(within, len(rel))
                rows.append({
                    "grid": grid_label(point), **point, "participants": n,
                    "procedure": name, "condition": g["condition"].iloc[0],
                    "method": g["method"].iloc[0], "replicates": len(rel),
                    "threshold_mean": float(np.nanmean(means)),
                    "threshold_sd": float(np.nanstd(means, ddof=1)) if len(means) > 1 else np.nan,
                    **_q(halves, "half_width_"), **_q(relative, "relative_half_width_"),
                    "error_mean": float(np.nanmean(errors)) if np.isfinite(errors).any() else np.nan,
                    "within_target": within, "assurance": within / len(rel),
                    "assurance_ci_low": low, "assurance_ci_high": high,
                    "no_estimate": missing,
                })
    table = pd.DataFrame(rows)
    results = []
    for (label, name), g in table.groupby(["grid", "procedure"], sort=False):
        reached = g[g["relative_half_width_q50"] <= settings.target_precision]
        assured = g[g["assurance"] >= settings.target_power]
        results.append({
            "grid": label, **{k: _plain(g[k].iloc[0]) for k in axes}, "procedure": name,
            "smallest_n": int(reached.iloc[0]["participants"]) if len(reached) else None,
            "smallest_n_assured": int(assured.iloc[0]["participants"]) if len(assured) else None,
            "relative_half_width_at_largest_n": float(g["relative_half_width_q50"].iloc[-1]),
        })
    summary = {
        "study": grid[0][1].name, "design": "adaptive", "parameter": grid[0][1].adaptive.parameter,
        "replicates": settings.replicates, "seed": settings.seed,
        "participants": list(settings.participants),
        "target_precision": settings.target_precision, "target_power": settings.target_power,
        "grid": {k: [_plain(v) for v in dict.fromkeys(p[k] for p, _ in grid)] for k in axes},
        "method": ("precision: half-width of the 95 % t interval of the participants' mean "
                   "threshold estimate, relative to it; smallest_n: the median reaches "
                   "target_precision; smallest_n_assured: a fraction target_power of the "
                   "replications reach it"),
        "results": results,
    }
    return PowerResult(table=table, summary=summary, kind="precision")


def _q(values, prefix: str) -> dict[str, float]:
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {f"{prefix}{k}": np.nan for k in ("q05", "q50", "q95")}
    return quantiles(v, prefix=prefix)


# --- the figure -------------------------------------------------------------------------


def figure(result: PowerResult):
    """Power (or relative precision) against N: one panel per comparison (procedure), one
    colour per grid value, the target as a grey dashed line. Power: the report's primary
    test (the GLMM's) solid, with its Clopper-Pearson interval; the Wilcoxon test the
    report also prints dotted, in the same colour."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    t, s = result.table, result.summary
    if result.kind == "power":
        panels = list(dict.fromkeys(zip(t["condition_a"], t["condition_b"], strict=True)))
        select = lambda g, p: g[(g["condition_a"] == p[0]) & (g["condition_b"] == p[1])]  # noqa: E731
        title = lambda p: f"{p[0]} vs {p[1]}"  # noqa: E731
        y, low, high, target = "power", "power_ci_low", "power_ci_high", s["target_power"]
        ylabel = f"power (Holm, alpha = {s['alpha']:g})"
    else:
        panels = list(dict.fromkeys(t["procedure"]))
        select = lambda g, p: g[g["procedure"] == p]  # noqa: E731
        title = str
        y, low, high = ("relative_half_width_q50", "relative_half_width_q05",
                        "relative_half_width_q95")
        target = s["target_precision"]
        ylabel = "95 % CI half-width / threshold"
    cols = min(len(panels), 3)
    rows = math.ceil(len(panels) / cols)
    fig, axs = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False,
                            sharey=True)
    grids = list(dict.fromkeys(t["grid"]))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    second = result.kind == "power"
    for ax, panel in zip(axs.flat, panels, strict=False):
        g = select(t, panel)
        for k, label in enumerate(grids):
            c = g[g["grid"] == label]
            colour = colours[k % len(colours)]
            # a small shift apart, so that curves at the same power stay visible
            x = c["participants"] + 0.1 * (k - (len(grids) - 1) / 2)
            ax.errorbar(x, c[y], yerr=[c[y] - c[low], c[high] - c[y]], marker="o", ms=4,
                        capsize=2, color=colour, label=label)
            if second:
                ax.plot(x, c["power_wilcoxon"], ls=":", marker="s", ms=3, color=colour)
        ax.axhline(target, ls="--", color="0.4", lw=1)
        ax.set_title(title(panel))
        ax.set_xlabel("participants N")
        ax.set_xticks(s["participants"])
        ax.grid(alpha=0.3)
        if result.kind == "power":
            ax.set_ylim(-0.02, 1.02)
        else:
            # the t interval of 2 participants is 6 times that of 4: a log scale shows both
            ax.set_yscale("log")
    for ax in axs[:, 0]:
        ax.set_ylabel(ylabel)
    for ax in list(axs.flat)[len(panels):]:
        ax.set_visible(False)
    handles, labels = axs.flat[0].get_legend_handles_labels()
    if grids == ["protocol"]:
        handles, labels = [], []
    if second:
        handles += [Line2D([], [], color="0.3", marker="o", ms=4),
                    Line2D([], [], color="0.3", ls=":", marker="s", ms=3)]
        labels += [f"{t['test'].iloc[0]} (primary)", "Wilcoxon signed-rank"]
    if handles:
        axs.flat[0].legend(handles, labels, fontsize=7,
                           loc="lower right" if result.kind == "power" else "upper right")
    band = "Clopper-Pearson 95 %" if result.kind == "power" else "q05-q95 of replications"
    fig.suptitle(f"{s['study']}: {s['replicates']} replications per point (bars: {band})",
                 fontsize=9)
    fig.tight_layout()
    return fig
