"""Trial orders under max_run (issue 13): feasibility is exact, and the planner finds an
order whenever one exists, the same order as before wherever redrawing found one."""

from __future__ import annotations

import itertools
from collections import Counter

import numpy as np
import pytest

from psychoclick.errors import ParameterError
from psychoclick.experiment.design import (
    MAX_REDRAWS,
    DesignSettings,
    _arrangeable,
    _draw,
    _longest_run,
    max_run_feasible,
    plan,
)


def _brute_force(counts: tuple[int, ...], last: int, run: int, m: int) -> bool:
    items = [i for i, c in enumerate(counts) for _ in range(c)]
    for order in set(itertools.permutations(items)):
        k, prev, ok = run, last, True
        for x in order:
            k = k + 1 if x == prev else 1
            prev = x
            if k > m:
                ok = False
                break
        if ok:
            return True
    return not items


@pytest.mark.parametrize("m", [1, 2, 3])
def test_the_arrangement_condition_is_exact(m):
    for n in (1, 2, 3):
        for counts in itertools.product(range(4), repeat=n):
            if sum(counts) > 7:
                continue
            for last in range(-1, n):
                for run in ([0] if last < 0 else range(1, m + 1)):
                    assert _arrangeable(list(counts), sum(counts), last, run, m) == \
                        _brute_force(counts, last, run, m), (counts, last, run, m)


@pytest.mark.parametrize("n, reps, m", [(1, 5, 4), (1, 5, 5), (2, 9, 1), (3, 1, 1), (1, 1, 1)])
def test_feasibility_matches_every_order_type(n, reps, m):
    feasible = max_run_feasible(n, reps, m)
    if n * reps <= 9:  # small enough to try every arrangement
        assert feasible == _brute_force((reps,) * n, -1, 0, m)
    if not feasible:
        with pytest.raises(ParameterError, match="'max_run' cannot hold"):
            DesignSettings(conditions=tuple(f"C{i}" for i in range(n)), repetitions=reps, max_run=m)


@pytest.mark.parametrize("order", ["random", "fullRandom", "sequential"])
@pytest.mark.parametrize("n, reps, m", [(2, 1000, 1), (3, 300, 1), (2, 500, 2), (50, 20, 1),
                                        (1, 7, 7), (4, 50, 1)])
def test_the_planner_keeps_max_run_whenever_it_can_be_kept(order, n, reps, m):
    d = DesignSettings(conditions=tuple(f"C{i}" for i in range(n)), repetitions=reps,
                       order=order, max_run=m, practice=("C0",))
    trials = plan(d, np.random.default_rng(7))
    main = [t.condition for t in trials if not t.is_practice]
    assert _longest_run(main) <= m
    assert Counter(main) == {c: reps for c in d.conditions}
    assert [t.trial_index for t in trials] == list(range(len(trials)))
    if order == "random":  # every block still holds each condition once
        blocks = {}
        for t in trials:
            if not t.is_practice:
                blocks.setdefault(t.block, []).append(t.condition)
        assert all(sorted(b) == sorted(d.conditions) for b in blocks.values())


def _old_plan(design, rng):
    """The planner before issue 13: redraw up to MAX_REDRAWS times."""
    for _ in range(MAX_REDRAWS):
        main = _draw(design, rng)
        if design.max_run is None or _longest_run([c for _, c in main]) <= design.max_run:
            return main
    raise AssertionError("no order")


@pytest.mark.parametrize("design", [
    DesignSettings(conditions=("C0", "C1", "C2"), repetitions=4, order="fullRandom", max_run=2),
    DesignSettings(conditions=("C0", "C1", "C2"), repetitions=10, order="random", max_run=1),
    DesignSettings(conditions=tuple(f"C{i}" for i in range(7)), repetitions=10,
                   order="fullRandom", max_run=4),
])
def test_where_redrawing_found_an_order_the_order_is_unchanged(design):
    for seed in range(5):
        new = [(t.block, t.condition) for t in plan(design, np.random.default_rng(seed))]
        assert new == _old_plan(design, np.random.default_rng(seed))
