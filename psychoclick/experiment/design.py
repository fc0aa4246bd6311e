"""Trial order: repetitions, randomisation and practice (as PsychoPy's TrialHandler names them).

* ``sequential``: every block presents the conditions in the listed order;
* ``random``: each repetition block is shuffled on its own (every condition once per block);
* ``fullRandom``: all trials are shuffled together.
An optional ``max_run`` bounds how many trials of the same condition may follow each other:
orders that break it are redrawn from the same generator (rejection sampling), and if
:data:`REDRAW_BUDGET_TRIALS` drawn trials have not given one, an order is built trial by
trial (:func:`_built_order`), each next trial drawn among the conditions that leave the
rest arrangeable. A ``max_run`` that no order can keep (:func:`max_run_feasible`) is an
error of the design itself, so a design that can be made always plans.
Practice trials come first, in the listed order, with block -1; they are recorded but not
analysed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # numpy loads where it is used: `psychoclick validate` needs none
    import numpy as np

from dataclasses import dataclass
from typing import Literal

from psychoclick.errors import require

Order = Literal["random", "fullRandom", "sequential"]
ORDERS: tuple[str, ...] = ("random", "fullRandom", "sequential")
MAX_REDRAWS = 10_000
#: redrawing stops once this many trials have been drawn in all (10 draws of 10,000 trials)
REDRAW_BUDGET_TRIALS = 100_000


def max_run_feasible(n_conditions: int, repetitions: int, max_run: int | None) -> bool:
    """Whether some order of ``repetitions`` blocks of ``n_conditions`` distinct conditions
    has no run longer than ``max_run``, for every order type: with two or more conditions
    always (sequential orders have runs of 1; a shuffled block can start with another
    condition than the last block ended with; all trials shuffled, each condition's r trials
    fit between the other conditions' (n - 1) r, since r <= max_run ((n - 1) r + 1)); with
    one condition only if ``max_run >= repetitions``."""
    return max_run is None or n_conditions >= 2 or max_run >= repetitions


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
        require(max_run_feasible(len(self.conditions), self.repetitions, self.max_run),
                f"'max_run' cannot hold: one condition repeated {self.repetitions} times runs "
                f"{self.repetitions} in a row (got max_run={self.max_run})")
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


def _arrangeable(counts: list[int], total: int, last: int, run: int, max_run: int) -> bool:
    """Whether ``counts`` trials per condition (``total`` in all) can follow a run of
    ``run`` trials of condition ``last`` with no run longer than ``max_run``: condition i's
    trials fit in the gaps between the others' (max_run each), and ``last``'s first gap
    holds only ``max_run - run`` more. The condition is exact (tests/experiment check it
    against every arrangement of small cases), so the builder below never gets stuck."""
    for i, c in enumerate(counts):
        if i == last:
            if c > (max_run - run) + max_run * (total - c):
                return False
        elif c > max_run * (total - c + 1):
            return False
    return True


def _weighted_pick(rng: np.random.Generator, choices: list[int], weights: list[int]) -> int:
    # weighted by the trials left, as drawing without replacement would
    pick = int(rng.integers(sum(weights)))
    for choice, w in zip(choices, weights, strict=True):
        if pick < w:
            return choice
        pick -= w
    raise AssertionError("unreachable: pick < sum(weights)")


def _built_order(design: DesignSettings, rng: np.random.Generator) -> list[tuple[int, str]]:
    """An order that keeps ``max_run``, built trial by trial (the fallback when redrawing
    whole orders fails, e.g. 1,000 repetitions of two conditions with ``max_run: 1``)."""
    conds, m, r = list(design.conditions), design.max_run, design.repetitions
    n = len(conds)
    if design.order == "random":
        # one shuffled block after another; a block that would start with the condition
        # the last one ended with swaps its first entry with a random other one (uniform
        # over the allowed permutations). Runs are at most 2, so only max_run 1 needs it.
        out: list[tuple[int, str]] = []
        for b in range(r):
            perm = [int(j) for j in rng.permutation(n)]
            if m == 1 and out and conds[perm[0]] == out[-1][1] and n > 1:
                j = int(rng.integers(1, n))
                perm[0], perm[j] = perm[j], perm[0]
            out += [(b, conds[j]) for j in perm]
        return out
    counts, total = [r] * n, n * r
    last, run = -1, 0
    out = []
    while total:
        # _arrangeable after placing i, in O(1) per candidate: the others' constraint
        # only binds for the largest count among them
        top = sorted(range(n), key=counts.__getitem__)[-2:]
        choices = []
        for i in range(n):
            if counts[i] == 0 or (i == last and run >= m):
                continue
            other = counts[top[-1]] if top[-1] != i else (counts[top[0]] if n > 1 else 0)
            rest, k = total - 1, (run + 1 if i == last else 1)
            if (counts[i] - 1 <= (m - k) + m * (rest - counts[i] + 1)
                    and other <= m * (rest - other + 1)):
                choices.append(i)
        i = _weighted_pick(rng, choices, [counts[c] for c in choices])
        run = run + 1 if i == last else 1
        last = i
        counts[i] -= 1
        total -= 1
        out.append((r - 1 - counts[i], conds[i]))
    return out


def _main_order(design: DesignSettings, rng: np.random.Generator) -> list[tuple[int, str]]:
    main = _draw(design, rng)
    if design.max_run is None:
        return main
    draws = min(MAX_REDRAWS, max(1, REDRAW_BUDGET_TRIALS // max(len(main), 1)))
    for _ in range(draws - 1):
        if _longest_run([c for _, c in main]) <= design.max_run:
            return main
        main = _draw(design, rng)
    if _longest_run([c for _, c in main]) <= design.max_run:
        return main
    return _built_order(design, rng)


def plan(design: DesignSettings, rng: np.random.Generator) -> list[PlannedTrial]:
    """The trial list of one participant. ``rng`` is that participant's order stream."""
    main = _main_order(design, rng)
    trials = [PlannedTrial(trial_index=i, block=-1, condition=c, is_practice=True)
              for i, c in enumerate(design.practice)]
    k = len(trials)
    trials += [PlannedTrial(trial_index=k + i, block=b, condition=c, is_practice=False)
               for i, (b, c) in enumerate(main)]
    return trials
