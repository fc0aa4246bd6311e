"""The emulator's byte stream to the host: a TCP socket or a pty master."""

from __future__ import annotations

import os
import select
import socket

#: a host that takes no byte for this long is gone: the connection is dropped (a TCP host)
#: or its session restarted (a pty, whose port the host closed), so the device is never
#: stuck behind a host that does not read and its buffers stay bounded
SEND_TIMEOUT_S = 30.0


class ConnectionClosed(Exception):
    """The connection ended (the host closed it, stopped reading, or a close-after fault)."""


class Connection:
    """Writes that wait for the host (at max speed the emulator goes as fast as the host
    reads), at most :data:`SEND_TIMEOUT_S` in all; reads of what is there once select says
    so (None: nothing after all; b"": the host is gone)."""

    def __init__(self, *, sock: socket.socket | None = None, fd: int | None = None,
                 send_timeout_s: float = SEND_TIMEOUT_S):
        self.sock, self.fd = sock, fd
        if sock is not None:
            # sendall's timeout bounds the whole write (Python >= 3.5)
            sock.settimeout(send_timeout_s)
        else:
            os.set_blocking(fd, False)
        self.send_timeout_s = send_timeout_s

    def fileno(self) -> int:
        return self.sock.fileno() if self.sock is not None else self.fd

    def recv(self) -> bytes | None:
        try:
            return self.sock.recv(1 << 16) if self.sock is not None else os.read(self.fd, 1 << 16)
        except (BlockingIOError, InterruptedError, TimeoutError):
            return None
        except (ConnectionError, OSError):
            return b""

    def send(self, data: bytes) -> None:
        try:
            if self.sock is not None:
                self.sock.sendall(data)
                return
            view = memoryview(data)
            while view:
                if not select.select([], [self.fd], [], self.send_timeout_s)[1]:
                    raise ConnectionClosed(f"the host took nothing for {self.send_timeout_s:g} s")
                try:
                    view = view[os.write(self.fd, view):]
                except (BlockingIOError, InterruptedError):
                    continue
        except (ConnectionError, OSError) as exc:  # TimeoutError included
            raise ConnectionClosed from exc
