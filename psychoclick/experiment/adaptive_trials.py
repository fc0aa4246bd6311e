"""Adaptive designs, trial by trial: the next level depends on the last answers.

A participant's run: the practice trials first, then the interleaved procedures
(:class:`~psychoclick.adaptive.Interleaved`, one staircase or QUEST per name) on one numeric
trial parameter, each procedure on the design's condition or on its own (a ``condition``
key in its config: interleaved staircases per condition, as PsychoPy's MultiStairHandler),
with catch trials placed at random (``design.catch``: a rate and a minimum gap, from node
(5, i); :mod:`psychoclick.experiment.catch`) or, as older protocols say, every
``catch_every`` trials. Trial t takes its press, sensor seed and answer uniform from
seed-tree node (2, i, t), like a fixed design (a 2IFC trial its intervals from their
nodes); the interleaving order from node (1, i). Because the state of every procedure is a
function of its history, a resumed session rebuilds it from the rows of ``trials.csv``.

A procedure's trial whose press was invalid (``valid`` False: the press never reached f1,
or the design's rule) does not update the procedure when the design repeats invalid
presses: the same procedure and level come again next, up to ``max_repeats`` times, after
which the answer counts. In a 2IFC study a procedure's "yes" is a correct answer (the
interval of the stimulus named).
"""

from __future__ import annotations

import functools
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from psychoclick.adaptive import Interleaved
from psychoclick.adaptive.design import AdaptiveDesign
from psychoclick.device.trial_spec import apply_level
from psychoclick.experiment.design import PlannedTrial
from psychoclick.experiment.study import Study, TrialDraw, draw_at
from psychoclick.participant.model import Participant


def rebuild(design: AdaptiveDesign, study: Study, participant_index: int,
            history: Sequence[tuple[str, float, bool]]) -> Interleaved:
    """The interleaved procedures after ``history`` ((procedure, level, yes) in order); the
    interleaving order comes from seed-tree node (1, i)."""
    rng = np.random.default_rng(np.random.SeedSequence(study.seed, spawn_key=(1, participant_index)))
    procs = dict(design.procedures)
    if not history:
        return Interleaved(procs, order=design.interleave, rng=rng)
    return Interleaved.from_history(procs, list(history), order=design.interleave, rng=rng)


def draw_trial(study: Study, participant: Participant, i: int, t: int, condition: str, spec,
               block: int, practice: bool) -> TrialDraw:
    # the same node (2, i, t) and draws, in the same order, as a fixed design's trial
    return draw_at(study, participant, i, PlannedTrial(trial_index=t, block=block,
                                                       condition=condition, is_practice=practice),
                   spec)


def _answered_yes(study: Study, row: dict) -> bool:
    """A procedure's response: yes/no as answered, or in a 2IFC study whether it was correct."""
    if study.two_interval:
        return str(row.get("correct")) == "True"
    return str(row["response"]) == "yes"


def procedure_history(study: Study, done: Sequence[dict]) -> list[tuple[str, float, bool]]:
    """(procedure, level, yes) of the recorded rows that update their procedure: every
    procedure trial but an invalid one the design repeats (the first ``max_repeats``
    invalid presses of one scheduled trial in a row)."""
    history: list[tuple[str, float, bool]] = []
    invalid_run: dict[str, int] = {}
    cap = study.design.max_repeats
    for r in done:
        proc = r.get("procedure")
        if not proc:
            continue
        if str(r.get("valid", "True")) == "False" and invalid_run.get(proc, 0) < cap:
            invalid_run[proc] = invalid_run.get(proc, 0) + 1
            continue
        invalid_run[proc] = 0
        history.append((proc, float(r["stimulus_level"]), _answered_yes(study, r)))
    return history


@functools.lru_cache(maxsize=64)
def _catch_places(seed: int, i: int, rate: float, min_gap: int, n_max: int) -> frozenset[int]:
    from psychoclick.experiment.catch import catch_positions

    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(5, i)))
    return frozenset(catch_positions(rate, min_gap, n_max, rng))


def catch_schedule(design: AdaptiveDesign, study: Study, i: int, n_max: int):
    """``is_catch(k)`` for main trial k of participant i: a random place (``design.catch``
    of the study, node (5, i)), every ``catch_every``-th (older protocols), or never."""
    rule = study.design.catch
    if rule is not None:
        places = _catch_places(study.seed, i, rule.rate, rule.min_gap, n_max)
        return rule.condition, places.__contains__
    if design.catch_every and design.catch_condition:
        every = design.catch_every
        return design.catch_condition, lambda k: (k + 1) % every == 0
    return None, lambda k: False


@dataclass(frozen=True, kw_only=True)
class AdaptiveTrial:
    draw: TrialDraw
    procedure: str  # "" for practice and catch trials
    level: float | None


def trials(design: AdaptiveDesign, study: Study, participant: Participant,
           done: Sequence[dict]) -> Iterator[tuple[AdaptiveTrial, Interleaved]]:
    """Yield the participant's next trials; the caller must ``send`` the answer (bool)
    back after each. ``done`` holds the rows already recorded (resume). The generator
    returns the final :class:`Interleaved` state (``StopIteration.value``)."""
    from psychoclick.experiment.schema import MAX_TRIALS_PER_PARTICIPANT

    i = study.participant_index(participant.id)
    inter = rebuild(design, study, i, procedure_history(study, done))
    t = len(done)
    practice = list(study.design.practice)
    catch_condition, is_catch = catch_schedule(design, study, i, 2 * MAX_TRIALS_PER_PARTICIPANT)
    while True:
        if t < len(practice):
            name = practice[t]
            spec = study.conditions[name]
            level = study.stimulus_levels.get(name)
            trial = AdaptiveTrial(draw=draw_trial(study, participant, i, t, name, spec, -1, True),
                                  procedure="", level=level)
            yield trial, inter
        else:
            k = t - len(practice)
            if is_catch(k):
                name = catch_condition
                trial = AdaptiveTrial(draw=draw_trial(study, participant, i, t, name,
                                                 study.conditions[name], 0, False),
                                      procedure="", level=None)
                yield trial, inter
            else:
                nxt = inter.next_trial()
                if nxt is None:
                    return inter
                proc, level = nxt
                cond = design.procedure_conditions[proc]
                spec = apply_level(study.conditions[cond], design.parameter, level)
                trial = AdaptiveTrial(draw=draw_trial(study, participant, i, t, cond, spec, 0, False),
                                      procedure=proc, level=level)
                response = yield trial, inter
                inter = inter.update(proc, level, bool(response))
        t += 1
