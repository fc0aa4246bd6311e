"""Emulators for the device tests: ``psychoclick emulate`` as a process on 127.0.0.1 (never
another address), its URL read from its first stdout line, killed at the end; its TCP
server in a thread of the test process; or one emulator session on a socket pair
(:class:`Pair`), the host's link on the other end."""

from __future__ import annotations

import select
import socket
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

from support import HANG_S

ROOT = Path(__file__).resolve().parents[2]
#: start-up (imports and the kernels' warm-up) takes ~2.5 s alone, more on a busy machine,
#: and a minute or more if the kernels are not compiled yet: a hang guard
START_TIMEOUT_S = HANG_S


class EmulatorProcess:
    """``psychoclick emulate --tcp 127.0.0.1:0 ARGS`` (or ``--pty``) as a child process."""

    def __init__(self, *args: str, pty: bool = False):
        where = ["--pty"] if pty else ["--tcp", "127.0.0.1:0"]
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "psychoclick", "emulate", *where, *args], cwd=ROOT,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self._url: str | None = None

    @property
    def url(self) -> str:
        """The address it listens on (waits for the first stdout line)."""
        if self._url is None:
            deadline = time.monotonic() + START_TIMEOUT_S
            while not select.select([self.proc.stdout], [], [], 0.5)[0]:
                if self.proc.poll() is not None or time.monotonic() > deadline:
                    self.kill()
                    raise RuntimeError(f"the emulator did not start: {self.proc.stderr.read()}")
            line = self.proc.stdout.readline().strip()
            prefix = "listening on "
            assert line.startswith(prefix), line
            self._url = line[len(prefix):]
            if not pty_url(self._url):
                assert self._url.startswith("socket://127.0.0.1:"), self._url
        return self._url

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=HANG_S)
        for stream in (self.proc.stdout, self.proc.stderr):
            stream.close()


def pty_url(url: str) -> bool:
    return url.startswith("serial:///dev/")


@contextmanager
def thread_emulator(**faults: int):
    """The emulator's TCP server (psychoclick.device.emulator.serve_tcp) in a thread of this
    process, at max speed with the given faults: the host's side of a fault without the
    2.5 s start of a process. Yields its URL; stops when the block ends."""
    from psychoclick.device.emulator import EmulatorSettings, Faults, serve_tcp, warm_up

    settings = EmulatorSettings(speed="max", faults=Faults(**faults))
    warm_up(settings)  # as the command does: the first trial must not outlast a timeout
    stop, ready, urls = threading.Event(), threading.Event(), []

    def announce(line: str) -> None:
        urls.append(line.removeprefix("listening on "))
        ready.set()

    thread = threading.Thread(target=serve_tcp, args=("127.0.0.1", 0, settings, announce),
                              kwargs={"stop": stop}, daemon=True)
    thread.start()
    assert ready.wait(HANG_S), "the emulator thread did not start"
    try:
        yield urls[0]
    finally:
        stop.set()
        thread.join(timeout=HANG_S)


class Pair:
    """An emulator session in a thread on one end of a socket pair; the host's link on the
    other (the same code as the emulate command, without a process)."""

    def __init__(self, speed="max"):
        from psychoclick.device.emulator import Connection, DeviceSession, EmulatorSettings
        from psychoclick.device.serial_backend import Link

        host, dev = socket.socketpair()
        self.dev_sock = dev
        self.session = DeviceSession(Connection(sock=dev), EmulatorSettings(speed=speed))
        self.thread = threading.Thread(target=self.session.serve, daemon=True)
        self.thread.start()
        host.settimeout(0)
        self.host = host
        self.link = Link(SocketPort(host), timeout_s=HANG_S)

    def close(self):
        self.host.close()
        self.thread.join(timeout=HANG_S)
        self.dev_sock.close()


class SocketPort:
    """The pyserial port interface the link uses, on a plain socket."""

    def __init__(self, sock):
        self.sock = sock

    def fileno(self):
        return self.sock.fileno()

    def write(self, data):
        self.sock.sendall(data)

    def read(self, n):
        return self.sock.recv(n)

    def reset_input_buffer(self):
        pass

    def close(self):
        self.sock.close()


def errors_until_ack(link, seq):
    """The ERRORs the device sends until it acknowledges frame ``seq`` (or refuses it)."""
    from psychoclick.device import wire

    out = []
    while True:
        m = link.receive()
        if isinstance(m, wire.Ack) and m.acked_seq == seq:
            return out
        if isinstance(m, wire.Error):
            out.append(m)
            if m.ref_seq == seq:
                return out


def check_a_live_setpoint_applies_from_the_next_sample(link) -> None:
    """One trial on a device that simulates its plate: a SETPOINT sent after f1 is applied
    from the next sample (EVENT setpoint_applied naming its seq), the set-points before it
    the configured ones, those after it the new ones until release. The same check for the
    emulator (tests/device/test_wire.py) and the firmware (tests/firmware/)."""
    import numpy as np
    import pytest

    from psychoclick.device import wire
    from psychoclick.device.serial_backend import configure_message
    from psychoclick.device.trial_spec import C1, TrialSpec
    from psychoclick.physics.finger import FingerLoad

    link.handshake()
    cfg = configure_message(TrialSpec(condition=C1), FingerLoad(), sample_period_s=1e-4,
                            channels=wire.CH_FORCE | wire.CH_SETPOINT, decimation=1,
                            samples_per_frame=10, tail_samples=0, max_samples=100_000)
    sim = wire.SimTrial(seed=1, peak_force_n=1.2, press_rate_n_s=8.0, hold_s=0.05,
                        release_rate_n_s=10.0)
    for m in (cfg, sim, wire.Arm(trial_id=1)):
        assert errors_until_ack(link, link.send(m)) == []
    blocks, applied, sent = [], None, False
    while True:
        m = link.receive()
        if isinstance(m, wire.Samples):
            blocks.append(m.values.copy())
            if not sent and m.first_sample >= 2000:  # after f1: both modes driven
                sp_seq = link.send(wire.Setpoint(u_bd_m_s=0.0, u_bq_m_s=0.2, u_ld_m_s=0.1,
                                                 u_lq_m_s=0.0))
                sent = True
        elif isinstance(m, wire.Event) and m.kind == wire.EV_SETPOINT_APPLIED:
            applied = m
        elif isinstance(m, wire.Summary):
            break
    assert applied is not None and applied.ref_seq == sp_seq
    ref = np.concatenate(blocks)[:, 1:]
    k = applied.sample_index
    assert 2000 <= k < m.k_release
    assert abs(ref[k - 1, 1]) == pytest.approx(0.3) and ref[k - 1, 2] == pytest.approx(0.3)
    after = ref[k:m.k_release]
    # from k on, the new set-points (U_Bq inverted after f2)
    assert np.allclose(np.abs(after[:, 1]), 0.2) and np.allclose(after[:, 2], 0.1)


@contextmanager
def killed_while_streaming(dev, kill):
    """Calls ``kill()`` (the device's process) once about 0.1 s of samples has reached
    ``dev``'s link, from a thread; yields the Event set when it did. The watcher stops when
    the block ends, whether or not it killed."""
    killed, done = threading.Event(), threading.Event()

    def watch():
        deadline = time.monotonic() + HANG_S
        while dev.link is None or dev.link.bytes_in < 40_000:  # ~0.1 s of samples
            if done.is_set() or time.monotonic() > deadline:
                return
            done.wait(0.002)
        kill()
        killed.set()

    watcher = threading.Thread(target=watch)
    watcher.start()
    try:
        yield killed
    finally:
        done.set()
        watcher.join()
