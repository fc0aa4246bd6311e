"""Psychometric function fits by maximum likelihood, with parametric-bootstrap intervals.

Model (Wichmann & Hill 2001a): psi(x) = guess + (1 - guess - lapse) F((t(x) - a) / b), with
F a normal, logistic or Gumbel ("weibull") cdf and t(x) the fitting scale: t(x) = x ("linear")
or t(x) = ln x ("log"). The Weibull is always on the log scale, so that F = 1 - exp(-(x /
lambda)^k) with a = ln lambda and b = 1 / k; a normal F on the log scale is the log-normal
psychometric function. A parameter with a positive domain (an amplitude, a force, a duration)
is fitted on the log scale, so that its threshold and every interval of it stay above 0; a
level x <= 0 sits at t = -inf, where psi = guess. In a yes/no task ``guess`` is the false-alarm
rate and is fitted by default; in n-AFC it is fixed at 1/n. ``lapse`` is fitted within [0, 0.1]
(Wichmann & Hill 2001a, section 2.2).

Reported, in stimulus-level units:
- threshold: the level where F = 0.5, the midpoint between guess and 1 - lapse;
- width: the distance between the levels where F = 0.05 and F = 0.95 (Schuett et al. 2016);
- slope: d psi / d x at the threshold.

The data may be aggregated (one row per level) or per trial (levels repeated, n_trials = 1, as
from an adaptive staircase): rows are pooled by level first, and the log-likelihood is the
Bernoulli one (no binomial coefficient), so both forms give the same fit and the same number.

The point estimate is the best of scipy.optimize's TNC and of a vectorised damped-Newton
iteration, from the best points of a grid of starts. The bootstrap refits B simulated data
sets at once with that same iteration, started at the estimate: one scipy fit costs 5-10 ms,
too slow for 1000 replicates per participant within the report's time budget.

Search ranges: the location a within the tested range extended by its span on both sides, the
scale b within [1e-3, 10] x the span (on the t axis). Intervals are percentile intervals of the
parametric bootstrap; in a 200-experiment simulation (7 levels x 40 trials, guess and lapse
fitted, 1000 refits) the 95 % intervals covered the generating threshold 95.5 % and width
90.0 % of the time for the normal (6 of the 200 fits were not identified and got
profile-likelihood intervals; without that check: 95.5 % and 88.5 %), 95.0 % and 85.5 % for
the Weibull (tests/analysis/test_psychometric.py runs a smaller version).

Identification. The data need not determine a and b: step-like data (every level at 0 or 100 %
but one) fit as well with any steeper function, and data that never leave the guess rate fit
with any threshold above the levels. The log-likelihood is then flat along that parameter and
the optimiser stops wherever its gradient test passes, so the "estimate" (and a bootstrap of
it) says nothing. Rule (practical identifiability, Raue et al. 2009, Bioinformatics 25:1923):
the profile log-likelihood of a and of ln b is computed on a grid over the whole search range;
a parameter is *not identified* when its profile-likelihood interval reaches an end of the
range, i.e. when the profile at that end is less than chi2_1(confidence) / 2 (1.92 for 95 %)
below the maximum. The range spans 4 decades of b and three times the tested range of a, so
an interval that reaches its end is unbounded for any practical purpose. Not-identified a
flags the threshold, not-identified b the width and the slope (``not_identified``). The
interval of a not-identified summary is its profile-likelihood interval instead of the
bootstrap's: open at the end the data do not bound (0 for a width or a log-scale threshold,
inf otherwise), its other end interpolated between grid points. A range end that fits as
well as the optimiser's estimate (the supremum of a step-like fit lies on the bound of b)
becomes the estimate, so that ``at_bound`` lists the parameters whose estimate is a bound.
The check costs the profile at the four range ends (benchmarks/psychometric.py); only a fit
that is not identified pays for the whole profile.

Steps on a level. A step between two levels fits them at the pooled rates on either side; a
step *on* a level t_k (a = t_k - b F^-1(F_k), b -> 0) fits that level at any rate between them,
so 1, 7, 10, 10, 10, 10 yes of 10 fits best as a step on the second level with 0.7 there. That
supremum is a ridge of width b in a, which neither a grid of smooth starts nor a profile started
from the estimate and the range's midpoint finds: the fit then stops short of the maximum and
the profile at the smallest b looks far below it, so a step looks identified (issue 24 item 8).
The maximum and every profiled value are therefore also started from each step-like fit the
levels allow (:func:`_step_starts`, :func:`_location_step_starts`), and the profile of a
includes the levels. tests/analysis/test_psychometric.py checks the maximum and the verdict
against a brute-force grid of the likelihood that knows nothing of this module.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from scipy import optimize, special, stats

from analysis.labels import parameter_label

Sigmoid = Literal["normal", "logistic", "weibull"]
SIGMOIDS: tuple[str, ...] = ("normal", "logistic", "weibull")
Scale = Literal["linear", "log"]
SCALES: tuple[str, ...] = ("linear", "log")
GUESS_BOUNDS = (0.0, 0.5)
LAPSE_BOUNDS = (0.0, 0.1)
WIDTH_ALPHA = 0.05  # width spans F = WIDTH_ALPHA .. 1 - WIDTH_ALPHA
_PSI_EPS = 1e-12  # keeps log(psi) finite when psi reaches 0 or 1 at a bound
_PARAMETERS = ("location", "log_scale", "guess", "lapse")
# The reported summaries each profiled parameter determines (module docstring).
_SUMMARIES_OF = {0: ("threshold",), 1: ("width", "slope")}
PROFILE_POINTS = 31  # grid points per profiled parameter, both ends of its range included
_STEP_STARTS = 2  # step-like starts kept per profiled value (_profile)


@dataclass(frozen=True, kw_only=True)
class PsychometricFit:
    """A fitted psychometric function; levels in the units of the data."""

    sigmoid: str
    scale_axis: str  # "linear" or "log": the axis t(x) the sigmoid is fitted on
    threshold: float
    width: float
    slope: float
    guess: float
    lapse: float
    guess_fitted: bool
    lapse_fitted: bool
    location: float  # a, on the t(x) axis
    scale: float  # b, on the t(x) axis
    log_likelihood: float
    n_trials: int
    n_levels: int
    threshold_ci: tuple[float, float]
    width_ci: tuple[float, float]
    ci_level: float
    # "parametric bootstrap", "profile likelihood" (when a summary is not identified) or "none"
    interval_method: str
    n_bootstrap: int  # bootstrap refits drawn (0 for profile-likelihood intervals)
    bootstrap_converged: float  # fraction of bootstrap refits that converged
    at_bound: tuple[str, ...]  # parameters of the estimate on a bound of their range
    not_identified: tuple[str, ...]  # summaries the data do not determine (module docstring)

    def predict(self, levels: np.ndarray | Sequence[float] | float) -> np.ndarray:
        """P(yes) at ``levels``."""
        theta = np.array([[self.location, np.log(self.scale), self.guess, self.lapse]])
        t = _axis(self.scale_axis, np.atleast_1d(np.asarray(levels, dtype=float)))
        return _psi_jacobian(self.sigmoid, theta, t)[0][0]


def fit_psychometric(
    levels: np.ndarray | Sequence[float],
    n_yes: np.ndarray | Sequence[float] | float,
    n_trials: np.ndarray | Sequence[float] | float,
    *,
    sigmoid: Sigmoid = "normal",
    scale: Scale | None = None,
    guess: float | None = None,
    lapse: float | None = None,
    bootstrap: int = 1000,
    confidence: float = 0.95,
    seed: int | np.random.SeedSequence | np.random.Generator | None = 0,
) -> PsychometricFit:
    """Fit psi to ``n_yes`` of ``n_trials`` at each of ``levels`` (arrays broadcast together).

    ``scale``: the axis the sigmoid is fitted on, "linear" or "log" (None: "log" for the
    Weibull, "linear" otherwise; use "log" for a parameter with a positive domain).
    ``guess``/``lapse``: a fixed value, or None to fit within :data:`GUESS_BOUNDS` /
    :data:`LAPSE_BOUNDS`. ``bootstrap``: number of parametric-bootstrap refits for the
    percentile intervals of threshold and width (0: no bootstrap; the profile-likelihood
    intervals of not-identified summaries are computed all the same). Raises ValueError for
    invalid data or fewer than two distinct usable levels.
    """
    if sigmoid not in SIGMOIDS:
        raise ValueError(f"'sigmoid' must be one of {', '.join(SIGMOIDS)} (got {sigmoid!r})")
    if scale is None:
        scale = "log" if sigmoid == "weibull" else "linear"
    if scale not in SCALES:
        raise ValueError(f"'scale' must be one of {', '.join(SCALES)} (got {scale!r})")
    if sigmoid == "weibull" and scale != "log":
        raise ValueError(
            f"the Weibull is defined on a log axis: 'scale' must be 'log' (got {scale!r})"
        )
    if not 0 < confidence < 1:
        raise ValueError(f"'confidence' must be in (0, 1) (got {confidence})")
    if bootstrap < 0:
        raise ValueError(f"'bootstrap' must be >= 0 (got {bootstrap})")
    t, y, n = _aggregate(scale, levels, n_yes, n_trials)

    finite_t = t[np.isfinite(t)]
    t_lo, t_hi = float(finite_t.min()), float(finite_t.max())
    span = t_hi - t_lo
    lo = np.array([t_lo - span, np.log(span * 1e-3), GUESS_BOUNDS[0], LAPSE_BOUNDS[0]])
    hi = np.array([t_hi + span, np.log(span * 10), GUESS_BOUNDS[1], LAPSE_BOUNDS[1]])
    for index, (name, value) in enumerate((("guess", guess), ("lapse", lapse))):
        if value is not None:
            if not 0 <= value < 1:
                raise ValueError(f"'{name}' must be in [0, 1) (got {value})")
            lo[2 + index] = hi[2 + index] = value
    if lo[2] + lo[3] >= 1:
        raise ValueError(f"'guess' + 'lapse' must be below 1 (got {lo[2]} + {lo[3]})")
    free = lo < hi

    theta_hat = _maximum_likelihood(sigmoid, t, y, n, lo, hi, free)
    # Identification needs the profile at the range ends only; the whole profile is computed
    # (below) only for the intervals of a fit that is not identified.
    range_ends = {
        index: _profile(
            sigmoid, t, y, n, lo, hi, theta_hat, index, np.array([lo[index], hi[index]])
        )
        for index in (0, 1)
    }
    theta_hat = _best_of_range_ends(sigmoid, t, y, n, theta_hat, range_ends)
    psi_hat = _psi_jacobian(sigmoid, theta_hat[None, :], t)[0][0]
    log_likelihood = -float(_nll(psi_hat[None, :], y[None, :], n)[0])
    threshold, width, slope = _summaries(sigmoid, scale, theta_hat[None, :])

    # Identification (module docstring): is the profile still within `cut` at a range end?
    cut = float(stats.chi2.ppf(confidence, 1)) / 2
    open_ends = {
        index: tuple(bool(v) for v in log_likelihood - profile_ll[[0, -1]] < cut)
        for index, (_, _, profile_ll) in range_ends.items()
    }
    not_identified = tuple(
        name for index in (0, 1) if any(open_ends[index]) for name in _SUMMARIES_OF[index]
    )

    threshold_ci = width_ci = (np.nan, np.nan)
    converged_fraction = np.nan
    interval_method = "none"
    if not_identified:
        # The bootstrap simulates from the estimate: from a step function every simulated data
        # set is step-like too, and its intervals only repeat where the optimiser stops. Both
        # intervals are then the profile-likelihood ones, open where the data set no bound.
        intervals = []
        for index in (0, 1):
            ends = _profile_interval(
                sigmoid,
                scale,
                (t, y, n, lo, hi),
                _profile(sigmoid, t, y, n, lo, hi, theta_hat, index),
                log_likelihood,
                cut,
                theta_hat,
                index,
            )
            open_low, open_high = open_ends[index]
            # The domain's ends: a threshold's is -inf, or 0 on the log scale; a width's is 0.
            low_end = float(_from_axis(scale, np.array(-np.inf))) if index == 0 else 0.0
            # A smaller b is a narrower function: the low end of b is the low end of the width.
            summary = 0 if index == 0 else 1
            intervals.append(
                (
                    low_end if open_low else ends[0][summary],
                    np.inf if open_high else ends[1][summary],
                )
            )
        threshold_ci, width_ci = intervals
        interval_method, bootstrap = "profile likelihood", 0
    elif bootstrap:
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        y_star = rng.binomial(n.astype(np.int64), psi_hat, size=(bootstrap, n.size)).astype(float)
        start = np.repeat(theta_hat[None, :], bootstrap, axis=0)
        theta_star, converged = _fit_batch(sigmoid, start, y_star, n, t, lo, hi, free)
        b_threshold, b_width, _ = _summaries(sigmoid, scale, theta_star)
        tail = 50 * (1 - confidence)
        threshold_ci = tuple(float(v) for v in np.percentile(b_threshold, [tail, 100 - tail]))
        width_ci = tuple(float(v) for v in np.percentile(b_width, [tail, 100 - tail]))
        converged_fraction = float(converged.mean())
        interval_method = "parametric bootstrap"

    tolerance = 1e-6 * np.maximum(1.0, np.abs(hi - lo))
    on_bound = free & ((theta_hat - lo < tolerance) | (hi - theta_hat < tolerance))
    at_bound = tuple(name for name, flag in zip(_PARAMETERS, on_bound, strict=True) if flag)
    return PsychometricFit(
        sigmoid=sigmoid,
        scale_axis=scale,
        threshold=float(threshold[0]),
        width=float(width[0]),
        slope=float(slope[0]),
        guess=float(theta_hat[2]),
        lapse=float(theta_hat[3]),
        guess_fitted=bool(free[2]),
        lapse_fitted=bool(free[3]),
        location=float(theta_hat[0]),
        scale=float(np.exp(theta_hat[1])),
        log_likelihood=log_likelihood,
        n_trials=int(n.sum()),
        n_levels=int(n.size),
        threshold_ci=threshold_ci,
        width_ci=width_ci,
        ci_level=confidence,
        interval_method=interval_method,
        n_bootstrap=bootstrap,
        bootstrap_converged=converged_fraction,
        at_bound=at_bound,
        not_identified=not_identified,
    )


def _aggregate(
    scale: str, levels: object, n_yes: object, n_trials: object
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate and pool rows by level: (t(level), n_yes, n_trials) per distinct level."""
    x, y, n = (np.asarray(v, dtype=float) for v in np.broadcast_arrays(levels, n_yes, n_trials))
    x, y, n = x.ravel(), y.ravel(), n.ravel()
    if not np.isfinite(x).all():
        raise ValueError("'levels' must be finite numbers")
    if not (np.isfinite(n).all() and (n >= 0).all() and (n == np.round(n)).all()):
        raise ValueError("'n_trials' must be non-negative integers")
    if not (
        np.isfinite(y).all() and (y >= 0).all() and (y <= n).all() and (y == np.round(y)).all()
    ):
        raise ValueError("'n_yes' must be integers between 0 and 'n_trials'")
    keep = n > 0
    unique, inverse = np.unique(x[keep], return_inverse=True)
    y_levels = np.bincount(inverse, weights=y[keep], minlength=unique.size)
    n_levels = np.bincount(inverse, weights=n[keep], minlength=unique.size)
    t = _axis(scale, unique)
    usable = np.unique(t[np.isfinite(t)])
    if usable.size < 2:
        what = "positive levels (a log scale is defined on x > 0)" if scale == "log" else "levels"
        raise ValueError(f"need at least 2 distinct {what} with trials (got {usable.size})")
    return t, y_levels, n_levels


def _axis(scale: str, levels: np.ndarray) -> np.ndarray:
    """t(x): the axis the sigmoid is fitted on; -inf for x <= 0 on the log axis."""
    if scale != "log":
        return levels
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(levels > 0, np.log(np.where(levels > 0, levels, 1.0)), -np.inf)


def _from_axis(scale: str, t: np.ndarray) -> np.ndarray:
    return np.exp(t) if scale == "log" else t


def _cdf(sigmoid: str, z: np.ndarray) -> np.ndarray:
    if sigmoid == "normal":
        return special.ndtr(z)
    if sigmoid == "logistic":
        return special.expit(z)
    with np.errstate(over="ignore"):  # exp(z) = inf far above threshold: F = 1, as it should
        return -np.expm1(-np.exp(z))  # Gumbel (minimum) cdf: the Weibull on a log axis


def _pdf(sigmoid: str, z: np.ndarray) -> np.ndarray:
    if sigmoid == "normal":
        return np.exp(-0.5 * z * z) / np.sqrt(2 * np.pi)
    if sigmoid == "logistic":
        return special.expit(z) * special.expit(-z)
    with np.errstate(over="ignore"):
        return np.exp(z - np.exp(z))


def _ppf(sigmoid: str, p: float) -> float:
    return float(_ppf_array(sigmoid, np.array(p)))


def _ppf_array(sigmoid: str, p: np.ndarray) -> np.ndarray:
    if sigmoid == "normal":
        return special.ndtri(p)
    if sigmoid == "logistic":
        return special.logit(p)
    return np.log(-np.log1p(-p))


def _psi_jacobian(sigmoid: str, theta: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """psi (B, L) and d psi / d theta (B, L, 4) for parameter rows theta = (a, ln b, g, l)."""
    a, b = theta[:, 0:1], np.exp(theta[:, 1:2])
    guess, lapse = theta[:, 2:3], theta[:, 3:4]
    z = (t[None, :] - a) / b
    F, f = _cdf(sigmoid, z), _pdf(sigmoid, z)
    span = 1 - guess - lapse
    psi = guess + span * F
    # At t = -inf (Weibull, x <= 0) psi = guess exactly and z * f is 0 * inf: use its limit 0.
    with np.errstate(invalid="ignore"):
        z_f = np.where(np.isfinite(z), z * f, 0.0)
    jacobian = np.stack([-span * f / b, -span * z_f, 1 - F, -F], axis=-1)
    return psi, jacobian


def _nll(psi: np.ndarray, y: np.ndarray, n: np.ndarray) -> np.ndarray:
    p = np.clip(psi, _PSI_EPS, 1 - _PSI_EPS)
    return -(y * np.log(p) + (n - y) * np.log1p(-p)).sum(axis=-1)


def _pdf_derivative(sigmoid: str, z: np.ndarray, F: np.ndarray, f: np.ndarray) -> np.ndarray:
    """dF'/dz, for the Hessian."""
    if sigmoid == "normal":
        return np.where(np.isfinite(z), -z * f, 0.0)
    if sigmoid == "logistic":
        return f * (1 - 2 * F)
    with np.errstate(over="ignore", invalid="ignore"):
        return np.where(np.isfinite(z), f * (1 - np.exp(z)), 0.0)


def _nll_gradient_hessian(
    sigmoid: str,
    theta: np.ndarray,
    y: np.ndarray,
    n: np.ndarray,
    t: np.ndarray,
    *,
    with_hessian: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Negative log-likelihood (B,), gradient (B, 4), Fisher information and observed Hessian
    (B, 4, 4 each).

    With psi = g + s F(z), s = 1 - g - l, z = (t - a) / b, b = e^beta, the non-zero second
    derivatives of psi are d2/da2 = s F''/b^2, d2/da dbeta = s (z F'' + F')/b,
    d2/dbeta2 = s z (z F'' + F'), d2/da dg = d2/da dl = F'/b, d2/dbeta dg = d2/dbeta dl = z F'.
    ``with_hessian=False`` skips the two matrices (None), for a first-order optimiser.
    """
    a, b = theta[:, 0:1], np.exp(theta[:, 1:2])
    span = 1 - theta[:, 2:3] - theta[:, 3:4]
    z = (t[None, :] - a) / b
    F, f = _cdf(sigmoid, z), _pdf(sigmoid, z)
    df = _pdf_derivative(sigmoid, z, F, f)
    finite = np.isfinite(z)
    # At t = -inf (Weibull, x <= 0) psi = guess exactly and z * f is 0 * inf: use its limit 0.
    with np.errstate(invalid="ignore"):
        z_f = np.where(finite, z * f, 0.0)
        z_df = np.where(finite, z * df, 0.0)
        z_z_df_f = np.where(finite, z * (z_df + f), 0.0)
    psi = theta[:, 2:3] + span * F
    jacobian = np.stack([-span * f / b, -span * z_f, 1 - F, -F], axis=-1)

    p = np.clip(psi, _PSI_EPS, 1 - _PSI_EPS)
    variance = p * (1 - p)
    nll = -(y * np.log(p) + (n - y) * np.log1p(-p)).sum(axis=-1)
    residual = (n * p - y) / variance
    gradient = np.einsum("bl,blp->bp", residual, jacobian)
    if not with_hessian:
        return nll, gradient, None, None
    information = np.einsum("bl,blp,blq->bpq", n / variance, jacobian, jacobian)

    second = np.zeros(z.shape + (4, 4))
    second[..., 0, 0] = span * df / b**2
    second[..., 0, 1] = second[..., 1, 0] = span * (z_df + f) / b
    second[..., 1, 1] = span * z_z_df_f
    second[..., 0, 2] = second[..., 2, 0] = second[..., 0, 3] = second[..., 3, 0] = f / b
    second[..., 1, 2] = second[..., 2, 1] = second[..., 1, 3] = second[..., 3, 1] = z_f
    curvature = y / p**2 + (n - y) / (1 - p) ** 2
    hessian = np.einsum("bl,blp,blq->bpq", curvature, jacobian, jacobian) + np.einsum(
        "bl,blpq->bpq", residual, second
    )
    return nll, gradient, information, hessian


def _maximum_likelihood(
    sigmoid: str,
    t: np.ndarray,
    y: np.ndarray,
    n: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    free: np.ndarray,
) -> np.ndarray:
    """The best of scipy.optimize's bounded truncated Newton (TNC) from the best point of a
    start grid and of the damped-Newton iteration from the five best grid points and from
    every step-like fit (:func:`_step_starts`).

    The likelihood can be multimodal when guess, lapse and a shallow slope trade off, so one
    start is not enough; two different optimisers guard against one stopping early. TNC rather
    than L-BFGS-B: on a loaded multi-core machine L-BFGS-B's BLAS calls cost up to 100 ms per
    fit here (OpenBLAS thread start-up on 4-vectors), TNC about 10 ms.
    """
    finite_t = t[np.isfinite(t)]
    t_lo, t_hi = finite_t.min(), finite_t.max()
    span = t_hi - t_lo
    a_grid = np.linspace(t_lo, t_hi, 9)
    log_b_grid = np.log(span * np.array([0.02, 0.05, 0.1, 0.2, 0.5, 1.0]))
    g0 = lo[2] if not free[2] else 0.02
    l0 = lo[3] if not free[3] else 0.02
    grid = np.array([[a, lb, g0, l0] for a in a_grid for lb in log_b_grid])
    grid = np.clip(grid, lo, hi)
    psi, _ = _psi_jacobian(sigmoid, grid, t)
    starts = grid[np.argsort(_nll(psi, y[None, :], n))[:5]]

    free_index = np.flatnonzero(free)

    def objective(x: np.ndarray) -> tuple[float, np.ndarray]:
        theta = lo.copy()
        theta[free_index] = x
        nll, gradient, _, _ = _nll_gradient_hessian(
            sigmoid, theta[None, :], y[None, :], n, t, with_hessian=False
        )
        return float(nll[0]), gradient[0, free_index]

    result = optimize.minimize(
        objective,
        starts[0, free_index],
        jac=True,
        method="TNC",
        bounds=list(zip(lo[free_index], hi[free_index], strict=True)),
    )
    scipy_theta = lo.copy()
    scipy_theta[free_index] = result.x
    # TNC stops at a looser tolerance than the Newton iteration the bootstrap uses: polish
    # its result, so that refitting the original data from the estimate returns it. The
    # step-like fits join the starts: their supremum (b at its bound, g and l the pooled
    # rates on either side) is where neither optimiser goes from the smooth grid above.
    steps = _step_starts(sigmoid, t, y, n, lo, hi, np.array([lo[1]]))
    candidates, _ = _fit_batch(
        sigmoid, np.vstack([scipy_theta, starts, steps]), y[None, :], n, t, lo, hi, free
    )
    psi, _ = _psi_jacobian(sigmoid, candidates, t)
    return candidates[int(np.argmin(_nll(psi, y[None, :], n)))]


def _fit_batch(
    sigmoid: str,
    theta0: np.ndarray,
    y: np.ndarray,
    n: np.ndarray,
    t: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    free: np.ndarray,
    *,
    max_iterations: int = 100,
) -> tuple[np.ndarray, np.ndarray]:
    """Maximise the likelihood of each row of ``y`` at once (projected, damped Newton).

    Each step solves (H + lambda diag I) d = -g, with H the observed Hessian where it is
    positive definite (quadratic convergence near the optimum, also when the model misfits)
    and the Fisher information I elsewhere (always positive semi-definite, so a descent
    direction). A parameter on a bound whose gradient points outwards is held fixed for that
    step (the active set of projected Newton methods, Bertsekas 1982). A step is kept only if
    it lowers the negative log-likelihood; otherwise lambda grows tenfold (Levenberg-Marquardt).
    Returns the parameters and which rows converged.
    """
    count = theta0.shape[0]
    # Bounds are one row for all, or one row per fit (a profile fixes a different value in each).
    lo, hi = np.broadcast_to(lo, theta0.shape), np.broadcast_to(hi, theta0.shape)
    free = np.broadcast_to(free, theta0.shape)
    theta = np.clip(theta0.astype(float), lo, hi)
    y = np.broadcast_to(y, (count, n.size))
    converged = np.zeros(count, dtype=bool)
    damping = np.full(count, 1e-3)
    nll, gradient, information, hessian = _nll_gradient_hessian(sigmoid, theta, y, n, t)
    eye = np.eye(theta.shape[1])
    bound_tolerance = 1e-10 * np.maximum(1.0, np.abs(hi - lo))
    # Work on the rows still iterating only: most converge in a few steps, a few (flat
    # likelihoods) take many more, and they should not make every row pay for them.
    rows = np.arange(count)
    for _ in range(max_iterations):
        th, g = theta[rows], gradient[rows]
        lo_r, hi_r, tolerance_r = lo[rows], hi[rows], bound_tolerance[rows]
        inactive = (
            ~free[rows]
            | ((th - lo_r <= tolerance_r) & (g > 0))
            | ((hi_r - th <= tolerance_r) & (g < 0))
        )
        projected = np.where(inactive, 0.0, g)
        diagonal = np.maximum(np.einsum("bpp->bp", information[rows]), 1e-300)
        # Gradient in units of its standard error: below 1e-4 the estimate is within 1e-4
        # standard errors of the optimum, far below the bootstrap's own resolution. A gradient
        # below 1e-9 in absolute terms counts too: along a direction without information (a
        # step-like fit's location between two levels) the scaled test is 0 / 0.
        negligible = (np.abs(projected) < 1e-4 * np.sqrt(diagonal)) | (np.abs(projected) < 1e-9)
        done = negligible.all(axis=1)
        converged[rows[done]] = True
        rows, th, projected, inactive = rows[~done], th[~done], projected[~done], inactive[~done]
        diagonal, lo_r, hi_r = diagonal[~done], lo_r[~done], hi_r[~done]
        if rows.size == 0:
            break
        keep = ~inactive
        both = keep[:, :, None] & keep[:, None, :]
        curvature = (
            np.where(both, hessian[rows], 0.0) + np.where(inactive, 1.0, 0.0)[:, :, None] * eye
        )
        positive = np.linalg.eigvalsh(curvature)[:, 0] > 0
        curvature = np.where(
            positive[:, None, None],
            curvature,
            np.where(both, information[rows], 0.0) + np.where(inactive, 1.0, 0.0)[:, :, None] * eye,
        )
        # Damp along the information's diagonal, floored so that a parameter without influence
        # (F' = 0 at every level of a step-like fit) still gets a non-singular system.
        # Only free parameters set the scale: a parameter held on its bound can have a huge
        # information (psi = 1 - lapse = 1 exactly) that would freeze all the others.
        floor = 1e-12 * np.maximum(np.where(keep, diagonal, 0.0).max(axis=1, keepdims=True), 1.0)
        ridge = np.where(keep, damping[rows, None] * np.maximum(diagonal, floor) + floor, 0.0)
        system = curvature + ridge[:, :, None] * eye
        step = -np.linalg.solve(system, projected[:, :, None])[:, :, 0]
        candidate = np.clip(th + step, lo_r, hi_r)
        c_nll, c_gradient, c_information, c_hessian = _nll_gradient_hessian(
            sigmoid, candidate, y[rows], n, t
        )
        better = c_nll <= nll[rows]
        # An accepted step that no longer changes the likelihood is convergence too: it covers
        # flat directions (e.g. a threshold outside the levels tested) where the gradient
        # test is slow to pass.
        stalled = better & (nll[rows] - c_nll <= 1e-12 * np.maximum(1.0, np.abs(c_nll)))
        stalled &= np.max(np.abs(candidate - th), axis=1) < 1e-8
        accepted = rows[better]
        theta[accepted] = candidate[better]
        nll[accepted] = c_nll[better]
        gradient[accepted] = c_gradient[better]
        information[accepted] = c_information[better]
        hessian[accepted] = c_hessian[better]
        damping[rows] = np.where(better, damping[rows] / 10, damping[rows] * 10)
        # Damping this large means no descent direction is left: a (possibly flat) optimum.
        finished = stalled | (damping[rows] > 1e12)
        converged[rows[finished]] = True
        rows = rows[~finished]
        if rows.size == 0:
            break
    return theta, converged


def _summaries(
    sigmoid: str, scale: str, theta: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Threshold, width and slope (level units) for parameter rows theta = (a, ln b, g, l)."""
    a, b = theta[:, 0], np.exp(theta[:, 1])
    span = 1 - theta[:, 2] - theta[:, 3]
    z_mid = _ppf(sigmoid, 0.5)
    threshold = _from_axis(scale, a + b * z_mid)
    width = _from_axis(scale, a + b * _ppf(sigmoid, 1 - WIDTH_ALPHA)) - _from_axis(
        scale, a + b * _ppf(sigmoid, WIDTH_ALPHA)
    )
    slope = span * _pdf(sigmoid, np.array(z_mid)) / b
    if scale == "log":
        slope = slope / threshold  # chain rule: dt/dx = 1/x on the log axis
    return threshold, width, slope


def _profile(
    sigmoid: str,
    t: np.ndarray,
    y: np.ndarray,
    n: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    theta_hat: np.ndarray,
    index: int,
    values: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Profile log-likelihood of parameter ``index`` (0: a, 1: ln b) at ``values`` (default:
    :data:`PROFILE_POINTS` over its search range, both ends included, and for a the tested
    levels too, where a step-like profile peaks).

    Returns the values, the maximising parameters at each value (K, 4) and the profile
    log-likelihood (K,). Each value is fitted from several starts at once, so that a start
    far from the data does not leave the profile at a poor local maximum, which would make a
    flat direction look identified: the other parameter of (a, ln b) from the estimate and
    from the tested range, and every step-like fit the value allows (:func:`_step_starts`,
    :func:`_location_step_starts`): a step that sits on a level is a narrow ridge of the
    likelihood that no smooth start reaches.
    """
    finite_t = t[np.isfinite(t)]
    if values is None:
        values = np.linspace(lo[index], hi[index], PROFILE_POINTS)
        if index == 0:
            inside = finite_t[(finite_t > lo[0]) & (finite_t < hi[0])]
            values = np.unique(np.concatenate([values, inside]))
    points = values.size
    t_lo, t_hi = float(finite_t.min()), float(finite_t.max())
    other = 1 - index
    if index == 0:
        # b from the estimate and at 3 % and 30 % of the tested range: where F' is 0 at every
        # level (b far below the level spacing) the gradient in b is 0 too, and a start there
        # would stay.
        alternatives = [theta_hat[1], *np.log((t_hi - t_lo) * np.array([0.03, 0.3]))]
        steps = _location_step_starts(sigmoid, t, y, n, lo, hi, values)
    else:
        alternatives = [theta_hat[0], 0.5 * (t_lo + t_hi)]
        steps = _step_starts(sigmoid, t, y, n, lo, hi, values).reshape(points, -1, 4)
    starts = np.tile(theta_hat, (len(alternatives), points, 1))
    starts[:, :, index] = values
    for k, value in enumerate(alternatives):
        starts[k, :, other] = value
    # The step-like starts already hold their family's best guess and lapse: the two that fit
    # best at each value are enough, and keep the profile's cost near that of the smooth starts.
    steps[:, :, index] = values[:, None]
    psi, _ = _psi_jacobian(sigmoid, steps.reshape(-1, 4), t)
    order = np.argsort(_nll(psi, y[None, :], n).reshape(points, -1), axis=1)[:, :_STEP_STARTS]
    steps = np.take_along_axis(steps, order[:, :, None], axis=1)
    starts = np.concatenate([starts, steps.transpose(1, 0, 2)])
    count = starts.shape[0]
    starts = starts.reshape(-1, theta_hat.size)
    row_lo = np.tile(lo, (starts.shape[0], 1))
    row_hi = np.tile(hi, (starts.shape[0], 1))
    row_lo[:, index] = row_hi[:, index] = starts[:, index]
    theta, _ = _fit_batch(sigmoid, starts, y[None, :], n, t, row_lo, row_hi, row_lo < row_hi)
    psi, _ = _psi_jacobian(sigmoid, theta, t)
    log_likelihood = -_nll(psi, y[None, :], n).reshape(count, points)
    best = np.argmax(log_likelihood, axis=0)
    columns = np.arange(points)
    path = theta.reshape(count, points, -1)[best, columns]
    return values, path, log_likelihood[best, columns]


def _pooled_rate(y: np.ndarray, n: np.ndarray, low: float, high: float) -> float:
    """The rate of ``y`` in ``n`` clipped to [low, high]; ``low`` when there are no trials."""
    total = float(n.sum())
    return low if total == 0 else min(max(float(y.sum()) / total, low), high)


def _step_sides(
    y: np.ndarray, n: np.ndarray, lo: np.ndarray, hi: np.ndarray, below: np.ndarray
) -> tuple[float, float]:
    """(guess, lapse) of a step with the levels ``below`` (a mask) at the guess rate and the
    others at 1 - lapse: the pooled rates on each side, within their bounds."""
    guess = _pooled_rate(y[below], n[below], lo[2], hi[2])
    lapse = 1 - _pooled_rate(y[~below], n[~below], 1 - hi[3], 1 - lo[3])
    return guess, lapse


def _step_starts(
    sigmoid: str,
    t: np.ndarray,
    y: np.ndarray,
    n: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    log_b: np.ndarray,
) -> np.ndarray:
    """Step-like parameter rows at each scale ``log_b``: shape (len(log_b) * S, 4).

    A step (b far below the level spacing) has psi = guess below a and 1 - lapse above; its
    likelihood is highest with guess and lapse the pooled rates on either side. The step is
    either between two levels (S includes one per gap and one beyond each end), or on a level
    t_k, where F(t_k) can take any value: a = t_k - b F^-1(F_k) with F_k chosen so that
    psi(t_k) is the observed rate there (when that rate lies between the two sides' rates;
    otherwise a step between levels fits better). At the smallest b these are the supremum
    of the step-like fits, which smooth starts miss (item 8 of issue 24: 1, 7, 10, 10, 10, 10
    yes of 10 fits best as a step on the second level).
    """
    rows = []
    finite = np.isfinite(t)
    levels = np.flatnonzero(finite)  # t is sorted (np.unique), -inf levels first
    span = float(t[finite].max() - t[finite].min())
    for k in range(levels[0], t.size + 1):
        # Between t[k-1] and t[k]; before the first finite level and after the last.
        below = np.arange(t.size) < k
        guess, lapse = _step_sides(y, n, lo, hi, below)
        if k == levels[0]:
            a = t[k] - 0.5 * span
        elif k == t.size:
            a = t[-1] + 0.5 * span
        else:
            a = 0.5 * (t[k - 1] + t[k])
        rows.append((a, np.nan, guess, lapse))
    for k in levels:
        # On t[k]: guess and lapse from the levels strictly below and above.
        others = np.arange(t.size) != k
        below = np.arange(t.size) < k
        guess = _pooled_rate(y[others & below], n[others & below], lo[2], hi[2])
        lapse = 1 - _pooled_rate(y[others & ~below], n[others & ~below], 1 - hi[3], 1 - lo[3])
        rate = y[k] / n[k]
        if guess < rate < 1 - lapse:
            rows.append((t[k], (rate - guess) / (1 - guess - lapse), guess, lapse))
    template = np.array(rows)  # column 1 holds F_k for an on-level step, NaN between levels
    on_level = np.isfinite(template[:, 1])
    z = np.zeros(template.shape[0])
    z[on_level] = _ppf_array(sigmoid, template[on_level, 1])
    out = np.repeat(template[None, :, :], log_b.size, axis=0)
    out[:, :, 1] = log_b[:, None]
    out[:, :, 0] = template[None, :, 0] - np.exp(log_b)[:, None] * z[None, :]
    return np.clip(out, lo, hi).reshape(-1, 4)


def _location_step_starts(
    sigmoid: str,
    t: np.ndarray,
    y: np.ndarray,
    n: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    a_values: np.ndarray,
) -> np.ndarray:
    """Step-like parameter rows at each location ``a_values``: shape (len(a_values), S, 4).

    For a fixed a: the step there (the smallest b, guess and lapse the pooled rates on either
    side of a), and for each level t_k the scale b = (t_k - a) / F^-1(F_k) at which psi(t_k)
    is the observed rate there (:func:`_step_starts`), where that b has the right sign and is
    in range: near a level the profile of a is a narrow ridge that peaks on it.
    """
    rows = np.empty((a_values.size, 1 + t.size, 4))
    finite = np.isfinite(t)
    for i, a in enumerate(a_values):
        guess, lapse = _step_sides(y, n, lo, hi, t < a)
        rows[i, 0] = (a, lo[1], guess, lapse)
        for k in range(t.size):
            rows[i, 1 + k] = rows[i, 0]
            if not finite[k]:
                continue
            others = np.arange(t.size) != k
            below = t < t[k]
            guess = _pooled_rate(y[others & below], n[others & below], lo[2], hi[2])
            lapse = 1 - _pooled_rate(y[others & ~below], n[others & ~below], 1 - hi[3], 1 - lo[3])
            rate = y[k] / n[k]
            if not guess < rate < 1 - lapse:
                continue
            z = float(_ppf_array(sigmoid, np.array([(rate - guess) / (1 - guess - lapse)]))[0])
            if z == 0 or (t[k] - a) / z <= 0:
                continue
            rows[i, 1 + k] = (a, np.log((t[k] - a) / z), guess, lapse)
    return np.clip(rows, lo, hi)


def _best_of_range_ends(
    sigmoid: str,
    t: np.ndarray,
    y: np.ndarray,
    n: np.ndarray,
    theta_hat: np.ndarray,
    range_ends: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]],
) -> np.ndarray:
    """The estimate, or the profile's fit at a range end if that fits as well.

    On a flat likelihood the optimiser stops where its gradient test passes, anywhere on the
    flat ray. When the profile at an end of the range fits as well (within 1e-9, the
    optimiser's own resolution), the likelihood never decreases towards that end: its
    supremum is there (the smallest b of step-like data), and that end is the estimate.
    """
    psi, _ = _psi_jacobian(sigmoid, theta_hat[None, :], t)
    best_ll = -float(_nll(psi, y[None, :], n)[0])
    ends = np.vstack([path for _, path, _ in range_ends.values()])
    ends_ll = np.concatenate([ll for _, _, ll in range_ends.values()])
    if ends_ll.max() >= best_ll - 1e-9:
        return ends[int(np.argmax(ends_ll))]
    return theta_hat


def _profile_interval(
    sigmoid: str,
    scale: str,
    data: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    profile: tuple[np.ndarray, np.ndarray, np.ndarray],
    log_likelihood: float,
    cut: float,
    theta_hat: np.ndarray,
    index: int,
) -> tuple[tuple[float, float], tuple[float, float]]:
    """(threshold, width) where the profile first drops ``cut`` below the maximum, below and
    above the estimate (NaN on a side where it never does).

    The coarse grid brackets each crossing; the bracket is profiled again on a grid of
    :data:`PROFILE_POINTS`, and the crossing interpolated linearly between the two points of
    that finer grid around it (within 1/900 of the search range).
    """
    t, y, n, lo, hi = data
    ends: list[tuple[float, float]] = []
    for side in (-1, 1):
        values, path, profile_ll = profile
        crossing = None
        for refine in (False, True):
            drop = log_likelihood - profile_ll
            beyond = np.flatnonzero((np.sign(values - theta_hat[index]) == side) & (drop >= cut))
            if beyond.size == 0:
                break
            outer = int(beyond.max() if side < 0 else beyond.min())
            inner = outer - side
            if 0 <= inner < values.size and np.sign(values[inner] - theta_hat[index]) == side:
                inner_value = float(values[inner])
                inner_theta, inner_drop = path[inner], max(float(drop[inner]), 0.0)
            else:
                inner_value, inner_theta, inner_drop = float(theta_hat[index]), theta_hat, 0.0
            weight = (cut - inner_drop) / (float(drop[outer]) - inner_drop)
            crossing = inner_theta + min(max(weight, 0.0), 1.0) * (path[outer] - inner_theta)
            if not refine:
                fine = np.sort(np.linspace(inner_value, float(values[outer]), PROFILE_POINTS))
                values, path, profile_ll = _profile(
                    sigmoid, t, y, n, lo, hi, theta_hat, index, fine
                )
        if crossing is None:
            ends.append((np.nan, np.nan))
            continue
        threshold, width, _ = _summaries(sigmoid, scale, crossing[None, :])
        ends.append((float(threshold[0]), float(width[0])))
    return ends[0], ends[1]


def identification_note(entry: Mapping[str, Any]) -> str | None:
    """A plain sentence on what a fit's data leave undetermined, or None if nothing.

    ``entry`` is one fit of ``stats.json``'s ``psychometric.fits`` (as
    :func:`analysis.parametric.fit_parametric` writes it): it reads ``not_identified``, the
    interval columns (an open end is 0 for a width or a log-scale threshold, and None or
    +-inf otherwise), ``at_bound``, ``participant``, ``condition``, ``stimulus_parameter``
    and ``ci_level``.
    """
    names = list(entry.get("not_identified") or [])
    if not names:
        return None
    label = parameter_label(str(entry.get("stimulus_parameter", "")))
    unit = f" {label.unit}" if label.unit else ""
    who = "pooled data" if entry.get("participant") == "pooled" else entry.get("participant")
    level = 100 * float(entry.get("ci_level") or 0.95)
    at_bound = entry.get("at_bound") or ""
    at_bound = set(at_bound.split(";") if isinstance(at_bound, str) else at_bound)

    def end(key: str) -> float | None:
        """A finite interval end, or None for an open one."""
        value = entry.get(key)
        if value is None or not np.isfinite(float(value)) or float(value) == 0.0:
            return None
        return float(value)

    limit = f"within the {level:.0f} % profile-likelihood limit"
    parts, bounds = [], []
    if "width" in names or "slope" in names:
        low, high = end("width_ci_low"), end("width_ci_high")
        if low is None and high is not None:
            how = f"a step fits {limit}, so the data only say the width is below {high:.3g}{unit}"
        elif high is None and low is not None:
            how = (
                f"a function as flat as the fit allows fits {limit}, so the data only say the "
                f"width is above {low:.3g}{unit}"
            )
        else:
            how = f"both a step and a flat function fit {limit}"
        parts.append(f"the slope and width are not identified: {how}")
        if "log_scale" in at_bound:
            bounds.append("slope and width")
    if "threshold" in names:
        low, high = end("threshold_ci_low"), end("threshold_ci_high")
        if low is None and high is not None:
            how = (
                f"any threshold below {high:.3g}{unit} fits {limit} (the responses are near "
                "their top rate already at the lowest levels)"
            )
        elif high is None and low is not None:
            how = (
                f"any threshold above {low:.3g}{unit} fits {limit} (the responses hardly rise "
                "above the guess rate)"
            )
        else:
            how = f"thresholds anywhere in the fit's search range fit {limit}"
        parts.append(f"the threshold is not identified: {how}")
        if "location" in at_bound:
            bounds.append("threshold")
    sentence = f"{who}, {entry.get('condition')} / {label.symbol}: {'; '.join(parts)}"
    if bounds:
        sentence += f"; the {' and '.join(bounds)} shown are the fit's search limits, not estimates"
    return sentence + "."
