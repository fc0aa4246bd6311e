"""Responders other than the participant model: who answers a session's presses.

A responder is the runner's ``Responder`` callable (:mod:`psychoclick.session.runner`):
``responder(person, draw, result, i, n)`` returns a :class:`Response` (or a bare True / False,
which records no key and no response time), or ``"undo"`` (ask the previous trial again), and
raises KeyboardInterrupt to stop the session resumably. The runner imports no responder (the
command line passes one in), only :class:`Response` and :func:`as_response`.

A person's answer is recorded in trials.csv as ``response``, ``response_key`` (the key as
typed) and ``rt_s`` (docs/data-format.md). The runner shows no live progress bar while a
responder is set: a bar redrawn on the terminal overwrites the prompt (issue 18), so the
:class:`TerminalResponder` prints its progress as a plain line before each prompt instead,
which reads the same on a terminal and in a piped log.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TextIO


@dataclass(frozen=True, kw_only=True)
class Response:
    """One answer: ``answer`` True if a click was felt; ``key`` as typed ("" if none);
    ``rt_s`` seconds from the end of the press to the key (None if not measured)."""

    answer: bool
    key: str = ""
    rt_s: float | None = None

    def __post_init__(self):
        if self.rt_s is not None and not self.rt_s >= 0:  # also refuses NaN
            raise ValueError(f"'rt_s' must be >= 0 (got rt_s={self.rt_s})")


def as_response(reply) -> Response:
    """What a responder returned (a Response, or a bare bool), as a Response."""
    if isinstance(reply, Response):
        return reply
    if isinstance(reply, bool):
        return Response(answer=reply)
    raise TypeError(f"a responder returns a Response, True, False or 'undo' (got {reply!r})")


#: what each key means (either case); with answers piped in, the words work too
KEYS = {"y": "yes", "n": "no", "u": "undo", "p": "pause", "q": "quit"}
WORDS = {**KEYS, **{w: w for w in KEYS.values()}}
#: keys that are not an attempt to answer, ignored silently: Enter, a space (someone used to
#: typing y + Enter would otherwise get an error after every answer), an empty piped line
IGNORED = {"", "\r", "\n", " ", "\t"}
EOF_KEY = "\x04"  # Ctrl-D in cbreak mode: end of input, like a closed pipe


class TerminalResponder:
    """A person answers each simulated press in the terminal.

    y / n: the answer; u: undo the last answer (that trial is asked again); p: pause until a
    key (Enter when answers are piped in); q: quit (the session is aborted and can be resumed
    with --resume). Ctrl-C stops the same way.

    On a terminal each answer is one key, no Enter needed (cbreak mode while a trial is
    asked, the terminal's settings restored after): the response time ends at the key, and
    keys typed before the trial is asked (during the press) are discarded, so they cannot
    answer a trial they did not see; of several keys arriving at once (a paste, y + Enter)
    the first is the answer. When stdin is not a terminal, one line is one answer. ``rt_s``
    runs from the call (the press has ended) to the answer, on ``clock`` (monotonic), less
    the time spent paused."""

    PROMPT = "felt a click? [y]es [n]o [u]ndo [p]ause [q]uit: "

    def __init__(self, stdin: TextIO | None = None, stdout: TextIO | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.stdin = sys.stdin if stdin is None else stdin
        self.stdout = sys.stdout if stdout is None else stdout
        self.clock = clock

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
        if not self._is_tty():
            yield
            return
        import termios
        import tty

        fd = self.stdin.fileno()
        old = termios.tcgetattr(fd)
        try:
            tty.setcbreak(fd)
            termios.tcflush(fd, termios.TCIFLUSH)
            yield
        finally:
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

    def _ask(self, prompt: str, *, any_key: bool = False) -> str:
        """Show ``prompt`` and return the next key (that is not ignored, unless ``any_key``),
        echoed after it (a terminal in cbreak mode does not echo; a pipe never does)."""
        self._write(prompt)
        while True:
            key = self._key()
            if any_key or key not in IGNORED:
                self._write(f"{'' if key in IGNORED else shown(key)}\n")
                return key

    def __call__(self, person, draw, result, i, n):
        start, paused = self.clock(), 0.0
        where = f"{i + 1}/{n}" if n else f"{i + 1}"
        practice = " (practice)" if draw.planned.is_practice else ""
        with self._keys():
            self._write(f"\ntrial {where}  participant {person.id}{practice} - press the plate\n")
            while True:
                key = self._ask(self.PROMPT)
                meaning = WORDS.get(key.lower())
                if meaning in ("yes", "no"):
                    rt = max(0.0, self.clock() - start - paused)
                    return Response(answer=meaning == "yes", key=key, rt_s=round(rt, 6))
                if meaning == "undo":
                    return "undo"
                if meaning == "pause":
                    t0 = self.clock()
                    self._ask("paused - press a key to continue " if self._is_tty()
                              else "paused - press Enter to continue ", any_key=True)
                    paused += self.clock() - t0
                    continue
                if meaning == "quit":
                    raise KeyboardInterrupt
                self._write(f"not an answer: {shown(key)} - please answer y, n, u, p or q\n")


def shown(key: str) -> str:
    """A key as it can be printed on one line (an escape sequence, a control key)."""
    return key if key.isprintable() else repr(key)
