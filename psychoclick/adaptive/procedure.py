"""What every adaptive procedure is: a trial, the estimate it gives, the protocol it follows.

A procedure is an immutable state machine whose state is a function of
``(settings, history)`` only: ``update(level, response)`` returns a *new* object, so a
session can keep every intermediate state and rebuild one after a crash from ``trials.csv``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Self

from psychoclick.errors import PsychoclickError

Trial = tuple[float, bool]
"""One trial of a procedure: (level presented, response), response True = "yes"."""


class ProcedureFinishedError(PsychoclickError, RuntimeError):
    """A response was given to a procedure that had already finished."""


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
    """What :class:`~psychoclick.adaptive.Interleaved` and a session runner need
    from an adaptive procedure."""

    @property
    def history(self) -> tuple[Trial, ...]: ...

    @property
    def finished(self) -> bool: ...

    def next_level(self) -> float | None: ...

    def update(self, level: float, response: bool) -> Self: ...

    def estimate(self) -> Estimate: ...
