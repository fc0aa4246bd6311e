"""Building-block statistics against hand computations and direct scipy / statsmodels calls."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats
from statsmodels.stats.multitest import multipletests
from statsmodels.stats.proportion import proportion_confint

from analysis.stats import (
    holm,
    mean_t_interval,
    paired_success_test,
    rank_biserial,
    rank_biserial_interval,
    signed_rank_test,
    wilson_interval,
)


def test_wilson_interval_7_of_10_by_hand() -> None:
    # p = 0.7, z = 1.95996: centre (0.7 + z^2/20) / (1 + z^2/10) = 0.64449,
    # half-width z / (1 + z^2/10) * sqrt(0.021 + z^2/400) = 0.24771.
    low, high = wilson_interval(7, 10)
    assert low == pytest.approx(0.39678, abs=1e-5)
    assert high == pytest.approx(0.89221, abs=1e-5)


@pytest.mark.parametrize(("k", "n"), [(0, 10), (10, 10), (3, 7), (1, 1), (95, 100)])
def test_wilson_interval_matches_statsmodels(k: int, n: int) -> None:
    low, high = wilson_interval(k, n)
    expected = proportion_confint(k, n, alpha=0.05, method="wilson")
    assert (float(low), float(high)) == pytest.approx(expected, abs=1e-12)


def test_wilson_interval_is_nan_without_trials() -> None:
    low, high = wilson_interval(np.array([0, 2]), np.array([0, 4]))
    assert np.isnan(low[0]) and np.isnan(high[0])
    assert np.isfinite(low[1]) and np.isfinite(high[1])


def test_signed_rank_without_ties_is_scipy_exact() -> None:
    a = np.array([0.9, 1.0, 0.8, 0.7, 1.0, 0.95, 0.6, 0.85])
    b = np.array([0.31, 0.52, 0.1, 0.45, 0.22, 0.98, 0.64, 0.0])
    result = signed_rank_test(a, b)
    expected = stats.wilcoxon(a, b, method="exact")
    assert result.method == "exact"
    assert result.p_value == pytest.approx(expected.pvalue, rel=1e-12)
    assert result.statistic == pytest.approx(expected.statistic)


def test_signed_rank_with_ties_and_zeros_is_the_exhaustive_permutation_test() -> None:
    # Success rates in steps of 0.1 tie; scipy's "auto" enumerates all 2^n sign flips for n <= 13.
    a = np.array([1.0, 0.9, 1.0, 0.8, 1.0, 1.0, 0.9, 0.7, 1.0, 1.0])
    b = np.array([0.3, 0.2, 0.5, 0.3, 1.0, 0.1, 0.4, 0.8, 0.3, 0.2])
    expected = stats.wilcoxon(a, b, method="auto")  # PermutationMethod, exhaustive at n = 10
    assert paired_success_test(a, b) == pytest.approx(expected.pvalue, rel=1e-9)


def test_signed_rank_all_zero_differences_gives_one() -> None:
    rates = np.array([1.0, 1.0, 0.9])
    result = signed_rank_test(rates, rates.copy())
    assert result.p_value == 1.0
    assert result.method == "no non-zero differences"
    assert paired_success_test(rates, rates) == 1.0


def test_signed_rank_drops_pairs_with_a_missing_value() -> None:
    a = np.array([0.9, np.nan, 0.8, 0.7, 1.0, 0.2])
    b = np.array([0.1, 0.5, 0.3, 0.6, 0.4, 0.9])
    result = signed_rank_test(a, b)
    assert result.n_pairs == 5
    keep = np.isfinite(a)
    assert result.p_value == pytest.approx(stats.wilcoxon(a[keep], b[keep]).pvalue)


def test_signed_rank_large_sample_uses_scipy_asymptotic() -> None:
    rng = np.random.default_rng(1)
    a = rng.integers(0, 11, 80) / 10
    b = rng.integers(0, 11, 80) / 10
    result = signed_rank_test(a, b)
    d = a - b
    expected = stats.wilcoxon(d[np.abs(d) > 1e-12], method="asymptotic")
    assert result.method == "asymptotic"
    assert result.p_value == pytest.approx(expected.pvalue, rel=1e-12)


def test_signed_rank_single_pair_is_not_significant() -> None:
    assert paired_success_test(np.array([1.0]), np.array([0.2])) == 1.0


def test_rank_biserial_by_hand() -> None:
    # |d| ranks: 0.1 -> 1, 0.2 -> 2, 0.3 -> 3; T+ = 1 + 3 = 4, T- = 2: r = (4 - 2) / 6.
    assert float(rank_biserial(np.array([0.1, -0.2, 0.3, 0.0]))) == pytest.approx(1 / 3)
    assert float(rank_biserial(np.array([0.5, 0.2]))) == 1.0
    assert float(rank_biserial(np.zeros(4))) == 0.0


def test_rank_biserial_interval_is_seeded_and_contains_the_estimate() -> None:
    d = np.array([0.1, -0.2, 0.3, 0.4, 0.5, 0.2, -0.1, 0.6])
    first = rank_biserial_interval(d, rng=np.random.default_rng(3), n_bootstrap=500)
    second = rank_biserial_interval(d, rng=np.random.default_rng(3), n_bootstrap=500)
    assert first == second
    assert first[0] <= float(rank_biserial(d)) <= first[1]


def test_mean_t_interval_matches_scipy() -> None:
    x = np.array([0.6, 0.7, 0.5, 0.9, 0.8])
    result = mean_t_interval(x)
    low, high = stats.t.interval(0.95, x.size - 1, loc=x.mean(), scale=stats.sem(x))
    assert (result.low, result.high) == pytest.approx((low, high))
    assert result.mean == pytest.approx(0.7)
    single = mean_t_interval(np.array([0.4]))
    assert single.mean == 0.4 and np.isnan(single.low)


def test_holm_on_known_p_values() -> None:
    # Sorted 0.01, 0.03, 0.04 -> 3 x 0.01 = 0.03, 2 x 0.03 = 0.06, max(1 x 0.04, 0.06) = 0.06.
    p = np.array([0.01, 0.04, 0.03])
    assert holm(p) == pytest.approx([0.03, 0.06, 0.06])
    assert holm(p) == pytest.approx(multipletests(p, method="holm")[1])


def test_holm_keeps_missing_p_values_missing() -> None:
    adjusted = holm(np.array([0.02, np.nan, 0.5]))
    assert np.isnan(adjusted[1])
    assert adjusted[[0, 2]] == pytest.approx([0.04, 0.5])
