"""Adaptive threshold procedures: up/down staircases, QUEST and their interleaving.

These are psychoclick's equivalents of PsychoPy's ``StairHandler``, ``QuestHandler`` and
``MultiStairHandler`` (``psychopy/data/staircase.py``), rewritten as pure state machines:

* every procedure is an immutable object whose state is a function of
  ``(settings, history)`` only; ``update(level, response)`` returns a *new* object and never
  mutates the old one, so a session can keep every intermediate state, and
  ``from_history(settings, trials)`` rebuilds exactly the same state after a crash (from
  ``trials.csv``);
* nothing reads a clock or a global random state; :class:`Interleaved` draws its random
  pass orders from a copy of the ``numpy.random.Generator`` it is given.

Response convention (yes/no detection). ``response=True`` means "yes, I felt a click" (PsychoPy's
``1``/correct). ``n_down`` consecutive yes make the stimulus *weaker* (the level goes down),
``n_up`` consecutive no make it stronger, so a staircase tracks the level detected with
probability ``p`` where ``p**n_down = 0.5`` (Levitt 1971): 50 % for 1-up-1-down, 70.7 % for
1-up-2-down, 79.4 % for 1-up-3-down.

Levels are in whatever unit the caller chooses (a set-point ``u_b_m_s`` in m/s, a force
difference ``f2_n - f1_n`` in N, ...). QUEST's Weibull is, as in Watson & Pelli (1983) and
PsychoPy, a function of *log10 intensity*: give QUEST levels as ``log10`` of the physical
quantity (or use ``psychometric='normal'``, a cumulative Gaussian in linear units).
"""

from __future__ import annotations

import copy
import difflib
import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import MISSING, dataclass, field, fields
from functools import lru_cache
from types import MappingProxyType
from typing import Any, Literal, Protocol, Self

import numpy as np
from scipy import special

from psychoclick.errors import ParameterError, PsychoclickError

__all__ = [
    "Estimate",
    "Interleaved",
    "Procedure",
    "ProcedureFinishedError",
    "Quest",
    "QuestSettings",
    "Staircase",
    "StaircaseSettings",
    "p_yes",
    "procedure_from_config",
]

StepType = Literal["lin", "log", "db"]
QuestMethod = Literal["quantile", "mean", "mode"]
Psychometric = Literal["weibull", "normal"]
Trial = tuple[float, bool]
"""One trial of a procedure: (level presented, response), response True = "yes"."""


class ProcedureFinishedError(PsychoclickError, RuntimeError):
    """A response was given to a procedure that had already finished."""


# --------------------------------------------------------------------------------------
# validation helpers: messages in the shape "'field' must ... (got field=value)"
# --------------------------------------------------------------------------------------


def _real(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"{name!r} must be a number (got {name}={value!r})")
    out = float(value)
    if not math.isfinite(out):
        raise ParameterError(f"{name!r} must be finite (got {name}={value!r})")
    return out


def _optional_real(name: str, value: object) -> float | None:
    return None if value is None else _real(name, value)


def _int(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ParameterError(f"{name!r} must be an integer (got {name}={value!r})")
    if value < minimum:
        raise ParameterError(f"{name!r} must be at least {minimum} (got {name}={value!r})")
    return int(value)


def _optional_int(name: str, value: object, minimum: int) -> int | None:
    return None if value is None else _int(name, value, minimum)


def _choice(name: str, value: object, choices: Sequence[str]) -> str:
    if not isinstance(value, str) or value not in choices:
        allowed = ", ".join(repr(c) for c in choices)
        raise ParameterError(f"{name!r} must be one of {allowed} (got {name}={value!r})")
    return value


def _response(value: object, where: str) -> bool:
    # bool, numpy.bool_ and the integers 0/1 only: bool("no") would be True.
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, numbers.Integral) and value in (0, 1):
        return bool(value)
    raise ParameterError(
        f"'response' must be a bool (True = 'yes') (got {where}response={value!r})"
    )


def _level(value: object, where: str, positive: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"'level' must be a number (got {where}level={value!r})")
    out = float(value)
    if not math.isfinite(out):
        raise ParameterError(f"'level' must be finite (got {where}level={value!r})")
    if positive and out <= 0.0:
        raise ParameterError(
            f"'level' must be greater than 0 for a 'log' or 'db' staircase (got {where}level={out!r})"
        )
    return out


def _check_bounds(settings: object, value_name: str) -> None:
    lo, hi = settings.min_value, settings.max_value  # type: ignore[attr-defined]
    value = getattr(settings, value_name)
    if lo is not None and hi is not None and not hi > lo:
        raise ParameterError(
            f"'max_value' must be greater than 'min_value' (got min_value={lo!r}, max_value={hi!r})"
        )
    if lo is not None and value < lo:
        raise ParameterError(
            f"{value_name!r} must be at least 'min_value' (got {value_name}={value!r}, min_value={lo!r})"
        )
    if hi is not None and value > hi:
        raise ParameterError(
            f"{value_name!r} must be at most 'max_value' (got {value_name}={value!r}, max_value={hi!r})"
        )


def _clip(value: float, lo: float | None, hi: float | None) -> float:
    if lo is not None and value < lo:
        return lo
    if hi is not None and value > hi:
        return hi
    return value


# --------------------------------------------------------------------------------------
# common result and protocol
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Estimate:
    """A threshold estimate.

    ``threshold`` is in level units. For a staircase, ``sd`` is the sample standard deviation
    (ddof=1, NaN for a single reversal) of the reversal levels used, in the staircase's step
    units (level units for 'lin', log10 units for 'log', dB for 'db'), and ``n`` the number of
    reversals averaged. For QUEST, ``sd`` is the posterior standard deviation in level units
    and ``n`` the number of trials.
    """

    threshold: float
    sd: float
    n: int


class Procedure(Protocol):
    """What :class:`Interleaved` and a session runner need from an adaptive procedure."""

    @property
    def history(self) -> tuple[Trial, ...]: ...

    @property
    def finished(self) -> bool: ...

    def next_level(self) -> float | None: ...

    def update(self, level: float, response: bool) -> Self: ...

    def estimate(self) -> Estimate: ...


def _validated_history(history: object, positive: bool) -> tuple[Trial, ...]:
    if isinstance(history, str | bytes) or not isinstance(history, Sequence):
        raise ParameterError(
            f"'history' must be a sequence of (level, response) pairs (got history={history!r})"
        )
    out = []
    for i, trial in enumerate(history):
        if isinstance(trial, str | bytes) or not isinstance(trial, Sequence) or len(trial) != 2:
            raise ParameterError(
                f"'history' items must be (level, response) pairs (got history[{i}]={trial!r})"
            )
        where = f"history[{i}] "
        out.append((_level(trial[0], where, positive), _response(trial[1], where)))
    return tuple(out)


# --------------------------------------------------------------------------------------
# up/down staircase (PsychoPy StairHandler)
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class StaircaseSettings:
    """Settings of an n-up/m-down staircase, with PsychoPy ``StairHandler`` semantics.

    start: first level.
    step_sizes: one step, or a list whose next entry is used after each reversal (the last
        entry is kept once the list is exhausted). A single number is accepted.
    step_type: 'lin' adds/subtracts the step; 'log' multiplies/divides the level by
        ``10**step`` (step in log10 units); 'db' by ``10**(step / 20)`` (step in dB). For
        'log' and 'db' every level must be > 0.
    n_up: consecutive "no" before the level goes up (stronger stimulus).
    n_down: consecutive "yes" before the level goes down (weaker stimulus).
    min_value, max_value: the level is clipped to this range (None = unbounded).
    n_trials: minimum number of trials (None = no minimum).
    n_reversals: minimum number of reversals; None means ``len(step_sizes)`` (PsychoPy).
        It may not be smaller than ``len(step_sizes)``, or some step sizes would never be
        used (PsychoPy silently raises it instead).
    apply_initial_rule: use 1-up/1-down until the first reversal (PsychoPy default).
    max_trials: hard cap on the number of trials (psychoclick addition; None = no cap).
        PsychoPy has none, so an observer who never reverses runs forever.

    The staircase finishes when it has at least ``n_reversals`` reversals AND at least
    ``n_trials`` trials, or when it has run ``max_trials`` trials.
    """

    start: float
    step_sizes: tuple[float, ...]
    step_type: StepType
    n_up: int = 1
    n_down: int = 3
    min_value: float | None = None
    max_value: float | None = None
    n_trials: int | None = None
    n_reversals: int | None = None
    apply_initial_rule: bool = True
    max_trials: int | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "start", _real("start", self.start))
        steps = self.step_sizes
        if isinstance(steps, numbers.Real) and not isinstance(steps, bool):
            steps = (steps,)
        if isinstance(steps, str | bytes) or not isinstance(steps, Sequence) or not steps:
            raise ParameterError(
                f"'step_sizes' must be a number or a non-empty list of numbers "
                f"(got step_sizes={self.step_sizes!r})"
            )
        checked = tuple(_real(f"step_sizes[{i}]", s) for i, s in enumerate(steps))
        for i, s in enumerate(checked):
            if s <= 0.0:
                raise ParameterError(
                    f"'step_sizes[{i}]' must be greater than 0 (got step_sizes[{i}]={s!r})"
                )
        set_(self, "step_sizes", checked)
        _choice("step_type", self.step_type, ("lin", "log", "db"))
        set_(self, "n_up", _int("n_up", self.n_up, 1))
        set_(self, "n_down", _int("n_down", self.n_down, 1))
        set_(self, "min_value", _optional_real("min_value", self.min_value))
        set_(self, "max_value", _optional_real("max_value", self.max_value))
        set_(self, "n_trials", _optional_int("n_trials", self.n_trials, 0))
        set_(self, "n_reversals", _optional_int("n_reversals", self.n_reversals, 0))
        set_(self, "max_trials", _optional_int("max_trials", self.max_trials, 1))
        if not isinstance(self.apply_initial_rule, bool):
            raise ParameterError(
                f"'apply_initial_rule' must be a bool "
                f"(got apply_initial_rule={self.apply_initial_rule!r})"
            )
        if self.n_reversals is not None and self.n_reversals < len(checked):
            raise ParameterError(
                "'n_reversals' must be at least the number of step sizes, or some would never "
                f"be used (got n_reversals={self.n_reversals!r}, len(step_sizes)={len(checked)})"
            )
        if (
            self.max_trials is not None
            and self.n_trials is not None
            and self.max_trials < self.n_trials
        ):
            raise ParameterError(
                "'max_trials' must be at least 'n_trials' "
                f"(got n_trials={self.n_trials!r}, max_trials={self.max_trials!r})"
            )
        if self.step_type != "lin":
            for name in ("start", "min_value"):
                value = getattr(self, name)
                if value is not None and value <= 0.0:
                    raise ParameterError(
                        f"{name!r} must be greater than 0 for step_type={self.step_type!r} "
                        f"(got {name}={value!r})"
                    )
        _check_bounds(self, "start")

    @property
    def min_reversals(self) -> int:
        """The reversal count needed to finish (``n_reversals`` or ``len(step_sizes)``)."""
        return len(self.step_sizes) if self.n_reversals is None else self.n_reversals


@dataclass(frozen=True)
class _StaircaseState:
    next_level: float
    step_index: int
    run: int  # signed length of the run of equal responses since the level last changed
    direction: Literal["start", "up", "down"]
    reversals: tuple[float, ...]
    reversal_indices: tuple[int, ...]
    finished: bool


def _staircase_initial(s: StaircaseSettings) -> _StaircaseState:
    return _StaircaseState(
        next_level=s.start,
        step_index=0,
        run=0,
        direction="start",
        reversals=(),
        reversal_indices=(),
        finished=False,  # min_reversals >= 1, so at least one trial is always run
    )


def _staircase_step(
    s: StaircaseSettings, st: _StaircaseState, level: float, response: bool, index: int
) -> _StaircaseState:
    """One transition of PsychoPy's ``StairHandler.calculateNextIntensity``.

    The next level is stepped from the staircase's own previous suggestion, not from the
    level reported as presented (as in PsychoPy): the level path depends only on the
    responses, so a level rounded when written to trials.csv cannot change it. The presented
    level is what is recorded as a reversal level.
    """
    if response:
        run = st.run + 1 if st.run > 0 else 1
    else:
        run = st.run - 1 if st.run < 0 else -1
    initial = s.apply_initial_rule and not st.reversals
    if initial:
        # 1-up/1-down until the first reversal; the reversal trial itself still takes a
        # 1-up/1-down step (PsychoPy's ``initialRule`` flag).
        move = "down" if response else "up"
    elif run >= s.n_down:
        move = "down"
    elif run <= -s.n_up:
        move = "up"
    else:
        move = None
    reversal = move is not None and st.direction not in ("start", move)
    direction = st.direction if move is None else move
    reversals, indices, step_index = st.reversals, st.reversal_indices, st.step_index
    if reversal:
        reversals = reversals + (level,)
        indices = indices + (index,)
        step_index = min(len(reversals), len(s.step_sizes) - 1)
    next_level = st.next_level
    if move is not None:
        step = s.step_sizes[step_index]
        # Multiply and divide exactly as PsychoPy's _intensityInc/_intensityDec do.
        if s.step_type == "lin":
            next_level = next_level + step if move == "up" else next_level - step
        else:
            factor = 10.0 ** (step / 20.0) if s.step_type == "db" else 10.0**step
            next_level = next_level * factor if move == "up" else next_level / factor
        next_level = _clip(next_level, s.min_value, s.max_value)
        run = 0
    n_done = index + 1
    finished = (len(reversals) >= s.min_reversals and n_done >= (s.n_trials or 0)) or (
        s.max_trials is not None and n_done >= s.max_trials
    )
    return _StaircaseState(
        next_level=next_level,
        step_index=step_index,
        run=run,
        direction=direction,
        reversals=reversals,
        reversal_indices=indices,
        finished=finished,
    )


@dataclass(frozen=True, kw_only=True, eq=False)
class Staircase:
    """An n-up/m-down staircase (PsychoPy ``StairHandler``), immutable.

    ``Staircase(settings=s)`` is the state before the first trial;
    ``Staircase(settings=s, history=trials)`` (or :meth:`from_history`) replays ``trials``.
    ``_state`` is internal: leave it out. Two staircases are equal when their settings,
    history and derived state are equal.
    """

    settings: StaircaseSettings
    history: tuple[Trial, ...] = ()
    _state: _StaircaseState | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.settings, StaircaseSettings):
            raise ParameterError(
                f"'settings' must be a StaircaseSettings (got settings={self.settings!r})"
            )
        if self._state is not None:  # built by update(): history already validated
            return
        history = _validated_history(self.history, self.settings.step_type != "lin")
        state = _staircase_initial(self.settings)
        for i, (level, response) in enumerate(history):
            if state.finished:
                raise ProcedureFinishedError(
                    f"the staircase finished after {i} trials but the history has "
                    f"{len(history)} (got history[{i}]={history[i]!r})"
                )
            state = _staircase_step(self.settings, state, level, response, i)
        object.__setattr__(self, "history", history)
        object.__setattr__(self, "_state", state)

    @classmethod
    def from_history(cls, settings: StaircaseSettings, history: Sequence[Trial]) -> Staircase:
        """Rebuild the state reached after ``history`` [(level, response), ...]."""
        return cls(settings=settings, history=tuple(history))

    def update(self, level: float, response: bool) -> Staircase:
        """Return the staircase after a trial at ``level`` answered ``response`` (True = yes).

        Raises :class:`ProcedureFinishedError` if the staircase has finished.
        """
        if self.finished:
            raise ProcedureFinishedError(
                f"the staircase has finished after {len(self.history)} trials"
            )
        where = f"trial {len(self.history)} "
        level = _level(level, where, self.settings.step_type != "lin")
        response = _response(response, where)
        state = _staircase_step(self.settings, self._st, level, response, len(self.history))
        return Staircase(
            settings=self.settings, history=self.history + ((level, response),), _state=state
        )

    @property
    def _st(self) -> _StaircaseState:
        assert self._state is not None  # set in __post_init__
        return self._state

    def next_level(self) -> float | None:
        """The level of the next trial, or None once finished."""
        return None if self._st.finished else self._st.next_level

    @property
    def finished(self) -> bool:
        return self._st.finished

    @property
    def reversals(self) -> tuple[float, ...]:
        """Levels (as presented) of the trials at which the direction reversed."""
        return self._st.reversals

    @property
    def reversal_indices(self) -> tuple[int, ...]:
        """0-based trial indices of the reversals (PsychoPy's ``reversalPoints``)."""
        return self._st.reversal_indices

    @property
    def step_size(self) -> float:
        """The step size the next step will use, in step units."""
        return self.settings.step_sizes[self._st.step_index]

    @property
    def direction(self) -> Literal["start", "up", "down"]:
        """Direction of the last step ('start' before the first)."""
        return self._st.direction

    @property
    def levels(self) -> tuple[float, ...]:
        return tuple(level for level, _ in self.history)

    @property
    def responses(self) -> tuple[bool, ...]:
        return tuple(response for _, response in self.history)

    def estimate(self, n_last: int | None = None) -> Estimate:
        """Threshold as the mean of the last ``n_last`` reversal levels.

        By default all reversals but the first 2 are used when there are more than 2 (the
        first ones mostly reflect the start level), else all of them. The mean is taken in
        step units: arithmetic for 'lin', geometric (mean of log10 levels) for 'log' and
        'db', because there the staircase moves symmetrically in log units.
        Raises ParameterError if there is no reversal yet or ``n_last`` is out of range.
        """
        revs = self.reversals
        if not revs:
            raise ParameterError(
                f"a staircase estimate needs at least 1 reversal (got 0 after "
                f"{len(self.history)} trials)"
            )
        if n_last is None:
            used = revs[2:] if len(revs) > 2 else revs
        else:
            n_last = _int("n_last", n_last, 1)
            if n_last > len(revs):
                raise ParameterError(
                    f"'n_last' must be at most the number of reversals "
                    f"(got n_last={n_last}, reversals={len(revs)})"
                )
            used = revs[-n_last:]
        values = np.asarray(used, dtype=float)
        step_type = self.settings.step_type
        if step_type != "lin":
            values = np.log10(values) * (20.0 if step_type == "db" else 1.0)
        centre = float(np.mean(values))
        sd = float(np.std(values, ddof=1)) if values.size > 1 else math.nan
        if step_type == "log":
            centre = 10.0**centre
        elif step_type == "db":
            centre = 10.0 ** (centre / 20.0)
        return Estimate(threshold=centre, sd=sd, n=len(used))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Staircase):
            return NotImplemented
        return (self.settings, self.history, self._state) == (
            other.settings,
            other.history,
            other._state,
        )

    def __hash__(self) -> int:
        return hash((self.settings, self.history))


# --------------------------------------------------------------------------------------
# QUEST (Watson & Pelli 1983; PsychoPy QuestHandler / Psychtoolbox Quest*)
# --------------------------------------------------------------------------------------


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
            set_(self, name, _real(name, getattr(self, name)))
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
        set_(self, "range", _optional_real("range", self.range))
        if self.range is not None and self.range < 2.0 * self.grain:
            raise ParameterError(
                "'range' must be at least 2 * 'grain' "
                f"(got range={self.range!r}, grain={self.grain!r})"
            )
        set_(self, "n_trials", _optional_int("n_trials", self.n_trials, 1))
        set_(self, "stop_interval", _optional_real("stop_interval", self.stop_interval))
        if self.stop_interval is not None and self.stop_interval <= 0.0:
            raise ParameterError(
                f"'stop_interval' must be greater than 0 (got stop_interval={self.stop_interval!r})"
            )
        if self.n_trials is None and self.stop_interval is None:
            raise ParameterError(
                "at least one of 'n_trials' and 'stop_interval' must be set "
                "(got n_trials=None, stop_interval=None)"
            )
        _choice("method", self.method, ("quantile", "mean", "mode"))
        _choice("psychometric", self.psychometric, ("weibull", "normal"))
        set_(self, "min_value", _optional_real("min_value", self.min_value))
        set_(self, "max_value", _optional_real("max_value", self.max_value))
        _check_bounds(self, "start_guess")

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
        history = _validated_history(self.history, positive=False)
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
        level = _level(level, where, positive=False)
        response = _response(response, where)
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
        nxt = _clip(suggestion, s.min_value, s.max_value)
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
        q = self.settings.quantile_order if q is None else _real("q", q)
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
        _choice("method", method, ("quantile", "mean", "mode"))
        if method == "quantile":
            threshold = self.quantile(0.5)
        elif method == "mean":
            threshold = self.mean()
        else:
            threshold = self.mode()
        return Estimate(threshold=threshold, sd=self.sd(), n=len(self.history))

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


# --------------------------------------------------------------------------------------
# interleaving (PsychoPy MultiStairHandler)
# --------------------------------------------------------------------------------------

InterleavedTrial = tuple[str, float, bool]
"""One trial of an interleaved run: (procedure name, level, response)."""


def _same_state(a: object, b: object) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same_state(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.array_equal(a, b))
    return a == b


class Interleaved:
    """Several named procedures run in interleaved passes (PsychoPy ``MultiStairHandler``).

    Each pass presents every unfinished procedure once: in the order given
    (``order='sequential'``) or in an order drawn from ``rng`` (``order='random'``, a
    permutation per pass). ``rng`` is copied, never advanced: give a Generator dedicated to
    the interleaving (one child of the session's SeedSequence) and the same seed rebuilds
    the same schedule. Immutable: :meth:`update` returns a new object. Finished when every
    procedure is.
    """

    __slots__ = ("_procedures", "_order", "_rng", "_pass", "_history")

    _procedures: dict[str, Procedure]
    _order: Literal["sequential", "random"]
    _rng: np.random.Generator | None
    _pass: tuple[str, ...]
    _history: tuple[InterleavedTrial, ...]

    def __init__(
        self,
        procedures: Mapping[str, Procedure],
        *,
        order: Literal["sequential", "random"] = "random",
        rng: np.random.Generator | None = None,
    ) -> None:
        if not isinstance(procedures, Mapping) or not procedures:
            raise ParameterError(
                f"'procedures' must be a non-empty mapping of name -> procedure "
                f"(got procedures={procedures!r})"
            )
        for name, proc in procedures.items():
            if not isinstance(name, str) or not name:
                raise ParameterError(f"procedure names must be non-empty strings (got {name!r})")
            if not all(hasattr(proc, a) for a in ("next_level", "update", "finished")):
                raise ParameterError(
                    f"procedure {name!r} must be a Staircase or Quest (got {type(proc).__name__})"
                )
        _choice("order", order, ("sequential", "random"))
        if order == "random" and not isinstance(rng, np.random.Generator):
            raise ParameterError(
                f"'rng' must be a numpy.random.Generator when order='random' (got rng={rng!r})"
            )
        procs = dict(procedures)
        own_rng = copy.deepcopy(rng) if order == "random" else None
        pass_, own_rng = _new_pass(procs, order, own_rng)
        self._set(procs, order, own_rng, pass_, ())

    def _set(
        self,
        procs: dict[str, Procedure],
        order: Literal["sequential", "random"],
        rng: np.random.Generator | None,
        pass_: tuple[str, ...],
        history: tuple[InterleavedTrial, ...],
    ) -> None:
        object.__setattr__(self, "_procedures", procs)
        object.__setattr__(self, "_order", order)
        object.__setattr__(self, "_rng", rng)
        object.__setattr__(self, "_pass", pass_)
        object.__setattr__(self, "_history", history)

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"Interleaved is immutable; use update() (tried to set {name!r})")

    @classmethod
    def from_history(
        cls,
        procedures: Mapping[str, Procedure],
        history: Sequence[InterleavedTrial],
        *,
        order: Literal["sequential", "random"] = "random",
        rng: np.random.Generator | None = None,
    ) -> Interleaved:
        """Rebuild the state after ``history`` [(name, level, response), ...], starting from
        the same initial ``procedures``, ``order`` and ``rng`` (same seed) as the original run.
        Raises ParameterError if the history does not follow that schedule."""
        state = cls(procedures, order=order, rng=rng)
        for i, trial in enumerate(history):
            if isinstance(trial, str | bytes) or not isinstance(trial, Sequence) or len(trial) != 3:
                raise ParameterError(
                    f"'history' items must be (name, level, response) triples "
                    f"(got history[{i}]={trial!r})"
                )
            state = state.update(*trial)
        return state

    def next_trial(self) -> tuple[str, float] | None:
        """(name, level) of the next trial, or None once every procedure has finished."""
        if not self._pass:
            return None
        name = self._pass[0]
        level = self._procedures[name].next_level()
        assert level is not None  # procedures in a pass are unfinished
        return name, level

    def update(self, name: str, level: float, response: bool) -> Interleaved:
        """Return the state after the scheduled trial (``name`` must be the one
        :meth:`next_trial` named) at ``level`` answered ``response`` (True = yes)."""
        if not self._pass:
            raise ProcedureFinishedError(
                f"every procedure has finished after {len(self._history)} trials"
            )
        expected = self._pass[0]
        if name != expected:
            raise ParameterError(
                f"trial {len(self._history)} must run the scheduled procedure {expected!r} "
                f"(got name={name!r}); a rebuilt history needs the original order and seed"
            )
        procs = dict(self._procedures)
        procs[name] = procs[name].update(level, response)
        record = (name, float(level), bool(response))
        pass_, rng = self._pass[1:], self._rng
        if not pass_:
            pass_, rng = _new_pass(procs, self._order, rng)
        new = object.__new__(Interleaved)
        new._set(procs, self._order, rng, pass_, self._history + (record,))
        return new

    @property
    def procedures(self) -> Mapping[str, Procedure]:
        """Current state of each procedure, by name (read-only)."""
        return MappingProxyType(self._procedures)

    def __getitem__(self, name: str) -> Procedure:
        return self._procedures[name]

    @property
    def order(self) -> Literal["sequential", "random"]:
        return self._order

    @property
    def history(self) -> tuple[InterleavedTrial, ...]:
        return self._history

    @property
    def pending(self) -> tuple[str, ...]:
        """Names still to run in the current pass, next first."""
        return self._pass

    @property
    def finished(self) -> bool:
        return not self._pass

    def estimates(self) -> dict[str, Estimate]:
        """Estimate of every procedure (each must be able to give one)."""
        return {name: proc.estimate() for name, proc in self._procedures.items()}

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Interleaved):
            return NotImplemented
        same_rng = (self._rng is None) == (other._rng is None) and (
            self._rng is None
            or _same_state(self._rng.bit_generator.state, other._rng.bit_generator.state)
        )
        return (
            list(self._procedures) == list(other._procedures)
            and self._procedures == other._procedures
            and self._order == other._order
            and self._pass == other._pass
            and self._history == other._history
            and same_rng
        )

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (
            f"Interleaved(names={list(self._procedures)!r}, order={self._order!r}, "
            f"trials={len(self._history)}, pending={self._pass!r})"
        )


def _new_pass(
    procs: Mapping[str, Procedure],
    order: str,
    rng: np.random.Generator | None,
) -> tuple[tuple[str, ...], np.random.Generator | None]:
    """The next pass over the unfinished procedures, and the generator after drawing it.

    The stored generator is copied before drawing, so no earlier state object sees it move.
    """
    running = [name for name, proc in procs.items() if not proc.finished]
    if order == "sequential" or not running:
        return tuple(running), rng
    assert rng is not None
    rng = copy.deepcopy(rng)
    permutation = rng.permutation(len(running))
    return tuple(running[int(i)] for i in permutation), rng


# --------------------------------------------------------------------------------------
# configuration
# --------------------------------------------------------------------------------------

_METHODS = ("staircase", "quest")


def _field_names(cls: type) -> tuple[list[str], list[str]]:
    all_names = [f.name for f in fields(cls)]
    required = [
        f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING
    ]
    return all_names, required


def _did_you_mean(word: str, choices: Sequence[str]) -> str:
    close = difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    if close:
        return f"did you mean {close[0]!r}?"
    return "allowed: " + ", ".join(repr(c) for c in sorted(choices))


def procedure_from_config(config: Mapping[str, Any]) -> Staircase | Quest:
    """Build a fresh procedure from a YAML-style mapping.

    ``{method: staircase, <StaircaseSettings fields>}`` or
    ``{method: quest, <QuestSettings fields>}``, where QUEST's own ``method`` (trial
    placement) is spelt ``quest_method``. Unknown keys are rejected with a did-you-mean;
    every error is a :class:`ParameterError` (a ValueError) naming the field, the rule and
    the value.
    """
    if not isinstance(config, Mapping):
        raise ParameterError(
            f"a procedure config must be a mapping (got {type(config).__name__}: {config!r})"
        )
    if "method" not in config:
        raise ParameterError("missing required key 'method' (must be one of 'staircase', 'quest')")
    method = config["method"]
    if not isinstance(method, str) or method not in _METHODS:
        hint = _did_you_mean(method, _METHODS) if isinstance(method, str) else ""
        if isinstance(method, str) and method in ("quantile", "mean", "mode"):
            hint = "QUEST's trial placement is the key 'quest_method'"
        raise ParameterError(
            f"'method' must be one of 'staircase', 'quest' (got method={method!r})"
            + (f"; {hint}" if hint else "")
        )
    cls: type = StaircaseSettings if method == "staircase" else QuestSettings
    names, required = _field_names(cls)
    kwargs = {k: v for k, v in config.items() if k != "method"}
    if method == "quest":
        names = [n for n in names if n != "method"] + ["quest_method"]
        if "quest_method" in kwargs:
            kwargs["method"] = kwargs.pop("quest_method")
    unknown = [k for k in config if k != "method" and k not in names]
    if unknown:
        issues = []
        for key in unknown:
            shown = key if isinstance(key, str) else repr(key)
            hint = _did_you_mean(key, names) if isinstance(key, str) else ""
            issues.append(f"unknown key {shown!r} for method {method!r} ({hint})")
        raise ParameterError("; ".join(issues))
    missing = [n for n in required if n not in kwargs]
    if missing:
        raise ParameterError(
            f"missing required key(s) {', '.join(repr(m) for m in missing)} for method {method!r}"
        )
    settings = cls(**kwargs)
    if method == "staircase":
        return Staircase(settings=settings)
    return Quest(settings=settings)
