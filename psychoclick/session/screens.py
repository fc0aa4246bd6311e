"""What the two people in the room read: the participant's screens and the experimenter's.

The participant sees only what a participant should: the instructions, "press the plate",
the question, a break, "thank you". The experimenter sees where the session is (the
participant, their trial counter "trial 4/33 of P02", invalid presses), each participant's
summary and the hand-over: on a second terminal (``psychoclick monitor``) or, on this one,
behind the experimenter's key. Pure text: :mod:`psychoclick.session.flow` decides when, the
terminal (:class:`psychoclick.session.responders.TerminalResponder`) shows them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

#: the key only the experimenter presses (Ctrl-E): it passes the hand-over screen and, at a
#: question, shows the experimenter's view
EXPERIMENTER_KEY = "\x05"
EXPERIMENTER_KEY_NAME = "Ctrl-E"


@dataclass(frozen=True, kw_only=True)
class ScreenSettings:
    """The protocol's texts (None: the defaults below) and breaks."""

    task: str = "yes_no"
    confidence: tuple[int, int] | None = None
    practice_text: str | None = None
    main_text: str | None = None
    end_text: str | None = None
    break_every: int | None = None
    break_between_blocks: bool = False
    break_text: str = "Take a short break. Press a key when you are ready to go on."


def screen_settings(resolved) -> ScreenSettings:
    """The screens of a resolved protocol."""
    m = resolved.model
    ins, br = m.instructions, m.breaks
    study = resolved.study()
    return ScreenSettings(
        task=m.response.task, confidence=study.confidence,
        practice_text=ins.practice if ins else None, main_text=ins.main if ins else None,
        end_text=ins.end if ins else None,
        break_every=br.every if br else None,
        break_between_blocks=bool(br and br.between_blocks),
        **({"break_text": br.text} if br else {}))


def _how(settings: ScreenSettings) -> str:
    if settings.task == "2ifc":
        text = ("Each trial has two presses. Press the plate with your fingertip and release "
                "it; when asked, press it again. Then answer which press held the click: 1 for "
                "the first, 2 for the second. If you are not sure, guess.")
    else:
        text = ("Each trial: press the plate with your fingertip and release it. Then answer "
                "whether you felt a click: y for yes, n for no.")
    if settings.confidence:
        lo, hi = settings.confidence
        text += f" Then say how sure you are, from {lo} (guessing) to {hi} (sure)."
    return text


def practice_text(settings: ScreenSettings) -> str:
    return settings.practice_text or _how(settings) + " First, a few practice trials."


def main_text(settings: ScreenSettings, *, after_practice: bool) -> str:
    if settings.main_text:
        return settings.main_text
    if after_practice:
        return "The practice is over. Now the experiment: answer as before."
    return _how(settings)


def end_text(settings: ScreenSettings) -> str:
    return settings.end_text or "Thank you! You have finished. Please tell the experimenter."


def question(task: str) -> str:
    if task == "2ifc":
        return "which press held the click? [1] first [2] second [u]ndo [p]ause [q]uit: "
    return "felt a click? [y]es [n]o [u]ndo [p]ause [q]uit: "


def confidence_question(scale: tuple[int, int]) -> str:
    lo, hi = scale
    return f"how sure? [{lo}] guessing .. [{hi}] sure [u]ndo: "


def press_line(interval: int | None) -> str:
    return "press the plate" if interval is None else f"press {interval} of 2 - press the plate"


@dataclass(frozen=True, kw_only=True)
class Progress:
    """A participant's progress, from their recorded rows: the experimenter's view."""

    participant: str
    done: int
    planned: int | None
    invalid: int = 0
    practice: int = 0
    #: condition -> (successes, analysed trials) of the valid main trials
    success: Mapping[str, tuple[int, int]] = field(default_factory=dict)
    mean_rt_s: float | None = None

    @property
    def complete(self) -> bool:
        return self.planned is not None and self.done >= self.planned

    def counter(self, *, next_trial: bool = False) -> str:
        """'trial 4/33 of P02' (the last recorded, or with ``next_trial`` the next one)."""
        k = self.done + (1 if next_trial else 0)
        total = f"/{self.planned}" if self.planned is not None else ""
        return f"trial {k}{total} of {self.participant}"


def progress_of(participant: str, rows: Sequence[Mapping[str, str]], planned: int | None
                ) -> Progress:
    """A participant's :class:`Progress` from their rows of trials.csv (text); ``planned``
    counts the repeats of invalid presses added so far."""
    success: dict[str, list[int]] = {}
    rts = []
    for r in rows:
        if r.get("rt_s"):
            rts.append(float(r["rt_s"]))
        if r.get("is_practice") == "True" or r.get("valid") == "False":
            continue
        s = success.setdefault(r.get("condition", ""), [0, 0])
        s[0] += r.get("correct") == "True"
        s[1] += 1
    return Progress(participant=participant, done=len(rows), planned=planned,
                    invalid=sum(r.get("valid") == "False" for r in rows),
                    practice=sum(r.get("is_practice") == "True" for r in rows),
                    success={c: (a, n) for c, (a, n) in success.items()},
                    mean_rt_s=sum(rts) / len(rts) if rts else None)


def success_line(p: Progress) -> str:
    if not p.success:
        return "no analysed trial yet"
    return "  ".join(f"{c} {100 * a / n:.0f}% ({a}/{n})" for c, (a, n) in sorted(p.success.items()))


def status_text(p: Progress) -> str:
    """One participant's status, the experimenter's view at a question."""
    rt = f", mean response time {p.mean_rt_s:.2f} s" if p.mean_rt_s is not None else ""
    return (f"{p.counter(next_trial=True)} - {p.done} recorded ({p.practice} practice), "
            f"{p.invalid} invalid press(es){rt}\nsuccess: {success_line(p)}")


def summary_text(p: Progress) -> str:
    """A participant's summary after the hand-over."""
    rt = f"; mean response time {p.mean_rt_s:.2f} s" if p.mean_rt_s is not None else ""
    return (f"{p.participant}: {p.done} trials recorded ({p.practice} practice), "
            f"{p.invalid} invalid press(es){rt}\nsuccess (valid main trials): {success_line(p)}")


@dataclass(frozen=True, kw_only=True)
class SessionView:
    """Where a session starts or resumes: the experimenter's first screen."""

    session: str
    protocol: str
    resumed: bool
    people: Sequence[Progress]
    #: the participant whose trial comes next (None: every one is done)
    next_up: Progress | None


def start_text(view: SessionView) -> str:
    n = len(view.people)
    recorded = sum(p.done for p in view.people)
    lines = [f"psychoclick - session {view.session} (protocol {view.protocol}, "
             f"{n} participant(s), answered at this terminal)"]
    if view.resumed:
        done = [p.participant for p in view.people if p.complete]
        lines.append(f"resuming: {recorded} trial(s) recorded"
                     + (f"; done: {', '.join(done)}" if done else ""))
    if view.next_up is not None:
        where = view.next_up
        total = f" of {where.planned}" if where.planned is not None else ""
        lines.append(f"{'resumes at' if view.resumed else 'starts with'} "
                     f"{where.participant}, trial {where.done + 1}{total}")
    lines.append(f"(the experimenter's key is {EXPERIMENTER_KEY_NAME}: it passes the "
                 f"hand-over and shows this view at any question)")
    return "\n".join(lines)


def handover_prompt(next_up: Progress | None) -> str:
    if next_up is None:
        return "every participant is done - [Enter] finish the session "
    return (f"next: {next_up.participant} ({next_up.counter(next_trial=True)}) - "
            f"[Enter] start {next_up.participant}  [q] stop here (resumable) ")
