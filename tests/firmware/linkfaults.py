"""A TCP proxy between the host and a firmware that injects the link faults of
docs/wire-protocol.md section 6 (the firmware itself has no fault switches: the faults are
the link's). It splits each direction into SLIP frames and counts them over its life (a fault
strikes once; a host that reconnects finds the link as it was, a stall or a close lasting):

    corrupt_after=N   device frame N+1 gets a flipped bit (its CRC fails)
    drop_after=N      device frame N+1 is not forwarded (a sequence gap)
    stall_after=N     nothing after device frame N (the connection stays open)
    close_after=N     the connection is closed after device frame N
    version=V         HELLO_INFO says protocol V.0 (CRC recomputed)
    corrupt_host_after=N, drop_host_after=N   the same on the host's frames
"""

from __future__ import annotations

import socket
import threading
import zlib
from dataclasses import dataclass, field

END = 0xC0


@dataclass(kw_only=True)
class Faults:
    corrupt_after: int | None = None
    drop_after: int | None = None
    stall_after: int | None = None
    close_after: int | None = None
    version: int | None = None
    corrupt_host_after: int | None = None
    drop_host_after: int | None = None


def _flip(frame: bytes) -> bytes:
    """One bit flipped in the middle, never making or breaking a SLIP byte."""
    data = bytearray(frame)
    special = (0xC0, 0xDB, 0xDC, 0xDD)
    i = len(data) // 2
    while data[i] in special or data[i] ^ 1 in special or data[i - 1] == 0xDB:
        i += 1
    data[i] ^= 1
    return bytes(data)


def _with_version(frame: bytes, major: int) -> bytes:
    """A HELLO_INFO frame re-encoded with another major version."""
    body = frame[1:-1].replace(b"\xdb\xdc", b"\xc0").replace(b"\xdb\xdd", b"\xdb")
    if not body or body[0] != 0x81:
        return frame
    b = bytearray(body[:-4])
    b[4] = major
    b[5] = 0
    b += zlib.crc32(bytes(b)).to_bytes(4, "little")
    enc = bytes(b).replace(b"\xdb", b"\xdb\xdd").replace(b"\xc0", b"\xdb\xdc")
    return b"\xc0" + enc + b"\xc0"


@dataclass(kw_only=True, eq=False)
class FaultyLink:
    """Listens on 127.0.0.1 (``url``), forwards to ``target`` (host, port) with ``faults``."""

    target: tuple[str, int]
    faults: Faults = field(default_factory=Faults)
    device_frames: int = 0
    host_frames: int = 0

    def __post_init__(self) -> None:
        self.server = socket.create_server(("127.0.0.1", 0))
        self.url = f"socket://127.0.0.1:{self.server.getsockname()[1]}"
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._conns: list[socket.socket] = []
        threading.Thread(target=self._accept, daemon=True).start()

    def close(self) -> None:
        self._stop.set()
        self.server.close()
        for s in self._conns:
            try:
                s.close()
            except OSError:
                pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                host, _ = self.server.accept()
            except OSError:
                return
            dev = socket.create_connection(self.target)
            self._conns += [host, dev]
            threading.Thread(target=self._pump, args=(dev, host, True), daemon=True).start()
            threading.Thread(target=self._pump, args=(host, dev, False), daemon=True).start()

    def _frames(self, data: bytes, tail: bytearray) -> list[bytes]:
        """Complete SLIP frames (with their ENDs) out of the stream."""
        tail += data
        out = []
        while True:
            start = tail.find(END)
            if start < 0:
                tail.clear()
                return out
            end = tail.find(END, start + 1)
            if end < 0:
                del tail[:start]
                return out
            if end == start + 1:
                del tail[:start + 1]  # back-to-back ENDs: the next frame's opening one
                continue
            out.append(bytes(tail[start:end + 1]))
            del tail[:end + 1]

    def _pump(self, src: socket.socket, dst: socket.socket, from_device: bool) -> None:
        f = self.faults
        tail = bytearray()
        try:
            while not self._stop.is_set():
                data = src.recv(65536)
                if not data:
                    break
                out = []
                for frame in self._frames(data, tail):
                    with self._lock:
                        if from_device:
                            self.device_frames += 1
                            k = self.device_frames
                            corrupt, drop = f.corrupt_after, f.drop_after
                        else:
                            self.host_frames += 1
                            k = self.host_frames
                            corrupt, drop = f.corrupt_host_after, f.drop_host_after
                    if from_device and f.close_after is not None and k > f.close_after:
                        if out:
                            dst.sendall(b"".join(out))
                        raise ConnectionAbortedError
                    if from_device and f.stall_after is not None and k > f.stall_after:
                        continue
                    if drop is not None and k == drop + 1:
                        continue
                    if corrupt is not None and k == corrupt + 1:
                        frame = _flip(frame)
                    if from_device and f.version is not None:
                        frame = _with_version(frame, f.version)
                    out.append(frame)
                if out:
                    dst.sendall(b"".join(out))
        except (OSError, ConnectionAbortedError):
            pass
        finally:
            for s in (src, dst):
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
