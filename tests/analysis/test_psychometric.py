"""Psychometric fits: parameter recovery, data forms, likelihood, and interval coverage."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import optimize, special, stats

from analysis.psychometric import fit_psychometric

LEVELS = np.linspace(0.4, 1.6, 7)


def _normal_psi(
    x: np.ndarray, threshold: float, sd: float, guess: float, lapse: float
) -> np.ndarray:
    return guess + (1 - guess - lapse) * special.ndtr((x - threshold) / sd)


def _weibull_psi(
    x: np.ndarray, scale: float, shape: float, guess: float, lapse: float
) -> np.ndarray:
    return guess + (1 - guess - lapse) * -np.expm1(-((x / scale) ** shape))


def test_recovers_parameters_from_expected_counts() -> None:
    # Expected counts (not samples) at a huge n: the maximum-likelihood estimate is the truth.
    n = np.full(LEVELS.size, 1e6)
    y = np.round(n * _normal_psi(LEVELS, 1.0, 0.3, 0.05, 0.02))
    fit = fit_psychometric(LEVELS, y, n, bootstrap=0)
    assert fit.threshold == pytest.approx(1.0, abs=1e-3)
    assert fit.width == pytest.approx(2 * stats.norm.ppf(0.95) * 0.3, rel=1e-3)
    assert (fit.guess, fit.lapse) == pytest.approx((0.05, 0.02), abs=1e-3)
    assert fit.slope == pytest.approx(0.93 * stats.norm.pdf(0) / 0.3, rel=1e-3)


@pytest.mark.parametrize("sigmoid", ["logistic", "weibull"])
def test_other_sigmoids_recover_their_midpoint(sigmoid: str) -> None:
    n = np.full(LEVELS.size, 1e6)
    if sigmoid == "logistic":
        psi = 0.02 + 0.96 * special.expit((LEVELS - 0.9) / 0.1)
        threshold, width = 0.9, 0.1 * 2 * np.log(19)
    else:
        psi = _weibull_psi(LEVELS, 1.1, 3.0, 0.02, 0.02)
        threshold = 1.1 * np.log(2) ** (1 / 3)
        width = 1.1 * ((-np.log(0.05)) ** (1 / 3) - (-np.log(0.95)) ** (1 / 3))
    fit = fit_psychometric(LEVELS, np.round(n * psi), n, sigmoid=sigmoid, bootstrap=0)
    assert fit.threshold == pytest.approx(threshold, rel=1e-3)
    assert fit.width == pytest.approx(width, rel=2e-3)
    assert fit.predict(fit.threshold)[0] == pytest.approx((1 + fit.guess - fit.lapse) / 2)


def test_per_trial_and_aggregated_data_give_the_same_fit() -> None:
    rng = np.random.default_rng(2)
    n = np.full(LEVELS.size, 30)
    y = rng.binomial(n, _normal_psi(LEVELS, 1.0, 0.3, 0.05, 0.02))
    aggregated = fit_psychometric(LEVELS, y, n, bootstrap=100, seed=4)
    levels = np.repeat(LEVELS, n)
    responses = np.concatenate(
        [np.r_[np.ones(k), np.zeros(m - k)] for k, m in zip(y, n, strict=True)]
    )
    order = rng.permutation(levels.size)  # trial order must not matter
    per_trial = fit_psychometric(levels[order], responses[order], 1, bootstrap=100, seed=4)
    assert per_trial.threshold == pytest.approx(aggregated.threshold, abs=1e-7)
    assert per_trial.log_likelihood == pytest.approx(aggregated.log_likelihood, abs=1e-8)
    assert per_trial.threshold_ci == pytest.approx(aggregated.threshold_ci, abs=1e-6)
    assert per_trial.n_trials == aggregated.n_trials == 210


def test_log_likelihood_is_the_bernoulli_likelihood_at_the_estimate() -> None:
    rng = np.random.default_rng(3)
    n = np.full(LEVELS.size, 25)
    y = rng.binomial(n, _normal_psi(LEVELS, 1.1, 0.2, 0.1, 0.0))
    fit = fit_psychometric(LEVELS, y, n, bootstrap=0)
    psi = fit.predict(LEVELS)
    assert fit.log_likelihood == pytest.approx(np.sum(y * np.log(psi) + (n - y) * np.log1p(-psi)))

    # An independent optimiser finds no better parameter set.
    def nll(theta: np.ndarray) -> float:
        p = np.clip(
            theta[2] + (1 - theta[2] - theta[3]) * special.ndtr((LEVELS - theta[0]) / theta[1]),
            1e-12,
            1 - 1e-12,
        )
        return -np.sum(y * np.log(p) + (n - y) * np.log1p(-p))

    best = optimize.minimize(
        nll,
        [1.0, 0.3, 0.05, 0.05],
        method="Nelder-Mead",
        bounds=[(0, 3), (1e-3, 5), (0, 0.5), (0, 0.1)],
        options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 20000},
    )
    assert -fit.log_likelihood <= best.fun + 1e-6


def test_fixed_guess_and_lapse_are_kept() -> None:
    rng = np.random.default_rng(5)
    n = np.full(LEVELS.size, 40)
    y = rng.binomial(n, _normal_psi(LEVELS, 1.0, 0.3, 0.5, 0.0))
    fit = fit_psychometric(LEVELS, y, n, guess=0.5, lapse=0.0, bootstrap=0)
    assert (fit.guess, fit.lapse) == (0.5, 0.0)
    assert not fit.guess_fitted and not fit.lapse_fitted
    assert fit.threshold == pytest.approx(1.0, abs=0.15)


def test_lapse_stays_within_its_bounds_and_is_flagged() -> None:
    # Top level at 70 % "yes": a lapse rate of 0.3 would fit best, the bound holds it at 0.1.
    n = np.full(LEVELS.size, 200)
    y = np.round(n * (0.0 + 0.7 * special.ndtr((LEVELS - 0.8) / 0.1)))
    fit = fit_psychometric(LEVELS, y, n, bootstrap=0)
    assert fit.lapse == pytest.approx(0.1)
    assert "lapse" in fit.at_bound


def test_staircase_like_data_with_many_levels() -> None:
    rng = np.random.default_rng(6)
    levels = rng.uniform(0.2, 2.0, size=400)  # every trial at its own level
    responses = rng.random(400) < _normal_psi(levels, 1.0, 0.25, 0.02, 0.01)
    fit = fit_psychometric(levels, responses, 1, bootstrap=200, seed=1)
    assert fit.n_levels == 400
    low, high = fit.threshold_ci
    assert low < 1.0 < high
    assert fit.bootstrap_converged > 0.95


def test_step_like_data_is_fitted_without_error() -> None:
    # 0 % "yes" below 1, 100 % above: the slope is unbounded, F' vanishes at every level and
    # the information matrix is singular; the fit must stop at the width bound, not crash.
    n = np.full(LEVELS.size, 10)
    y = np.where(LEVELS < 1.0, 0, 10)
    fit = fit_psychometric(LEVELS, y, n, bootstrap=200, seed=0)
    assert 0.8 < fit.threshold < 1.2
    assert fit.threshold_ci[0] <= fit.threshold <= fit.threshold_ci[1]


@pytest.mark.parametrize(
    ("levels", "n_yes", "n_trials", "kwargs", "message"),
    [
        ([1.0, 1.0], [1, 0], [2, 2], {}, "at least 2 distinct levels"),
        ([0.0, -1.0, 1.0], [0, 0, 1], [1, 1, 1], {"sigmoid": "weibull"}, "positive levels"),
        ([1.0, 2.0], [3, 0], [2, 2], {}, "'n_yes' must be integers between 0 and 'n_trials'"),
        ([1.0, np.nan], [1, 0], [2, 2], {}, "'levels' must be finite"),
        ([1.0, 2.0], [1, 0], [2, 2], {"sigmoid": "probit"}, "'sigmoid' must be one of"),
        ([1.0, 2.0], [1, 0], [2, 2], {"guess": 0.6, "lapse": 0.5}, "must be below 1"),
    ],
)
def test_invalid_input_is_rejected(levels, n_yes, n_trials, kwargs, message) -> None:
    with pytest.raises(ValueError, match=message):
        fit_psychometric(levels, n_yes, n_trials, bootstrap=0, **kwargs)


def test_bootstrap_is_reproducible_from_its_seed() -> None:
    n = np.full(LEVELS.size, 20)
    y = np.random.default_rng(8).binomial(n, _normal_psi(LEVELS, 1.0, 0.3, 0.05, 0.02))
    first = fit_psychometric(LEVELS, y, n, bootstrap=100, seed=11)
    second = fit_psychometric(LEVELS, y, n, bootstrap=100, seed=11)
    assert first == second


@pytest.mark.parametrize("sigmoid", ["normal", "weibull"])
def test_bootstrap_intervals_cover_the_generating_parameters(sigmoid: str) -> None:
    """Coverage simulation: 95 % intervals from 50 simulated experiments (7 levels x 40 trials,
    guess and lapse fitted) must contain the generating threshold and width about 95 % of the
    time. If the threshold intervals are right, the count covered is Binomial(50, 0.95); we
    require at least 42 (P = 0.0008 for correct intervals), so a failure means under-coverage,
    not bad luck. The percentile width interval under-covers a little (0.925 for the normal
    in a 200-replication run: the lapse bound biases the width); its bar is 40 of 50, which a
    true coverage of 0.92 misses with P = 0.002.
    """
    if sigmoid == "normal":
        psi = _normal_psi(LEVELS, 1.0, 0.3, 0.05, 0.02)
        threshold, width = 1.0, 2 * stats.norm.ppf(0.95) * 0.3
    else:
        psi = _weibull_psi(LEVELS, 1.1, 3.0, 0.05, 0.02)
        threshold = 1.1 * np.log(2) ** (1 / 3)
        width = 1.1 * ((-np.log(0.05)) ** (1 / 3) - (-np.log(0.95)) ** (1 / 3))
    rng = np.random.default_rng(2024)
    n = np.full(LEVELS.size, 40)
    covered_threshold = covered_width = 0
    replications = 50
    for replication in range(replications):
        fit = fit_psychometric(
            LEVELS, rng.binomial(n, psi), n, sigmoid=sigmoid, bootstrap=200, seed=replication
        )
        covered_threshold += fit.threshold_ci[0] <= threshold <= fit.threshold_ci[1]
        covered_width += fit.width_ci[0] <= width <= fit.width_ci[1]
    assert stats.binom.cdf(41, replications, 0.95) < 0.001
    assert stats.binom.cdf(39, replications, 0.92) < 0.01
    assert covered_threshold >= 42
    assert covered_width >= 40
