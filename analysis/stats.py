"""Small-sample statistics on success counts and paired success rates.

Each function is a pure function on arrays. The study-level tests that assemble them live in
:mod:`analysis.inference`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats
from statsmodels.stats.multitest import multipletests

# Up to this many non-zero differences the signed-rank null distribution is enumerated exactly
# (it is a convolution over ranks, O(n^3) at worst); scipy's own exact cut-off is the same.
EXACT_SIGNED_RANK_MAX_N = 50


def wilson_interval(
    successes: np.ndarray | float, n: np.ndarray | float, confidence: float = 0.95
) -> tuple[np.ndarray, np.ndarray]:
    """Wilson score interval for a binomial proportion (Wilson 1927), NaN where ``n == 0``.

    Chosen over the Wald interval because success rates sit at 0 or 100 % for many
    participants, where Wald collapses to a point.
    """
    k = np.asarray(successes, dtype=float)
    n = np.asarray(n, dtype=float)
    z = stats.norm.ppf(0.5 + confidence / 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = k / n
        denominator = 1 + z**2 / n
        centre = (p + z**2 / (2 * n)) / denominator
        half = z / denominator * np.sqrt(p * (1 - p) / n + z**2 / (4 * n**2))
    low, high = np.clip(centre - half, 0, 1), np.clip(centre + half, 0, 1)
    # Analytically the bound is exactly 0 at k = 0 and 1 at k = n; rounding gives 1 - 1e-16.
    low, high = np.where(k == 0, 0.0, low), np.where(k == n, 1.0, high)
    empty = n == 0
    return np.where(empty, np.nan, low), np.where(empty, np.nan, high)


@dataclass(frozen=True, kw_only=True)
class SignedRankResult:
    """Wilcoxon signed-rank test of paired values (zero differences dropped, Wilcoxon 1945)."""

    statistic: float  # min(T+, T-), scipy's two-sided convention
    p_value: float
    n_pairs: int
    n_nonzero: int
    method: str  # "exact", "asymptotic" or "no non-zero differences"


def signed_rank_test(a: np.ndarray, b: np.ndarray) -> SignedRankResult:
    """Two-sided Wilcoxon signed-rank test of ``a - b``; pairs with a NaN are left out.

    Exact whenever there are at most :data:`EXACT_SIGNED_RANK_MAX_N` non-zero differences:
    the null distribution of T+ is enumerated over all sign flips given the observed mid-ranks,
    so it stays exact with ties (success rates in steps of 10 % tie often). Without ties it is
    scipy's ``method="exact"``; with ties, scipy's exhaustive permutation test. Beyond that
    size, the normal approximation with tie correction. All differences zero gives p = 1.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"paired samples must have equal length (got {a.size} and {b.size})")
    both = np.isfinite(a) & np.isfinite(b)
    d = a[both] - b[both]
    # Rates are ratios of small integers: treat float noise around zero as a zero difference.
    d[np.abs(d) < 1e-12] = 0.0
    nonzero = d[d != 0]
    n_pairs, n_nonzero = int(d.size), int(nonzero.size)
    if n_nonzero == 0:
        return SignedRankResult(
            statistic=0.0,
            p_value=1.0,
            n_pairs=n_pairs,
            n_nonzero=0,
            method="no non-zero differences",
        )
    ranks = stats.rankdata(np.abs(nonzero))
    t_plus = float(ranks[nonzero > 0].sum())
    t_minus = float(ranks[nonzero < 0].sum())
    if n_nonzero <= EXACT_SIGNED_RANK_MAX_N:
        p_value, method = _exact_signed_rank_p(ranks, t_plus), "exact"
    else:
        p_value = float(stats.wilcoxon(nonzero, method="asymptotic").pvalue)
        method = "asymptotic"
    return SignedRankResult(
        statistic=min(t_plus, t_minus),
        p_value=p_value,
        n_pairs=n_pairs,
        n_nonzero=n_nonzero,
        method=method,
    )


def _exact_signed_rank_p(ranks: np.ndarray, t_plus: float) -> float:
    """Two-sided p of T+ under independent fair signs, by convolving the rank distributions.

    Mid-ranks are multiples of 1/2, so twice the ranks are integers and the distribution of
    2 T+ lives on an integer grid: P starts as a point mass at 0 and each rank r shifts half of
    it by 2r.
    """
    doubled = np.rint(2 * ranks).astype(np.int64)
    distribution = np.zeros(int(doubled.sum()) + 1)
    distribution[0] = 1.0
    for r in doubled:
        shifted = np.zeros_like(distribution)
        shifted[r:] = distribution[:-r]
        distribution = 0.5 * (distribution + shifted)
    observed = int(round(2 * t_plus))
    p_low = distribution[: observed + 1].sum()
    p_high = distribution[observed:].sum()
    return float(min(1.0, 2 * min(p_low, p_high)))


def paired_success_test(rates_a: np.ndarray, rates_b: np.ndarray) -> float:
    """p-value of the paired test of two conditions' success rates, one pair per participant.

    Wilcoxon signed-rank (exact when possible, see :func:`signed_rank_test`); returns 1.0 when
    every participant has the same rate in both conditions. Used for the C1 vs C2 comparison.
    """
    return signed_rank_test(rates_a, rates_b).p_value


def rank_biserial(differences: np.ndarray) -> np.ndarray:
    """Matched-pairs rank-biserial correlation (Kerby 2014) of each row of ``differences``.

    r = (T+ - T-) / (T+ + T-), zero differences left out; 0 for a row with none non-zero (no
    direction dominates). Accepts a 1-D sample (returns a 0-d array) or a (B, n) stack.
    """
    d = np.atleast_2d(np.asarray(differences, dtype=float))
    magnitude = np.where(d == 0, np.nan, np.abs(d))
    ranks = stats.rankdata(magnitude, axis=1, nan_policy="omit")
    t_plus = np.where(d > 0, ranks, 0.0).sum(axis=1)
    t_minus = np.where(d < 0, ranks, 0.0).sum(axis=1)
    total = t_plus + t_minus
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(total > 0, (t_plus - t_minus) / total, 0.0)
    return r.reshape(()) if np.ndim(differences) == 1 else r


def rank_biserial_interval(
    differences: np.ndarray,
    *,
    rng: np.random.Generator,
    n_bootstrap: int = 2000,
    confidence: float = 0.95,
) -> tuple[float, float]:
    """Percentile bootstrap interval of the rank-biserial r, resampling participants."""
    d = np.asarray(differences, dtype=float)
    d = d[np.isfinite(d)]
    if d.size < 2:
        return (np.nan, np.nan)
    resampled = d[rng.integers(0, d.size, size=(n_bootstrap, d.size))]
    r = rank_biserial(resampled)
    tail = 50 * (1 - confidence)
    low, high = np.percentile(r, [tail, 100 - tail])
    return float(low), float(high)


@dataclass(frozen=True, kw_only=True)
class MeanInterval:
    """A mean with its Student-t interval."""

    mean: float
    low: float
    high: float
    n: int


def mean_t_interval(values: np.ndarray, confidence: float = 0.95) -> MeanInterval:
    """Mean and t interval of the finite values (NaN bounds with fewer than two).

    Applied to paired differences it is the paired mean difference and its interval.
    """
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return MeanInterval(mean=np.nan, low=np.nan, high=np.nan, n=0)
    mean = float(x.mean())
    if x.size < 2:
        return MeanInterval(mean=mean, low=np.nan, high=np.nan, n=1)
    half = stats.t.ppf(0.5 + confidence / 2, x.size - 1) * x.std(ddof=1) / np.sqrt(x.size)
    return MeanInterval(mean=mean, low=float(mean - half), high=float(mean + half), n=int(x.size))


def holm(p_values: np.ndarray) -> np.ndarray:
    """Holm step-down adjusted p-values (statsmodels ``multipletests``); NaN entries stay NaN."""
    p = np.asarray(p_values, dtype=float)
    adjusted = np.full(p.shape, np.nan)
    finite = np.isfinite(p)
    if finite.any():
        adjusted[finite] = multipletests(p[finite], method="holm")[1]
    return adjusted
