"""Is there a display the native viewer can open a window on? Asked in bounded time.

``DISPLAY`` set is not enough: when it names no running X server, the viewer prints "Failed
to open connection to X server" and exits, and the SDK that spawned it waits for it
forever. So :func:`display_problem` knocks on the display's door first, the way an X or
Wayland client starts: it connects to the server's socket, with a timeout, and closes.

* X11, ``DISPLAY=[HOST]:N[.S]``: no host (or ``unix``) is the local socket
  ``/tmp/.X11-unix/XN`` (on Linux also its abstract twin), a host is TCP port 6000 + N
  (an SSH-forwarded display is ``localhost:10``); a path before ``:N`` (XQuartz) is a socket;
* Wayland, ``WAYLAND_DISPLAY``: a socket name in ``XDG_RUNTIME_DIR``, or an absolute path.

Either answering is enough. macOS and Windows always have a display.
"""

from __future__ import annotations

import os
import re
import socket
import sys
from collections.abc import Mapping
from pathlib import Path

X11_SOCKET_DIR = Path("/tmp/.X11-unix")
X11_TCP_BASE_PORT = 6000
#: each knock waits at most this long (a few knocks stay well under 5 s)
CONNECT_TIMEOUT_S = 1.5

_DISPLAY = re.compile(r"^(?P<host>.*):(?P<number>\d+)(?:\.\d+)?$")


def has_display(environ: Mapping[str, str] | None = None, platform: str | None = None) -> bool:
    """Whether a display is configured (on Linux: ``DISPLAY`` or ``WAYLAND_DISPLAY`` set);
    :func:`display_problem` asks whether it answers."""
    environ = os.environ if environ is None else environ
    platform = sys.platform if platform is None else platform
    if platform.startswith(("darwin", "win32", "cygwin")):
        return True
    return bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


def display_problem(
    environ: Mapping[str, str] | None = None,
    platform: str | None = None,
    *,
    x11_dir: Path = X11_SOCKET_DIR,
    timeout_s: float = CONNECT_TIMEOUT_S,
) -> str | None:
    """None if a configured display answers; else why not, as one clause for a message
    ("DISPLAY=:5 names no running X server (nothing answers on /tmp/.X11-unix/X5)")."""
    environ = os.environ if environ is None else environ
    platform = sys.platform if platform is None else platform
    if platform.startswith(("darwin", "win32", "cygwin")):
        return None
    problems = []
    if environ.get("WAYLAND_DISPLAY"):
        problem = _wayland_problem(environ["WAYLAND_DISPLAY"], environ, timeout_s)
        if problem is None:
            return None
        problems.append(problem)
    if environ.get("DISPLAY"):
        problem = _x11_problem(environ["DISPLAY"], x11_dir, timeout_s)
        if problem is None:
            return None
        problems.append(problem)
    return "; ".join(problems) or "neither DISPLAY nor WAYLAND_DISPLAY is set"


def _x11_problem(display: str, x11_dir: Path, timeout_s: float) -> str | None:
    shown = f"DISPLAY={display[:40]}"
    match = _DISPLAY.match(display)
    if match is None:
        return f"{shown} is not an X display name ([HOST]:NUMBER)"
    host, number = match["host"], int(match["number"])
    if host.startswith("/"):  # XQuartz: the socket's path, then :N
        candidates = [host]
    elif host in ("", "unix"):
        path = str(x11_dir / f"X{number}")
        # Xorg and Xwayland also listen in Linux's abstract namespace (containers often
        # share the network namespace but not /tmp).
        candidates = [path, "\0" + path] if sys.platform.startswith("linux") else [path]
    else:
        candidates = []
    if candidates:
        if any(_answers_unix(c, timeout_s) for c in candidates):
            return None
        return f"{shown} names no running X server (nothing answers on {candidates[0]})"
    port = X11_TCP_BASE_PORT + number
    if _answers_tcp(host, port, timeout_s):
        return None
    return f"{shown} names no running X server (nothing answers on {host[:40]}:{port})"


def _wayland_problem(name: str, environ: Mapping[str, str], timeout_s: float) -> str | None:
    shown = f"WAYLAND_DISPLAY={name[:40]}"
    if os.path.isabs(name):
        path = name
    elif environ.get("XDG_RUNTIME_DIR"):
        path = os.path.join(environ["XDG_RUNTIME_DIR"], name)
    else:
        return f"{shown} but XDG_RUNTIME_DIR, where its socket lives, is not set"
    if _answers_unix(path, timeout_s):
        return None
    return f"{shown} names no running compositor (nothing answers on {path[:80]})"


def _answers_unix(path: str, timeout_s: float) -> bool:
    if not hasattr(socket, "AF_UNIX"):
        return False
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(timeout_s)
        try:
            s.connect(path)
        except (OSError, ValueError):  # ValueError: a path too long or with a NUL
            return False
    return True


def _answers_tcp(host: str, port: int, timeout_s: float) -> bool:
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except (OSError, UnicodeError):  # refused, unreachable, timed out, unknown host
        return False
