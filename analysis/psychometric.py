"""Psychometric function fits by maximum likelihood, with parametric-bootstrap intervals.

Model (Wichmann & Hill 2001a): psi(x) = guess + (1 - guess - lapse) F((t(x) - a) / b), with
F a normal, logistic or Gumbel ("weibull") cdf, t(x) = x for the first two and t(x) = ln x for
the Weibull, so that F = 1 - exp(-(x / lambda)^k) with a = ln lambda and b = 1 / k. In a yes/no
task ``guess`` is the false-alarm rate and is fitted by default; in n-AFC it is fixed at 1/n.
``lapse`` is fitted within [0, 0.1] (Wichmann & Hill 2001a, section 2.2).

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
scale b within [1e-3, 10] x the span (a fit on a range bound is listed in ``at_bound``: for a
step-like participant the width is then an upper bound, not an estimate). Intervals are
percentile intervals of the parametric bootstrap; in a 200-experiment simulation (7 levels x
40 trials, guess and lapse fitted) the 95 % intervals covered the generating threshold 93.5 %
and width 92.5 % of the time (tests/test_analysis_psychometric.py runs a smaller version).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import optimize, special

Sigmoid = Literal["normal", "logistic", "weibull"]
SIGMOIDS: tuple[str, ...] = ("normal", "logistic", "weibull")
GUESS_BOUNDS = (0.0, 0.5)
LAPSE_BOUNDS = (0.0, 0.1)
WIDTH_ALPHA = 0.05  # width spans F = WIDTH_ALPHA .. 1 - WIDTH_ALPHA
_PSI_EPS = 1e-12  # keeps log(psi) finite when psi reaches 0 or 1 at a bound
_PARAMETERS = ("location", "log_scale", "guess", "lapse")


@dataclass(frozen=True, kw_only=True)
class PsychometricFit:
    """A fitted psychometric function; levels in the units of the data."""

    sigmoid: str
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
    n_bootstrap: int
    bootstrap_converged: float  # fraction of bootstrap refits that converged
    at_bound: tuple[str, ...]  # parameters of the estimate on a bound of their range

    def predict(self, levels: np.ndarray | Sequence[float] | float) -> np.ndarray:
        """P(yes) at ``levels``."""
        theta = np.array([[self.location, np.log(self.scale), self.guess, self.lapse]])
        t = _axis(self.sigmoid, np.atleast_1d(np.asarray(levels, dtype=float)))
        return _psi_jacobian(self.sigmoid, theta, t)[0][0]


def fit_psychometric(
    levels: np.ndarray | Sequence[float],
    n_yes: np.ndarray | Sequence[float] | float,
    n_trials: np.ndarray | Sequence[float] | float,
    *,
    sigmoid: Sigmoid = "normal",
    guess: float | None = None,
    lapse: float | None = None,
    bootstrap: int = 1000,
    confidence: float = 0.95,
    seed: int | np.random.SeedSequence | np.random.Generator | None = 0,
) -> PsychometricFit:
    """Fit psi to ``n_yes`` of ``n_trials`` at each of ``levels`` (arrays broadcast together).

    ``guess``/``lapse``: a fixed value, or None to fit within :data:`GUESS_BOUNDS` /
    :data:`LAPSE_BOUNDS`. ``bootstrap``: number of parametric-bootstrap refits for the
    percentile intervals of threshold and width (0: no intervals). Raises ValueError for
    invalid data or fewer than two distinct usable levels.
    """
    if sigmoid not in SIGMOIDS:
        raise ValueError(f"'sigmoid' must be one of {', '.join(SIGMOIDS)} (got {sigmoid!r})")
    if not 0 < confidence < 1:
        raise ValueError(f"'confidence' must be in (0, 1) (got {confidence})")
    if bootstrap < 0:
        raise ValueError(f"'bootstrap' must be >= 0 (got {bootstrap})")
    t, y, n = _aggregate(sigmoid, levels, n_yes, n_trials)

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
    psi_hat = _psi_jacobian(sigmoid, theta_hat[None, :], t)[0][0]
    log_likelihood = -float(_nll(psi_hat[None, :], y[None, :], n)[0])
    threshold, width, slope = _summaries(sigmoid, theta_hat[None, :])

    threshold_ci = width_ci = (np.nan, np.nan)
    converged_fraction = np.nan
    if bootstrap:
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        y_star = rng.binomial(n.astype(np.int64), psi_hat, size=(bootstrap, n.size)).astype(float)
        start = np.repeat(theta_hat[None, :], bootstrap, axis=0)
        theta_star, converged = _fit_batch(sigmoid, start, y_star, n, t, lo, hi, free)
        b_threshold, b_width, _ = _summaries(sigmoid, theta_star)
        tail = 50 * (1 - confidence)
        threshold_ci = tuple(float(v) for v in np.percentile(b_threshold, [tail, 100 - tail]))
        width_ci = tuple(float(v) for v in np.percentile(b_width, [tail, 100 - tail]))
        converged_fraction = float(converged.mean())

    tolerance = 1e-6 * np.maximum(1.0, np.abs(hi - lo))
    on_bound = free & ((theta_hat - lo < tolerance) | (hi - theta_hat < tolerance))
    at_bound = tuple(name for name, flag in zip(_PARAMETERS, on_bound, strict=True) if flag)
    return PsychometricFit(
        sigmoid=sigmoid,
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
        n_bootstrap=bootstrap,
        bootstrap_converged=converged_fraction,
        at_bound=at_bound,
    )


def _aggregate(
    sigmoid: str, levels: object, n_yes: object, n_trials: object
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
    t = _axis(sigmoid, unique)
    usable = np.unique(t[np.isfinite(t)])
    if usable.size < 2:
        what = (
            "positive levels (the Weibull is defined on x > 0)"
            if sigmoid == "weibull"
            else "levels"
        )
        raise ValueError(f"need at least 2 distinct {what} with trials (got {usable.size})")
    return t, y_levels, n_levels


def _axis(sigmoid: str, levels: np.ndarray) -> np.ndarray:
    """t(x): the axis the sigmoid is linear on; -inf for x <= 0 on the Weibull's log axis."""
    if sigmoid != "weibull":
        return levels
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(levels > 0, np.log(np.where(levels > 0, levels, 1.0)), -np.inf)


def _from_axis(sigmoid: str, t: np.ndarray) -> np.ndarray:
    return np.exp(t) if sigmoid == "weibull" else t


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
    if sigmoid == "normal":
        return float(special.ndtri(p))
    if sigmoid == "logistic":
        return float(special.logit(p))
    return float(np.log(-np.log1p(-p)))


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
    start grid and of the damped-Newton iteration from the five best grid points.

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
    # its result, so that refitting the original data from the estimate returns it.
    candidates, _ = _fit_batch(
        sigmoid, np.vstack([scipy_theta, starts]), y[None, :], n, t, lo, hi, free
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
    theta = np.clip(theta0.astype(float), lo, hi)
    count = theta.shape[0]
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
        inactive = (
            ~free[None, :]
            | ((th - lo <= bound_tolerance) & (g > 0))
            | ((hi - th <= bound_tolerance) & (g < 0))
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
        diagonal = diagonal[~done]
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
        candidate = np.clip(th + step, lo, hi)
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


def _summaries(sigmoid: str, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Threshold, width and slope (level units) for parameter rows theta = (a, ln b, g, l)."""
    a, b = theta[:, 0], np.exp(theta[:, 1])
    span = 1 - theta[:, 2] - theta[:, 3]
    z_mid = _ppf(sigmoid, 0.5)
    threshold = _from_axis(sigmoid, a + b * z_mid)
    width = _from_axis(sigmoid, a + b * _ppf(sigmoid, 1 - WIDTH_ALPHA)) - _from_axis(
        sigmoid, a + b * _ppf(sigmoid, WIDTH_ALPHA)
    )
    slope = span * _pdf(sigmoid, np.array(z_mid)) / b
    if sigmoid == "weibull":
        slope = slope / threshold  # chain rule: dt/dx = 1/x on the log axis
    return threshold, width, slope
