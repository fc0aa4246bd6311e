"""Responders other than the participant model: who answers a session's presses.

A responder is the runner's ``Responder`` callable (:mod:`psychoclick.session.runner`):
``responder(person, draw, result, i, n)`` (``i`` the trial's index in the participant's
run, ``n`` their planned trials, 0 if unknown) returns a :class:`Response` (or a bare True /
False, or 1 / 2 for a 2IFC trial, which records no key and no response time), or
``"undo"`` (ask the previous trial again), and raises KeyboardInterrupt to stop the session
resumably. A responder may have ``screens`` (:class:`psychoclick.session.flow.Screens`): the
instructions, breaks, hand-overs and the experimenter's views between the questions. The
runner imports no responder (the command line passes one in), only :class:`Response` and
:func:`as_response`.

A person's answer is recorded in trials.csv as ``response``, ``response_key`` (the key as
typed), ``rt_s`` and ``confidence`` (docs/data-format.md). The runner shows no live
progress bar while a responder is set: a bar redrawn on the terminal overwrites the prompt
(issue 18).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TextIO

from psychoclick.session.screens import (
    EXPERIMENTER_KEY,
    Progress,
    ScreenSettings,
    SessionView,
    confidence_question,
    end_text,
    handover_prompt,
    press_line,
    question,
    start_text,
    status_text,
    summary_text,
)


@dataclass(frozen=True, kw_only=True)
class Response:
    """One answer: ``answer`` True if a click was felt (a 2IFC trial: the interval named, 1
    or 2); ``key`` as typed ("" if none); ``rt_s`` seconds from the end of the press to the
    key (None if not measured); ``confidence`` the rating given after it (None if none)."""

    answer: bool | int
    key: str = ""
    rt_s: float | None = None
    confidence: int | None = None

    def __post_init__(self):
        if self.rt_s is not None and not self.rt_s >= 0:  # also refuses NaN
            raise ValueError(f"'rt_s' must be >= 0 (got rt_s={self.rt_s})")
        if not isinstance(self.answer, bool) and self.answer not in (1, 2):
            raise ValueError(f"'answer' must be True, False, 1 or 2 (got answer={self.answer!r})")


def as_response(reply) -> Response:
    """What a responder returned (a Response, a bare bool, or 1 / 2), as a Response."""
    if isinstance(reply, Response):
        return reply
    if isinstance(reply, bool) or (isinstance(reply, int) and reply in (1, 2)):
        return Response(answer=reply)
    raise TypeError(f"a responder returns a Response, True, False, 1, 2 or 'undo' (got "
                    f"{reply!r})")


#: what each key means (either case); with answers piped in, the words work too
KEYS = {"y": "yes", "n": "no", "u": "undo", "p": "pause", "q": "quit"}
WORDS = {**KEYS, **{w: w for w in KEYS.values()}}
#: keys that are not an attempt to answer, ignored silently: Enter, a space (someone used to
#: typing y + Enter would otherwise get an error after every answer), an empty piped line
IGNORED = {"", "\r", "\n", " ", "\t"}
EOF_KEY = "\x04"  # Ctrl-D in cbreak mode: end of input, like a closed pipe
ENTER = {"\r", "\n", ""}
#: clears the terminal and its scrollback (a participant does not scroll back to the
#: previous one's answers)
CLEAR = "\x1b[H\x1b[2J\x1b[3J"


class TerminalResponder:
    """A person answers each simulated press in the terminal, and sees the session's screens
    (:mod:`psychoclick.session.screens`).

    y / n: the answer (a 2IFC trial: 1 / 2); u: undo the last answer (that trial is asked
    again); p: pause until a key (Enter when answers are piped in); q: quit (the session is
    aborted and can be resumed with --resume); Ctrl-E (the experimenter's key): the
    experimenter's view of where the session is, then back to the question or stop. Ctrl-C
    stops the same way as q. With a confidence scale, the rating follows the answer (u there
    asks the answer again).

    On a terminal each answer is one key, no Enter needed (cbreak mode while a trial is
    asked, the terminal's settings restored after): the response time ends at the key, and
    keys typed before the trial is asked (during the press) are discarded, so they cannot
    answer a trial they did not see; of several keys arriving at once (a paste, y + Enter)
    the first is the answer. The screens are cleared between participants; the instructions
    and breaks wait for a key, the hand-over for the experimenter's key. When stdin is not a
    terminal, one line is one answer, the screens are printed without waiting, and each press
    says its counter (there is no participant to read it). ``rt_s`` runs from the call (the
    press has ended) to the answer, on ``clock`` (monotonic), less the time spent paused."""

    PROMPT = question("yes_no")

    def __init__(self, stdin: TextIO | None = None, stdout: TextIO | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.stdin = sys.stdin if stdin is None else stdin
        self.stdout = sys.stdout if stdout is None else stdout
        self.clock = clock
        self.settings = ScreenSettings()
        self._progress: Progress | None = None
        self._in_keys = False

    @property
    def screens(self) -> TerminalResponder:
        return self

    # ------------------------------------------------------------------ the terminal

    def _is_tty(self) -> bool:
        try:
            return self.stdin.isatty()
        except (AttributeError, ValueError):
            return False

    @contextmanager
    def _keys(self) -> Iterator[None]:
        """A terminal in cbreak mode, typeahead discarded; nothing for another stdin.
        cbreak, not raw: Ctrl-C still raises KeyboardInterrupt, and the settings are
        restored however the question ends."""
        if not self._is_tty() or self._in_keys:
            yield  # nested: the outer block's mode and flush stand
            return
        import termios
        import tty

        fd = self.stdin.fileno()
        old = termios.tcgetattr(fd)
        try:
            tty.setcbreak(fd)
            termios.tcflush(fd, termios.TCIFLUSH)
            self._in_keys = True
            yield
        finally:
            self._in_keys = False
            termios.tcsetattr(fd, termios.TCSADRAIN, old)

    def _key(self) -> str:
        """One key as typed (a terminal), or one stripped line (anything else)."""
        if self._is_tty():
            # os.read, not the buffered stdin, so that nothing typed is held for the next
            # trial; an escape sequence (an arrow key) arrives whole and is one key
            typed = os.read(self.stdin.fileno(), 32).decode("utf-8", errors="replace")
            if typed in ("", EOF_KEY):
                raise KeyboardInterrupt
            return typed if typed.startswith("\x1b") else typed[0]
        line = self.stdin.readline()
        if line == "":  # end of input: stop, resumable
            raise KeyboardInterrupt
        return line.strip()

    def _write(self, text: str) -> None:
        self.stdout.write(text)
        self.stdout.flush()

    def _clear(self) -> None:
        if self._is_tty():
            self._write(CLEAR)
        else:
            self._write("\n")

    def _ask(self, prompt: str, *, any_key: bool = False) -> str:
        """Show ``prompt`` and return the next key (that is not ignored, unless ``any_key``),
        echoed after it (a terminal in cbreak mode does not echo; a pipe never does)."""
        self._write(prompt)
        while True:
            key = self._key()
            if any_key or key not in IGNORED:
                self._write(f"{'' if key in IGNORED or key == EXPERIMENTER_KEY else shown(key)}\n")
                return key

    def _wait(self, prompt: str, accept: Callable[[str], bool] | None = None, *,
              refused: str = "") -> str:
        """On a terminal: ``prompt``, then the first key ``accept`` takes (any key if None);
        another key is ignored, said once as ``refused`` if given. With answers piped in:
        the prompt alone, no wait (a pipe holds answers only)."""
        if not self._is_tty():
            self._write(prompt + "\n")
            return ""
        said = False
        # cbreak and the typeahead flushed before the prompt is shown, never after: a key
        # pressed as soon as the screen shows must not be discarded with the typeahead
        with self._keys():
            self._write(prompt)
            while True:
                key = self._key()
                if accept is None or accept(key):
                    self._write("\n")
                    return key
                if refused and not said:
                    self._write(f"\n{refused}\n")
                    said = True

    # ------------------------------------------------------------------ the screens

    def begin(self, view: SessionView, settings: ScreenSettings) -> None:
        """The experimenter's first screen: the session and where it starts or resumes."""
        self.settings = settings
        with self._keys():
            self._clear()
            self._write("\n".join(_wrapped(line) for line in start_text(view).splitlines())
                        + "\n\n")
            key = self._wait("[Enter] begin  [q] quit (resumable) ",
                             lambda k: k in ENTER or k.lower() == "q")
        if key.lower() == "q":
            raise KeyboardInterrupt

    def instructions(self, participant: str, text: str) -> None:
        with self._keys():
            self._clear()
            self._write(_wrapped(text) + "\n\n")
            self._wait("press a key to start ")
        if self._is_tty():
            self._clear()  # the trials on a screen of their own

    def press(self, participant: str, interval: int | None) -> None:
        where = ""
        if not self._is_tty() and self._progress is not None:
            where = f"{self._progress.counter(next_trial=True)} - "
        self._write(f"{where}{press_line(interval)}\n")

    def rest(self, text: str) -> None:
        with self._keys():
            self._write("\n" + _wrapped(text) + "\n")
            self._wait("break - press a key to continue ")

    def status(self, progress: Progress) -> None:
        self._progress = progress

    def handover(self, done: Progress, next_up: Progress | None) -> None:
        """The participant's "thank you", which only the experimenter's key passes; then
        (the experimenter's view) their summary and who comes next: Enter goes on, q stops."""
        with self._keys():
            self._clear()
            self._write(_wrapped(end_text(self.settings)) + "\n")
            self._wait("", lambda k: k == EXPERIMENTER_KEY,
                       refused="(the experimenter will take it from here)")
            self._clear()
            self._write("\n".join(_wrapped(line) for line in
                                  f"[experimenter] {summary_text(done)}".splitlines()) + "\n\n")
            key = self._wait(handover_prompt(next_up),
                             lambda k: k in ENTER or (next_up is not None and k.lower() == "q"))
        if key.lower() == "q":
            raise KeyboardInterrupt

    def _experimenter(self) -> None:
        """The experimenter's view at a question: where the session is; Enter back, q stops."""
        status = status_text(self._progress) if self._progress is not None else ""
        self._write(f"\n[experimenter] {status}\n")
        while True:
            key = self._ask("[Enter] back to the question  [q] stop (resumable) ", any_key=True)
            if key.lower() == "q":
                raise KeyboardInterrupt
            if key in ENTER:
                return

    # ---------------------------------------------------------------- the question

    def __call__(self, person, draw, result, i, n):
        start, paused = self.clock(), 0.0
        two = getattr(draw, "reference", None) is not None
        answers = {"1": 1, "2": 2} if two else {"yes": True, "no": False}
        keys_said = "1, 2, u, p or q" if two else "y, n, u, p or q"
        with self._keys():
            while True:
                key = self._ask(question("2ifc" if two else "yes_no"))
                meaning = key if two and key in ("1", "2") else WORDS.get(key.lower())
                if meaning in answers:
                    rt = max(0.0, self.clock() - start - paused)
                    confidence = None
                    if self.settings.confidence is not None:
                        t0 = self.clock()
                        confidence = self._confidence()
                        paused += self.clock() - t0
                        if confidence is None:  # undo: the answer again
                            continue
                    return Response(answer=answers[meaning], key=key, rt_s=round(rt, 6),
                                    confidence=confidence)
                if meaning == "undo":
                    return "undo"
                if meaning == "pause" or key == EXPERIMENTER_KEY:
                    t0 = self.clock()
                    if key == EXPERIMENTER_KEY:
                        self._experimenter()
                    else:
                        self._ask("paused - press a key to continue " if self._is_tty()
                                  else "paused - press Enter to continue ", any_key=True)
                    paused += self.clock() - t0
                    continue
                if meaning == "quit":
                    raise KeyboardInterrupt
                self._write(f"not an answer: {shown(key)} - please answer {keys_said}\n")

    def _confidence(self) -> int | None:
        """The rating (None: u, take the answer back)."""
        lo, hi = self.settings.confidence
        while True:
            key = self._ask(confidence_question(self.settings.confidence))
            if key.isdigit() and lo <= int(key) <= hi:
                return int(key)
            if key.lower() in ("u", "undo"):
                return None
            self._write(f"not a rating: {shown(key)} - please answer {lo} to {hi}, or u\n")


def _wrapped(text: str, width: int = 78) -> str:
    """Text as paragraphs wrapped to ``width`` (a YAML block keeps its own line breaks)."""
    import textwrap

    paragraphs = [p for p in text.strip().split("\n\n")]
    return "\n\n".join(textwrap.fill(" ".join(p.split()), width) for p in paragraphs)


def shown(key: str) -> str:
    """A key as it can be printed on one line (an escape sequence, a control key)."""
    return key if key.isprintable() else repr(key)
