"""Catch trials at random, with a mean rate and a minimum gap, never periodic (issue 25)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from psychoclick.experiment.catch import (
    catch_positions,
    max_catch,
    n_catch,
    place_in_block,
    rate_problem,
)


def _gaps(positions: list[int]) -> list[int]:
    """Other trials before each catch trial (since the start or the last catch trial)."""
    edges = [-1, *positions]
    return [b - a - 1 for a, b in zip(edges, edges[1:], strict=False)]


@pytest.mark.parametrize(("rate", "min_gap"), [(0.2, 2), (0.2, 0), (0.1, 3), (0.3, 1)])
def test_an_open_run_has_the_rate_and_the_minimum_gap_and_random_gaps(rate, min_gap):
    rng = np.random.default_rng(1)
    positions = catch_positions(rate, min_gap, 200_000, rng)
    gaps = _gaps(positions)
    assert min(gaps) == min_gap  # the gap is kept, and reached
    # the share of catch trials is the rate (the mean gap (1 - rate) / rate)
    share = len(positions) / (positions[-1] + 1)
    assert share == pytest.approx(rate, rel=0.02)
    assert np.mean(gaps) == pytest.approx((1 - rate) / rate, rel=0.02)
    # not periodic: the gaps vary (a geometric spread above the minimum)
    extra = (1 - rate) / rate - min_gap
    assert np.std(gaps) == pytest.approx(math.sqrt(extra * (1 + extra)), rel=0.05)
    assert len(set(gaps)) > 5


def test_the_same_stream_places_them_the_same():
    a = catch_positions(0.2, 2, 500, np.random.default_rng(9))
    b = catch_positions(0.2, 2, 500, np.random.default_rng(9))
    assert a == b and a != catch_positions(0.2, 2, 500, np.random.default_rng(10))


def test_a_rate_needs_room_for_its_randomness():
    assert rate_problem(0.2, 2) is None
    assert "below 1 / (min_gap + 1)" in rate_problem(0.25, 3)  # every 4th: periodic
    assert rate_problem(1.0, 0) and rate_problem(0.0, 1)


@pytest.mark.parametrize(("n_other", "k", "min_gap"), [(5, 2, 1), (6, 2, 2), (4, 1, 3), (7, 3, 1)])
def test_a_block_arrangement_is_drawn_uniformly_among_those_keeping_the_gap(n_other, k, min_gap):
    valid = set()
    for places in itertools.combinations(range(n_other + k), k):
        if all(g >= min_gap for g in _gaps(list(places))):
            valid.add(places)
    rng = np.random.default_rng(3)
    draws = 400 * len(valid)
    seen: dict[tuple[int, ...], int] = {}
    for _ in range(draws):
        places = tuple(place_in_block(n_other, k, min_gap, rng))
        seen[places] = seen.get(places, 0) + 1
    assert set(seen) == valid  # every valid arrangement, nothing else
    expected = draws / len(valid)
    assert all(abs(c - expected) < 5 * math.sqrt(expected) for c in seen.values())


def test_a_block_gets_its_share_of_catch_trials():
    assert n_catch(30, 0.2) == 8  # 7.5 rounded half up: 8 of 38 (21 %)
    assert n_catch(10, 0.2) == 3  # 2.5 -> 3
    assert n_catch(40, 0.2) == 10  # exactly 20 %
    assert max_catch(10, 2) == 5 and max_catch(10, 0) == 11
    with pytest.raises(ValueError, match="need"):
        place_in_block(3, 2, 2, np.random.default_rng(0))


def test_catch_trials_of_a_planned_block_follow_the_rule(tmp_path):
    from psychoclick.experiment.design import participant_plan
    from psychoclick.experiment.protocol import load_protocol

    f = tmp_path / "p.yaml"
    f.write_text("""name: c
seed: 4
participants: {count: 12}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
  C2: {bending_on: f2}
design: {repetitions: 10, catch: {rate: 0.2, min_gap: 2}}
""")
    study = load_protocol(f).study()
    sequences = []
    for i in range(12):
        plan = participant_plan(study.design, study.seed, i)
        conditions = [t.condition for t in plan]
        assert conditions.count("C0") == 5  # 20 other trials: 5 catch trials, 20 %
        assert conditions.count("C1") == conditions.count("C2") == 10
        places = [k for k, c in enumerate(conditions) if c == "C0"]
        assert min(_gaps(places)) >= 2
        sequences.append(tuple(places))
    assert len(set(sequences)) > 6  # a different place for each participant
