"""How the runner cuts a session's trials into simulation batches (issue 15: a batch's
memory must not depend on how long a session is, only on the protocol)."""

from __future__ import annotations

import pytest

from psychoclick.session.runner import batches


def test_batches_cover_every_trial_once_in_order() -> None:
    lengths = [5, 7, 3, 9, 1, 4, 8, 2]
    spans = batches(lengths, max_trials=3, max_samples=12)
    assert [i for s in spans for i in s] == list(range(len(lengths)))


@pytest.mark.parametrize("max_trials, max_samples", [(3, 12), (16, 10), (2, 100), (1, 0)])
def test_no_batch_exceeds_its_limits_but_none_is_empty(max_trials: int, max_samples: int) -> None:
    lengths = [5, 7, 3, 9, 1, 4, 8, 2, 30]
    for span in batches(lengths, max_trials=max_trials, max_samples=max_samples):
        assert 1 <= len(span) <= max_trials
        assert len(span) == 1 or sum(lengths[i] for i in span) <= max_samples


def test_a_trial_longer_than_the_budget_is_a_batch_of_its_own() -> None:
    assert batches([2, 50, 2], max_trials=16, max_samples=10) == [range(0, 1), range(1, 2), range(2, 3)]


def test_short_trials_fill_a_batch_to_its_trial_count() -> None:
    assert batches([1] * 5, max_trials=2, max_samples=100) == [range(0, 2), range(2, 4), range(4, 5)]
    assert batches([], max_trials=2, max_samples=100) == []
