"""Success rates per participant and condition, and the paper's Table 1 across participants."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from analysis.io import natural_key
from analysis.stats import wilson_interval
from psychoclick.record.format import REFERENCE_STATISTICS

RATE_COLUMNS = (
    "participant",
    "condition",
    "is_catch",
    "trials",
    "successes",
    "n_yes",
    "success_rate",
    "wilson_low",
    "wilson_high",
)
# Table 1's columns: the condition, then exactly the statistics a reference table may give
TABLE1_COLUMNS = ("condition", *REFERENCE_STATISTICS)


def participant_rates(trials: pd.DataFrame, conditions: Sequence[str]) -> pd.DataFrame:
    """One row per participant and condition presented to them (``RATE_COLUMNS``).

    A condition a participant never saw has no row rather than a 0/0 rate, so that it counts
    as missing, not as a failure, everywhere downstream.
    """
    grouped = trials.groupby(["participant", "condition"], sort=False)
    rates = grouped.agg(
        is_catch=("is_catch", "first"),
        trials=("success", "size"),
        successes=("success", "sum"),
        n_yes=("response_yes", "sum"),
    ).reset_index()
    rates["success_rate"] = rates["successes"] / rates["trials"]
    rates["wilson_low"], rates["wilson_high"] = wilson_interval(rates["successes"], rates["trials"])
    order = {c: i for i, c in enumerate(conditions)}
    rates = rates.assign(
        _p=rates["participant"].map(natural_key), _c=rates["condition"].map(order)
    ).sort_values(["_p", "_c"], kind="stable")
    return rates.loc[:, list(RATE_COLUMNS)].reset_index(drop=True)


def rate_matrix(rates: pd.DataFrame, conditions: Sequence[str]) -> pd.DataFrame:
    """Success rates as a participant x condition matrix (NaN where a condition is missing)."""
    matrix = rates.pivot(index="participant", columns="condition", values="success_rate")
    matrix = matrix.reindex(columns=list(conditions))
    return matrix.loc[sorted(matrix.index, key=natural_key)]


def table1(rates: pd.DataFrame, conditions: Sequence[str]) -> pd.DataFrame:
    """The paper's Table 1: distribution across participants of each condition's success (%).

    ``std_pct`` is the sample standard deviation (ddof=1): it reproduces the paper's values
    (e.g. C0: nine participants at 100 % and one at 80 % give 6.32). Quartiles use numpy's
    linear interpolation, the same as the box plot of Figure 13.
    """
    rows = []
    for condition in conditions:
        pct = 100 * rates.loc[rates["condition"] == condition, "success_rate"].to_numpy(float)
        n = pct.size
        rows.append(
            {
                "condition": condition,
                "n_participants": n,
                "median_pct": np.median(pct) if n else np.nan,
                "std_pct": pct.std(ddof=1) if n > 1 else np.nan,
                "mean_pct": pct.mean() if n else np.nan,
                "q1_pct": np.percentile(pct, 25) if n else np.nan,
                "q3_pct": np.percentile(pct, 75) if n else np.nan,
                "min_pct": pct.min() if n else np.nan,
                "max_pct": pct.max() if n else np.nan,
            }
        )
    return pd.DataFrame(rows, columns=list(TABLE1_COLUMNS))


def reference_comparison(
    table: pd.DataFrame, reference: Mapping[str, Mapping[str, float]]
) -> pd.DataFrame:
    """Long table (condition, statistic, measured, reference, difference) for each given value.

    Conditions in the reference but not in the data appear with a NaN measured value, so a
    missing condition is visible rather than silently skipped.
    """
    measured = table.set_index("condition")
    rows = []
    for condition, values in reference.items():
        for statistic in REFERENCE_STATISTICS:
            if statistic not in values:
                continue
            ours = (
                float(measured.loc[condition, statistic]) if condition in measured.index else np.nan
            )
            theirs = float(values[statistic])
            rows.append(
                {
                    "condition": condition,
                    "statistic": statistic,
                    "measured": ours,
                    "reference": theirs,
                    "difference": ours - theirs,
                }
            )
    return pd.DataFrame(
        rows, columns=["condition", "statistic", "measured", "reference", "difference"]
    )
