"""Psychometric functions for a parametric protocol: one fit per participant, and pooled.

A protocol is parametric when its trials name a ``stimulus_parameter`` and give a numeric
``stimulus_level``. Each stimulus condition with such trials gets its own fits (catch trials
have no stimulus to vary). The pooled fit treats all participants' trials as one observer: it
describes the group, and it is flatter than the typical participant when thresholds differ.
A parameter with a positive domain (:mod:`analysis.labels`) is fitted on a log scale, so that
no threshold or interval leaves its domain; the Weibull is on a log scale anyway.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from analysis.figures import PsychometricPanel
from analysis.io import natural_key
from analysis.labels import parameter_label
from analysis.psychometric import PsychometricFit, Sigmoid, fit_psychometric

POOLED = "pooled"


@dataclass(frozen=True, kw_only=True)
class ParametricResult:
    """Fit rows (one per participant or pooled, per condition and parameter), panels, notes."""

    rows: tuple[dict[str, object], ...]
    panels: tuple[PsychometricPanel, ...]
    notes: tuple[str, ...]


def parametric_trials(trials: pd.DataFrame) -> pd.DataFrame:
    """Stimulus trials with a named parameter and a numeric level (empty if not parametric)."""
    usable = (
        ~trials["is_catch"].to_numpy(bool)
        & (trials["stimulus_parameter"].to_numpy(dtype=object) != "")
        & np.isfinite(trials["stimulus_level"].to_numpy(float))
    )
    return trials.loc[usable]


def fit_parametric(
    trials: pd.DataFrame,
    conditions: Sequence[str],
    *,
    sigmoid: Sigmoid,
    bootstrap: int,
    seed: np.random.SeedSequence,
) -> ParametricResult:
    """Fit every (condition, parameter) group of :func:`parametric_trials`, pooled first."""
    data = parametric_trials(trials)
    # psychoclick names the levels of a constant-stimuli factor "C1@0.05", "C1@0.1", ...:
    # one psychometric function runs across them, so group by the name before the "@"
    data = data.assign(condition=data["condition"].astype(str).str.split("@").str[0])
    groups = list(dict.fromkeys(str(c).split("@")[0] for c in conditions))
    rows: list[dict[str, object]] = []
    panels: list[PsychometricPanel] = []
    notes: list[str] = []
    for condition in groups:
        in_condition = data[data["condition"] == condition]
        for parameter in sorted(in_condition["stimulus_parameter"].unique()):
            group = in_condition[in_condition["stimulus_parameter"] == parameter]
            pooled = _fit_rows(group, sigmoid, bootstrap, seed.spawn(1)[0])
            fits: list[PsychometricFit] = []
            label = f"{condition} / {parameter}"
            if isinstance(pooled, str):
                notes.append(f"{label}, pooled: not fitted ({pooled})")
                pooled = None
            else:
                rows.append(_row(POOLED, condition, parameter, pooled))
            for participant in sorted(group["participant"].unique(), key=natural_key):
                fit = _fit_rows(
                    group[group["participant"] == participant], sigmoid, bootstrap, seed.spawn(1)[0]
                )
                if isinstance(fit, str):
                    notes.append(f"{label}, {participant}: not fitted ({fit})")
                    continue
                fits.append(fit)
                rows.append(_row(participant, condition, parameter, fit))
            levels, inverse = np.unique(
                group["stimulus_level"].to_numpy(float), return_inverse=True
            )
            n = np.bincount(inverse, minlength=levels.size).astype(float)
            n_yes = np.bincount(
                inverse, weights=group["response_yes"].to_numpy(float), minlength=levels.size
            )
            panels.append(
                PsychometricPanel(
                    condition=condition,
                    parameter=parameter,
                    levels=levels,
                    proportion_yes=n_yes / n,
                    n_trials=n,
                    pooled=pooled,
                    participants=tuple(fits),
                )
            )
    return ParametricResult(rows=tuple(rows), panels=tuple(panels), notes=tuple(notes))


def _fit_rows(
    group: pd.DataFrame, sigmoid: Sigmoid, bootstrap: int, seed: np.random.SeedSequence
) -> PsychometricFit | str:
    """The fit of per-trial rows (all of one parameter), or the reason it cannot be fitted."""
    parameter = str(group["stimulus_parameter"].iloc[0])
    scale = "log" if sigmoid == "weibull" else parameter_label(parameter).scale
    # two intervals: the guess rate is 0.5 (a correct answer by chance), not fitted
    guess = 0.5 if "task" in group and (group["task"] == "2ifc").all() else None
    try:
        return fit_psychometric(
            group["stimulus_level"].to_numpy(float),
            group["response_yes"].to_numpy(float),
            1,
            guess=guess,
            sigmoid=sigmoid,
            scale=scale,
            bootstrap=bootstrap,
            seed=np.random.default_rng(seed),
        )
    except ValueError as exc:
        return str(exc)


def _row(
    participant: str, condition: str, parameter: str, fit: PsychometricFit
) -> dict[str, object]:
    return {
        "participant": participant,
        "condition": condition,
        "stimulus_parameter": parameter,
        "parameter_label": parameter_label(parameter).axis_label,
        "unit": parameter_label(parameter).unit,
        "sigmoid": fit.sigmoid,
        "scale": fit.scale_axis,
        "n_trials": fit.n_trials,
        "n_levels": fit.n_levels,
        "threshold": fit.threshold,
        "threshold_ci_low": fit.threshold_ci[0],
        "threshold_ci_high": fit.threshold_ci[1],
        "width": fit.width,
        "width_ci_low": fit.width_ci[0],
        "width_ci_high": fit.width_ci[1],
        "slope": fit.slope,
        "guess": fit.guess,
        "lapse": fit.lapse,
        "log_likelihood": fit.log_likelihood,
        "ci_level": fit.ci_level,
        "interval_method": fit.interval_method,
        "n_bootstrap": fit.n_bootstrap,
        "bootstrap_converged": fit.bootstrap_converged,
        "at_bound": ";".join(fit.at_bound),
        # A list (stats.json); analysis.psychometric.identification_note says it in words.
        "not_identified": list(fit.not_identified),
    }
