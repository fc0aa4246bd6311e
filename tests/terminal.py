"""A program on a real terminal for the tests of people's sessions: tmux runs it and renders
what a person sees; a test sends one key at a time and waits for the screen to show what
that key leads to (never a line of input to a one-key interface, never a sleep as a
synchronisation: a loaded machine only makes the wait longer). Each Screen has its own
tmux server (a socket in a private directory), killed when closed."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

# how long a wait may take before it is a hang: the suite's one guard (issue 27 item 7)
from support import HANG_S

ROOT = Path(__file__).resolve().parents[1]


def env() -> dict:
    return {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}


def quote(s: str) -> str:
    return "'" + s.replace("'", "'\\''") + "'"


def have_tmux() -> bool:
    return shutil.which("tmux") is not None


class Screen:
    """``argv`` on a 100 x 30 terminal in ``cwd``."""

    def __init__(self, argv: list[str], cwd: Path, *, width: int = 100, height: int = 30):
        self.dir = tempfile.mkdtemp(prefix="pc-tmux-")
        self.socket = os.path.join(self.dir, "s")
        self.status = Path(self.dir) / "exit"
        command = " ".join(map(quote, argv)) + f"; echo $? > {quote(str(self.status))}; sleep 600"
        self._tmux("new-session", "-d", "-x", str(width), "-y", str(height), "-c", str(cwd),
                   command)

    def _tmux(self, *args: str) -> str:
        return subprocess.run(["tmux", "-S", self.socket, *args], check=True, capture_output=True,
                              text=True, env=env(), timeout=HANG_S).stdout

    def text(self) -> str:
        """The visible screen."""
        return self._tmux("capture-pane", "-p")

    def history(self) -> str:
        """The screen and what scrolled off it since it was last cleared."""
        return self._tmux("capture-pane", "-p", "-S", "-")

    def key(self, key: str) -> None:
        """One key (a tmux key name: y, Enter, Space, C-e, C-c)."""
        self._tmux("send-keys", key)

    def wait(self, predicate: Callable[[str], bool], what: str, timeout_s: float = HANG_S) -> str:
        """The history once ``predicate(history)`` holds."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            shown = self.history()
            if predicate(shown):
                return shown
            time.sleep(0.05)
        raise AssertionError(f"timed out waiting for {what}; the screen:\n{self.history()}")

    def exit_code(self, timeout_s: float = HANG_S) -> int:
        self.wait(lambda _: self.status.exists() and self.status.read_text().strip() != "",
                  "the program to end", timeout_s)
        return int(self.status.read_text())

    def close(self) -> None:
        subprocess.run(["tmux", "-S", self.socket, "kill-server"], capture_output=True, timeout=HANG_S)
        shutil.rmtree(self.dir, ignore_errors=True)


def lines(shown: str) -> list[str]:
    return [line.rstrip() for line in shown.splitlines() if line.strip()]


def last_line(shown: str) -> str:
    rows = lines(shown)
    return rows[-1] if rows else ""


def waiting_at(prompt: str, answered: int | None = None) -> Callable[[str], bool]:
    """The screen waits at ``prompt`` (its last line, nothing typed after it), and, given
    ``answered``, ``prompt`` has been answered that many times since the screen was cleared."""
    bare = prompt.rstrip()

    def ready(shown: str) -> bool:
        rows = lines(shown)
        if not rows or rows[-1] != bare:
            return False
        return answered is None or sum(r.startswith(bare) and r != bare for r in rows) == answered

    return ready


def flat(text: str) -> str:
    """Text with its line breaks and runs of spaces as one space (a wrapped line reads the
    same as the unwrapped one)."""
    return " ".join(text.split())


def showing(*texts: str) -> Callable[[str], bool]:
    """The screen shows each of ``texts`` (wrapped or not)."""
    return lambda shown: all(flat(t) in flat(shown) for t in texts)
