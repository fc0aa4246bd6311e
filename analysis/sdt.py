"""Signal detection theory for the yes/no task: sensitivity d' and criterion c per participant.

Hits are "yes" on a stimulus condition, false alarms "yes" on the catch condition(s) of the
same participant (pooled if there are several). Rates of 0 or 1 would give infinite z-scores,
and with 10 presentations per condition they are common, so the log-linear correction of
Hautus (1995) is applied to every participant: add 0.5 to the hit and false-alarm counts and
1 to the number of trials.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.special import ndtri

from analysis.io import natural_key
from analysis.stats import mean_t_interval

SDT_COLUMNS = (
    "participant",
    "condition",
    "hits",
    "n_signal",
    "false_alarms",
    "n_noise",
    "hit_rate",
    "false_alarm_rate",
    "d_prime",
    "criterion",
)


@dataclass(frozen=True, kw_only=True)
class DetectionIndices:
    """d' = z(H) - z(F) and c = -(z(H) + z(F)) / 2 with log-linear corrected H and F."""

    hit_rate: np.ndarray
    false_alarm_rate: np.ndarray
    d_prime: np.ndarray
    criterion: np.ndarray


def detection_indices(
    hits: np.ndarray, n_signal: np.ndarray, false_alarms: np.ndarray, n_noise: np.ndarray
) -> DetectionIndices:
    """d' and c (Macmillan & Creelman 2005, eqs. 1.5 and 2.1) with the Hautus (1995) correction."""
    h = (np.asarray(hits, dtype=float) + 0.5) / (np.asarray(n_signal, dtype=float) + 1)
    f = (np.asarray(false_alarms, dtype=float) + 0.5) / (np.asarray(n_noise, dtype=float) + 1)
    z_h, z_f = ndtri(h), ndtri(f)
    return DetectionIndices(
        hit_rate=h, false_alarm_rate=f, d_prime=z_h - z_f, criterion=-(z_h + z_f) / 2
    )


def sdt_table(
    rates: pd.DataFrame, conditions: Sequence[str], catch_conditions: Sequence[str]
) -> pd.DataFrame:
    """d' and c per participant and stimulus condition (``SDT_COLUMNS``).

    ``rates`` is :func:`analysis.table.participant_rates`. A participant without catch trials
    gets no row: their false-alarm rate is unknown, and a guessed one would bias d'.
    """
    if not catch_conditions:
        return pd.DataFrame(columns=list(SDT_COLUMNS))
    noise = (
        rates[rates["condition"].isin(catch_conditions)]
        .groupby("participant")
        .agg(false_alarms=("n_yes", "sum"), n_noise=("trials", "sum"))
    )
    stimulus = [c for c in conditions if c not in catch_conditions]
    signal = rates[rates["condition"].isin(stimulus)].rename(
        columns={"n_yes": "hits", "trials": "n_signal"}
    )
    table = signal.join(noise, on="participant", how="inner")
    if table.empty:
        return pd.DataFrame(columns=list(SDT_COLUMNS))
    indices = detection_indices(
        table["hits"], table["n_signal"], table["false_alarms"], table["n_noise"]
    )
    table = table.assign(
        hit_rate=indices.hit_rate,
        false_alarm_rate=indices.false_alarm_rate,
        d_prime=indices.d_prime,
        criterion=indices.criterion,
    )
    order = {c: i for i, c in enumerate(conditions)}
    table = table.assign(
        _p=table["participant"].map(natural_key), _c=table["condition"].map(order)
    ).sort_values(["_c", "_p"], kind="stable")
    return table.loc[:, list(SDT_COLUMNS)].reset_index(drop=True)


def sdt_summary(table: pd.DataFrame, conditions: Sequence[str]) -> list[dict[str, float | str]]:
    """Per stimulus condition: mean d' and c across participants with t intervals, median d'."""
    summary = []
    for condition in conditions:
        rows = table[table["condition"] == condition]
        if rows.empty:
            continue
        d = mean_t_interval(rows["d_prime"].to_numpy(float))
        c = mean_t_interval(rows["criterion"].to_numpy(float))
        summary.append(
            {
                "condition": condition,
                "n_participants": d.n,
                "mean_d_prime": d.mean,
                "d_prime_ci_low": d.low,
                "d_prime_ci_high": d.high,
                "median_d_prime": float(rows["d_prime"].median()),
                "mean_criterion": c.mean,
                "criterion_ci_low": c.low,
                "criterion_ci_high": c.high,
            }
        )
    return summary


def sdt_description(
    table: pd.DataFrame, conditions: Sequence[str], catch_conditions: Sequence[str]
) -> str:
    """How d' was computed, or why it could not be."""
    if not catch_conditions:
        return "no catch condition, so no false-alarm rate"
    if len(catch_conditions) == len(conditions):
        return "no stimulus condition, so no hit rate"
    if table.empty:
        return "no participant has both catch and stimulus trials"
    return (
        "hits: 'yes' on each stimulus condition; false alarms: 'yes' on "
        f"{', '.join(catch_conditions)}; log-linear correction (Hautus 1995)"
    )


def false_alarm_summary(rates: pd.DataFrame, catch_conditions: Sequence[str]) -> dict | None:
    """The catch condition(s) as what they measure: the false-alarm rate ('yes' with no
    stimulus), raw (not corrected), across participants (mean with its t interval, median)
    and pooled; ``None`` without catch trials."""
    noise = rates[rates["condition"].isin(catch_conditions)]
    if noise.empty:
        return None
    per = noise.groupby("participant").agg(yes=("n_yes", "sum"), n=("trials", "sum"))
    rate = (per["yes"] / per["n"]).to_numpy(float)
    mean = mean_t_interval(rate)
    return {
        "conditions": list(catch_conditions),
        "n_participants": int(len(per)),
        "false_alarms": int(per["yes"].sum()),
        "trials": int(per["n"].sum()),
        "pooled_rate": float(per["yes"].sum() / per["n"].sum()),
        "mean_rate": mean.mean,
        "mean_rate_ci_low": mean.low,
        "mean_rate_ci_high": mean.high,
        "median_rate": float(np.median(rate)),
        "participants_with_false_alarms": int((per["yes"] > 0).sum()),
    }
