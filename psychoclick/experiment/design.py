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

Blocks (:func:`participant_plan`): the conditions may be grouped into named blocks, run one
after another, each presenting its conditions ``repetitions`` times in the design's
``order`` (and ``max_run``) within the block; the blocks' order is fixed (as listed),
random per participant, or counterbalanced across participants by a Williams design
(:mod:`psychoclick.experiment.counterbalance`; without named blocks, each condition is a
block of its own). Catch trials may be placed at random into each block
(:mod:`psychoclick.experiment.catch`) instead of being a condition shuffled with the others.
A design with neither plans exactly as before, from the same stream.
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
BlockOrder = Literal["fixed", "random", "latin-square"]
BLOCK_ORDERS: tuple[str, ...] = ("fixed", "random", "latin-square")
#: what makes a press invalid (its trial.csv flags): never reached f1, or f2
VALIDITY_FLAGS: tuple[str, ...] = ("no_f1", "no_f2")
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
class CatchRule:
    """Catch trials of ``condition`` placed at random: ``rate`` of the trials, at least
    ``min_gap`` other trials before each (:mod:`psychoclick.experiment.catch`)."""

    condition: str
    rate: float
    min_gap: int = 1

    def __post_init__(self) -> None:
        from psychoclick.experiment.catch import rate_problem

        require(self.min_gap >= 0, f"'min_gap' must be >= 0 (got min_gap={self.min_gap})")
        problem = rate_problem(self.rate, self.min_gap)
        require(problem is None, problem or "")


@dataclass(frozen=True, kw_only=True)
class DesignSettings:
    conditions: tuple[str, ...]
    repetitions: int = 10
    order: Order = "random"
    max_run: int | None = None
    practice: tuple[str, ...] = ()
    #: named blocks (name, its conditions), run one after another; () for none
    blocks: tuple[tuple[str, tuple[str, ...]], ...] = ()
    #: how the blocks follow each other per participant ("latin-square": a Williams design
    #: across participants; without named blocks, each condition is a block)
    block_order: BlockOrder = "random"
    #: catch trials placed at random into each block, or None (the catch condition, if
    #: any, is then a condition like the others)
    catch: CatchRule | None = None
    #: a press with any of these flags is invalid (recorded so, ``valid`` False)
    invalid_if: tuple[str, ...] = ("no_f1",)
    #: an invalid press's trial is presented again later in its block, at most
    #: ``max_repeats`` times (0: never)
    max_repeats: int = 0

    def __post_init__(self) -> None:
        require(len(self.conditions) > 0, "'conditions' must name at least one condition (got none)")
        require(self.repetitions >= 1, f"'repetitions' must be >= 1 (got repetitions={self.repetitions})")
        require(self.order in ORDERS, f"'order' must be one of {ORDERS} (got order={self.order!r})")
        require(self.max_run is None or self.max_run >= 1,
                f"'max_run' must be >= 1 (got max_run={self.max_run})")
        require(max_run_feasible(len(self.conditions), self.repetitions, self.max_run),
                f"'max_run' cannot hold: one condition repeated {self.repetitions} times runs "
                f"{self.repetitions} in a row (got max_run={self.max_run})")
        known = set(self.conditions) | ({self.catch.condition} if self.catch else set())
        unknown = [p for p in self.practice if p not in known]
        require(not unknown, f"'practice' names unknown condition(s) {unknown} "
                             f"(conditions: {list(self.conditions)})")
        require(self.block_order in BLOCK_ORDERS,
                f"'block_order' must be one of {BLOCK_ORDERS} (got {self.block_order!r})")
        for name, conds in self.blocks:
            require(len(conds) > 0, f"block {name!r} must name at least one condition")
            stray = [c for c in conds if c not in self.conditions]
            require(not stray, f"block {name!r} names unknown condition(s) {stray}")
        for name, conds in (self.block_list() if self.blocked else []):
            require(max_run_feasible(len(conds), self.repetitions, self.max_run),
                    f"'max_run' cannot hold in block {name!r}: one condition repeated "
                    f"{self.repetitions} times runs {self.repetitions} in a row "
                    f"(got max_run={self.max_run})")
        bad = [f for f in self.invalid_if if f not in VALIDITY_FLAGS]
        require(not bad, f"'invalid_if' must name flags of {VALIDITY_FLAGS} (got {bad})")
        require(self.max_repeats >= 0, f"'max_repeats' must be >= 0 (got {self.max_repeats})")

    @property
    def blocked(self) -> bool:
        """Whether the trials run in blocks (named, or one per condition when counterbalanced)."""
        return bool(self.blocks) or self.block_order == "latin-square"

    def block_list(self) -> list[tuple[str, tuple[str, ...]]]:
        """The blocks as (name, conditions): the named ones, each condition its own block
        (a counterbalanced design without named blocks), or one unnamed block of all."""
        if self.blocks:
            return [(n, tuple(c)) for n, c in self.blocks]
        if self.block_order == "latin-square":
            return [(c, (c,)) for c in self.conditions]
        return [("", self.conditions)]

    def block_sizes(self) -> list[tuple[int, int]]:
        """(other trials, catch trials) of each block of :meth:`block_list`."""
        from psychoclick.experiment.catch import n_catch

        out = []
        for _, conds in self.block_list():
            n = len(conds) * self.repetitions
            out.append((n, n_catch(n, self.catch.rate) if self.catch else 0))
        return out

    def n_trials(self) -> int:
        """Trials of one participant, practice included (repeats of invalid presses not)."""
        return len(self.practice) + sum(n + k for n, k in self.block_sizes())

    def is_invalid(self, flags) -> bool:
        """Whether a press with these flags is invalid."""
        return any(f in self.invalid_if for f in flags)


@dataclass(frozen=True, kw_only=True)
class PlannedTrial:
    trial_index: int
    block: int
    condition: str
    is_practice: bool
    #: the block's name in a blocked design ("" otherwise)
    block_name: str = ""
    #: the participant's row of the counterbalancing design (None if not counterbalanced)
    counterbalance_row: int | None = None
    #: the trial_index of the invalid presentation this one repeats (None: a first one)
    repeat_of: int | None = None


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


def _rng(seed: int, *key: int) -> np.random.Generator:
    import numpy as np

    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))


def block_sequence(design: DesignSettings, seed: int, participant_index: int
                   ) -> tuple[list[int], int | None]:
    """(the participant's order of :meth:`DesignSettings.block_list`, its counterbalancing
    row or None): as listed, a permutation of node (4, i), or its Williams row."""
    n = len(design.block_list())
    if design.block_order == "fixed" or n == 1:
        return list(range(n)), None
    if design.block_order == "random":
        return [int(b) for b in _rng(seed, 4, participant_index).permutation(n)], None
    from psychoclick.experiment.counterbalance import participant_order

    row, order = participant_order(seed, participant_index, n)
    return order, row


def participant_plan(design: DesignSettings, seed: int, participant_index: int
                     ) -> list[PlannedTrial]:
    """The trial list of the ``participant_index``-th participant of a study of ``seed``:
    the practice, then each block in the participant's order (:func:`block_sequence`), its
    conditions ordered from node (1, i) as :func:`plan` orders a design, catch trials
    placed into it from node (5, i). A design without blocks or catch rule is
    :func:`plan` of node (1, i), unchanged."""
    order_rng = _rng(seed, 1, participant_index)
    if not design.blocked and design.catch is None:
        return plan(design, order_rng)
    from dataclasses import replace

    from psychoclick.experiment.catch import place_in_block

    blocks = design.block_list()
    sequence, row = block_sequence(design, seed, participant_index)
    catch_rng = _rng(seed, 5, participant_index)
    trials = [PlannedTrial(trial_index=i, block=-1, condition=c, is_practice=True,
                           counterbalance_row=row)
              for i, c in enumerate(design.practice)]
    for position, b in enumerate(sequence):
        name, conds = blocks[b]
        within = replace(design, conditions=conds, blocks=(), block_order="fixed", catch=None,
                         practice=())
        main = _main_order(within, order_rng)
        entries = [((position if design.blocked else rep), c) for rep, c in main]
        if design.catch is not None:
            n_other = len(entries)
            k = _n_catch(n_other, design.catch.rate)
            for at in place_in_block(n_other, k, design.catch.min_gap, catch_rng):
                block_of = entries[at - 1][0] if at else entries[0][0]
                entries.insert(at, (block_of, design.catch.condition))
        trials += [PlannedTrial(trial_index=len(trials) + j, block=blk, condition=c,
                                is_practice=False, block_name=name, counterbalance_row=row)
                   for j, (blk, c) in enumerate(entries)]
    return trials


def _n_catch(n_other: int, rate: float) -> int:
    from psychoclick.experiment.catch import n_catch

    return n_catch(n_other, rate)
