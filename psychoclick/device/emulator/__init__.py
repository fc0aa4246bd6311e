"""The device, emulated: a process that speaks docs/wire-protocol.md (``psychoclick emulate``).

It is the DSP of the paper as far as the host can tell: on ARM it computes the trial with
:class:`~psychoclick.device.simulated.SimulatedDevice` (plate, emulated finger, click logic,
controller) and streams it sample by sample; at ``realtime`` a frame of k samples leaves
once its last sample's 100 us period is over (a monotonic clock, frames batched), at ``max``
as fast as the host reads. Given SIM_TRIAL (the host's seed and press), the trial is the
in-process one exactly, so the serial path can be tested against the simulation.

A set-point change during a trial is applied from the next sample not yet measured: the
emulator re-simulates the trial with the new set-points from that sample on (the loop is
causal, so the samples before it are unchanged), which costs it one trial's simulation.

Faults (test only, ``--fault``): ``corrupt-after=N`` (frame N+1 has a flipped bit),
``drop-after=N`` (frame N+1 is not sent, its sequence number is used), ``stall-after=N``
(nothing is sent after frame N, the connection stays open), ``close-after=N`` (the
connection is closed after frame N), ``version=V`` (the hello says protocol V). Frames are
counted over the process's life, so a fault strikes once and a host that reconnects after
it finds the device as it was (a stall or a close lasts, as a dead device does).

The emulator never dies of what a host sends and never grows without bound: every
CONFIGURE, SETPOINT and SIM_TRIAL value outside docs/wire-protocol.md's ranges is ERROR
bad_value (:mod:`psychoclick.device.ranges`), a press is simulated only up to the trial's
``max_samples`` (at most 600000 samples), each command gets one answer, a host that stops
reading for 30 s is dropped, and a bug in handling a frame is ERROR internal, not an exit.
"""

from __future__ import annotations

import os
import socket
import sys
import threading
import tty
from collections.abc import Callable

from psychoclick.device.emulator.connection import Connection, ConnectionClosed
from psychoclick.device.emulator.session import DeviceSession
from psychoclick.device.emulator.settings import EmulatorSettings, Faults, parse_faults
from psychoclick.device.emulator.trials import Unsupported
from psychoclick.device.press_model import PressProfile
from psychoclick.device.simulated import SimulatedDevice
from psychoclick.device.trial_spec import C1, TrialSpec
from psychoclick.physics.loop import simulate

__all__ = ["Connection", "ConnectionClosed", "DeviceSession", "EmulatorSettings", "Faults",
           "Unsupported", "parse_faults", "serve_pty", "serve_tcp", "warm_up"]


def warm_up(settings: EmulatorSettings) -> None:
    """Load the compiled kernels before the first host arrives (the first trial would
    otherwise take a second)."""
    device = SimulatedDevice(plate=settings.plate)
    r = device.run_trial(TrialSpec(condition=C1), PressProfile(
        peak_force_n=1.0, press_rate_n_s=20.0, hold_s=0.01, release_rate_n_s=20.0), seed=0)
    simulate(settings.plate, r.setpoints_m_s, force_n=r.force_true_n,
             settings=TrialSpec().controller, finger=device.finger, parallel=False)


def serve_tcp(host: str, port: int, settings: EmulatorSettings,
              announce: Callable[[str], None], *, stop: threading.Event | None = None) -> None:
    """Listen on host:port (0: any free port), one connection at a time, until ``stop`` is
    set (checked between connections) or forever."""
    with socket.create_server((host, port)) as server:
        announce(f"listening on socket://{host}:{server.getsockname()[1]}")
        frames_sent = [0]
        server.settimeout(None if stop is None else 0.05)
        while stop is None or not stop.is_set():
            try:
                sock, _ = server.accept()
            except TimeoutError:
                continue
            with sock:
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                _serve_one(DeviceSession(Connection(sock=sock), settings,
                                         frames_sent=frames_sent))


def serve_pty(settings: EmulatorSettings, announce: Callable[[str], None]) -> None:
    """A pseudo-terminal that is the device's serial port, forever. The emulator keeps the
    port's end open, so a host may close and reopen it (each HELLO starts anew); a host
    that stopped reading restarts the device's session on the same port."""
    master, slave = os.openpty()
    tty.setraw(slave)
    announce(f"listening on serial://{os.ttyname(slave)}")
    frames_sent = [0]
    while True:
        _serve_one(DeviceSession(Connection(fd=master), settings, frames_sent=frames_sent))


def _serve_one(session: DeviceSession) -> None:
    """One connection's session. The device outlives anything that goes wrong in it (each
    command's own failures are answered ERROR; this is the last line of defence): one line
    on stderr, and the next host finds the device as it was."""
    try:
        session.serve()
    except Exception as exc:  # noqa: BLE001 - reported, then the next connection
        text = f"{type(exc).__name__}: {exc}".replace("\n", " ")
        print(f"psychoclick emulate: connection dropped: {text}", file=sys.stderr, flush=True)
