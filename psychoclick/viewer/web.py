"""The web viewer of a recording, served on one address (127.0.0.1 unless told otherwise).

The SDK's in-process servers (``RecordingStream.serve_grpc``, ``rerun.serve_web_viewer``)
listen on every interface, 0.0.0.0, and take no address: a replay "on localhost" would be
open to the whole network. The ``rerun`` command line takes ``--bind``, so the recording is
served by it: :func:`serve_rrd` starts ``rerun --serve-web --bind ADDR FILE.rrd``, waits
(bounded) until both its ports answer, says where, and stops it when ``wait()`` returns.

:class:`WebAddresses` is the pure part: where to listen, what to print, which URL to open.
"""

from __future__ import annotations

import importlib.util
import ipaddress
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import urllib.parse
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from psychoclick.errors import PsychoclickError

DEFAULT_BIND = "127.0.0.1"
DEFAULT_WEB_PORT = 9090
DEFAULT_GRPC_PORT = 9876
#: the gRPC server keeps everything logged for browsers that connect late
SERVER_MEMORY_LIMIT = "4GiB"
#: the server is polled this often, this many times, for its ports (15 s in all)
READY_POLL_S = 0.1
READY_POLLS = 150
STOP_TIMEOUT_S = 5.0
_ANSI = re.compile(r"\x1b\[[0-9;]*m")


class WebServeError(PsychoclickError, RuntimeError):
    """The web viewer could not be served (port taken, server failed or did not start)."""


@dataclass(frozen=True, kw_only=True)
class WebAddresses:
    """Where the web viewer (HTTP) and the recording (gRPC) listen, and how to reach them."""

    bind: str = DEFAULT_BIND
    web_port: int = DEFAULT_WEB_PORT
    grpc_port: int = DEFAULT_GRPC_PORT

    def __post_init__(self) -> None:
        ipaddress.ip_address(self.bind)  # ValueError for anything but an IP address

    @property
    def every_interface(self) -> bool:
        return ipaddress.ip_address(self.bind).is_unspecified

    @property
    def connect_host(self) -> str:
        """The address a client on this machine connects to."""
        ip = ipaddress.ip_address(self.bind)
        if ip.is_unspecified:  # 0.0.0.0, and :: (which rerun binds dual-stack)
            return "127.0.0.1"
        return f"[{ip}]" if ip.version == 6 else str(ip)

    @property
    def grpc_uri(self) -> str:
        return f"rerun+http://{self.connect_host}:{self.grpc_port}/proxy"

    @property
    def url(self) -> str:
        """The page to open: the web viewer, connected to the recording."""
        # localhost for a server on this machine's loopback or on every interface (what a
        # browser here reaches), the address itself otherwise.
        ip = ipaddress.ip_address(self.bind)
        host = "localhost" if ip.is_unspecified or str(ip) == DEFAULT_BIND else self.connect_host
        return web_viewer_url(self.grpc_uri, self.web_port, host)

    @property
    def listening(self) -> str:
        """Where the server really listens, for the message:
        '127.0.0.1:9090 (web viewer) and 127.0.0.1:9876 (recording)'."""
        ip = ipaddress.ip_address(self.bind)
        shown = f"[{ip}]" if ip.version == 6 else str(ip)
        where = "every interface: " if ip.is_unspecified else ""
        return f"{where}{shown}:{self.web_port} (web viewer) and {shown}:{self.grpc_port} (recording)"


def web_viewer_url(grpc_uri: str, web_port: int, host: str = "localhost") -> str:
    """URL of the web viewer at ``host:web_port`` connected to the gRPC server ``grpc_uri``."""
    return f"http://{host}:{web_port}/?url={urllib.parse.quote(grpc_uri, safe=':/')}"


def serve_rrd(
    path: Path, addresses: WebAddresses, *, announce: Callable[[str], None],
    wait: Callable[[], None],
) -> None:
    """Serve the recording ``path`` at ``addresses``: once both ports answer, ``announce``
    the URL, then serve until ``wait()`` returns. Raises :class:`WebServeError` (one line)
    if a port is taken or the server stops or does not listen within 15 s."""
    for port in (addresses.web_port, addresses.grpc_port):
        _check_free(addresses.bind, port)
    command = [*rerun_command(), "--serve-web", "--bind", addresses.bind,
               "--port", str(addresses.grpc_port),
               "--web-viewer-port", str(addresses.web_port),
               "--server-memory-limit", SERVER_MEMORY_LIMIT, str(path)]
    # RERUN_APP_ONLY: what rerun's own spawn sets (no analytics banner on first use).
    env = {**os.environ, "RERUN_APP_ONLY": "true"}
    with tempfile.TemporaryFile() as log, _terminate_as_exit():
        process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                   stderr=log, env=env, start_new_session=True)
        try:
            _wait_until_listening(process, addresses, log)
            announce(addresses.url)
            wait()
        finally:
            _stop(process)


def rerun_command() -> list[str]:
    """The ``rerun`` executable itself (not its Python wrapper, which would leave it running
    when stopped), else the entry point next to this Python."""
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        binary = Path(spec.origin).with_name("rerun.exe" if sys.platform == "win32" else "rerun")
        if binary.is_file():
            return [str(binary)]
    script = Path(sys.executable).with_name("rerun")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "rerun_cli"]


# --------------------------------------------------------------------------- internals


@contextmanager
def _terminate_as_exit() -> Iterator[None]:
    """SIGTERM raises SystemExit while serving, so that ``finally`` stops the server (by
    default SIGTERM ends Python at once and would leave it running). Ctrl-C already raises."""
    try:
        previous = signal.signal(signal.SIGTERM, _exit_on_signal)
    except ValueError:  # not the main thread: signals are not ours to handle
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _exit_on_signal(signum: int, _frame: object) -> None:
    raise SystemExit(128 + signum)


def _check_free(bind: str, port: int) -> None:
    """A port another program listens on would answer our readiness poll: refuse it first."""
    family = socket.AF_INET6 if ipaddress.ip_address(bind).version == 6 else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((bind, port))
        except OSError as exc:
            raise WebServeError(f"cannot listen on {bind}:{port} ({exc.strerror}); choose "
                                f"another port (--web-port, --grpc-port) or address (--bind)") from None


def _answers(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host.strip("[]"), port), timeout=READY_POLL_S):
            return True
    except OSError:
        return False


def _wait_until_listening(process: subprocess.Popen, addresses: WebAddresses, log: IO[bytes]) -> None:
    host = addresses.connect_host
    for _ in range(READY_POLLS):
        if _answers(host, addresses.web_port) and _answers(host, addresses.grpc_port):
            return
        try:
            code = process.wait(timeout=READY_POLL_S)  # the pause, and whether it died
        except subprocess.TimeoutExpired:
            continue
        raise WebServeError(f"the web viewer server stopped at once (exit {code}): "
                            f"{last_message(log)}")
    raise WebServeError(f"the web viewer server did not listen on {addresses.listening} "
                        f"within {READY_POLL_S * READY_POLLS:.0f} s")


def last_message(log: IO[bytes]) -> str:
    """The last error line (or last line) a rerun process wrote to ``log``, without its
    colours, cut to 200 characters: what a one-line message quotes."""
    log.seek(0)
    lines = [_ANSI.sub("", line).strip() for line in log.read().decode(errors="replace").splitlines()]
    lines = [line for line in lines if line]
    errors = [line for line in lines if "error" in line.lower()]
    last = (errors or lines or ["no message"])[-1]
    return last if len(last) <= 200 else last[:197] + "..."


def _stop(process: subprocess.Popen) -> None:
    """Stop the server we started (its process group on POSIX: a wrapper's child too)."""
    if process.poll() is not None:
        return
    killpg = getattr(os, "killpg", None)
    try:
        if killpg is not None:
            killpg(process.pid, signal.SIGTERM)
        else:
            process.terminate()
        process.wait(timeout=STOP_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        if killpg is not None:
            killpg(process.pid, signal.SIGKILL)
        else:
            process.kill()
        process.wait(timeout=STOP_TIMEOUT_S)
    except ProcessLookupError:
        pass
