"""Psychometric fits: parameter recovery, data forms, likelihood, and interval coverage."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import optimize, special, stats

from analysis.psychometric import fit_psychometric, identification_note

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
    not bad luck. The width interval under-covers (200 replications, 1000 refits: 0.90 for the
    normal, 0.855 for the Weibull; the lapse bound biases the width). Its bar, 40 of 50, only
    guards against gross under-coverage: a true 0.70 passes it with P = 0.08, a true 0.855
    with P = 0.90 (the seed is fixed, so the test is deterministic).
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


# The example of issue 17: a step between 0.1375 and 0.3125 with one level in between.
STEP_LEVELS = np.array([0.05, 0.1375, 0.225, 0.3125, 0.4])
STEP_YES = np.array([0, 0, 23, 40, 40])


def _brute_profile_limits(levels, n_yes, n) -> tuple[float, float, float]:
    """Independent 95 % profile-likelihood limits of the step example (normal, no guess or
    lapse): threshold low, threshold high and width high, by a dense grid over b and brentq."""
    b_grid = np.exp(np.linspace(np.log(3.5e-4), np.log(3.5), 4000))

    def log_likelihood(a, b):
        p = np.clip(special.ndtr((levels[:, None] - a) / b), 1e-300, 1 - 1e-16)
        return (n_yes[:, None] * np.log(p) + (n - n_yes)[:, None] * np.log1p(-p)).sum(axis=0)

    # The supremum, approached as b -> 0: 0 and 1 at the outer levels, 23/40 at 0.225.
    best = 23 * np.log(23 / 40) + 17 * np.log(17 / 40)
    cut = stats.chi2.ppf(0.95, 1) / 2
    drop_a = lambda a: best - log_likelihood(a, b_grid).max() - cut  # noqa: E731
    low = optimize.brentq(drop_a, 0.19, 0.222)
    high = optimize.brentq(drop_a, 0.226, 0.25)

    def drop_b(b):
        fit = optimize.minimize_scalar(
            lambda a: -log_likelihood(a, np.array([b]))[0],
            bounds=(0.1, 0.35),
            method="bounded",
            options={"xatol": 1e-12},
        )
        return best + fit.fun - cut

    width_high = optimize.brentq(drop_b, 0.01, 0.2) * 2 * stats.norm.ppf(0.95)
    return low, high, width_high


def test_step_like_example_is_flagged_with_profile_likelihood_limits() -> None:
    fit = fit_psychometric(STEP_LEVELS, STEP_YES, 40, guess=0.0, lapse=0.0, scale="linear")
    # The log-likelihood is flat along the slope: it says so, and the estimate is the bound.
    assert fit.not_identified == ("width", "slope")
    assert fit.at_bound == ("log_scale",)
    assert fit.log_likelihood == pytest.approx(23 * np.log(23 / 40) + 17 * np.log(17 / 40))
    assert fit.interval_method == "profile likelihood" and fit.n_bootstrap == 0
    low, high, width_high = _brute_profile_limits(STEP_LEVELS, STEP_YES, 40)
    assert fit.threshold_ci == pytest.approx((low, high), abs=2e-4)
    assert fit.width_ci[0] == 0.0  # open: any steeper function fits as well
    assert fit.width_ci[1] == pytest.approx(width_high, rel=2e-3)


def test_step_like_example_is_flagged_on_the_log_scale_too() -> None:
    fit = fit_psychometric(STEP_LEVELS, STEP_YES, 40, guess=0.0, lapse=0.0, scale="log")
    assert fit.not_identified == ("width", "slope")
    assert 0 < fit.threshold_ci[0] < 0.225 < fit.threshold_ci[1] < 0.3125
    assert fit.width_ci[0] == 0.0 and 0 < fit.width_ci[1] < 0.3


def test_data_at_the_guess_rate_leave_the_threshold_open_above() -> None:
    # Never a "yes": any threshold above the levels fits; only a lower limit is known.
    fit = fit_psychometric(LEVELS, np.zeros(LEVELS.size), 20, guess=0.0, lapse=0.0)
    assert "threshold" in fit.not_identified
    assert fit.threshold_ci[1] == np.inf and np.isfinite(fit.threshold_ci[0])
    note = identification_note(
        {
            "participant": "P3",
            "condition": "C1",
            "stimulus_parameter": "u_b_m_s",
            "not_identified": list(fit.not_identified),
            "threshold_ci_low": fit.threshold_ci[0],
            "threshold_ci_high": None,  # as stats.json writes inf
            "width_ci_low": fit.width_ci[0],
            "width_ci_high": fit.width_ci[1],
            "at_bound": ";".join(fit.at_bound),
            "ci_level": 0.95,
        }
    )
    assert note is not None and note.startswith("P3, C1 / U_B: ")
    assert f"any threshold above {fit.threshold_ci[0]:.3g} m/s" in note


def _glm_probit(levels: np.ndarray, n_yes: np.ndarray, n: np.ndarray) -> np.ndarray:
    import statsmodels.api as sm

    design = sm.add_constant(levels)
    response = np.column_stack([n_yes, n - n_yes])
    glm = sm.GLM(response, design, family=sm.families.Binomial(sm.families.links.Probit()))
    return glm.fit(tol=1e-12).params


@pytest.mark.parametrize("scale", ["linear", "log"])
def test_well_sampled_fit_is_identified_and_agrees_with_a_probit_glm(scale: str) -> None:
    rng = np.random.default_rng(12)
    n = np.full(LEVELS.size, 60)
    y = rng.binomial(n, _normal_psi(LEVELS, 1.0, 0.3, 0.0, 0.0))
    fit = fit_psychometric(LEVELS, y, n, guess=0.0, lapse=0.0, scale=scale, bootstrap=200)
    assert fit.not_identified == () and fit.at_bound == ()
    assert fit.interval_method == "parametric bootstrap"
    intercept, coefficient = _glm_probit(np.log(LEVELS) if scale == "log" else LEVELS, y, n)
    # Probit P = Phi(b0 + b1 t): threshold t = -b0 / b1, slope dP/dx = phi(0) b1 dt/dx there.
    threshold = -intercept / coefficient
    slope = stats.norm.pdf(0) * coefficient
    if scale == "log":
        threshold = np.exp(threshold)
        slope /= threshold
    assert fit.threshold == pytest.approx(threshold, rel=1e-5)
    assert fit.slope == pytest.approx(slope, rel=1e-4)
    assert identification_note({"not_identified": list(fit.not_identified)}) is None


# P02-like: 10 trials at each of the ub_threshold protocol's levels, threshold close to the
# lowest level, false alarms fitted. On a linear axis the intervals cross 0 m/s.
P02_LEVELS = np.array([0.05, 0.1, 0.15, 0.2, 0.3, 0.4])
P02_LIKE = [np.array([7, 8, 8, 10, 10, 10]), np.array([4, 8, 9, 10, 8, 10])]


@pytest.mark.parametrize("n_yes", P02_LIKE)
def test_no_interval_of_an_amplitude_goes_below_zero_on_the_log_scale(n_yes) -> None:
    linear = fit_psychometric(P02_LEVELS, n_yes, 10, scale="linear", bootstrap=500, seed=0)
    assert linear.threshold_ci[0] < 0  # the defect of issue 17: an amplitude below 0 m/s
    fit = fit_psychometric(P02_LEVELS, n_yes, 10, scale="log", bootstrap=500, seed=0)
    assert fit.threshold > 0 and fit.width > 0
    assert fit.threshold_ci[0] >= 0 and fit.width_ci[0] >= 0
    assert fit.threshold_ci[0] <= fit.threshold <= fit.threshold_ci[1]


def test_scale_is_validated() -> None:
    with pytest.raises(ValueError, match="'scale' must be one of linear, log"):
        fit_psychometric(LEVELS, [1] * 7, 2, scale="logit", bootstrap=0)
    with pytest.raises(ValueError, match="the Weibull is defined on a log axis"):
        fit_psychometric(LEVELS, [1] * 7, 2, sigmoid="weibull", scale="linear", bootstrap=0)
    with pytest.raises(ValueError, match="positive levels"):
        fit_psychometric([-1.0, 0.0, 1.0], [0, 0, 1], 1, scale="log", bootstrap=0)


def test_identification_note_of_the_step_example_names_the_bound() -> None:
    fit = fit_psychometric(STEP_LEVELS, STEP_YES, 40, guess=0.0, lapse=0.0, scale="log")
    entry = {
        "participant": "P02",
        "condition": "C1",
        "stimulus_parameter": "u_b_m_s",
        "not_identified": list(fit.not_identified),
        "threshold_ci_low": fit.threshold_ci[0],
        "threshold_ci_high": fit.threshold_ci[1],
        "width_ci_low": fit.width_ci[0],
        "width_ci_high": fit.width_ci[1],
        "at_bound": ";".join(fit.at_bound),
        "ci_level": 0.95,
    }
    assert identification_note(entry) == (
        "P02, C1 / U_B: the slope and width are not identified: a step fits within the 95 % "
        f"profile-likelihood limit, so the data only say the width is below "
        f"{fit.width_ci[1]:.3g} m/s; the slope and width shown are the fit's search limits, "
        "not estimates."
    )
    # A flat function fitting as well: the width is bounded below only.
    flat = entry | {"width_ci_low": 0.02, "width_ci_high": None, "at_bound": ""}
    assert "the data only say the width is above 0.02 m/s" in identification_note(flat)
    assert identification_note(entry | {"not_identified": []}) is None


# Issue 24 item 8: protocols/ub_threshold.yaml's session (seed 7), yes of 10 at each U_B level
# per participant. Most are step-like, several with the step on a level (P04: 1, 7, 10, ...).
UBT_LEVELS = np.array([0.05, 0.1, 0.15, 0.2, 0.3, 0.4])
UBT_YES = {
    "P01": [2, 9, 9, 9, 10, 8],
    "P02": [1, 3, 7, 10, 10, 9],
    "P03": [1, 9, 10, 10, 10, 10],
    "P04": [1, 7, 10, 10, 10, 10],
    "P05": [0, 8, 10, 10, 10, 10],
    "P06": [0, 5, 10, 10, 10, 10],
    "P07": [4, 7, 10, 9, 10, 10],
    "P08": [0, 7, 10, 9, 10, 8],
    "P09": [6, 8, 8, 9, 10, 10],
    "P10": [1, 4, 9, 9, 9, 10],
}


def _binomial_ll(y, n, p) -> float:
    y, n, p = (np.asarray(v, dtype=float) for v in (y, n, p))
    return float((special.xlogy(y, p) + special.xlogy(n - y, 1 - p)).sum())


def _grid_ll(F: np.ndarray, lower, upper, y, n) -> np.ndarray:
    p = lower[:, None] + (upper - lower)[:, None] * F
    return (special.xlogy(y, p) + special.xlogy(n - y, 1 - p)).sum(axis=1)


def _best_guess_and_lapse(F: np.ndarray, y, n, sweeps: int = 8) -> np.ndarray:
    """max over guess in [0, 0.5] and 1 - lapse in [0.9, 1] of the log-likelihood at each row
    of F (the sigmoid at the levels). psi is affine in (guess, 1 - lapse), so the likelihood is
    concave in them: coordinate ascent, each coordinate by safeguarded Newton on its
    derivative within a shrinking bracket, the bounds themselves compared at the end."""
    lower, upper = np.zeros(F.shape[0]), np.ones(F.shape[0])
    for _ in range(sweeps):
        for which, bounds in ((0, (0.0, 0.5)), (1, (0.9, 1.0))):
            weight = 1 - F if which == 0 else F
            x = (lower if which == 0 else upper).copy()
            low, high = np.full(x.size, bounds[0]), np.full(x.size, bounds[1])
            for _ in range(12):
                g, u = (x, upper) if which == 0 else (lower, x)
                p = g[:, None] + (u - g)[:, None] * F
                with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                    first = np.where(y > 0, y / p, 0.0) - np.where(n > y, (n - y) / (1 - p), 0.0)
                    second = np.where(y > 0, y / p**2, 0.0) + np.where(
                        n > y, (n - y) / (1 - p) ** 2, 0.0
                    )
                    d1 = np.nan_to_num((first * weight).sum(axis=1), nan=0.0)
                    d2 = np.nan_to_num((second * weight**2).sum(axis=1), nan=np.inf)
                    newton = x + d1 / d2
                low, high = np.where(d1 > 0, x, low), np.where(d1 > 0, high, x)
                inside = np.isfinite(newton) & (newton > low) & (newton < high)
                x = np.where(inside, newton, 0.5 * (low + high))
            candidates = [x, np.full(x.size, bounds[0]), np.full(x.size, bounds[1])]
            values = np.vstack(
                [
                    _grid_ll(F, c, upper, y, n) if which == 0 else _grid_ll(F, lower, c, y, n)
                    for c in candidates
                ]
            )
            chosen = np.choose(np.argmax(values, axis=0), candidates)
            lower, upper = (chosen, upper) if which == 0 else (lower, chosen)
    return _grid_ll(F, lower, upper, y, n)


def _brute_force(levels, n_yes, n, cdf) -> tuple[float, dict[str, float]]:
    """Independent of analysis.psychometric: the maximum log-likelihood over a grid of
    (a, ln b), guess and lapse maximised exactly at each point, and the profile at the four
    ends of the search range the module documents (a within the tested log range extended by
    its span on both sides, b within [1e-3, 10] x the span). The grid of a is uniform plus,
    at each b, a fan of 25 points around each level (t_k + b z, |z| <= 3): the ridge of a step
    on that level, which a uniform grid misses."""
    t = np.log(levels)
    y = np.asarray(n_yes, dtype=float)
    n = np.broadcast_to(np.asarray(n, dtype=float), y.shape)
    span = t.max() - t.min()
    a_lo, a_hi = t.min() - span, t.max() + span
    log_b = np.linspace(np.log(1e-3 * span), np.log(10 * span), 41)
    a_rows, b_rows = [], []
    for value in log_b:
        a = np.concatenate(
            [
                np.linspace(a_lo, a_hi, 201),
                (t[:, None] + np.exp(value) * np.linspace(-3, 3, 25)).ravel(),
            ]
        )
        a = a[(a >= a_lo) & (a <= a_hi)]
        a_rows.append(a)
        b_rows.append(np.full(a.size, value))
    a, b = np.concatenate(a_rows), np.concatenate(b_rows)
    ll = _best_guess_and_lapse(cdf((t[None, :] - a[:, None]) / np.exp(b)[:, None]), y, n)
    ends = {
        "location low": ll[a == a_lo].max(),
        "location high": ll[a == a_hi].max(),
        "scale low": ll[b == log_b[0]].max(),
        "scale high": ll[b == log_b[-1]].max(),
    }
    return float(ll.max()), ends


def test_steps_on_a_level_fit_their_closed_form_supremum() -> None:
    # P04: a step on 0.1 m/s, 0.1 below it (the guess), 1 above, 0.7 on it: any steeper
    # function fits as well, so the width is not identified and is open down to 0.
    fit = fit_psychometric(UBT_LEVELS, UBT_YES["P04"], 10, scale="log", bootstrap=200)
    assert fit.log_likelihood == pytest.approx(
        _binomial_ll([1, 7, 40], [10, 10, 40], [0.1, 0.7, 1.0]), abs=1e-6
    )
    assert fit.not_identified == ("width", "slope")
    assert fit.interval_method == "profile likelihood"
    assert fit.width_ci[0] == 0.0
    assert fit.threshold == pytest.approx(0.1, rel=1e-2)
    assert fit.predict(UBT_LEVELS) == pytest.approx([0.1, 0.7, 1, 1, 1, 1], abs=1e-6)
    # P07: the maximum is the step on 0.1 m/s with guess 0.4 (4 of 10 at 0.05 m/s) and lapse
    # 1/40 (39 of 40 above): -17.515, not the smooth fit's -17.613 of issue 24.
    fit = fit_psychometric(UBT_LEVELS, UBT_YES["P07"], 10, scale="log", bootstrap=0)
    assert fit.log_likelihood == pytest.approx(
        _binomial_ll([4, 7, 39], [10, 10, 40], [0.4, 0.7, 39 / 40]), abs=1e-6
    )
    assert (fit.guess, fit.lapse) == pytest.approx((0.4, 0.025), abs=1e-6)
    # P05: 0, 8, 10, ...: the threshold's profile-likelihood interval (issue 24: the bootstrap
    # said [0.0922, 0.1000]); above 0.1 m/s F(0.1) < 0.5 costs 10 (0.8 ln 1.6 + 0.2 ln 0.4)
    # = 1.93 > 1.92, so the interval ends on the level.
    fit = fit_psychometric(UBT_LEVELS, UBT_YES["P05"], 10, scale="log", bootstrap=200)
    assert fit.not_identified == ("width", "slope")
    assert fit.threshold_ci == pytest.approx((0.0689, 0.1000), abs=5e-4)


def _on_level_step_supremum(n_yes: np.ndarray, n: np.ndarray, k: int) -> float | None:
    """The log-likelihood of a step on level k as b -> 0: the guess the pooled rate below,
    1 - lapse the pooled rate above (within [0, 0.5] and [0.9, 1]), level k at its own rate;
    None when that rate is not between them (a step between levels then fits better)."""
    guess = min(n_yes[:k].sum() / n[:k].sum(), 0.5) if k > 0 else 0.0
    top = max(n_yes[k + 1 :].sum() / n[k + 1 :].sum(), 0.9) if k < n.size - 1 else 1.0
    rate = n_yes[k] / n[k]
    if not guess < rate < top:
        return None
    p = np.r_[np.full(k, guess), rate, np.full(n.size - k - 1, top)]
    return _binomial_ll(n_yes, n, p)


def test_random_steps_on_levels_reach_their_supremum_and_are_flagged() -> None:
    """Data drawn from steps on a level (guess, lapse and F on the level random): the fit is at
    least as good as the closed-form step on that level, and when that step fits within
    chi2_1(0.95) / 2 of the maximum the width is not identified."""
    rng = np.random.default_rng(24)
    levels = np.geomspace(0.05, 0.4, 6)
    n = np.full(levels.size, 10.0)
    cut = stats.chi2.ppf(0.95, 1) / 2
    checked = flagged = 0
    for _ in range(30):
        k = int(rng.integers(0, levels.size))
        guess, lapse, on_level = rng.uniform(0, 0.3), rng.uniform(0, 0.08), rng.uniform(0.2, 0.8)
        psi = np.r_[np.full(k, guess), on_level, np.full(levels.size - k - 1, 1 - lapse)]
        n_yes = rng.binomial(10, psi).astype(float)
        supremum = _on_level_step_supremum(n_yes, n, k)
        if supremum is None:
            continue
        fit = fit_psychometric(levels, n_yes, n, scale="log", bootstrap=0)
        assert fit.log_likelihood >= supremum - 1e-6, n_yes
        if fit.log_likelihood - supremum < cut - 1e-3:
            assert "width" in fit.not_identified and fit.width_ci[0] == 0.0, n_yes
            flagged += 1
        checked += 1
    assert checked >= 20 and flagged >= 15


@pytest.mark.parametrize("participant", [*sorted(UBT_YES), "pooled"])
def test_ub_threshold_session_fits_match_a_brute_force_likelihood(participant: str) -> None:
    """The reported maximum is the maximum (at least the grid's, and at most a little above
    it: the grid resolves a smooth maximum to its 41 x 201 points and the ridge of a step to
    its fan of 25, within 0.02 of log-likelihood here) and the verdict is the
    grid's: not identified when the profile at a range end is within chi2_1(0.95) / 2 of the
    maximum. 9 of the 10 participants are step-like (issue 24 item 8); P09 (6 of 10 yes at
    the lowest level) is identified, its profile at the smallest b 1.977 below the maximum.
    Pooled, a step on 0.1 m/s is 1.23 below the maximum: not identified either."""
    # pooled: the report's fit of all ten as one observer, 100 trials a level
    pooled = participant == "pooled"
    yes = np.sum(list(UBT_YES.values()), axis=0) if pooled else UBT_YES[participant]
    n = 100 if pooled else 10
    fit = fit_psychometric(UBT_LEVELS, yes, n, scale="log", bootstrap=0)
    best, ends = _brute_force(UBT_LEVELS, yes, n, special.ndtr)
    assert best - 1e-6 <= fit.log_likelihood <= best + 0.05
    cut = stats.chi2.ppf(0.95, 1) / 2
    drop = {end: max(best, fit.log_likelihood) - value for end, value in ends.items()}
    # Away from the cut: a verdict the grid's resolution could flip is no check.
    assert all(abs(d - cut) > 0.03 for d in drop.values()), drop
    expected = (("width", "slope") if min(drop["scale low"], drop["scale high"]) < cut else ()) + (
        ("threshold",) if min(drop["location low"], drop["location high"]) < cut else ()
    )
    assert set(fit.not_identified) == set(expected), drop
    assert (participant != "P09") == ("width" in fit.not_identified)
