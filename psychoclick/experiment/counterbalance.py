"""Counterbalancing across participants: Latin squares balanced for first-order carry-over.

A Latin square of n treatments (blocks, or conditions run as blocks) has n rows, the orders
participants follow: each treatment once in each row and once in each position. A
*Williams* design (Williams 1949) also balances first-order carry-over: every treatment
follows every other one equally often. For an even n one square does it (each ordered pair
adjacent exactly once); for an odd n no single square can, and the design is the square
and its mirror image, 2n rows (each ordered pair adjacent exactly twice, each treatment
twice in each position). That is "where the count allows": :func:`williams_rows` always
returns the balanced design, n or 2n rows.

Which participant follows which row comes from the seed tree (never the wall clock), and
in a way that keeps the balance: the study's participants, in the order of its list, fall
into consecutive groups of R (the number of rows); group c takes the rows in the order of a
permutation drawn from node ``(6, 1, c)``, so every complete group of R participants
covers the design exactly once. The treatments' labelling (which block is treatment 0) is
a permutation drawn from node ``(6, 0)``: a relabelled Williams design is still one.
"""

from __future__ import annotations

from collections.abc import Sequence


def williams_rows(n: int) -> list[list[int]]:
    """The rows of a Williams design of ``n`` treatments 0..n-1: n rows for an even n, 2n
    (the square, then each row reversed) for an odd n. Row r of the square is the first
    row shifted by r (mod n); the first row is 0, 1, n-1, 2, n-2, 3, ... (Williams 1949;
    the construction of Bradley 1958)."""
    if n < 1:
        raise ValueError(f"'n' must be >= 1 (got n={n})")
    first = [0]
    lo, hi = 1, n - 1
    while len(first) < n:
        first.append(lo)
        lo += 1
        if len(first) < n:
            first.append(hi)
            hi -= 1
    square = [[(t + r) % n for t in first] for r in range(n)]
    if n % 2 == 0 or n == 1:
        return square
    return square + [list(reversed(row)) for row in square]


def participant_row(seed: int, participant_index: int, n_rows: int) -> int:
    """The design row of the ``participant_index``-th participant of the study (module
    docstring): group ``c = index // n_rows`` takes the rows in the order of the
    permutation of node (6, 1, c)."""
    import numpy as np

    group, k = divmod(participant_index, n_rows)
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(6, 1, group)))
    return int(rng.permutation(n_rows)[k])


def labelling(seed: int, n: int) -> list[int]:
    """Treatment j of the design is item ``labelling[j]`` of the study's list (node (6, 0))."""
    import numpy as np

    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(6, 0)))
    return [int(j) for j in rng.permutation(n)]


def participant_order(seed: int, participant_index: int, n: int) -> tuple[int, list[int]]:
    """(design row, the order of the n items) of a participant: its row of the Williams
    design, through the study's labelling."""
    rows = williams_rows(n)
    row = participant_row(seed, participant_index, len(rows))
    label = labelling(seed, n)
    return row, [label[t] for t in rows[row]]


def is_latin(rows: Sequence[Sequence[int]], n: int) -> bool:
    """Every row a permutation of 0..n-1, and (in each consecutive square of n rows) every
    treatment once in each position."""
    if any(sorted(r) != list(range(n)) for r in rows) or len(rows) % n:
        return False
    return all(sorted(rows[s + i][p] for i in range(n)) == list(range(n))
               for s in range(0, len(rows), n) for p in range(n))


def carryover_counts(rows: Sequence[Sequence[int]], n: int) -> dict[tuple[int, int], int]:
    """How often treatment b immediately follows treatment a, for every ordered a != b."""
    counts = {(a, b): 0 for a in range(n) for b in range(n) if a != b}
    for r in rows:
        for a, b in zip(r, r[1:], strict=False):
            counts[(a, b)] += 1
    return counts
