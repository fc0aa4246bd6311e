"""A session run trial by trial: every human session, and the model's on designs whose next
trial depends on what happened (adaptive procedures, invalid presses presented again,
two-interval trials).

Each participant's next trial is :func:`psychoclick.experiment.sequence.next_presentation`
of their recorded rows, so that an undo, a resume and a run straight through present the
same trials. With a person at a terminal (a responder with ``screens``, as
:class:`~psychoclick.session.responders.TerminalResponder` has) the run is the timeline a
lab runs (PsychoPy Builder's routines, jsPsych's timeline), each screen shown by the
terminal (:mod:`psychoclick.session.screens`):

1. the experimenter's screen: the session, where it starts or resumes ("P02, trial 12 of
   33"), the experimenter's key; Enter starts;
2. per participant: the practice's instructions, the practice, the main trials'
   instructions, the main trials with their breaks (every N trials, between blocks), each
   trial "press the plate" (twice for 2IFC) then the question (and a confidence rating);
3. the participant's "thank you", which only the experimenter's key passes, then that
   participant's summary and the next participant's hand-over (Enter, or q to stop there:
   the session is then aborted, resumable where it stopped).

Counters are per participant and survive a resume: trial ``trial_index + 1`` of the
participant's plan ("trial 4/33 of P02"). An undo takes back the last answer of the
current participant recorded in this run, never one before a hand-over or a resume.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Protocol

from psychoclick.experiment.intervals import pair
from psychoclick.experiment.sequence import Presentation, next_presentation
from psychoclick.experiment.study import Study, TrialDraw, answer
from psychoclick.session.responders import as_response
from psychoclick.session.screens import (
    Progress,
    ScreenSettings,
    SessionView,
    main_text,
    practice_text,
    progress_of,
)

#: what a participant resumed mid-way reads before the instructions
RESUMED = "We go on where we stopped.\n\n"


class Screens(Protocol):
    """What a responder shows between the questions (all may raise KeyboardInterrupt: the
    session stops, resumable)."""

    def begin(self, view: SessionView, settings: ScreenSettings) -> None: ...

    def instructions(self, participant: str, text: str) -> None: ...

    def press(self, participant: str, interval: int | None) -> None: ...

    def rest(self, text: str) -> None: ...

    def status(self, progress: Progress) -> None: ...

    def handover(self, done: Progress, next_up: Progress | None) -> None: ...


def run_press(device, interval) -> object:
    """One press on the device: the one place this flow calls it."""
    (result,) = device.run_batch([interval.spec], [interval.press], [interval.device_seed])
    return result


def present(device, draw: TrialDraw, before_press: Callable[[int | None], None] | None = None):
    """The presses of a trial, in order (``before_press(interval)`` first: the screen that
    asks for it): a device result, or a 2IFC trial's :class:`TwoIntervalResult`."""
    if draw.reference is None:
        if before_press:
            before_press(None)
        return run_press(device, draw.stimulus)
    results = []
    for k, interval in enumerate(draw.intervals, start=1):
        if before_press:
            before_press(k)
        results.append(run_press(device, interval))
    return pair(*results, draw.stimulus_interval)


def _rows_by_participant(rows: Sequence[dict], people) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {p.id: [] for p in people}
    for r in rows:
        out.setdefault(r["participant"], []).append(r)
    return out


def _planned(study: Study, nxt: Presentation | None, done: int) -> int | None:
    if nxt is not None:
        return nxt.n_planned
    return None if study.adaptive is not None else done


def run_sequential(run, people, responder, recorded: Sequence[dict], *, settings: ScreenSettings,
                   advance: Callable[[int], None], on_trial: Callable[[int, int], None] | None,
                   resumed: bool) -> None:
    """Every remaining trial of ``people`` (``run``: the runner's recording of trials;
    ``responder`` None: the participant model answers; ``recorded``: the rows already in
    trials.csv, as text)."""
    study = run.study
    screens: Screens | None = getattr(responder, "screens", None) if responder else None
    rows = _rows_by_participant(recorded, people)
    nexts = {p.id: next_presentation(study, p, rows[p.id]) for p in people}
    view = [progress_of(p.id, rows[p.id], _planned(study, nexts[p.id], len(rows[p.id])))
            for p in people]
    if screens is not None:
        pending = [v for v, p in zip(view, people, strict=True) if nexts[p.id] is not None]
        screens.begin(SessionView(session=run.session, protocol=study.name, resumed=resumed,
                                  people=view, next_up=pending[0] if pending else None),
                      settings)
    count = 0
    for k, person in enumerate(people):
        done = rows[person.id]
        nxt = nexts[person.id]
        if nxt is None:
            advance(1)
            continue
        written: list[dict] = []  # this run's rows of this participant: what an undo takes back
        shown_main = False
        if screens is not None:
            first = nxt.draw.planned
            if first.is_practice:
                text = practice_text(settings)
            else:
                text = main_text(settings,
                                 after_practice=any(r["is_practice"] == "True" for r in done))
                shown_main = True
            # a participant resumed mid-way reads where they are
            screens.instructions(person.id, (RESUMED + text) if done else text)
        while nxt is not None:
            draw = nxt.draw
            planned = nxt.n_planned
            if screens is not None:
                screens.status(progress_of(person.id, done, planned))
            if screens is not None and not draw.planned.is_practice:
                if not shown_main:
                    screens.instructions(person.id, main_text(settings, after_practice=True))
                    shown_main = True
                elif _break_due(settings, done, draw):
                    screens.rest(settings.break_text)
            asks = functools.partial(screens.press, person.id) if screens is not None else None
            result = present(run.device, draw, asks)
            extra = {"level": nxt.level, "procedure": nxt.procedure} if study.adaptive else {}
            if responder is None:
                reply, p = answer(person, draw, result)
                extra_answer = {}
            else:
                got = responder(person, draw, result, draw.planned.trial_index, planned or 0)
                if got == "undo":
                    if written:
                        run.writer.drop_last()
                        last = written.pop()
                        done.pop()
                        run._remove_part(person.id, int(last["trial_index"]))
                    nxt = next_presentation(study, person, done)
                    continue
                response = as_response(got)
                reply, p = response.answer, None
                extra_answer = {"response_key": response.key, "rt_s": response.rt_s,
                                "confidence": response.confidence}
            row = run.record(person, draw, result, reply, p, **extra, **extra_answer)
            done.append(row)
            written.append(row)
            count += 1
            if on_trial:
                on_trial(count, 0)
            nxt = next_presentation(study, person, done)
        if screens is not None:
            later = [q for q in people[k + 1:] if nexts[q.id] is not None]
            up = None
            if later:
                q = later[0]
                up = progress_of(q.id, rows[q.id], _planned(study, nexts[q.id], len(rows[q.id])))
            screens.handover(progress_of(person.id, done, _planned(study, None, len(done))), up)
        advance(1)


def _break_due(settings: ScreenSettings, done: Sequence[dict], draw: TrialDraw) -> bool:
    """A break before this main trial: after every ``break_every`` main trials, or at a new
    block (not before the first main trial)."""
    main = [r for r in done if r["is_practice"] != "True"]
    if not main:
        return False
    if settings.break_every and len(main) % settings.break_every == 0:
        return True
    last = main[-1]
    return settings.break_between_blocks and (
        int(last["block"]), last.get("block_name", "")) != (draw.planned.block,
                                                            draw.planned.block_name)
