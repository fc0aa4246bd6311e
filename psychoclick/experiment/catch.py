"""Catch trials placed at random: a mean rate and a minimum gap, never periodically.

A catch trial every k-th trial (``pc....c....c....``) is learnt within a block: the
participant knows when the blank press comes, and the false-alarm rate it measures is no
longer that of an unexpected blank. Here at least ``min_gap`` other trials come before each
catch trial (and so between two of them), and beyond that their places are random:

* a design of known length (a fixed design's block of n other trials) gets
  k = round(n rate / (1 - rate)) catch trials, so that they are ``rate`` of the block's
  trials, in an arrangement drawn uniformly among all that keep the gap
  (:func:`place_in_block`);
* an adaptive design, whose length the answers decide, draws the gaps one after another:
  ``min_gap`` plus a geometric number of other trials, with the mean that makes catch
  trials ``rate`` of all trials (mean gap (1 - rate) / rate; :func:`catch_positions`).

Both draw from one stream per participant (seed-tree node (5, i): the caller's ``rng``), so
the same seed places them the same, and a resumed session rebuilds them. A rate needs room
for its randomness: ``rate < 1 / (min_gap + 1)`` (at that rate the gaps would all be
``min_gap``, periodic again; :func:`rate_problem`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np


def rate_problem(rate: float, min_gap: int) -> str | None:
    """Why ``rate`` and ``min_gap`` cannot place catch trials at random (None if they can)."""
    if not 0 < rate < 1:
        return f"'rate' must be in (0, 1) (got rate={rate})"
    if rate >= 1 / (min_gap + 1):
        return (f"'rate' must be below 1 / (min_gap + 1) = {1 / (min_gap + 1):.3g}: with at "
                f"least {min_gap} other trial(s) before each catch trial, a rate of {rate:g} "
                f"leaves no room to place them at random (got rate={rate}, min_gap={min_gap})")
    return None


def n_catch(n_other: int, rate: float) -> int:
    """Catch trials among ``n_other`` other trials: ``rate`` of all, rounded half up."""
    import math

    return int(math.floor(n_other * rate / (1 - rate) + 0.5))


def max_catch(n_other: int, min_gap: int) -> int:
    """The most catch trials ``n_other`` other trials can separate by ``min_gap``."""
    return n_other // min_gap if min_gap else n_other + 1


def place_in_block(n_other: int, k: int, min_gap: int, rng: np.random.Generator) -> list[int]:
    """The positions (0-based, in the block of ``n_other + k`` trials) of ``k`` catch trials,
    each after at least ``min_gap`` other trials since the block's start or the last catch
    trial, drawn uniformly among all such arrangements: each catch trial is glued to the
    ``min_gap`` trials before it, and the k units and the ``n_other - k min_gap`` free
    trials are arranged at random (k of their ``n_other - k min_gap + k`` places)."""
    if k == 0:
        return []
    free = n_other - k * min_gap
    if free < 0:
        raise ValueError(f"{k} catch trials need {k * min_gap} other trials before them "
                         f"(got {n_other})")
    units = sorted(int(u) for u in rng.choice(free + k, size=k, replace=False))
    # the j-th unit at slot u_j: before it, u_j - j free trials and j units of min_gap + 1
    return [u + j * min_gap + min_gap for j, u in enumerate(units)]


def catch_positions(rate: float, min_gap: int, n_max: int, rng: np.random.Generator
                    ) -> list[int]:
    """The positions (0-based, among a run's trials) of its catch trials, below ``n_max``:
    gaps of ``min_gap`` + G other trials, G geometric on {0, 1, ...} with mean
    (1 - rate) / rate - min_gap, drawn in order (module docstring)."""
    mean_extra = (1 - rate) / rate - min_gap
    p = 1.0 / (1.0 + mean_extra)
    out: list[int] = []
    position = -1
    while True:
        gap = min_gap + int(rng.geometric(p)) - 1  # numpy's geometric counts from 1
        position += gap + 1
        if position >= n_max:
            return out
        out.append(position)
