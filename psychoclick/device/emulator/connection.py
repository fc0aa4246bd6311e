"""The emulator's byte stream to the host: a TCP socket or a pty master."""

from __future__ import annotations

import os
import socket


class ConnectionClosed(Exception):
    """The connection ended (the host closed it, or a close-after fault)."""


class Connection:
    """Blocking writes (at max speed the emulator goes as fast as the host reads), reads of
    what is there once select says so; b"" when the host is gone."""

    def __init__(self, *, sock: socket.socket | None = None, fd: int | None = None):
        self.sock, self.fd = sock, fd

    def fileno(self) -> int:
        return self.sock.fileno() if self.sock is not None else self.fd

    def recv(self) -> bytes:
        try:
            return self.sock.recv(1 << 16) if self.sock is not None else os.read(self.fd, 1 << 16)
        except (ConnectionError, OSError):
            return b""

    def send(self, data: bytes) -> None:
        try:
            if self.sock is not None:
                self.sock.sendall(data)
                return
            view = memoryview(data)
            while view:
                view = view[os.write(self.fd, view):]
        except (ConnectionError, OSError) as exc:
            raise ConnectionClosed from exc
