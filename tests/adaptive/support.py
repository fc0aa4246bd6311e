"""Helpers shared by the tests of psychoclick.adaptive."""

from __future__ import annotations

from psychoclick.adaptive import Quest, QuestSettings, Staircase, StaircaseSettings

Y, N = True, False


def run(proc, responses):
    """Feed responses at the suggested levels; return the final state."""
    for r in responses:
        proc = proc.update(proc.next_level(), r)
    return proc


def stair(**kw):
    base = dict(start=0.5, step_sizes=(0.1,), step_type="lin", n_up=1, n_down=2, n_reversals=20)
    base.update(kw)
    return Staircase(settings=StaircaseSettings(**base))


def quest(**kw):
    base = dict(start_guess=0.0, start_sd=0.3, gamma=0.02, delta=0.01, n_trials=20)
    base.update(kw)
    return Quest(settings=QuestSettings(**base))


def until_finished(proc, responses):
    for r in responses:
        if proc.finished:
            break
        proc = proc.update(proc.next_level(), r)
    return proc
