"""A procedure whose intensity is log10 of the level presented (a protocol's ``scale: log10``).

QUEST assumes its intensity is a log: the Weibull of Watson & Pelli (1983) is a function of
log10 intensity, and PsychoPy's ``QuestHandler`` expects the user to pass log10 values (its
default ``beta`` 3.5 is a slope per log10 unit). On a linear amplitude a Gaussian prior and
posterior put mass below 0, so an interval can include a negative amplitude (issue 24 item
6). :class:`Log10Levels` keeps the procedure in its own units (x = log10 of the level) and
the rest of psychoclick in the parameter's: the level presented is ``10**x``, each answer
updates the procedure at ``log10(level)``, and the estimate comes back as a level.

Exact resume. The procedure is updated at ``log10`` of the level *as presented*, not at the x
it suggested: ``log10(10**x)`` need not be x to the last bit, but a resumed session reads the
presented level from trials.csv (written at full precision) and takes the same ``log10`` of
it, so a resumed run replays exactly the states of an uninterrupted one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from psychoclick.adaptive.checks import as_level, as_response
from psychoclick.adaptive.procedure import Estimate, Trial
from psychoclick.errors import ParameterError

SCALES = ("linear", "log10")


def to_level(scale: str, intensity: float) -> float:
    """The level presented for the procedure's ``intensity`` (``10**x`` on a log10 scale)."""
    return 10.0**intensity if scale == "log10" else intensity


def to_intensity(scale: str, level: float) -> float:
    """The procedure's intensity for a presented ``level`` (``log10`` of it on a log10 scale)."""
    return math.log10(level) if scale == "log10" else level


@dataclass(frozen=True, kw_only=True)
class Log10Levels:
    """``procedure`` (a Staircase or Quest) run in log10 units, seen in level units.

    ``history`` holds the levels as presented; ``procedure.history`` their log10. The
    procedure's settings (``start_guess``, ``start_sd``, ``grain``, ``range``, ``min_value``,
    ``max_value``; a staircase's ``start`` and steps) are in log10 units.
    """

    procedure: Any  # Staircase | Quest, in log10 units
    history: tuple[Trial, ...] = field(default=())

    scale = "log10"

    def __post_init__(self) -> None:
        if len(self.history) != len(self.procedure.history):
            raise ParameterError(
                f"'history' must hold the levels of the procedure's {len(self.procedure.history)} "
                f"trials (got {len(self.history)})"
            )

    @property
    def settings(self) -> Any:
        return self.procedure.settings

    @property
    def finished(self) -> bool:
        return bool(self.procedure.finished)

    def next_level(self) -> float | None:
        """The next level to present, ``10**x``, or None once finished."""
        intensity = self.procedure.next_level()
        return None if intensity is None else to_level("log10", intensity)

    def update(self, level: float, response: bool) -> Log10Levels:
        """The state after a trial at ``level`` (level units, > 0) answered ``response``."""
        where = f"trial {len(self.history)} "
        level = as_level(level, where, positive=False)
        if level <= 0.0:
            raise ParameterError(
                f"'level' must be greater than 0 for a procedure on a log10 scale "
                f"(got {where}level={level!r})"
            )
        response = as_response(response, where)
        return Log10Levels(
            procedure=self.procedure.update(to_intensity("log10", level), response),
            history=self.history + ((level, response),),
        )

    @property
    def reversals(self) -> tuple[float, ...]:
        """The procedure's reversal levels, in level units (QUEST has none)."""
        return tuple(to_level("log10", x) for x in self.procedure.reversals)

    def estimate(self, **options: Any) -> Estimate:
        """The procedure's estimate as a level: ``10**`` of its threshold; ``sd`` stays in
        log10 units (a factor of ``10**sd``). ``options`` go to the procedure's
        ``estimate`` (QUEST's ``method``, a staircase's ``n_last``)."""
        e = self.procedure.estimate(**options)
        return Estimate(threshold=to_level("log10", e.threshold), sd=e.sd, n=e.n)

    def interval(self, confidence: float = 0.95) -> tuple[float, float]:
        """The procedure's interval (:meth:`Quest.interval`, :meth:`Staircase.interval`) as
        levels: ``10**`` of both ends, so it stays above 0."""
        low, high = self.procedure.interval(confidence)
        return to_level("log10", low), to_level("log10", high)

    def min_level(self) -> float | None:
        """The lowest level the procedure presents (its ``min_value``), in level units."""
        v = self.settings.min_value
        return None if v is None else to_level("log10", v)

    def max_level(self) -> float | None:
        v = self.settings.max_value
        return None if v is None else to_level("log10", v)
