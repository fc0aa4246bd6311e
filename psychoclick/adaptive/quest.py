"""QUEST (Watson & Pelli 1983): PsychoPy's ``QuestHandler`` and Psychtoolbox's ``Quest*``.

The settings, the psychometric function QUEST assumes, the threshold grid with its prior, and
the procedure, which keeps the posterior as a log pdf on that grid. QUEST's Weibull is, as in
Watson & Pelli (1983) and PsychoPy, a function of *log10 intensity*: give QUEST levels as
``log10`` of the physical quantity (or use ``psychometric='normal'``, a cumulative Gaussian in
linear units).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Literal

import numpy as np
from scipy import special

from psychoclick.adaptive.checks import (
    as_choice,
    as_history,
    as_level,
    as_optional_int,
    as_optional_real,
    as_real,
    as_response,
    check_bounds,
    clip,
)
from psychoclick.adaptive.procedure import Estimate, ProcedureFinishedError, Trial
from psychoclick.errors import ParameterError

QuestMethod = Literal["quantile", "mean", "mode"]
Psychometric = Literal["weibull", "normal"]


@dataclass(frozen=True, kw_only=True)
class QuestSettings:
    """Settings of QUEST (Watson & Pelli 1983) as in PsychoPy's ``QuestHandler``.

    start_guess, start_sd: mean and sd of the Gaussian prior on the threshold (level units);
        the first trial is at ``start_guess``.
    p_threshold: P(yes) that defines the threshold (PsychoPy default 0.82).
    beta: slope. Weibull: P depends on ``10**(beta * (level - threshold))`` (levels in log10
        units; PsychoPy default 3.5). Normal: cumulative Gaussian with sd ``1 / beta``.
    delta: lapse rate, the fraction of trials answered blindly (PsychoPy default 0.01).
    gamma: P(yes) at zero intensity. In psychoclick's yes/no task this is the false-alarm
        rate, so it has no default (PsychoPy's 0.5 is the 2AFC guess rate).
    grain, range: the posterior lives on a grid of step ``grain`` spanning ``range`` centred on
        ``start_guess`` (None = 500 grains, PsychoPy); outside it the prior is zero.
    n_trials: stop after this many trials; stop_interval: stop once the 5-95 % posterior
        interval is narrower than this. At least one is required; whichever comes first.
    method: where the next trial goes: the optimal 'quantile' of the posterior (King-Smith et
        al. 1994, as Psychtoolbox's QuestQuantile), its 'mean' or its 'mode'.
    psychometric: 'weibull' (QUEST's) or 'normal'.
    min_value, max_value: clip the suggested levels (None = unbounded).

    The psychometric function (PsychoPy's, with the offset solved in closed form):
    ``P(yes | x, T) = delta*gamma + (1 - delta)*(gamma + (1 - gamma)*F(beta*(x - T) + u0))``
    with ``F(u) = 1 - exp(-10**u)`` (Weibull) or ``Phi(u)`` (normal) and ``u0`` chosen so that
    ``P(yes | T, T) = p_threshold``.
    """

    start_guess: float
    start_sd: float
    gamma: float
    p_threshold: float = 0.82
    beta: float = 3.5
    delta: float = 0.01
    grain: float = 0.01
    range: float | None = None
    n_trials: int | None = None
    stop_interval: float | None = None
    method: QuestMethod = "quantile"
    psychometric: Psychometric = "weibull"
    min_value: float | None = None
    max_value: float | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name in ("start_guess", "start_sd", "gamma", "p_threshold", "beta", "delta", "grain"):
            set_(self, name, as_real(name, getattr(self, name)))
        for name in ("start_sd", "beta", "grain"):
            value = getattr(self, name)
            if value <= 0.0:
                raise ParameterError(f"{name!r} must be greater than 0 (got {name}={value!r})")
        for name in ("gamma", "delta"):
            value = getattr(self, name)
            if not 0.0 <= value < 1.0:
                raise ParameterError(f"{name!r} must be in [0, 1) (got {name}={value!r})")
        upper = self.gamma + (1.0 - self.gamma) * (1.0 - self.delta)
        if not self.gamma < self.p_threshold < upper:
            raise ParameterError(
                "'p_threshold' must lie strictly between the asymptotes 'gamma' and "
                f"gamma + (1 - gamma)*(1 - delta) (got p_threshold={self.p_threshold!r}, "
                f"gamma={self.gamma!r}, delta={self.delta!r}, upper={upper!r})"
            )
        set_(self, "range", as_optional_real("range", self.range))
        if self.range is not None and self.range < 2.0 * self.grain:
            raise ParameterError(
                "'range' must be at least 2 * 'grain' "
                f"(got range={self.range!r}, grain={self.grain!r})"
            )
        set_(self, "n_trials", as_optional_int("n_trials", self.n_trials, 1))
        set_(self, "stop_interval", as_optional_real("stop_interval", self.stop_interval))
        if self.stop_interval is not None and self.stop_interval <= 0.0:
            raise ParameterError(
                f"'stop_interval' must be greater than 0 (got stop_interval={self.stop_interval!r})"
            )
        if self.n_trials is None and self.stop_interval is None:
            raise ParameterError(
                "at least one of 'n_trials' and 'stop_interval' must be set "
                "(got n_trials=None, stop_interval=None)"
            )
        as_choice("method", self.method, ("quantile", "mean", "mode"))
        as_choice("psychometric", self.psychometric, ("weibull", "normal"))
        set_(self, "min_value", as_optional_real("min_value", self.min_value))
        set_(self, "max_value", as_optional_real("max_value", self.max_value))
        check_bounds(self, "start_guess")

    @property
    def quantile_order(self) -> float:
        """The posterior quantile that is the most informative next level.

        Psychtoolbox QuestRecompute (King-Smith et al. 1994), from the asymptotes
        pL = gamma and pH = gamma + (1 - gamma)(1 - delta); eps keeps log(0) out for gamma = 0.
        """
        eps = 1e-14
        p_lo = self.gamma
        p_hi = self.gamma + (1.0 - self.gamma) * (1.0 - self.delta)
        p_e = (
            p_hi * math.log(p_hi + eps)
            - p_lo * math.log(p_lo + eps)
            + (1.0 - p_hi + eps) * math.log(1.0 - p_hi + eps)
            - (1.0 - p_lo + eps) * math.log(1.0 - p_lo + eps)
        )
        p_e = 1.0 / (1.0 + math.exp(p_e / (p_lo - p_hi)))
        return (p_e - p_lo) / (p_hi - p_lo)


def _u0(s: QuestSettings) -> float:
    # Solve P(yes | T, T) = p_threshold for the core F: F(u0) = (p - gamma) / ((1-g)(1-d)).
    f_target = (s.p_threshold - s.gamma) / ((1.0 - s.gamma) * (1.0 - s.delta))
    if s.psychometric == "weibull":
        return math.log10(-math.log1p(-f_target))
    return float(special.ndtri(f_target))


def _log_p(
    s: QuestSettings, level: float | np.ndarray, threshold: float | np.ndarray, response: bool
) -> np.ndarray:
    """log P(response | level, threshold), computed without cancellation.

    P(yes) = gamma + (1-gamma)(1-delta) F(u) and P(no) = (1-gamma)(delta + (1-delta) S(u)),
    with S = 1 - F evaluated directly (exp(-10**u) or Phi(-u)).
    """
    u = s.beta * (np.asarray(level, dtype=float) - np.asarray(threshold, dtype=float)) + _u0(s)
    with np.errstate(divide="ignore", over="ignore"):
        if s.psychometric == "weibull":
            ten_u = np.power(10.0, u)
            core_f = -np.expm1(-ten_u)
            core_s = np.exp(-ten_u)
        else:
            core_f = special.ndtr(u)
            core_s = special.ndtr(-u)
        if response:
            return np.log(s.gamma + (1.0 - s.gamma) * (1.0 - s.delta) * core_f)
        return np.log1p(-s.gamma) + np.log(s.delta + (1.0 - s.delta) * core_s)


def p_yes(
    settings: QuestSettings, level: float | np.ndarray, threshold: float | np.ndarray
) -> float | np.ndarray:
    """P(yes) at ``level`` for an observer of threshold ``threshold``, under the psychometric
    function of ``settings`` (so ``p_yes(s, T, T) == s.p_threshold``). Use it to simulate
    an observer QUEST's model fits exactly."""
    out = np.exp(_log_p(settings, level, threshold, True))
    return float(out) if out.ndim == 0 else out


@lru_cache(maxsize=64)
def _quest_grid(s: QuestSettings) -> tuple[np.ndarray, np.ndarray]:
    """Threshold grid and log prior (PsychoPy QuestObject.recompute: dim grains, centred)."""
    if s.range is None:
        dim = 500
    else:
        dim = 2 * math.ceil(round(s.range / s.grain, 9) / 2.0)
    x = s.start_guess + s.grain * np.arange(-dim // 2, dim // 2 + 1, dtype=float)
    log_prior = -0.5 * ((x - s.start_guess) / s.start_sd) ** 2
    x.setflags(write=False)
    log_prior.setflags(write=False)
    return x, log_prior


def _quantile(x: np.ndarray, pdf: np.ndarray, q: float) -> float:
    # Psychtoolbox QuestQuantile: interpolate the cumulative sum over its strictly
    # increasing points.
    cum = np.cumsum(pdf)
    index = np.nonzero(np.diff(np.concatenate(([-1.0], cum))))[0]
    return float(np.interp(q * cum[-1], cum[index], x[index]))


@dataclass(frozen=True, kw_only=True, eq=False)
class Quest:
    """QUEST (Watson & Pelli 1983), immutable; the posterior is kept as a log pdf on a grid.

    ``Quest(settings=s)`` is the state before the first trial, whose level is
    ``start_guess`` (as in PsychoPy); ``Quest(settings=s, history=trials)`` or
    :meth:`from_history` replays trials. The posterior uses the levels as presented, so
    write them to trials.csv at full precision for an exact resume. ``_log_pdf`` and
    ``_next`` are internal: leave them out.
    """

    settings: QuestSettings
    history: tuple[Trial, ...] = ()
    _log_pdf: np.ndarray | None = field(default=None, repr=False)
    _next: float | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.settings, QuestSettings):
            raise ParameterError(
                f"'settings' must be a QuestSettings (got settings={self.settings!r})"
            )
        if self._log_pdf is not None:  # built by update()
            return
        history = as_history(self.history, positive=False)
        _, log_pdf = _quest_grid(self.settings)
        state = Quest(
            settings=self.settings, history=(), _log_pdf=log_pdf, _next=self.settings.start_guess
        )
        for i, (level, response) in enumerate(history):
            if state.finished:
                raise ProcedureFinishedError(
                    f"QUEST finished after {i} trials but the history has {len(history)} "
                    f"(got history[{i}]={history[i]!r})"
                )
            state = state.update(level, response)
        object.__setattr__(self, "history", history)
        object.__setattr__(self, "_log_pdf", state._log_pdf)
        object.__setattr__(self, "_next", state._next)

    @classmethod
    def from_history(cls, settings: QuestSettings, history: Sequence[Trial]) -> Quest:
        """Rebuild the state reached after ``history`` [(level, response), ...]."""
        return cls(settings=settings, history=tuple(history))

    def update(self, level: float, response: bool) -> Quest:
        """Return QUEST after a trial at ``level`` answered ``response`` (True = yes).

        Bayes' rule on the grid: log pdf += log P(response | level, T). Raises
        :class:`ProcedureFinishedError` once finished.
        """
        if self.finished:
            raise ProcedureFinishedError(f"QUEST has finished after {len(self.history)} trials")
        where = f"trial {len(self.history)} "
        level = as_level(level, where, positive=False)
        response = as_response(response, where)
        s = self.settings
        x, _ = _quest_grid(s)
        log_pdf = self._lp + _log_p(s, level, x, response)
        peak = float(np.max(log_pdf))
        if not math.isfinite(peak):
            raise ParameterError(
                f"the QUEST posterior is zero everywhere after trial {len(self.history)} "
                f"(got level={level!r}, response={response!r}); with gamma=0 and delta=0 a "
                "response can be impossible under the model"
            )
        log_pdf = log_pdf - peak  # keep the maximum at 0: no underflow over long runs
        log_pdf.setflags(write=False)
        history = self.history + ((level, response),)
        done = Quest(settings=s, history=history, _log_pdf=log_pdf, _next=None)
        if len(history) == s.n_trials or (
            s.stop_interval is not None and done.interval_width() < s.stop_interval
        ):
            return done
        if s.method == "quantile":
            suggestion = done.quantile()
        elif s.method == "mean":
            suggestion = done.mean()
        else:
            suggestion = done.mode()
        nxt = clip(suggestion, s.min_value, s.max_value)
        return Quest(settings=s, history=history, _log_pdf=log_pdf, _next=nxt)

    @property
    def _lp(self) -> np.ndarray:
        assert self._log_pdf is not None  # set in __post_init__
        return self._log_pdf

    def next_level(self) -> float | None:
        """The level of the next trial, or None once finished."""
        return self._next

    @property
    def finished(self) -> bool:
        return self._next is None

    @property
    def reversals(self) -> tuple[float, ...]:
        """Always empty: QUEST has no up/down rule (as PsychoPy's QuestHandler)."""
        return ()

    def posterior(self) -> tuple[np.ndarray, np.ndarray]:
        """(threshold grid, posterior pdf normalised to sum 1), read-only arrays."""
        x, _ = _quest_grid(self.settings)
        pdf = np.exp(self._lp)
        pdf /= np.sum(pdf)
        pdf.setflags(write=False)
        return x, pdf

    def mean(self) -> float:
        """Posterior mean of the threshold."""
        x, pdf = self.posterior()
        return float(np.sum(pdf * x))

    def sd(self) -> float:
        """Posterior standard deviation of the threshold."""
        x, pdf = self.posterior()
        m = float(np.sum(pdf * x))
        return float(math.sqrt(max(float(np.sum(pdf * (x - m) ** 2)), 0.0)))

    def mode(self) -> float:
        """Posterior mode (first grid point of maximal density)."""
        x, _ = _quest_grid(self.settings)
        return float(x[int(np.argmax(self._lp))])

    def quantile(self, q: float | None = None) -> float:
        """Posterior quantile; by default ``settings.quantile_order``."""
        q = self.settings.quantile_order if q is None else as_real("q", q)
        if not 0.0 <= q <= 1.0:
            raise ParameterError(f"'q' must be in [0, 1] (got q={q!r})")
        x, pdf = self.posterior()
        return _quantile(x, pdf, q)

    def interval_width(self) -> float:
        """Width of the 5-95 % posterior interval (PsychoPy ``confInterval(True)``)."""
        return self.quantile(0.95) - self.quantile(0.05)

    def estimate(self, method: QuestMethod | None = None) -> Estimate:
        """Threshold estimate and posterior sd.

        ``method`` defaults to ``settings.method``; for 'quantile' the estimate is the
        posterior median (the placement quantile is for choosing levels, not estimating).
        """
        method = self.settings.method if method is None else method
        as_choice("method", method, ("quantile", "mean", "mode"))
        if method == "quantile":
            threshold = self.quantile(0.5)
        elif method == "mean":
            threshold = self.mean()
        else:
            threshold = self.mode()
        return Estimate(threshold=threshold, sd=self.sd(), n=len(self.history))

    def interval(self, confidence: float = 0.95) -> tuple[float, float]:
        """The central posterior interval of the threshold: its (1 - c)/2 and (1 + c)/2
        quantiles (the 2.5 and 97.5 % ones for c = 0.95)."""
        confidence = as_real("confidence", confidence)
        if not 0.0 < confidence < 1.0:
            raise ParameterError(f"'confidence' must be in (0, 1) (got confidence={confidence!r})")
        tail = (1.0 - confidence) / 2
        return self.quantile(tail), self.quantile(1.0 - tail)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Quest):
            return NotImplemented
        return (
            self.settings == other.settings
            and self.history == other.history
            and self._next == other._next
            and np.array_equal(self._lp, other._lp)
        )

    def __hash__(self) -> int:
        return hash((self.settings, self.history))
