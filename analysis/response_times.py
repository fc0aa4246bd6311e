"""Response times of a session run with a person (``rt_s``, docs/data-format.md).

A person answers at the terminal; ``rt_s`` is the time from the end of the press (when the
question appears) to the key, less any pause. The participant model presses no key and leaves
it empty, so a model session has no response times and this part of the report is left out.

Response times are skewed (a long right tail of hesitations), so they are summarised by
medians and interquartile ranges, never by means: per condition over all its trials, split by
the answer given (a "no" often takes longer than a "yes"), and per participant and condition.
The across-participant figure is the median of the participants' medians, which weighs each
person once whatever their number of trials.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd


def _summary(values: np.ndarray) -> dict[str, Any]:
    values = values[np.isfinite(values)]
    if values.size == 0:
        return {"n": 0, "median_s": None, "q1_s": None, "q3_s": None}
    q1, median, q3 = np.percentile(values, [25, 50, 75])
    return {"n": int(values.size), "median_s": float(median), "q1_s": float(q1), "q3_s": float(q3)}


def response_times(trials: pd.DataFrame, conditions: Sequence[str]) -> dict[str, Any] | None:
    """Medians and IQRs of ``rt_s`` per condition (and by answer) and per participant and
    condition; None when no analysed trial has a response time (a model session)."""
    if "rt_s" not in trials or not np.isfinite(trials["rt_s"].to_numpy(float)).any():
        return None
    rt = trials.assign(rt_s=trials["rt_s"].astype(float))
    per_condition, per_participant = [], []
    for condition in conditions:
        rows = rt[rt["condition"] == condition]
        medians = rows.groupby("participant", sort=False)["rt_s"].median().dropna()
        per_condition.append(
            {
                "condition": condition,
                **_summary(rows["rt_s"].to_numpy(float)),
                "yes": _summary(rows.loc[rows["response_yes"], "rt_s"].to_numpy(float)),
                "no": _summary(rows.loc[~rows["response_yes"], "rt_s"].to_numpy(float)),
                "n_participants": int(medians.size),
                "median_of_participant_medians_s": float(medians.median())
                if medians.size
                else None,
            }
        )
        for participant, group in rows.groupby("participant", sort=False):
            per_participant.append(
                {
                    "participant": participant,
                    "condition": condition,
                    **_summary(group["rt_s"].to_numpy(float)),
                }
            )
    n_missing = int((~np.isfinite(rt["rt_s"].to_numpy(float))).sum())
    return {
        "description": (
            "Response time: from the end of the press (when the question appears) to the "
            "answer key, pauses excluded, as recorded with each trial. Medians and interquartile "
            "ranges (Q1-Q3), over trials; the median of the participants' medians weighs each "
            "person once."
        ),
        "n_without_rt": n_missing,
        "per_condition": per_condition,
        "per_participant": per_participant,
    }
