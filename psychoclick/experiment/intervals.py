"""A two-interval (2IFC) trial's two presses, as the device ran them.

A 2IFC trial presents the condition's stimulus in one interval and the reference (the
protocol's catch condition, nothing, unless ``response.reference`` names another) in the
other, in an order drawn from the seed tree (:mod:`psychoclick.experiment.study`). Each
interval is one press, one device trial; the trial's row in trials.csv holds the stimulus
interval's events and features, the reference interval's in ``reference_*`` columns, and
both presses' traces are the trial's, end to end on its ``t_s`` (docs/data-format.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True, kw_only=True, eq=False)
class TwoIntervalResult:
    """The two presses of a 2IFC trial in the order presented (``first``, ``second``: device
    results, :class:`~psychoclick.device.backend.TrialResult` or a feature-only result), and
    which of them held the stimulus."""

    first: Any
    second: Any
    stimulus_interval: int
    #: where the second press starts on the trial's time: after the whole first press (its
    #: samples at the device's rate; :func:`pair` computes it)
    second_start_s: float

    def __post_init__(self) -> None:
        if self.stimulus_interval not in (1, 2):
            raise ValueError(f"'stimulus_interval' must be 1 or 2 (got {self.stimulus_interval})")

    @property
    def intervals(self) -> tuple[Any, Any]:
        return (self.first, self.second)

    @property
    def stimulus(self):
        return self.intervals[self.stimulus_interval - 1]

    @property
    def reference(self):
        return self.intervals[2 - self.stimulus_interval]

    def offset_s(self, interval: int) -> float:
        """The trial time at which interval ``interval`` (1 or 2) starts."""
        return 0.0 if interval == 1 else self.second_start_s


def pair(first, second, stimulus_interval: int, *, first_samples: int | None = None,
         sample_period_s: float | None = None) -> TwoIntervalResult:
    """The two presses of a trial; the second starts after the first's samples (those of
    ``first``'s traces, or ``first_samples`` at ``sample_period_s`` for a feature-only
    result, which has none: the press's length, :func:`psychoclick.device.force.n_samples`)."""
    force = getattr(first, "force_n", None)
    if force is not None:
        start = force.size * first.sample_period_s
    else:
        start = first_samples * sample_period_s
    return TwoIntervalResult(first=first, second=second, stimulus_interval=stimulus_interval,
                             second_start_s=float(start))


def flags_of(result) -> tuple[str, ...]:
    """Every flag of a trial's press(es): a 2IFC trial's two presses together."""
    if isinstance(result, TwoIntervalResult):
        return tuple(dict.fromkeys(result.first.events.flags + result.second.events.flags))
    return tuple(result.events.flags)
