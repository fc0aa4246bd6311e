"""The population psychometric function: every participant's trials in one binomial GLMM
with the stimulus level as a covariate and participants as random effects (Moscatelli,
Mezzetti and Lacquaniti 2012), fitted by the machinery of :mod:`analysis.glmm`.

The model. For participant i and a trial at level x (t = ln x for a positive parameter, the
axis the per-participant fits use, :mod:`analysis.parametric`; t = x otherwise),

    P(yes) = g + (1 - g - l) F(b0 + u0_i + (b1 + u1_i) (t - c)),  (u0_i, u1_i) ~ N(0, Sigma),

F the report's sigmoid (normal, logistic, or for the Weibull the Gumbel cdf on the log
axis, as :mod:`analysis.psychometric` defines them), c the mean t of the stimulus trials
(it only conditions the numbers: the model and every reported value are the same for any
c). The random slope u1 is kept where the data support it: the fit with it is not singular
and its likelihood-ratio test against the random intercept alone has p < 0.2 (Matuschek et
al. 2017, as :mod:`analysis.mixed_model` chooses the condition model's random effects);
the random-intercept model is fitted by adaptive Gauss-Hermite quadrature (15 points), the
one with slopes by the Laplace approximation.

Guess and lapse. g and l are common to all participants and estimated with the other
parameters by maximum likelihood, g in [0, 0.5] and l in [0, 0.1] as the per-participant fits
bound them. The catch trials are in the likelihood, as trials whose P(yes) is g (no stimulus:
F = 0), so g is set mostly by the false-alarm rate they measure and the lowest levels, and l
by the highest. Fixing g at the catch trials' false-alarm rate would ignore that estimate's
own uncertainty and the information of the low levels; fixing l at a guess (0, 0.01) biases
the slope when the lapses are not that rate (Wichmann and Hill 2001a). A participant-specific
g or l would add a dimension of integration per rate; participants' differences in them are
not modelled (their false-alarm rates are in the signal-detection and catch tables). Both
enter the optimisation as g = 0.5 sin^2 r, l = 0.1 sin^2 s, so that a rate on either bound is
an interior optimum (r = 0 or pi / 2), as a variance at 0 is for theta.

Reported, for a participant whose random effects are 0 (the median participant of a random
intercept: each participant's threshold is then normal about it on the t axis, log-normal
for a positive parameter), in the units of the level and with the per-participant fits'
definitions: the threshold, the level where F = 0.5 (the midpoint between g and 1 - l); the
slope, d P(yes) / dx there; the width, the distance between the levels where F = 0.05 and
0.95; and b1, the slope on the fitting axis, with its Wald standard error. The threshold's,
slope's and width's intervals are profile-likelihood intervals: the deviance minimised over every other
parameter (the random effects' covariance, g and l included) with the summary held at a
value, rising by the chi-squared(1) quantile above its minimum; the model is
reparametrised by the summary for that (the threshold tau: F's argument b1 (t - tau) + z_0.5).
Profile likelihood rather than a parametric bootstrap: in an adaptive design each level
depends on the responses before it; the likelihood is the same whatever rule chose the
levels (the choice is ignorable), while a bootstrap at the recorded levels does not
reproduce the design. Deterministic: no random numbers are drawn. An end of an interval
that the data do not bound within the search range (the tested range of t extended by its
span on both sides for the threshold, a factor 10^4 for the slope and width) is open: 0 or
inf.

Without guess and lapse (g = l = 0 fixed), a logistic F and slopes, the model is
``glmer(yes ~ t + (1 + t | participant), family = binomial)`` (and without slopes
``(1 | participant)`` with ``nAGQ = 15``); tests/analysis/test_population.py checks that the
two agree.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import special, stats

from analysis import glmm
from analysis.io import natural_key
from analysis.labels import parameter_label
from analysis.mixed_model import N_AGQ, SLOPE_ALPHA
from analysis.parametric import parametric_trials
from analysis.psychometric import GUESS_BOUNDS, LAPSE_BOUNDS, WIDTH_ALPHA, fit_psychometric

INTERCEPT_ONLY = "intercept"
SLOPES = "slopes"
#: the report's sigmoid -> glmm's F (a Weibull is a Gumbel cdf on the log axis)
SIGMOID_F = {"normal": "normal", "logistic": "logistic", "weibull": "gumbel"}
#: a start's rate parameters are at least this far from a bound (r; 1e-4 of the rate's range)
RATE_MARGIN = 0.01
#: how far (a factor) the slope's and width's interval may reach before it is open
RATIO_BOUND = 1e4
POPULATION_COLUMNS = (
    "condition", "stimulus_parameter", "parameter_label", "unit", "sigmoid", "scale",
    "structure", "random_effects", "n_participants", "n_trials", "n_catch_trials",
    "threshold", "threshold_ci_low", "threshold_ci_high",
    "slope", "slope_ci_low", "slope_ci_high",
    "width", "width_ci_low", "width_ci_high",
    "axis_slope", "axis_slope_se",
    "guess", "lapse", "intercept_sd", "slope_sd", "correlation",
    "log_likelihood", "approximation", "converged", "singular", "ci_level", "interval_method",
)


# ------------------------------------------------------------------------------- the data


@dataclass(frozen=True, kw_only=True)
class Design:
    """One (condition, parameter)'s trials as cells: per participant, its distinct levels
    and one floor cell (its catch trials, and levels at t = -inf), padded with n = 0."""

    participants: tuple[str, ...]
    t: np.ndarray  # (P, C) the fitting axis; 0 in the floor and padding cells
    yes: np.ndarray  # (P, C)
    n: np.ndarray  # (P, C)
    floor: np.ndarray  # (P, C) bool: P(yes) = g there
    scale: str  # "log" or "linear"
    center: float  # c

    @classmethod
    def from_levels(cls, participant: Sequence[str], level: np.ndarray, yes: np.ndarray,
                    catch: np.ndarray, *, scale: str) -> Design:
        """From per-trial rows: participant id, level (ignored on a catch trial), 'yes'
        (0/1 or bool), catch flag."""
        frame = pd.DataFrame({"p": np.asarray(participant, dtype=object),
                              "x": np.asarray(level, dtype=float),
                              "y": np.asarray(yes, dtype=float),
                              "catch": np.asarray(catch, dtype=bool)})
        with np.errstate(divide="ignore", invalid="ignore"):
            frame["t"] = (np.where(frame["x"] > 0, np.log(np.abs(frame["x"])), -np.inf)
                          if scale == "log" else frame["x"])
        frame.loc[frame["catch"], "t"] = -np.inf
        ids = tuple(sorted(frame["p"].unique(), key=natural_key))
        cells = []
        for p in ids:
            own = frame[frame["p"] == p]
            stim = own[np.isfinite(own["t"])].groupby("t")["y"].agg(["sum", "size"])
            low = own[~np.isfinite(own["t"])]
            cells.append((stim.index.to_numpy(float), stim["sum"].to_numpy(float),
                          stim["size"].to_numpy(float), float(low["y"].sum()), float(len(low))))
        width = 1 + max(len(c[0]) for c in cells)
        shape = (len(ids), width)
        t, y, n = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        floor = np.zeros(shape, dtype=bool)
        for i, (ti, yi, ni, y0, n0) in enumerate(cells):
            t[i, :len(ti)], y[i, :len(ti)], n[i, :len(ti)] = ti, yi, ni
            floor[i, -1], y[i, -1], n[i, -1] = True, y0, n0
        stimulus = (n > 0) & ~floor
        center = float(np.sum(t * n * stimulus) / np.sum(n * stimulus))
        return cls(participants=ids, t=t, yes=y, n=n, floor=floor, scale=scale, center=center)

    @property
    def stimulus(self) -> np.ndarray:
        return (self.n > 0) & ~self.floor

    def to_level(self, t):
        return np.exp(t) if self.scale == "log" else t


# ---------------------------------------------------------------------------- the model


@dataclass(frozen=True, kw_only=True)
class Model:
    """The population model on a :class:`Design`: which sigmoid, which random effects, and
    guess and lapse fixed (a number) or estimated (None)."""

    design: Design
    sigmoid: str = "normal"  # glmm's F: logistic, normal, gumbel
    slopes: bool = False
    guess: float | None = None
    lapse: float | None = None
    #: quadrature points (None: :data:`N_AGQ` for the random intercept, Laplace with slopes)
    agq: int | None = None

    @property
    def z_mid(self) -> float:
        """F's argument at F = 0.5."""
        return float(_ppf(self.sigmoid, 0.5))

    @property
    def n_rates(self) -> int:
        return (self.guess is None) + (self.lapse is None)

    def rates(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(g, l) from the last :attr:`n_rates` parameters (lead + (n_rates,))."""
        k = 0
        out = []
        for fixed_value, top in ((self.guess, GUESS_BOUNDS[1]), (self.lapse, LAPSE_BOUNDS[1])):
            if fixed_value is None:
                out.append(top * np.sin(r[..., k]) ** 2)
                k += 1
            else:
                out.append(np.full(r.shape[:-1], float(fixed_value)))
        return out[0], out[1]

    def rate_parameters(self, guess: float, lapse: float) -> np.ndarray:
        """The inverse of :meth:`rates` for the estimated ones."""
        out = []
        for fixed_value, value, top in ((self.guess, guess, GUESS_BOUNDS[1]),
                                        (self.lapse, lapse, LAPSE_BOUNDS[1])):
            if fixed_value is None:
                out.append(np.arcsin(np.sqrt(min(max(value / top, 0.0), 1.0))))
        return np.array(out)

    def start(self, theta: np.ndarray, beta: np.ndarray, n_line: int
              ) -> tuple[np.ndarray, np.ndarray]:
        """A start with each estimated rate moved :data:`RATE_MARGIN` off its bounds: on a
        bound (r = 0 or pi / 2) the gradient in r is 0 whatever the likelihood does, and a
        Newton step would never leave it."""
        beta = np.array(beta, dtype=float)
        r = np.arcsin(np.abs(np.sin(beta[..., n_line:])))  # the same rates, r in [0, pi/2]
        beta[..., n_line:] = np.clip(r, RATE_MARGIN, np.pi / 2 - RATE_MARGIN)
        return np.asarray(theta, dtype=float), beta

    def cells(self, line: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
              n_line: int) -> glmm.Cells:
        """Cells whose fixed parameters are ``n_line`` line parameters v, then the estimated
        rates r: (b0, b1) = line(v, r)."""
        d = self.design
        t_c = np.where(d.stimulus, d.t - d.center, 0.0)

        def predict(beta):
            v, r = beta[..., :n_line], beta[..., n_line:]
            b0, b1 = line(v, r)
            g, lam = self.rates(r)
            eta = b0[..., None, None] + b1[..., None, None] * t_c
            return eta, g[..., None, None], lam[..., None, None]

        z = np.ones(t_c.shape + (1,)) if not self.slopes else np.stack(
            [np.ones_like(t_c), t_c], -1)
        return glmm.Cells(
            y=d.yes[None], n=d.n[None], x=np.zeros((d.t.shape[1], 0)), z=z[None],
            fixed_names=("b0", "b1")[:n_line], random_names=("(Intercept)", "t")[:z.shape[-1]],
            psychometric=glmm.Psychometric(sigmoid=self.sigmoid, predict=predict,
                                           n_parameters=n_line + self.n_rates, floor=d.floor))

    def natural(self) -> glmm.Cells:
        """Parameters (b0, b1, rates)."""
        return self.cells(lambda v, r: (v[..., 0], v[..., 1]), 2)

    @property
    def n_agq(self) -> int:
        if self.agq is not None:
            return self.agq
        return 1 if self.slopes else N_AGQ


def _ppf(sigmoid: str, p):
    if sigmoid == "logistic":
        return special.logit(p)
    if sigmoid == "normal":
        return special.ndtri(p)
    return np.log(-np.log1p(-np.asarray(p, dtype=float)))


def _pdf(sigmoid: str, z):
    if sigmoid == "logistic":
        return special.expit(z) * special.expit(-z)
    if sigmoid == "normal":
        return stats.norm.pdf(z)
    return np.exp(z - np.exp(z))


# ---------------------------------------------------------------------- the summaries


@dataclass(frozen=True, kw_only=True)
class Summary:
    """A summary of (b0, b1, g, l) and how to hold it fixed: ``solve(w, v, r)`` gives
    (b0, b1) from the summary's working value w, the free line parameters v and the rate
    parameters r."""

    name: str
    value: Callable[[float, float, float, float], float]  # (b0, b1, g, l) -> working value
    free: Callable[[float, float], np.ndarray]  # (b0, b1) -> free line parameters
    solve: Callable[[float, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
    # solve(value, free (lead + (k,)), rates (lead + (n_rates,))) -> (b0, b1)
    n_free: int
    to_report: Callable[[float], float]  # working value -> reported value
    low: float  # search range of the working value
    high: float
    open_low: float  # the reported end of an interval open below / above
    open_high: float


def summaries(model: Model, estimate: dict) -> list[Summary]:
    """Threshold, slope and width (level units), each with the working axis its profile is
    searched on: t for the threshold, ln for the slope and width; ``estimate``: the fit's
    ``line`` (b0, b1) and ``rates`` (g, l)."""
    d, z_mid, f = model.design, model.z_mid, model.sigmoid
    c = d.center
    log = d.scale == "log"
    pdf_mid = float(_pdf(f, z_mid))
    c1, c0 = float(_ppf(f, 1 - WIDTH_ALPHA)) - z_mid, float(_ppf(f, WIDTH_ALPHA)) - z_mid
    tested = d.t[d.stimulus]
    span = float(tested.max() - tested.min())
    lo_t, hi_t = float(tested.min()) - span, float(tested.max()) + span

    def tau(b0, b1):
        return c + (z_mid - b0) / b1

    def line_from_tau(tau_value, b1):
        return z_mid - b1 * (tau_value - c), b1

    out = [Summary(
        name="threshold", value=lambda b0, b1, g, lam: tau(b0, b1),
        free=lambda b0, b1: np.array([b1]),
        solve=lambda w, v, r: line_from_tau(w, v[..., 0]), n_free=1,
        to_report=lambda w: float(d.to_level(w)), low=lo_t, high=hi_t,
        open_low=0.0 if log else -np.inf, open_high=np.inf)]

    def slope(b0, b1, g, lam):
        s = (1 - g - lam) * pdf_mid * b1
        return s / np.exp(tau(b0, b1)) if log else s

    if log:
        # ln S = ln((1 - g - l) F'(z) b1) - tau: tau from (ln b1, rates)
        def solve_slope(w, v, r):
            b1 = np.exp(v[..., 0])
            g, lam = model.rates(r)
            return line_from_tau(np.log((1 - g - lam) * pdf_mid * b1) - w, b1)

        def solve_width(w, v, r):
            b1 = np.exp(v[..., 0])
            return line_from_tau(w - np.log(np.exp(c1 / b1) - np.exp(c0 / b1)), b1)

        def free_log(b0, b1):
            return np.array([np.log(b1)])

        slope_free, width_free = free_log, free_log
    else:
        # S = (1 - g - l) F'(z) b1 and W = (c1 - c0) / b1: b1 from them, b0 free
        def solve_slope(w, v, r):
            g, lam = model.rates(r)
            return v[..., 0], np.exp(w) / ((1 - g - lam) * pdf_mid)

        def solve_width(w, v, r):
            return v[..., 0], (c1 - c0) / np.exp(w) + 0 * v[..., 0]

        def slope_free(b0, b1):
            return np.array([b0])

        width_free = slope_free

    def width(b0, b1, g, lam):
        th = tau(b0, b1)
        return float(d.to_level(th + c1 / b1) - d.to_level(th + c0 / b1))

    ln_ratio = np.log(RATIO_BOUND)
    s_hat = np.log(slope(*estimate["line"], *estimate["rates"]))
    w_hat = np.log(width(*estimate["line"], *estimate["rates"]))
    out.append(Summary(
        name="slope", value=lambda b0, b1, g, lam: float(np.log(slope(b0, b1, g, lam))),
        free=slope_free, solve=solve_slope, n_free=1, to_report=lambda w: float(np.exp(w)),
        low=s_hat - ln_ratio, high=s_hat + ln_ratio, open_low=0.0, open_high=np.inf))
    out.append(Summary(
        name="width", value=lambda b0, b1, g, lam: float(np.log(width(b0, b1, g, lam))),
        free=width_free, solve=solve_width, n_free=1, to_report=lambda w: float(np.exp(w)),
        low=w_hat - ln_ratio, high=w_hat + ln_ratio, open_low=0.0, open_high=np.inf))
    return out


# -------------------------------------------------------------------------------- fitting


@dataclass(frozen=True, kw_only=True)
class Estimate:
    fit: glmm.Fit
    line: tuple[float, float]  # (b0, b1)
    rates: tuple[float, float]  # (g, l)

    @property
    def deviance(self) -> float:
        return float(self.fit.deviance[0])


def _estimate(model: Model, fit: glmm.Fit) -> Estimate:
    beta = fit.beta[0]
    g, lam = model.rates(beta[2:][None])
    return Estimate(fit=fit, line=(float(beta[0]), float(beta[1])),
                    rates=(float(g[0]), float(lam[0])))


def start_values(model: Model) -> tuple[float, float, float, float]:
    """(b0, b1, g, l) of the pooled data's psychometric function (one observer), the start
    of the GLMM: analysis.psychometric's fit, with its grid of starts."""
    d = model.design
    stim = d.stimulus
    levels = d.to_level(d.t[stim])
    sigmoid = {v: k for k, v in SIGMOID_F.items()}[model.sigmoid]
    pooled = fit_psychometric(levels, d.yes[stim], d.n[stim], sigmoid=sigmoid, scale=d.scale,
                              guess=model.guess, lapse=model.lapse, bootstrap=0)
    b1 = 1 / pooled.scale
    b0 = (d.center - pooled.location) / pooled.scale
    g = pooled.guess
    catch_n = float(d.n[d.floor].sum())
    if model.guess is None and catch_n > 0:  # the catch trials' false-alarm rate
        g = float(d.yes[d.floor].sum()) / catch_n
    return b0, b1, g, pooled.lapse


def fit_model(model: Model, start: tuple[np.ndarray, np.ndarray] | None = None, *,
              hessian: bool = True) -> Estimate:
    """The maximum-likelihood fit, from ``start`` (theta, (b0, b1, rates)) or from the
    pooled data's function with theta = 1 on Lambda's diagonal (lme4's start)."""
    cells = model.natural()
    if start is None:
        b0, b1, g, lam = start_values(model)
        q = 2 if model.slopes else 1
        theta = np.array([1.0, 0.0, 1.0]) if q == 2 else np.array([1.0])
        beta = np.concatenate([[b0, b1], model.rate_parameters(g, lam)])
        start = (theta[None], beta[None])
    return _estimate(model, glmm.fit(cells, model.n_agq, start=model.start(*start, 2),
                                     hessian=hessian))


def profile(model: Model, best: Estimate, summary: Summary, confidence: float
            ) -> tuple[float, float]:
    """The profile-likelihood interval of ``summary`` (reported units): where the deviance
    minimised with the summary held fixed first rises by the chi-squared(1) quantile above
    its minimum, walking out from the estimate on each side.

    The walk (as lme4's profile) steps on the summary's working axis, the first step to
    the Wald end, each next one to where the signed root deviance zeta(w) = sign(w - w^)
    (D(w) - D^)^(1/2), linear in w for a quadratic deviance, would reach the quantile's
    root on the line through the last two points (between 0.5 and 4 times the last step);
    each point is fitted from the one before it (continuation). A point past the quantile
    is fitted from the estimate too, the lower deviance kept: with random slopes, and with
    guess and lapse, the likelihood has several maxima, and a continuation can stray onto a
    lower one. The crossing is then refined between the last two points
    (:func:`_crossing`). An end the walk does not reach within the summary's search range
    is its open value (the data do not bound the summary on that side)."""
    target = float(stats.chi2.ppf(confidence, 1))
    root_target = target**0.5
    w_hat = summary.value(*best.line, *best.rates)
    mle = (best.fit.theta[:1],
           np.concatenate([summary.free(*best.line), best.fit.beta[0, 2:]])[None])

    def rise(w: float, starts) -> tuple[float, tuple[np.ndarray, np.ndarray]]:
        """D(w) - D^ and its parameters, the best of a batch fitted from ``starts``."""
        cells = model.cells(lambda v, r: summary.solve(w, v, r), summary.n_free)
        cells = cells.replace(y=np.repeat(cells.y, len(starts), 0),
                              n=np.repeat(cells.n, len(starts), 0),
                              z=np.repeat(cells.z, len(starts), 0))
        fit = glmm.fit(cells, model.n_agq, hessian=False, start=model.start(
            np.concatenate([s[0] for s in starts]), np.concatenate([s[1] for s in starts]),
            summary.n_free))
        deviance = np.where(np.isfinite(fit.deviance), fit.deviance, np.inf)
        k = int(np.argmin(deviance))
        return float(deviance[k]) - best.deviance, (fit.theta[k:k + 1], fit.beta[k:k + 1])

    se = _working_se(model, best, summary)
    if not (np.isfinite(se) and se > 0):
        se = 0.01 * (summary.high - summary.low)
    ends = []
    for side, bound, open_end in ((-1.0, summary.low, summary.open_low),
                                  (1.0, summary.high, summary.open_high)):
        inside = (w_hat, 0.0, mle)
        beyond = None
        step = root_target * se  # the Wald end first
        while beyond is None:
            w = inside[0] + side * step
            if (w - bound) * side >= 0:
                w = bound
            value, solution = rise(w, [inside[2]])
            if value >= target:  # a crossing, unless the estimate's basin is lower there
                value, solution = rise(w, [solution, mle])
                if value >= target:
                    beyond = (w, value, solution)
                    break
            if w == bound:
                break
            # the next step from the local slope of zeta (doubling where it is flat)
            gained = np.sqrt(max(value, 0.0)) - np.sqrt(max(inside[1], 0.0))
            missing = root_target - np.sqrt(max(value, 0.0))
            step *= float(np.clip(missing / gained, 0.5, 4.0)) if gained > 0 else 2.0
            inside = (w, value, solution)
        if beyond is None:
            ends.append(open_end)
            continue
        ends.append(summary.to_report(_crossing(rise, inside, beyond, target)))
    return ends[0], ends[1]


#: a profile's end is found when its signed root deviance is this close to the quantile's
ZETA_TOL = 1e-6


def _crossing(rise, inside, beyond, target: float, max_evaluations: int = 30) -> float:
    """w between the walk's last two points where the rise is ``target``: regula falsi on
    the root of the rise (nearly linear in w), with the Illinois rule (the end kept twice
    has its value halved), each point fitted from the inside end's solution."""
    goal = target**0.5
    (w_in, r_in, start), (w_out, r_out, _) = inside, beyond
    z_in, z_out = np.sqrt(max(r_in, 0.0)) - goal, np.sqrt(max(r_out, 0.0)) - goal
    kept = 0
    for _ in range(max_evaluations):
        w = w_in + z_in * (w_out - w_in) / (z_in - z_out)
        value, solution = rise(w, [start])
        z = np.sqrt(max(value, 0.0)) - goal
        if abs(z) < ZETA_TOL:
            return w
        if z < 0:
            w_in, z_in, start = w, z, solution
            kept = kept + 1 if kept >= 0 else 1
            if kept >= 2:
                z_out /= 2
        else:
            w_out, z_out = w, z
            kept = kept - 1 if kept <= 0 else -1
            if kept <= -2:
                z_in /= 2
    return w


def _working_se(model: Model, best: Estimate, summary: Summary) -> float:
    """The Wald standard error of the summary's working value (delta method on the
    natural parameters' covariance), to size the first steps of the profile search."""
    beta = best.fit.beta[0]
    vcov = best.fit.vcov[0]
    if not np.all(np.isfinite(vcov)):
        return np.nan

    def value(b):
        g, lam = model.rates(b[2:][None])
        return summary.value(b[0], b[1], float(g[0]), float(lam[0]))

    grad = np.zeros(len(beta))
    for k in range(len(beta)):
        h = 1e-6 * max(1.0, abs(beta[k]))
        up, down = beta.copy(), beta.copy()
        up[k] += h
        down[k] -= h
        grad[k] = (value(up) - value(down)) / (2 * h)
    var = float(grad @ vcov @ grad)
    return float(np.sqrt(var)) if var > 0 else np.nan


# ---------------------------------------------------------------------------- the report


def population_fit(participant: Sequence[str], level, yes, catch, *, sigmoid: str,
                   scale: str, confidence: float = 0.95) -> dict:
    """The population psychometric function of per-trial rows (module docstring): the
    random structure chosen, the estimates and their profile-likelihood intervals, in the
    level's units (JSON-safe). ``sigmoid``: the report's (normal, logistic, weibull).
    Raises ValueError when the data cannot give it (fewer than two participants or two
    levels)."""
    f = SIGMOID_F[sigmoid]
    design = Design.from_levels(participant, level, yes, catch, scale=scale)
    stimulus = design.stimulus
    if len(design.participants) < 2:
        raise ValueError("needs at least two participants: a random effect's variance is not "
                         "estimable from one")
    if np.unique(design.t[stimulus]).size < 2:
        raise ValueError("needs at least two distinct levels with trials")
    # the random structure: both by Laplace, the slopes from the intercept's fit (and
    # lme4's start for their factor), kept where supported (Matuschek et al. 2017)
    intercept_model = Model(design=design, sigmoid=f, agq=1)
    intercept = fit_model(intercept_model, hessian=False)
    slope_model = Model(design=design, sigmoid=f, slopes=True, agq=1)
    theta0 = np.array([[intercept.fit.theta[0, 0], 0.0, 1.0]])
    slope = fit_model(slope_model, (theta0, intercept.fit.beta), hessian=False)
    statistic = max(intercept.deviance - slope.deviance, 0.0)
    p_value = float(stats.chi2.sf(statistic, 2))
    slope_singular = bool(slope.fit.singular[0])
    keep = bool(slope.fit.converged[0]) and not slope_singular and p_value < SLOPE_ALPHA
    # the chosen model again for its Hessian (the random intercept by quadrature)
    model = slope_model if keep else Model(design=design, sigmoid=f)
    chosen = slope if keep else intercept
    best = fit_model(model, (chosen.fit.theta, chosen.fit.beta))
    b0, b1 = best.line
    g, lam = best.rates
    entry: dict = {
        "structure": SLOPES if keep else INTERCEPT_ONLY,
        "random_effects": "(1 + t | participant)" if keep else "(1 | participant)",
        "axis": "ln(level)" if scale == "log" else "level",
        "center": design.center,
        "n_participants": len(design.participants),
        "n_trials": int(design.n[stimulus].sum()),
        "n_catch_trials": int(design.n[design.floor].sum()),
        "n_agq": model.n_agq,
        "approximation": (f"adaptive Gauss-Hermite quadrature, {model.n_agq} points"
                          if model.n_agq > 1 else "Laplace"),
        "log_likelihood": -best.deviance / 2,
        "converged": bool(best.fit.converged[0]),
        "singular": bool(best.fit.singular[0]),
        "guess": g, "lapse": lam,
        "axis_slope": b1,
        "ci_level": confidence,
        "interval_method": "profile likelihood",
        "selection": {
            "chosen": SLOPES if keep else INTERCEPT_ONLY, "alpha": SLOPE_ALPHA,
            "statistic": statistic, "df": 2, "p_value": p_value,
            "slopes_singular": slope_singular,
            "slopes_converged": bool(slope.fit.converged[0]),
        },
    }
    covariance = best.fit.covariance[0]
    sd = np.sqrt(np.diag(covariance))
    entry["intercept_sd"] = float(sd[0])
    entry["slope_sd"] = float(sd[1]) if keep else None
    entry["correlation"] = (float(covariance[0, 1] / (sd[0] * sd[1]))
                            if keep and sd[0] * sd[1] > 0 else None)
    se = best.fit.std_error[0]
    entry["axis_slope_se"] = float(se[1]) if np.isfinite(se[1]) else None
    if not b1 > 0:
        return entry | {
            "reason": "the fitted function does not increase with the level: no threshold",
            **{k: None for k in ("threshold", "threshold_ci_low", "threshold_ci_high", "slope",
                                 "slope_ci_low", "slope_ci_high", "width", "width_ci_low",
                                 "width_ci_high")}}
    entry["reason"] = ""
    open_ends = []
    for summary in summaries(model, {"line": (b0, b1), "rates": (g, lam)})[:3]:
        estimate = summary.to_report(summary.value(b0, b1, g, lam))
        low, high = profile(model, best, summary, confidence)
        entry |= {summary.name: estimate, f"{summary.name}_ci_low": low,
                  f"{summary.name}_ci_high": high}
        open_ends += [f"{summary.name} {side}" for side, end, value in
                      (("low", low, summary.open_low), ("high", high, summary.open_high))
                      if end == value]
    entry["open_ends"] = open_ends
    return entry


def analyse_population(trials: pd.DataFrame, conditions: Sequence[str], *, sigmoid: str,
                       confidence: float = 0.95) -> dict:
    """The population psychometric function of each (condition, parameter) that the
    per-participant fits have (:func:`analysis.parametric.fit_parametric`'s groups), with
    the catch trials of the same participants (``stats.json``'s
    ``population_psychometric``)."""
    data = parametric_trials(trials)
    data = data.assign(condition=data["condition"].astype(str).str.split("@").str[0])
    catch = trials[trials["is_catch"].to_numpy(bool)]
    groups = list(dict.fromkeys(str(c).split("@")[0] for c in conditions))
    fits, notes = [], []
    for condition in groups:
        in_condition = data[data["condition"] == condition]
        for parameter in sorted(in_condition["stimulus_parameter"].unique()):
            group = in_condition[in_condition["stimulus_parameter"] == parameter]
            own_catch = catch[catch["participant"].isin(set(group["participant"]))]
            rows = pd.concat([group, own_catch])
            label = parameter_label(parameter)
            scale = "log" if sigmoid == "weibull" else label.scale
            try:
                entry = population_fit(
                    rows["participant"].to_numpy(object),
                    rows["stimulus_level"].to_numpy(float),
                    rows["response_yes"].to_numpy(bool), rows["is_catch"].to_numpy(bool),
                    sigmoid=sigmoid, scale=scale, confidence=confidence)
            except ValueError as exc:
                notes.append(f"{condition} / {parameter}: not fitted ({exc})")
                continue
            fits.append({"condition": condition, "stimulus_parameter": parameter,
                         "parameter_label": label.axis_label, "unit": label.unit,
                         "sigmoid": sigmoid, "scale": scale} | entry)
    return {"fits": fits, "notes": notes}


def population_table(result: dict) -> pd.DataFrame:
    """``population_psychometric.csv``: one row per (condition, parameter)."""
    return pd.DataFrame([{k: f.get(k) for k in POPULATION_COLUMNS} for f in result["fits"]],
                        columns=list(POPULATION_COLUMNS))
