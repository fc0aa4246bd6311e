"""Adaptive designs, trial by trial: the next level depends on the last answers.

A participant's run: the practice trials first, then the interleaved procedures
(:class:`~psychoclick.experiment.adaptive.Interleaved`, one staircase or QUEST per name) on one numeric
trial parameter, each procedure on the design's condition or on its own (a ``condition``
key in its config: interleaved staircases per condition, as PsychoPy's MultiStairHandler),
with a catch trial every ``catch_every`` trials. Trial t
takes its press, sensor seed and answer uniform from seed-tree node (2, i, t), like a fixed
design; the interleaving order from node (1, i). Because the state of every procedure is a
function of its history, a resumed session rebuilds it from the rows of ``trials.csv``.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from psychoclick.adaptive import Interleaved
from psychoclick.adaptive.design import AdaptiveDesign
from psychoclick.device.trial_spec import apply_level
from psychoclick.experiment.design import PlannedTrial
from psychoclick.experiment.study import SEED_BITS, Study, TrialDraw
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
    rng = np.random.default_rng(np.random.SeedSequence(study.seed, spawn_key=(2, i, t)))
    press = study.population.press.press(participant.press, rng)
    return TrialDraw(planned=PlannedTrial(trial_index=t, block=block, condition=condition,
                                          is_practice=practice),
                     spec=spec, press=press, device_seed=int(rng.integers(SEED_BITS)),
                     answer_u=float(rng.random()))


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
    i = study.participant_index(participant.id)
    history = [(r["procedure"], float(r["stimulus_level"]), str(r["response"]) == "yes")
               for r in done if r.get("procedure")]
    inter = rebuild(design, study, i, history)
    t = len(done)
    practice = list(study.design.practice)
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
            if design.catch_every and design.catch_condition and (k + 1) % design.catch_every == 0:
                name = design.catch_condition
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
