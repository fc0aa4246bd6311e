"""Tests of psychoclick.adaptive.interleave: passes, seeds and replay."""

from __future__ import annotations

import numpy as np
import pytest
from adaptive.support import quest, stair

from psychoclick.adaptive import Interleaved, ProcedureFinishedError
from psychoclick.errors import ParameterError


def three_stairs():
    return {
        "C0": stair(start=0.5, n_down=1, n_reversals=2),
        "C1": stair(start=0.3, n_down=1, n_reversals=3),
        "C2": stair(start=0.4, n_down=1, n_reversals=4),
    }


def run_interleaved(inter, threshold=0.35, limit=500):
    for _ in range(limit):
        nxt = inter.next_trial()
        if nxt is None:
            return inter
        name, level = nxt
        inter = inter.update(name, level, level > threshold)
    raise AssertionError("did not finish")


def test_sequential_interleaving_is_round_robin_skipping_finished():
    done = run_interleaved(Interleaved(three_stairs(), order="sequential"))
    names = [n for n, _, _ in done.history]
    assert names[:6] == ["C0", "C1", "C2", "C0", "C1", "C2"]
    assert done.finished and all(p.finished for p in done.procedures.values())
    # C0 needs 2 reversals, so after its last trial it never appears again
    last_c0 = max(i for i, n in enumerate(names) if n == "C0")
    assert set(names[last_c0 + 1 :]) <= {"C1", "C2"}
    assert done.next_trial() is None
    with pytest.raises(ProcedureFinishedError):
        done.update("C0", 0.5, True)


def test_random_interleaving_is_deterministic_for_a_seed_and_passes_are_permutations():
    a = run_interleaved(Interleaved(three_stairs(), rng=np.random.default_rng(11)))
    b = run_interleaved(Interleaved(three_stairs(), rng=np.random.default_rng(11)))
    c = run_interleaved(Interleaved(three_stairs(), rng=np.random.default_rng(12)))
    assert a == b and a.history == b.history
    assert [n for n, _, _ in a.history] != [n for n, _, _ in c.history]
    # every pass presents each unfinished procedure exactly once
    inter = Interleaved(three_stairs(), rng=np.random.default_rng(11))
    while not inter.finished:
        running = {n for n, p in inter.procedures.items() if not p.finished}
        pass_ = inter.pending
        assert sorted(pass_) == sorted(running)
        for _ in pass_:
            name, level = inter.next_trial()
            inter = inter.update(name, level, level > 0.35)


def test_interleaving_does_not_advance_the_callers_generator():
    rng = np.random.default_rng(5)
    before = rng.bit_generator.state
    run_interleaved(Interleaved(three_stairs(), rng=rng))
    assert rng.bit_generator.state == before


@pytest.mark.parametrize("order", ["sequential", "random"])
def test_interleaved_from_history_rebuilds_the_same_state(order):
    live = Interleaved(three_stairs(), order=order, rng=np.random.default_rng(3))
    for _ in range(9):
        name, level = live.next_trial()
        live = live.update(name, level, level > 0.35)
    rebuilt = Interleaved.from_history(
        three_stairs(), list(live.history), order=order, rng=np.random.default_rng(3)
    )
    assert rebuilt == live
    assert rebuilt.next_trial() == live.next_trial()
    assert rebuilt.pending == live.pending
    # continuing both gives identical runs
    assert run_interleaved(rebuilt) == run_interleaved(live)


def test_interleaved_rejects_off_schedule_trials_and_a_missing_generator():
    inter = Interleaved(three_stairs(), order="sequential")
    with pytest.raises(ParameterError, match=r"scheduled procedure 'C0' \(got name='C1'\)"):
        inter.update("C1", 0.3, True)
    with pytest.raises(ParameterError, match="'rng' must be a numpy.random.Generator"):
        Interleaved(three_stairs(), order="random")
    with pytest.raises(AttributeError, match="immutable"):
        inter._history = ()


def test_interleaved_mixes_staircases_and_quest():
    procs = {"stair": stair(n_down=1, n_reversals=3), "quest": quest(n_trials=6)}
    done = run_interleaved(Interleaved(procs, rng=np.random.default_rng(0)))
    assert done["quest"].finished and len(done["quest"].history) == 6
    assert set(done.estimates()) == {"stair", "quest"}
