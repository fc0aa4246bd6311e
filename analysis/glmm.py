"""A binomial generalized linear mixed model (logit link) by maximum likelihood, on numpy.

The model of Moscatelli, Mezzetti and Lacquaniti (2012, J. Vis. 12(11):26) for psychophysical
data, as lme4's ``glmer`` fits it: for participant i and cell c (a condition, or a condition
at a stimulus level),

    y_ic ~ Binomial(n_ic, mu_ic),  logit(mu_ic) = x_c' beta + z_c' b_i,  b_i = Lambda u_i,
    u_i ~ N(0, I_q),

with Lambda the lower-triangular relative covariance factor whose entries (column-major, as
lme4 orders them) are ``theta``. The participants' random effects are independent, so the
marginal likelihood is a product of q-dimensional integrals, one per participant,

    L_i = integral exp(g_i(u)) phi(u) du,  g_i(u) = sum_c y_ic eta_ic - n_ic log(1 + e^eta_ic),

and the deviance -2 log L is a sum over participants (the Bernoulli log-likelihood of the
trials: no binomial coefficient, as glmer's logLik on 0/1 rows). Each integral is
approximated at the conditional mode u_i^ of g_i(u) - |u|^2 / 2 (found by Newton's method,
the penalized iteratively reweighted least squares of lme4, per participant):

* Laplace (``n_agq = 1``): -2 log L_i = -2 g_i(u^) + |u^|^2 + log det A_i, with
  A_i = Lambda' Z_i' W_i Z_i Lambda + I and W = diag(n mu (1 - mu)) at u^ (Bates et al. 2015,
  lme4's ``nAGQ = 1``);
* adaptive Gauss-Hermite quadrature (``n_agq = K > 1``, scalar random effects only, as in
  lme4): with sigma_i = A_i^(-1/2) and the K-point rule (z_k, w_k) of the standard normal,
  L_i = sigma_i sum_k w_k exp(g_i(u^ + sigma_i z_k)) phi(u^ + sigma_i z_k) / phi(z_k)
  (Pinheiro and Bates 1995); K = 1 is the Laplace approximation.

The deviance is minimised over (theta, beta) jointly by a damped Newton method on
finite-difference derivatives; the covariance of beta is the beta block of 2 H^-1, H the
deviance's Hessian in (theta, beta) at the optimum (what lme4's ``vcov`` uses for
``nAGQ >= 1``), by Richardson-extrapolated central differences. Lambda's columns may change sign without changing the model (u_j -> -u_j),
so theta is unconstrained and a singular fit (a variance at zero) is an interior optimum.

Every array has a leading batch axis: a power analysis fits thousands of data sets in one
call, each a pure function of its own counts.

Psychometric responses (:class:`Psychometric`). The population psychometric function
(:mod:`analysis.population`) replaces the logit by P(yes) = g + (1 - g - l) F(eta), F a
logistic, normal or Gumbel cdf, with a guess rate g, a lapse rate l and eta a function of
the fixed parameters that need not be linear. The conditional log-likelihood is then
sum_c y_c log psi_c + (n_c - y_c) log(1 - psi_c), which is no longer concave in eta: the
modes are found by Newton's method on the observed curvature where it is positive definite
and by Fisher scoring (the expected information, positive always) where it is not, each step
checked by a line search. The Laplace approximation and the quadrature's scale use the
expected curvature n psi'^2 / (psi (1 - psi)) at the mode, as lme4 does for a non-canonical
link (its PIRLS working weights): it is positive definite everywhere, so the deviance is a
smooth function of the parameters, where the observed curvature is not positive definite
for every parameter value (log psi is convex in eta in a tail that flattens onto g or
1 - l) and a switch between the two would make the deviance jump. With g = l = 0 and a
logistic F both equal n mu (1 - mu), and the model is the one above.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy import stats
from scipy.special import expit, log_ndtr

#: lme4's tolerance of ``isSingular``: a diagonal entry of Lambda below it is a variance at 0
SINGULAR_TOL = 1e-4
#: finite-difference step of the derivatives that steer the optimisation (lme4's ``deriv12``
#: delta)
FD_STEP = 1e-4
#: the step of the reported Hessian, Richardson-extrapolated from h and 2 h: a step of 1e-4
#: leaves rounding errors of ~1e-5 of a standard error when theta and beta correlate (the
#: deviance's last digits, divided by h^2), one of 1e-3 alone a truncation error of ~1e-6
HESSIAN_STEP = 1e-3
#: the longest Newton step in any coordinate (log-odds, or theta)
MAX_STEP = 5.0
#: a linear predictor beyond this is a separated cell (probability 1 - 1e-7 or more)
SEPARATED_ETA = 16.0


@lru_cache(maxsize=32)
def gauss_hermite(k: int) -> tuple[np.ndarray, np.ndarray]:
    """The k-point Gauss-Hermite rule for the standard normal: nodes z, log weights
    (sum of weights 1), lme4's ``GHrule(k)``."""
    nodes, weights = np.polynomial.hermite_e.hermegauss(k)
    return nodes, np.log(weights / np.sqrt(2 * np.pi))


def n_theta(q: int) -> int:
    return q * (q + 1) // 2


def lambda_from_theta(theta: np.ndarray, q: int) -> np.ndarray:
    """(..., t) -> (..., q, q): theta fills the lower triangle column by column (lme4's order)."""
    rows, cols = _tril(q)
    out = np.zeros(theta.shape[:-1] + (q, q))
    out[..., rows, cols] = theta
    return out


@lru_cache(maxsize=8)
def _tril(q: int) -> tuple[np.ndarray, np.ndarray]:
    cols, rows = np.triu_indices(q)  # column-major lower triangle = row-major upper, swapped
    return rows, cols


def diagonal_index(q: int) -> np.ndarray:
    """Positions of Lambda's diagonal in theta."""
    rows, cols = _tril(q)
    return np.flatnonzero(rows == cols)


#: the sigmoids F of a psychometric response (:class:`Psychometric`)
SIGMOIDS = ("logistic", "normal", "gumbel")


@dataclass(frozen=True, kw_only=True)
class Psychometric:
    """A response P(yes) = guess + (1 - guess - lapse) F(eta) whose linear predictor, guess
    and lapse are functions of the fixed parameters: ``predict(beta)`` with beta of shape
    lead + (p,) returns (eta0, guess, lapse), eta0 broadcastable to lead + (P, C) (the
    random effects are added to it), guess and lapse to lead + (1, 1). ``floor``: (P, C)
    cells without a stimulus (catch trials), whose P(yes) is the guess rate whatever eta."""

    sigmoid: str
    predict: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]
    n_parameters: int
    floor: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.sigmoid not in SIGMOIDS:
            raise ValueError(f"'sigmoid' must be one of {', '.join(SIGMOIDS)} "
                             f"(got {self.sigmoid!r})")


@dataclass(frozen=True, kw_only=True)
class Cells:
    """A batch of binomial data sets on a common cell layout.

    ``y``, ``n``: (B, P, C) 'yes' counts and trials per data set, participant and cell
    (n = 0 for a cell or a participant a data set does not have); ``x``: fixed-effects design,
    (C, p) or (B, P, C, p); ``z``: random-effects design, (C, q) or (B, P, C, q).
    """

    y: np.ndarray
    n: np.ndarray
    x: np.ndarray
    z: np.ndarray
    fixed_names: tuple[str, ...]
    random_names: tuple[str, ...]
    #: a known term of the linear predictor, broadcast to (B, P, C) (a coefficient held fixed)
    offset: np.ndarray | None = None
    #: a psychometric response instead of the logit of x beta (``x`` is then unused); its
    #: ``predict`` is the same for every data set of the batch (one data set's model fitted
    #: from several starts), broadcasting over the batch axis of beta
    psychometric: Psychometric | None = None

    @property
    def p(self) -> int:
        if self.psychometric is not None:
            return self.psychometric.n_parameters
        return self.x.shape[-1]

    @property
    def q(self) -> int:
        return self.z.shape[-1]

    @property
    def batch(self) -> int:
        return self.y.shape[0]

    def subset(self, rows) -> Cells:
        """The data sets ``rows`` (a slice or an index array) of the batch."""
        return dataclasses.replace(
        self, y=self.y[rows], n=self.n[rows], x=self.x if self.x.ndim == 2 else self.x[rows],
        z=self.z if self.z.ndim == 2 else self.z[rows],
        offset=None if self.offset is None else np.broadcast_to(
            self.offset, self.y.shape)[rows])

    def replace(self, **changes) -> Cells:
        return dataclasses.replace(self, **changes)


# --- the deviance ------------------------------------------------------------------------


def deviance(cells: Cells, theta: np.ndarray, beta: np.ndarray, n_agq: int = 1,
             u0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """-2 log L at (theta, beta) of shapes lead + (t,), lead + (p,), lead = (..., B): the
    deviance per data set (lead), and the conditional modes u^ (lead + (P, q)).

    Each participant's mode is found on its own (Newton's method, stopped where its own
    gradient is below :data:`MODE_TOL`), so a data set's deviance does not depend on the
    others evaluated with it: a batch gives the numbers of its data sets fitted one by one.
    """
    q = cells.q
    x, z = cells.x, cells.z
    response = None
    if cells.psychometric is not None:
        eta0, guess, lapse = cells.psychometric.predict(beta)
        eta0 = np.asarray(eta0, dtype=float)
    elif x.ndim > 2:
        eta0 = np.einsum("...pck,...k->...pc", x, beta)
    else:
        eta0 = np.einsum("ck,...k->...c", x, beta)[..., None, :]
    if cells.offset is not None:
        eta0 = eta0 + cells.offset
    lam = lambda_from_theta(theta, q)
    if z.ndim > 2:
        zl = np.einsum("...ck,...kj->...cj", z, lam[..., None, :, :])
    else:
        zl = np.einsum("ck,...kj->...cj", z, lam)[..., None, :, :]
    shape = np.broadcast_shapes(eta0.shape, cells.y.shape)  # lead + (P, C)
    rows = int(np.prod(shape[:-1]))
    c = shape[-1]
    eta0 = np.broadcast_to(eta0, shape).reshape(rows, c)
    y = np.broadcast_to(cells.y, shape).reshape(rows, c)
    n = np.broadcast_to(cells.n, shape).reshape(rows, c)
    z = [np.broadcast_to(zl[..., j], shape).reshape(rows, c) for j in range(q)]
    if cells.psychometric is not None:
        floor = cells.psychometric.floor
        response = _Response.of(
            cells.psychometric.sigmoid, np.broadcast_to(guess, shape).reshape(rows, c),
            np.broadcast_to(lapse, shape).reshape(rows, c),
            None if floor is None else np.broadcast_to(floor, shape).reshape(rows, c))
    start = None if u0 is None else np.broadcast_to(u0, shape[:-1] + (q,)).reshape(rows, q)
    if response is None:
        u = _modes(eta0, z, y, n, start)
    else:
        u = _global_modes(eta0, z, y, n, start, response)
    eta = _predictor(eta0, z, u)
    if response is None:
        g = _log_likelihood(eta, y, n, response)
        mu = expit(eta)
        a = _precision(z, n * mu * (1 - mu))
    else:
        ll, _, _, expected = _score_weights(eta, y, n, response)
        g = np.sum(ll, -1)
        a = _precision(z, expected)
    per_row = -2 * g + np.sum(u * u, -1) + _logdet(a)
    if n_agq > 1:
        if q != 1:
            raise ValueError(f"'n_agq' > 1 needs one scalar random effect (got q={q})")
        nodes, log_w = gauss_hermite(n_agq)
        sigma = 1 / np.sqrt(a[0][0])
        uk = u + sigma[:, None] * nodes  # (rows, K)
        eta_k = eta0[:, None, :] + z[0][:, None, :] * uk[:, :, None]
        if response is None:
            g_k = np.sum(y[:, None, :] * eta_k - n[:, None, :] * np.logaddexp(0.0, eta_k), -1)
        else:
            g_k = _log_likelihood(eta_k, y[:, None, :], n[:, None, :], response.expand(1))
        terms = log_w + g_k - g[:, None] - 0.5 * (uk**2 - u**2) + 0.5 * nodes**2
        per_row = per_row - 2 * _logsumexp(terms)
    return per_row.reshape(shape[:-1]).sum(-1), u.reshape(shape[:-1] + (q,))


@dataclass(frozen=True)
class _Response:
    """A psychometric response per row and cell (:class:`Psychometric`), as arrays of the
    rows' shape (logs of g, l and 1 - g - l; the floor cells), so that the rows still moving
    can be taken out with them."""

    sigmoid: str
    log_g: np.ndarray
    log_l: np.ndarray
    log_k: np.ndarray
    floor: np.ndarray | None

    @classmethod
    def of(cls, sigmoid, guess, lapse, floor) -> _Response:
        with np.errstate(divide="ignore"):
            return cls(sigmoid, np.log(guess), np.log(lapse), np.log1p(-(guess + lapse)),
                       None if floor is None or not floor.any() else floor)

    def take(self, rows) -> _Response:
        return _Response(self.sigmoid, self.log_g[rows], self.log_l[rows], self.log_k[rows],
                         None if self.floor is None else self.floor[rows])

    def expand(self, axis: int) -> _Response:
        """With a new axis (quadrature nodes) at ``axis``."""
        return _Response(self.sigmoid, *(None if v is None else np.expand_dims(v, axis)
                                         for v in (self.log_g, self.log_l, self.log_k,
                                                   self.floor)))


def _sigmoid_logs(sigmoid: str, eta: np.ndarray, derivatives: bool = True):
    """log F, log (1 - F), and (``derivatives``) log F' and F'' / F' of the sigmoid at eta,
    each without cancellation in either tail."""
    with np.errstate(over="ignore", divide="ignore"):
        if sigmoid == "logistic":
            log_f = -np.logaddexp(0.0, -eta)
            log_s = log_f - eta  # log(1 - F) = log F - eta
            if not derivatives:
                return log_f, log_s
            return log_f, log_s, log_f + log_s, np.tanh(-eta / 2)
        if sigmoid == "normal":
            log_f, log_s = log_ndtr(eta), log_ndtr(-eta)
            if not derivatives:
                return log_f, log_s
            return log_f, log_s, -0.5 * eta * eta - 0.5 * np.log(2 * np.pi), -eta
        # Gumbel (a Weibull on the log axis): F = 1 - exp(-e^eta)
        e = np.exp(eta)
        log_f, log_s = np.log(-np.expm1(-e)), -e
        if not derivatives:
            return log_f, log_s
        return log_f, log_s, eta - e, 1 - e


def _logs(eta, response: _Response, derivatives: bool):
    """log psi and log (1 - psi) per cell (and log psi' and F''/F')."""
    parts = _sigmoid_logs(response.sigmoid, eta, derivatives)
    log_f, log_s = parts[0], parts[1]
    floor = response.floor
    if floor is not None:
        log_f, log_s = np.where(floor, -np.inf, log_f), np.where(floor, 0.0, log_s)
    log_psi = np.logaddexp(response.log_g, response.log_k + log_f)
    log_q = np.logaddexp(response.log_l, response.log_k + log_s)
    if not derivatives:
        return log_psi, log_q
    log_d = response.log_k + parts[2]
    if floor is not None:
        log_d = np.where(floor, -np.inf, log_d)
    return log_psi, log_q, log_d, parts[3]


def _bernoulli(y, n, log_psi, log_q):
    """y log psi + (n - y) log (1 - psi), a term with no trials 0 (not 0 x -inf)."""
    return y * np.where(y > 0, log_psi, 0.0) + (n - y) * np.where(n > y, log_q, 0.0)


def _log_likelihood(eta, y, n, response: _Response | None) -> np.ndarray:
    """The conditional log-likelihood of each row, summed over its cells (last axis)."""
    if response is None:
        return np.sum(y * eta - n * np.logaddexp(0.0, eta), axis=-1)
    return np.sum(_bernoulli(y, n, *_logs(eta, response, derivatives=False)), axis=-1)


def _score_weights(eta, y, n, response: _Response):
    """Per cell of a psychometric response: the log-likelihood, d loglik / d eta, the
    observed curvature -d2 loglik / d eta2 and its expectation n psi'^2 / (psi (1 - psi)),
    from A = psi' / psi and B = psi' / (1 - psi)."""
    log_psi, log_q, log_d, shape = _logs(eta, response, derivatives=True)
    with np.errstate(invalid="ignore"):
        a = np.exp(log_d - log_psi)
        b = np.exp(log_d - log_q)
    if response.floor is not None:  # no stimulus: eta does not matter (0, not -inf - -inf)
        a, b = np.where(response.floor, 0.0, a), np.where(response.floor, 0.0, b)
    score = y * a - (n - y) * b
    observed = -shape * score + y * a * a + (n - y) * b * b
    return _bernoulli(y, n, log_psi, log_q), score, observed, n * a * b


def _positive(a: list[list[np.ndarray]]) -> np.ndarray:
    """Whether each row's matrix is positive definite (q = 1, 2; else by eigenvalues)."""
    q = len(a)
    if q == 1:
        return a[0][0] > 0
    if q == 2:
        return (a[0][0] > 0) & (a[0][0] * a[1][1] - a[0][1] ** 2 > 0)
    return np.linalg.eigvalsh(_matrix(a))[..., 0] > 0


#: a participant's conditional mode is found when its gradient is below this
MODE_TOL = 1e-11


def _modes(eta0, z, y, n, u0, response: _Response | None = None,
           max_iter: int = 60) -> np.ndarray:
    """Per row (a participant of a data set at one parameter point): the u maximising
    g(u) - |u|^2 / 2, by Newton's method. For the logit this function is concave: a step
    longer than :data:`MODE_CHECKED_STEP` is halved until it increases the function (far
    from the mode a logistic's curvature misleads); shorter ones are in Newton's quadratic
    range. A psychometric response is not concave: Newton's step on the observed curvature
    where it is positive definite, Fisher scoring's elsewhere, every step checked. Each row
    stops at its own convergence (its u is not touched after), so that a row's mode does not
    depend on the rows computed with it."""
    rows, q = eta0.shape[0], len(z)
    u = np.zeros((rows, q)) if u0 is None else np.array(u0, dtype=float)
    index = np.arange(rows)
    ua, za, e0, ya, na, ra = u, z, eta0, y, n, response
    for _ in range(max_iter):
        eta = _predictor(e0, za, ua)
        if ra is None:
            mu = expit(eta)
            residual, weight, expected, current = ya - na * mu, na * mu * (1 - mu), None, None
        else:
            ll, residual, weight, expected = _score_weights(eta, ya, na, ra)
            current = np.sum(ll, -1)
        grad = np.stack([np.sum(zj * residual, -1) for zj in za], -1) - ua
        moving = np.max(np.abs(grad), axis=-1) >= MODE_TOL
        count = int(np.count_nonzero(moving))
        if count == 0:
            break
        if count < 0.75 * len(index):  # drop the converged rows from the arrays
            u[index] = ua
            index, ua, e0, ya, na, eta, weight, grad = (
                v[moving] for v in (index, ua, e0, ya, na, eta, weight, grad))
            za = [zj[moving] for zj in za]
            if ra is not None:
                ra, expected, current = ra.take(moving), expected[moving], current[moving]
            moving = np.ones(count, dtype=bool)
        a = _precision(za, weight)
        if ra is not None:
            ok = _positive(a)
            if not ok.all():
                a = [[np.where(ok, o, e) for o, e in zip(orow, er, strict=True)]
                     for orow, er in zip(a, _precision(za, expected), strict=True)]
        step = _solve(a, grad)
        if ra is None:
            long = np.flatnonzero(np.max(np.abs(step), -1) > MODE_CHECKED_STEP)
        else:
            long = np.arange(len(step))
        if len(long):
            step[long] = _checked(step[long], ua[long], [zj[long] for zj in za], e0[long],
                                  ya[long], na[long], eta[long],
                                  None if ra is None else ra.take(long),
                                  None if current is None else current[long])
        ua = ua + np.where(moving[:, None], step, 0.0)
    u[index] = ua
    return u


def _global_modes(eta0, z, y, n, u0, response: _Response) -> np.ndarray:
    """From ``u0`` when given (a point near one whose modes are known: a fit's stencil and
    line search), else the highest of the modes found from u = 0 and from
    +-:data:`MODE_SPREAD` on each axis of a vector random effect: a psychometric response's
    g(u) - |u|^2 / 2 can have two maxima (a participant's 'yes' at low levels explained by
    a lower threshold or by guesses), and the Laplace approximation is taken at the
    highest."""
    if u0 is not None:
        return _modes(eta0, z, y, n, u0, response)
    rows, q = eta0.shape[0], len(z)
    starts = [np.zeros((rows, q))]
    if q > 1:
        for j in range(q):
            for sign in (-1.0, 1.0):
                start = np.zeros((rows, q))
                start[:, j] = sign * MODE_SPREAD
                starts.append(start)
    best, value = None, None
    for start in starts:
        u = _modes(eta0, z, y, n, start, response)
        f = _log_likelihood(_predictor(eta0, z, u), y, n, response) - 0.5 * np.sum(u * u, -1)
        if best is None:
            best, value = u, f
        else:
            better = f > value + 1e-12 * np.abs(value)
            best, value = np.where(better[:, None], u, best), np.where(better, f, value)
    return best


#: the other starts of a vector random effect's modes, in prior standard deviations
MODE_SPREAD = 1.5


#: a mode step longer than this (in prior standard deviations) is checked by a line search
MODE_CHECKED_STEP = 0.5


def _predictor(eta0: np.ndarray, z: list[np.ndarray], u: np.ndarray) -> np.ndarray:
    eta = eta0 + z[0] * u[:, 0:1]
    for j in range(1, len(z)):
        eta = eta + z[j] * u[:, j:j + 1]
    return eta


def _checked(step, ua, za, e0, ya, na, eta, response=None, ll=None) -> np.ndarray:
    """Newton steps halved until each increases g(u) - |u|^2 / 2 (``ll``: g(u) if known)."""
    if ll is None:
        ll = _log_likelihood(eta, ya, na, response)
    f = ll - 0.5 * np.sum(ua * ua, -1)
    scale = np.ones(len(step))
    trying = np.arange(len(step))
    for _ in range(30):
        trial = ua[trying] + scale[trying, None] * step[trying]
        eta_t = _predictor(e0[trying], [zj[trying] for zj in za], trial)
        f_t = _log_likelihood(eta_t, ya[trying], na[trying],
                              None if response is None else response.take(trying)) - 0.5 * (
            np.sum(trial * trial, -1))
        worse = f_t < f[trying] - 1e-12 * np.abs(f[trying])
        trying = trying[worse]
        if not len(trying):
            break
        scale[trying] /= 2
    return step * scale[:, None]


def _precision(z: list[np.ndarray], w: np.ndarray) -> list[list[np.ndarray]]:
    """A = (Z Lambda)' W (Z Lambda) + I per row, as nested lists of (rows,) entries."""
    q = len(z)
    a = [[None] * q for _ in range(q)]
    for i in range(q):
        zw = z[i] * w
        for j in range(i, q):
            a[i][j] = a[j][i] = np.sum(zw * z[j], -1) + (1.0 if i == j else 0.0)
    return a


def _solve(a: list[list[np.ndarray]], b: np.ndarray) -> np.ndarray:
    """a^-1 b per row, in closed form for q = 1 and 2."""
    q = len(a)
    if q == 1:
        return b / a[0][0][:, None]
    if q == 2:
        det = a[0][0] * a[1][1] - a[0][1] ** 2
        return np.stack([a[1][1] * b[:, 0] - a[0][1] * b[:, 1],
                         a[0][0] * b[:, 1] - a[0][1] * b[:, 0]], -1) / det[:, None]
    return np.linalg.solve(_matrix(a), b[..., None])[..., 0]


def _logdet(a: list[list[np.ndarray]]) -> np.ndarray:
    q = len(a)
    if q == 1:
        return np.log(a[0][0])
    if q == 2:
        return np.log(a[0][0] * a[1][1] - a[0][1] ** 2)
    return np.linalg.slogdet(_matrix(a))[1]


def _matrix(a: list[list[np.ndarray]]) -> np.ndarray:
    return np.stack([np.stack(row, -1) for row in a], -2)


def _logsumexp(a: np.ndarray) -> np.ndarray:
    m = np.max(a, axis=-1, keepdims=True)
    return m[..., 0] + np.log(np.sum(np.exp(a - m), axis=-1))


# --- fitting -------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Fit:
    """Maximum-likelihood fits of a batch: arrays with the batch axis first."""

    cells: Cells = field(repr=False)
    n_agq: int
    theta: np.ndarray  # (B, t), each column of Lambda with a non-negative diagonal
    beta: np.ndarray  # (B, p)
    deviance: np.ndarray  # (B,)
    hessian: np.ndarray  # (B, t + p, t + p) of the deviance
    modes: np.ndarray  # (B, P, q) conditional modes u^
    iterations: np.ndarray  # (B,)
    converged: np.ndarray  # (B,) bool

    @property
    def log_likelihood(self) -> np.ndarray:
        return -self.deviance / 2

    @property
    def vcov(self) -> np.ndarray:
        """Covariance of beta, 2 H^-1's beta block (NaN where H is not invertible)."""
        t = self.theta.shape[-1]
        out = np.full(self.beta.shape + (self.beta.shape[-1],), np.nan)
        for b in range(self.beta.shape[0]):
            try:
                inv = np.linalg.inv(self.hessian[b])
            except np.linalg.LinAlgError:
                continue
            block = inv[t:, t:]
            out[b] = block + block.T
        return out

    @property
    def std_error(self) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return np.sqrt(np.diagonal(self.vcov, axis1=-2, axis2=-1))

    @property
    def covariance(self) -> np.ndarray:
        """The random effects' covariance Lambda Lambda' (B, q, q)."""
        lam = lambda_from_theta(self.theta, self.cells.q)
        return lam @ np.swapaxes(lam, -1, -2)

    @property
    def singular(self) -> np.ndarray:
        """lme4's ``isSingular``: a diagonal entry of Lambda below :data:`SINGULAR_TOL`."""
        d = self.theta[:, diagonal_index(self.cells.q)]
        return np.any(np.abs(d) < SINGULAR_TOL, axis=-1)


def fit(cells: Cells, n_agq: int = 1, *, start: tuple[np.ndarray, np.ndarray] | None = None,
        max_iter: int = 100, tol: float = 1e-10, hessian: bool = True) -> Fit:
    """Fit every data set of ``cells`` (Laplace for ``n_agq = 1``, else adaptive
    Gauss-Hermite quadrature with ``n_agq`` points). ``start``: (theta, beta) of shape
    (B, t), (B, p); default theta = 1 on Lambda's diagonal (lme4's start) and beta of the
    model without random effects. ``hessian=False`` leaves the reported Hessian NaN (a fit
    wanted for its deviance only, such as a profile's point: it costs two stencils)."""
    q, p, batch = cells.q, cells.p, cells.batch
    t = n_theta(q)
    if start is None:
        if cells.psychometric is not None:
            raise ValueError("a psychometric response needs a 'start' (no linear design)")
        theta0 = np.zeros((batch, t))
        theta0[:, diagonal_index(q)] = 1.0
        beta0 = glm_start(cells)
    else:
        theta0, beta0 = (np.array(s, dtype=float) for s in start)
    phi = np.concatenate([theta0, beta0], axis=-1)
    m = t + p
    stencil = _stencil(m)

    def dev(points: np.ndarray, u0: np.ndarray | None, rows: np.ndarray):
        """Deviance of data sets ``rows`` at ``points`` (..., len(rows), m)."""
        part = cells.subset(rows)
        return deviance(part, points[..., :t], points[..., t:], n_agq, u0)

    every = np.arange(batch)
    d0, modes = dev(phi, None, every)
    iterations = np.zeros(batch, dtype=int)
    converged = np.zeros(batch, dtype=bool)
    active = every
    for _ in range(max_iter):
        if not len(active):
            break
        values, _ = dev(phi[active][None] + FD_STEP * stencil[:, None, :],
                        modes[active][None], active)
        _, grad, hess = _derivatives(values, m, FD_STEP)
        # Newton's step on |H| (a descent direction whatever the curvature), at most
        # MAX_STEP long: a separated cell's log-odds walk off towards infinity in steps
        vals, vecs = np.linalg.eigh(hess)
        floor = 1e-8 * np.maximum(np.max(np.abs(vals), -1, keepdims=True), 1.0)
        step = -np.einsum("bij,bj,bkj,bk->bi", vecs, 1 / np.maximum(np.abs(vals), floor),
                          vecs, grad)
        length = np.max(np.abs(step), -1)
        step *= np.minimum(1.0, MAX_STEP / np.maximum(length, 1e-300))[:, None]
        decrement = -np.sum(grad * step, -1)
        done = decrement < tol
        converged[active[done]] = True
        active, step, decrement = active[~done], step[~done], decrement[~done]
        if not len(active):
            break
        iterations[active] += 1
        # backtracking: halve each data set's step until its deviance decreases enough
        trying = np.arange(len(active))
        scale = np.ones(len(active))
        moved = np.zeros(len(active), dtype=bool)
        for _ in range(40):
            rows = active[trying]
            trial = phi[rows] + scale[trying, None] * step[trying]
            d_trial, m_trial = dev(trial, modes[rows], rows)
            ok = d_trial <= d0[rows] - 1e-4 * scale[trying] * decrement[trying]
            phi[rows[ok]], d0[rows[ok]], modes[rows[ok]] = trial[ok], d_trial[ok], m_trial[ok]
            moved[trying[ok]] = True
            trying = trying[~ok]
            if not len(trying):
                break
            scale[trying] /= 2
        # no decrease along the step: at the optimum as far as the derivatives can tell
        # (their rounding), or stuck
        stuck = ~moved
        converged[active[stuck & (decrement < 1e-6)]] = True
        active = active[~stuck]
    if hessian:
        hess = (4 * _hessian(dev, phi, modes, HESSIAN_STEP, every)
                - _hessian(dev, phi, modes, 2 * HESSIAN_STEP, every)) / 3
    else:
        hess = np.full((batch, m, m), np.nan)
    theta = _canonical_theta(phi[:, :t], q)
    return Fit(cells=cells, n_agq=n_agq, theta=theta, beta=phi[:, t:], deviance=d0,
               hessian=_sign_hessian(hess, phi[:, :t], theta, q, t),
               modes=modes, iterations=iterations, converged=converged)


def _canonical_theta(theta: np.ndarray, q: int) -> np.ndarray:
    """Flip the sign of each column of Lambda whose diagonal entry is negative (the same
    model: u_j -> -u_j), as lme4 reports theta."""
    lam = lambda_from_theta(theta, q)
    signs = np.where(np.diagonal(lam, axis1=-2, axis2=-1) < 0, -1.0, 1.0)
    lam = lam * signs[..., None, :]
    rows, cols = _tril(q)
    return lam[..., rows, cols]


def _sign_hessian(hess, theta_raw, theta, q, t):
    """The Hessian in the canonical theta: the flipped coordinates change sign."""
    flip = np.where(np.sign(theta_raw) * np.sign(theta) < 0, -1.0, 1.0)
    d = np.concatenate([flip, np.ones((hess.shape[0], hess.shape[-1] - t))], -1)
    return hess * d[:, :, None] * d[:, None, :]


@lru_cache(maxsize=16)
def _stencil(m: int) -> np.ndarray:
    """Points (in steps) of the central differences: centre, +-e_i, and +-(e_i + e_j)."""
    eye = np.eye(m)
    points = [np.zeros(m)]
    for i in range(m):
        points += [eye[i], -eye[i]]
    for i in range(m):
        for j in range(i + 1, m):
            points += [eye[i] + eye[j], -eye[i] - eye[j]]
    return np.array(points)


def _hessian(dev, phi: np.ndarray, modes: np.ndarray, h: float, rows) -> np.ndarray:
    values, _ = dev(phi[None] + h * _stencil(phi.shape[-1])[:, None, :], modes[None], rows)
    return _derivatives(values, phi.shape[-1], h)[2]


def _derivatives(values: np.ndarray, m: int, h: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Deviance, gradient and Hessian from the stencil's values (S, B) at step h: second
    differences along each axis, and along e_i + e_j for the cross terms."""
    f0 = values[0]
    plus, minus = values[1:2 * m + 1:2], values[2:2 * m + 1:2]  # (m, B)
    grad = ((plus - minus) / (2 * h)).T
    diag = ((plus - 2 * f0 + minus) / h**2).T
    hess = np.zeros(f0.shape + (m, m))
    hess[:, np.arange(m), np.arange(m)] = diag
    k = 2 * m + 1
    for i in range(m):
        for j in range(i + 1, m):
            both = (values[k] - 2 * f0 + values[k + 1]) / h**2
            hess[:, i, j] = hess[:, j, i] = (both - diag[:, i] - diag[:, j]) / 2
            k += 2
    return f0, grad, hess


def glm_start(cells: Cells, iterations: int = 25) -> np.ndarray:
    """beta of the logistic model without random effects (Newton), a start for the GLMM;
    kept within +-:data:`SEPARATED_ETA` where a cell is separated."""
    p, batch = cells.p, cells.batch
    beta = np.zeros((batch, p))
    x = np.broadcast_to(cells.x, cells.y.shape + (p,)) if cells.x.ndim == 2 else cells.x
    offset = 0.0 if cells.offset is None else cells.offset
    for _ in range(iterations):
        eta = np.einsum("bpck,bk->bpc", x, beta) + offset
        mu = expit(eta)
        grad = np.einsum("bpck,bpc->bk", x, cells.y - cells.n * mu)
        info = np.einsum("bpck,bpc,bpcj->bkj", x, cells.n * mu * (1 - mu), x)
        info += 1e-8 * np.eye(p)
        beta = beta + np.linalg.solve(info, grad[..., None])[..., 0]
        beta = np.clip(beta, -SEPARATED_ETA, SEPARATED_ETA)
    return beta


# --- tests -------------------------------------------------------------------------------


def likelihood_ratio(full: Fit, null: Fit, df: int) -> tuple[np.ndarray, np.ndarray]:
    """The likelihood-ratio statistic 2 (logL_full - logL_null), floored at 0, and its
    chi-squared(df) p-value."""
    statistic = np.maximum(null.deviance - full.deviance, 0.0)
    return statistic, stats.chi2.sf(statistic, df)


def wald(fit: Fit, contrast: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Estimate and standard error of contrast' beta (B,)."""
    estimate = fit.beta @ contrast
    with np.errstate(invalid="ignore"):
        se = np.sqrt(np.einsum("i,bij,j->b", contrast, fit.vcov, contrast))
    return estimate, se


def profile_interval(cells: Cells, best: Fit, index: int, *, n_agq: int, confidence: float,
                     bound: float = 30.0) -> tuple[float, float]:
    """The profile-likelihood interval of beta[index] of data set 0: where the deviance,
    minimised over the other parameters with beta[index] fixed, rises by the chi-squared(1)
    quantile above its minimum. An end beyond ``bound`` log-odds from the estimate is
    infinite (a separated direction)."""
    from scipy.optimize import brentq

    target = stats.chi2.ppf(confidence, 1)
    estimate = float(best.beta[0, index])
    se = float(best.std_error[0, index])
    others = [k for k in range(cells.p) if k != index]
    single = cells.subset(slice(0, 1))
    x = single.x
    column = x[..., index] if x.ndim == 4 else x[:, index][None, None, :]
    reduced = single.replace(x=x[..., others],
                             fixed_names=tuple(cells.fixed_names[k] for k in others))

    def rise(value: float) -> float:
        # beta[index] held at value: its column becomes an offset, the others stay free
        base = 0.0 if single.offset is None else single.offset
        refit = fit(reduced.replace(offset=base + value * column), n_agq,
                    start=(best.theta[:1], best.beta[:1, others]))
        return float(refit.deviance[0] - best.deviance[0]) - target

    step = se if np.isfinite(se) and se > 0 else 1.0
    ends = []
    for direction in (-1.0, 1.0):
        lo = estimate
        hi = estimate + direction * 2 * step
        value = rise(hi)
        while value < 0 and abs(hi - estimate) < bound:
            lo, hi = hi, estimate + 2 * (hi - estimate)
            value = rise(hi)
        if value < 0:
            ends.append(direction * np.inf)
            continue
        ends.append(brentq(rise, lo, hi, xtol=1e-8))
    return ends[0], ends[1]
