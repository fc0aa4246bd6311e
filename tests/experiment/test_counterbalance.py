"""Counterbalancing by Williams designs: Latin squares balanced for first-order carry-over,
rows assigned to participants from the seed tree in balanced groups (issue 25)."""

from __future__ import annotations

import itertools

import pytest

from psychoclick.experiment.counterbalance import (
    carryover_counts,
    is_latin,
    labelling,
    participant_order,
    participant_row,
    williams_rows,
)


@pytest.mark.parametrize("n", range(1, 11))
def test_each_treatment_once_in_each_position_of_each_square(n):
    rows = williams_rows(n)
    assert len(rows) == (n if n % 2 == 0 or n == 1 else 2 * n)
    assert is_latin(rows, n)
    # each square: every treatment once per row and once per position
    for start in range(0, len(rows), n):
        square = rows[start:start + n]
        for position in range(n):
            assert sorted(r[position] for r in square) == list(range(n))


@pytest.mark.parametrize("n", range(2, 11))
def test_every_treatment_follows_every_other_equally_often(n):
    counts = carryover_counts(williams_rows(n), n)
    # an even n: each ordered pair adjacent once in the n rows; an odd n: twice in 2n rows
    assert set(counts.values()) == {1 if n % 2 == 0 else 2}


def test_an_odd_square_alone_cannot_balance_carry_over():
    # why an odd n takes 2n rows: no single 3x3 Latin square has each ordered pair once
    for perm in itertools.permutations(range(3)):
        square = [[(t + r) % 3 for t in perm] for r in range(3)]
        assert set(carryover_counts(square, 3).values()) != {1}
    assert set(carryover_counts(williams_rows(3)[:3], 3).values()) != {1}


def test_the_rows_are_shared_out_in_balanced_groups_from_the_seed():
    n_rows = len(williams_rows(4))
    for seed in (0, 7, 2020):
        first = [participant_row(seed, i, n_rows) for i in range(n_rows)]
        second = [participant_row(seed, i, n_rows) for i in range(n_rows, 2 * n_rows)]
        assert sorted(first) == sorted(second) == list(range(n_rows))
        # the same seed, the same rows; the wall clock plays no part
        assert first == [participant_row(seed, i, n_rows) for i in range(n_rows)]
    assert any([participant_row(s, i, n_rows) for i in range(n_rows)] != list(range(n_rows))
               for s in range(5))


def test_a_participant_order_is_a_relabelled_williams_row():
    for n in (2, 3, 4, 5):
        label = labelling(11, n)
        assert sorted(label) == list(range(n))
        orders = [participant_order(11, i, n)[1] for i in range(len(williams_rows(n)))]
        # relabelled, the design stays a balanced Latin design
        inverse = {item: t for t, item in enumerate(label)}
        design = [[inverse[item] for item in order] for order in orders]
        assert sorted(map(tuple, design)) == sorted(map(tuple, williams_rows(n)))
        assert len(set(carryover_counts(design, n).values())) == 1
