"""d' and c with the log-linear correction, against hand computations."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.stats import norm

from analysis.sdt import detection_indices, sdt_summary, sdt_table
from analysis.table import participant_rates


def test_symmetric_hand_case() -> None:
    # 9/10 hits, 1/10 false alarms: H = 9.5/11, F = 1.5/11 = 1 - H, so c = 0 and
    # d' = 2 z(9.5/11) = 2 x 1.09680 = 2.19360.
    result = detection_indices(9, 10, 1, 10)
    assert result.hit_rate == pytest.approx(9.5 / 11)
    assert result.false_alarm_rate == pytest.approx(1.5 / 11)
    assert result.d_prime == pytest.approx(2.19360, abs=1e-5)
    assert result.criterion == pytest.approx(0.0, abs=1e-12)


def test_perfect_performance_stays_finite() -> None:
    # 10/10 hits, 0/10 false alarms: H = 10.5/11, F = 0.5/11 (Hautus 1995).
    result = detection_indices(10, 10, 0, 10)
    assert result.d_prime == pytest.approx(norm.ppf(10.5 / 11) - norm.ppf(0.5 / 11))
    assert np.isfinite(result.criterion)


def test_criterion_sign_follows_the_bias() -> None:
    # Few "yes" overall: a conservative observer, c > 0.
    result = detection_indices(3, 10, 0, 10)
    assert result.criterion == pytest.approx(-(norm.ppf(3.5 / 11) + norm.ppf(0.5 / 11)) / 2)
    assert result.criterion > 0


def _trials(rows: list[tuple[str, str, bool, int, int]]) -> pd.DataFrame:
    """(participant, condition, is_catch, n_yes, n) -> one row per trial."""
    records = []
    for participant, condition, is_catch, n_yes, n in rows:
        for k in range(n):
            yes = k < n_yes
            records.append(
                {
                    "participant": participant,
                    "condition": condition,
                    "is_catch": is_catch,
                    "response_yes": yes,
                    "success": yes != is_catch,
                }
            )
    return pd.DataFrame(records)


def test_table_pools_catch_conditions_and_skips_participants_without_them() -> None:
    trials = _trials(
        [
            ("P1", "C1", False, 9, 10),
            ("P1", "C0", True, 1, 6),
            ("P1", "CX", True, 0, 4),
            ("P2", "C1", False, 5, 10),  # no catch trials: no false-alarm rate, no row
        ]
    )
    rates = participant_rates(trials, ["C0", "CX", "C1"])
    table = sdt_table(rates, ["C0", "CX", "C1"], ["C0", "CX"])
    assert list(table["participant"]) == ["P1"]
    row = table.iloc[0]
    assert (row["false_alarms"], row["n_noise"]) == (1, 10)
    assert row["d_prime"] == pytest.approx(2.19360, abs=1e-5)


def test_summary_has_a_t_interval_per_condition() -> None:
    trials = _trials(
        [("P1", "C1", False, 9, 10), ("P1", "C0", True, 1, 10)]
        + [("P2", "C1", False, 10, 10), ("P2", "C0", True, 0, 10)]
        + [("P3", "C1", False, 7, 10), ("P3", "C0", True, 2, 10)]
    )
    rates = participant_rates(trials, ["C0", "C1"])
    table = sdt_table(rates, ["C0", "C1"], ["C0"])
    (summary,) = sdt_summary(table, ["C0", "C1"])
    d = table["d_prime"].to_numpy()
    assert summary["mean_d_prime"] == pytest.approx(d.mean())
    half = summary["d_prime_ci_high"] - summary["mean_d_prime"]
    assert half == pytest.approx(4.302653 * d.std(ddof=1) / np.sqrt(3), rel=1e-6)  # t(0.975, 2)


def test_no_catch_condition_gives_an_empty_table() -> None:
    trials = _trials([("P1", "C1", False, 9, 10)])
    rates = participant_rates(trials, ["C1"])
    assert sdt_table(rates, ["C1"], []).empty
