"""Trial order: repetitions, randomisation and practice (as PsychoPy's TrialHandler names them).

* ``sequential``: every block presents the conditions in the listed order;
* ``random``: each repetition block is shuffled on its own (every condition once per block);
* ``fullRandom``: all trials are shuffled together.
An optional ``max_run`` bounds how many trials of the same condition may follow each other:
orders that break it are redrawn from the same generator (rejection sampling, bounded).
Practice trials come first, in the listed order, with block -1; they are recorded but not
analysed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # numpy loads where it is used: `psychoclick validate` needs none
    import numpy as np

from dataclasses import dataclass
from typing import Literal

from psychoclick.errors import ParameterError, require

Order = Literal["random", "fullRandom", "sequential"]
ORDERS: tuple[str, ...] = ("random", "fullRandom", "sequential")
MAX_REDRAWS = 10_000


@dataclass(frozen=True, kw_only=True)
class DesignSettings:
    conditions: tuple[str, ...]
    repetitions: int = 10
    order: Order = "random"
    max_run: int | None = None
    practice: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        require(len(self.conditions) > 0, "'conditions' must name at least one condition (got none)")
        require(self.repetitions >= 1, f"'repetitions' must be >= 1 (got repetitions={self.repetitions})")
        require(self.order in ORDERS, f"'order' must be one of {ORDERS} (got order={self.order!r})")
        require(self.max_run is None or self.max_run >= 1,
                f"'max_run' must be >= 1 (got max_run={self.max_run})")
        unknown = [p for p in self.practice if p not in self.conditions]
        require(not unknown, f"'practice' names unknown condition(s) {unknown} "
                             f"(conditions: {list(self.conditions)})")


@dataclass(frozen=True, kw_only=True)
class PlannedTrial:
    trial_index: int
    block: int
    condition: str
    is_practice: bool


def _longest_run(seq: list[str]) -> int:
    best = run = 1
    for a, b in zip(seq, seq[1:], strict=False):
        run = run + 1 if a == b else 1
        best = max(best, run)
    return best if seq else 0


def _draw(design: DesignSettings, rng: np.random.Generator) -> list[tuple[int, str]]:
    conds = list(design.conditions)
    if design.order == "sequential":
        return [(b, c) for b in range(design.repetitions) for c in conds]
    if design.order == "random":
        return [(b, conds[j]) for b in range(design.repetitions) for j in rng.permutation(len(conds))]
    trials = [(b, c) for b in range(design.repetitions) for c in conds]
    return [trials[j] for j in rng.permutation(len(trials))]


def plan(design: DesignSettings, rng: np.random.Generator) -> list[PlannedTrial]:
    """The trial list of one participant. ``rng`` is that participant's order stream."""
    for _ in range(MAX_REDRAWS):
        main = _draw(design, rng)
        if design.max_run is None or _longest_run([c for _, c in main]) <= design.max_run:
            break
        if design.order == "sequential":
            raise ParameterError(f"'max_run' = {design.max_run} cannot hold with a sequential order "
                                 f"of {list(design.conditions)}")
    else:
        raise ParameterError(f"no order with 'max_run' <= {design.max_run} found in {MAX_REDRAWS} draws "
                             f"(conditions {list(design.conditions)}, order {design.order!r})")
    trials = [PlannedTrial(trial_index=i, block=-1, condition=c, is_practice=True)
              for i, c in enumerate(design.practice)]
    k = len(trials)
    trials += [PlannedTrial(trial_index=k + i, block=b, condition=c, is_practice=False)
               for i, (b, c) in enumerate(main)]
    return trials
