"""Per-participant success and the paper's Table 1."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis.table import TABLE1_COLUMNS, participant_rates, reference_comparison, table1


def _rates(per_condition: dict[str, list[float]]) -> pd.DataFrame:
    rows = []
    for condition, values in per_condition.items():
        for i, value in enumerate(values):
            rows.append({"participant": f"P{i + 1}", "condition": condition, "success_rate": value})
    return pd.DataFrame(rows)


def test_table1_reproduces_the_papers_standard_deviations() -> None:
    # Rates in steps of 10 % that give the paper's Table 1 with the sample std (ddof=1):
    # C0 nine at 100 % and one at 80 %: sqrt(360 / 9) = 6.32; C1 seven at 100 %, one at 90 %,
    # two at 80 %: mean 95, sqrt(650 / 9) = 8.498 (the paper prints 8.49).
    rates = _rates({"C0": [1.0] * 9 + [0.8], "C1": [1.0] * 7 + [0.9, 0.8, 0.8]})
    table = table1(rates, ["C0", "C1"]).set_index("condition")
    assert table.loc["C0", "std_pct"] == pytest.approx(6.3246, abs=1e-4)
    assert table.loc["C1", "std_pct"] == pytest.approx(8.4984, abs=1e-4)
    assert table.loc["C1", "mean_pct"] == pytest.approx(95.0)
    assert table.loc["C0", "median_pct"] == table.loc["C1", "median_pct"] == 100.0


def test_table1_columns_and_quartiles_match_numpy() -> None:
    values = [0.3, 0.1, 0.6, 0.2, 0.5, 0.3, 0.0, 0.7, 0.4, 0.2]
    table = table1(_rates({"C2": values}), ["C2"])
    assert tuple(table.columns) == TABLE1_COLUMNS
    pct = 100 * np.array(values)
    row = table.iloc[0]
    assert row["q1_pct"] == pytest.approx(np.percentile(pct, 25))
    assert row["q3_pct"] == pytest.approx(np.percentile(pct, 75))
    assert (row["min_pct"], row["max_pct"]) == pytest.approx((0.0, 70.0))
    assert row["std_pct"] == pytest.approx(pct.std(ddof=1))
    assert row["n_participants"] == 10


def test_table1_with_one_participant_has_no_std() -> None:
    row = table1(_rates({"C1": [0.9]}), ["C1"]).iloc[0]
    assert row["median_pct"] == pytest.approx(90.0)
    assert np.isnan(row["std_pct"])


def test_participant_rates_count_successes_and_order_naturally() -> None:
    trials = pd.DataFrame(
        {
            "participant": ["P10", "P10", "P2", "P2", "P2"],
            "condition": ["C1", "C0", "C1", "C1", "C0"],
            "is_catch": [False, True, False, False, True],
            "response_yes": [True, True, True, False, False],
        }
    )
    trials["success"] = trials["response_yes"] != trials["is_catch"]
    rates = participant_rates(trials, ["C0", "C1"])
    assert list(zip(rates["participant"], rates["condition"], strict=True)) == [
        ("P2", "C0"),
        ("P2", "C1"),
        ("P10", "C0"),
        ("P10", "C1"),
    ]
    p2_c1 = rates.iloc[1]
    assert (p2_c1["trials"], p2_c1["successes"], p2_c1["n_yes"]) == (2, 1, 1)
    p10_c0 = rates.iloc[2]  # "yes" on a catch trial is a failure
    assert (p10_c0["successes"], p10_c0["success_rate"]) == (0, 0.0)


def test_reference_comparison_lists_each_given_value() -> None:
    table = table1(_rates({"C0": [1.0] * 9 + [0.8]}), ["C0"])
    comparison = reference_comparison(
        table, {"C0": {"median_pct": 100, "std_pct": 6.32}, "C9": {"median_pct": 50}}
    )
    assert list(comparison["statistic"]) == ["median_pct", "std_pct", "median_pct"]
    std = comparison.iloc[1]
    assert std["difference"] == pytest.approx(6.3246 - 6.32, abs=1e-4)
    assert np.isnan(comparison.iloc[2]["measured"])  # C9 is not in the data
