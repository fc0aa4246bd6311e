"""The n-up/m-down staircase: PsychoPy's ``StairHandler`` as a pure state machine.

Response convention (yes/no detection). ``response=True`` means "yes, I felt a click" (PsychoPy's
``1``/correct). ``n_down`` consecutive yes make the stimulus *weaker* (the level goes down),
``n_up`` consecutive no make it stronger, so a staircase tracks the level detected with
probability ``p`` where ``p**n_down = 0.5`` (Levitt 1971): 50 % for 1-up-1-down, 70.7 % for
1-up-2-down, 79.4 % for 1-up-3-down.

Levels are in whatever unit the caller chooses (a set-point ``u_b_m_s`` in m/s, a force
difference ``f2_n - f1_n`` in N, ...).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from psychoclick.adaptive.checks import (
    as_choice,
    as_history,
    as_int,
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

StepType = Literal["lin", "log", "db"]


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
        set_(self, "start", as_real("start", self.start))
        steps = self.step_sizes
        if isinstance(steps, numbers.Real) and not isinstance(steps, bool):
            steps = (steps,)
        if isinstance(steps, str | bytes) or not isinstance(steps, Sequence) or not steps:
            raise ParameterError(
                f"'step_sizes' must be a number or a non-empty list of numbers "
                f"(got step_sizes={self.step_sizes!r})"
            )
        checked = tuple(as_real(f"step_sizes[{i}]", s) for i, s in enumerate(steps))
        for i, s in enumerate(checked):
            if s <= 0.0:
                raise ParameterError(
                    f"'step_sizes[{i}]' must be greater than 0 (got step_sizes[{i}]={s!r})"
                )
        set_(self, "step_sizes", checked)
        as_choice("step_type", self.step_type, ("lin", "log", "db"))
        set_(self, "n_up", as_int("n_up", self.n_up, 1))
        set_(self, "n_down", as_int("n_down", self.n_down, 1))
        set_(self, "min_value", as_optional_real("min_value", self.min_value))
        set_(self, "max_value", as_optional_real("max_value", self.max_value))
        set_(self, "n_trials", as_optional_int("n_trials", self.n_trials, 0))
        set_(self, "n_reversals", as_optional_int("n_reversals", self.n_reversals, 0))
        set_(self, "max_trials", as_optional_int("max_trials", self.max_trials, 1))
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
        check_bounds(self, "start")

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
        next_level = clip(next_level, s.min_value, s.max_value)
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
        history = as_history(self.history, self.settings.step_type != "lin")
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
        level = as_level(level, where, self.settings.step_type != "lin")
        response = as_response(response, where)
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
        """The levels presented, trial by trial."""
        return tuple(level for level, _ in self.history)

    def estimate(self, n_last: int | None = None) -> Estimate:
        """Threshold as the mean of the last ``n_last`` reversal levels.

        By default all reversals but the first 2 are used when there are more than 2 (the
        first ones mostly reflect the start level), else all of them. The mean is taken in
        step units: arithmetic for 'lin', geometric (mean of log10 levels) for 'log' and
        'db', because there the staircase moves symmetrically in log units.
        Raises ParameterError if there is no reversal yet or ``n_last`` is out of range.
        """
        values = self._step_values(n_last)
        sd = float(np.std(values, ddof=1)) if values.size > 1 else math.nan
        return Estimate(threshold=self._from_step(float(np.mean(values))), sd=sd, n=values.size)

    def interval(self, confidence: float = 0.95, n_last: int | None = None) -> tuple[float, float]:
        """The t interval of :meth:`estimate`'s mean, as levels: mean +- t(1/2 + c/2, n - 1)
        sd / sqrt(n) over the reversals it averages, in step units (so geometric for 'log'
        and 'db'); (nan, nan) for a single reversal. Successive reversals are not
        independent: the interval is a rough guide, narrower than a between-session one."""
        from scipy import stats  # scipy.stats is slow to import: only when asked

        confidence = as_real("confidence", confidence)
        if not 0.0 < confidence < 1.0:
            raise ParameterError(f"'confidence' must be in (0, 1) (got confidence={confidence!r})")
        values = self._step_values(n_last)
        if values.size < 2:
            return math.nan, math.nan
        centre = float(np.mean(values))
        half = float(stats.t.ppf(0.5 + confidence / 2, values.size - 1))
        half *= float(np.std(values, ddof=1))
        half /= math.sqrt(values.size)
        return self._from_step(centre - half), self._from_step(centre + half)

    def _step_values(self, n_last: int | None) -> np.ndarray:
        """The reversal levels an estimate averages, in step units (log10 of them for 'log',
        20 log10 for 'db')."""
        revs = self.reversals
        if not revs:
            raise ParameterError(
                f"a staircase estimate needs at least 1 reversal (got 0 after "
                f"{len(self.history)} trials)"
            )
        if n_last is None:
            used = revs[2:] if len(revs) > 2 else revs
        else:
            n_last = as_int("n_last", n_last, 1)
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
        return values

    def _from_step(self, value: float) -> float:
        """The level of a value in step units."""
        if self.settings.step_type == "log":
            return 10.0**value
        if self.settings.step_type == "db":
            return 10.0 ** (value / 20.0)
        return value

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
