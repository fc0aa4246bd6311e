"""A participant's next trial, from the rows recorded so far: the one trial path of a session
answered trial by trial (a person, or the model on a design whose trials depend on what
happened: adaptive procedures, invalid presses presented again).

:func:`next_presentation` is a pure function of the study, the participant and their
recorded rows (trials.csv's text), so that an undo, a resume and an uninterrupted run
present the same trials: nothing is carried from one trial to the next but the record.

* A fixed design's trials are the participant's plan
  (:func:`~psychoclick.experiment.design.participant_plan`), presented in order. A press
  the design deems invalid (``valid`` False: by default, it never reached f1) when the
  design repeats invalid presses (``max_repeats`` > 0) puts its trial back into the queue
  at a random place among the trials left in its block (node (7, i, t); right after it when
  none is left), with ``repeat_of`` naming it, at most ``max_repeats`` times per planned
  trial. Trial t, whatever it presents, draws its press from node (2, i, t).
* An adaptive design's next trial is its procedures' (rebuilt from the recorded answers:
  :mod:`psychoclick.experiment.adaptive_trials`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

from psychoclick.errors import SessionError
from psychoclick.experiment.design import PlannedTrial, participant_plan
from psychoclick.experiment.study import Study, TrialDraw, draw_at
from psychoclick.participant.model import Participant


@dataclass(frozen=True, kw_only=True)
class Presentation:
    """The next trial of a participant: its draws, the adaptive procedure and level that
    chose it ("" and None otherwise), and how many trials the participant has in all as
    far as is known now (the plan and the repeats added so far; None for an adaptive
    design, whose answers decide)."""

    draw: TrialDraw
    procedure: str = ""
    level: float | None = None
    n_planned: int | None = None

    @property
    def trial_index(self) -> int:
        return self.draw.planned.trial_index


def sequential(study: Study) -> bool:
    """Whether the model's trials run one at a time: the design's next trial depends on
    what happened (adaptive procedures, invalid presses repeated), or a trial is two
    presses (a fixed yes/no design runs as one batch)."""
    return (study.adaptive is not None or study.two_interval
            or study.design.max_repeats > 0)


def _invalid(row: Mapping[str, str]) -> bool:
    return str(row.get("valid", "True")) == "False"


def repeat_place(seed: int, participant_index: int, trial_index: int, n_left: int) -> int:
    """Where the repeat of invalid trial ``trial_index`` goes among the ``n_left`` trials
    left in its block: after 1 to ``n_left`` of them, uniformly (node (7, i, t)); 0 (next)
    when none is left."""
    if n_left == 0:
        return 0
    import numpy as np

    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(7, participant_index,
                                                                         trial_index)))
    return 1 + int(rng.integers(n_left))


def _same_block(a: PlannedTrial, b: PlannedTrial) -> bool:
    return (a.block, a.block_name, a.is_practice) == (b.block, b.block_name, b.is_practice)


def fixed_queue(study: Study, i: int, done: Sequence[Mapping[str, str]]
                ) -> list[PlannedTrial]:
    """The trials still to present to the ``i``-th participant after ``done`` (the plan,
    with the repeats of invalid presses put back); refuses rows that do not follow it."""
    design = study.design
    queue = list(participant_plan(design, study.seed, i))
    origin: dict[int, int] = {}  # presentation -> the planned trial it presents
    repeats: dict[int, int] = {}  # planned trial -> its repeats so far
    for t, row in enumerate(done):
        if not queue:
            raise SessionError(f"{study.name}: participant {study.participant_ids[i]} has more "
                               f"recorded trials than the protocol plans ({len(done)})")
        slot = queue.pop(0)
        if row.get("condition") != slot.condition or int(row.get("trial_index", t)) != t:
            raise SessionError(f"{study.name}: participant {study.participant_ids[i]}'s trial "
                               f"{t} is {row.get('condition')!r} in the record, the protocol "
                               f"plans {slot.condition!r}: the record does not follow its plan")
        first = origin.get(slot.repeat_of, slot.trial_index) if slot.repeat_of is not None \
            else slot.trial_index
        origin[t] = first
        if _invalid(row) and repeats.get(first, 0) < design.max_repeats:
            repeats[first] = repeats.get(first, 0) + 1
            n_left = 0
            while n_left < len(queue) and _same_block(queue[n_left], slot):
                n_left += 1
            place = repeat_place(study.seed, i, t, n_left)
            queue.insert(place, replace(slot, repeat_of=t))
    return queue


def next_presentation(study: Study, participant: Participant,
                      done: Sequence[Mapping[str, str]]) -> Presentation | None:
    """The participant's next trial after the recorded rows ``done`` (their rows of
    trials.csv, in order, as text), or None once they have none left (module docstring)."""
    i = study.participant_index(participant.id)
    t = len(done)
    if study.adaptive is not None:
        from psychoclick.experiment.adaptive_trials import trials

        step = next(trials(study.adaptive, study, participant, done), None)
        if step is None:
            return None
        trial = step[0]
        return Presentation(draw=trial.draw, procedure=trial.procedure, level=trial.level)
    queue = fixed_queue(study, i, done)
    if not queue:
        return None
    planned = replace(queue[0], trial_index=t)
    draw = draw_at(study, participant, i, planned, study.conditions[planned.condition])
    return Presentation(draw=draw, n_planned=t + len(queue))


def n_planned(study: Study, participant_id: str) -> int | None:
    """A participant's planned trials (None for an adaptive design): what a counter shows
    before any repeat."""
    if study.adaptive is not None:
        return None
    return study.design.n_trials()


def draw_from_row(study: Study, participant: Participant, row: Mapping[str, str]) -> TrialDraw:
    """The draws of a recorded trial, from its row (text): what it presented (condition,
    level, block, ...) and the seed tree's nodes of its trial_index; for recomputing a
    trial's traces. Refuses a row whose 2IFC interval is not the seed tree's."""
    from psychoclick.device.trial_spec import apply_level

    def number(key: str) -> int | None:
        return int(row[key]) if row.get(key, "") != "" else None

    i = study.participant_index(participant.id)
    planned = PlannedTrial(trial_index=int(row["trial_index"]), block=int(row["block"]),
                           condition=row["condition"], is_practice=row["is_practice"] == "True",
                           block_name=row.get("block_name", ""),
                           counterbalance_row=number("counterbalance_row"),
                           repeat_of=number("repeat_of"))
    spec = study.conditions[row["condition"]]
    if row.get("procedure"):
        spec = apply_level(spec, study.adaptive.parameter, float(row["stimulus_level"]))
    draw = draw_at(study, participant, i, planned, spec)
    if draw.stimulus_interval is not None and number("stimulus_interval") != draw.stimulus_interval:
        raise SessionError(f"{participant.id} trial {planned.trial_index}: its stimulus interval "
                           f"({row.get('stimulus_interval')}) is not the seed's "
                           f"({draw.stimulus_interval})")
    return draw
