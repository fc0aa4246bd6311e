"""Responders other than the participant model: who answers a session's presses.

A responder is the runner's ``Responder`` callable (:mod:`psychoclick.session.runner`):
``responder(person, draw, result, i, n)`` returns True (felt a click), False, or ``"undo"``
(ask the previous trial again), and raises KeyboardInterrupt to stop the session resumably.
The runner imports none of them: the command line passes one in.
"""

from __future__ import annotations

import sys
from typing import TextIO


class TerminalResponder:
    """A person answers each simulated press in the terminal.

    y / n: the answer; u: undo the last answer (that trial is asked again); p: pause until
    Enter; q: quit (the session is aborted and can be resumed with --resume)."""

    PROMPT = "felt a click? [y]es [n]o [u]ndo [p]ause [q]uit: "

    def __init__(self, stdin: TextIO = sys.stdin, stdout: TextIO = sys.stdout):
        self.stdin, self.stdout = stdin, stdout

    def _ask(self, prompt: str) -> str:
        self.stdout.write(prompt)
        self.stdout.flush()
        line = self.stdin.readline()
        if line == "":  # end of input: stop, resumable
            raise KeyboardInterrupt
        return line.strip().lower()

    def __call__(self, person, draw, result, i, n):
        self.stdout.write(f"\ntrial {i + 1}/{n}  participant {person.id}  "
                          f"{'(practice) ' if draw.planned.is_practice else ''}- press the plate\n")
        while True:
            a = self._ask(self.PROMPT)
            if a in ("y", "yes"):
                return True
            if a in ("n", "no"):
                return False
            if a in ("u", "undo"):
                return "undo"
            if a in ("p", "pause"):
                self._ask("paused - press Enter to continue ")
                continue
            if a in ("q", "quit"):
                raise KeyboardInterrupt
            self.stdout.write("please answer y, n, u, p or q\n")
