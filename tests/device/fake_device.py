"""A fake device for the host's checks (issue 23, item 6): the device side of
docs/wire-protocol.md from a script, a TCP server in a thread on 127.0.0.1 (never another
address), one connection at a time.

It answers HELLO with HELLO_INFO (seq 0), each command with one ACK, and ARM with the
emulator's trial (:func:`psychoclick.device.emulator.trials.compute_trial`: the in-process
simulation, so an unfaulted trial equals SimulatedDevice's), as a list of frames: SAMPLES,
EVENT after the frame that holds its sample, SUMMARY. A *fault* is a function that gets
that list (and the :class:`Trial`) and returns the frames to send: any iterable of wire
messages, :class:`Raw` frames or :class:`Bytes` (an endless one is a device that never ends
its trial; the host's ABORT is recorded in ``received``). ``faults`` maps a trial number
(1, 2, ... over the fake's life, across reconnections) to its fault; ``hello`` changes the
HELLO_INFO (its fields, or ``seq``).
"""

from __future__ import annotations

import select
import socket
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace

import numpy as np
from support import HANG_S

from psychoclick.device import wire
from psychoclick.device.emulator.trials import CAPABILITIES, compute_trial, spec_from_config
from psychoclick.device.serial_backend import plate_tuple
from psychoclick.physics.plate import PlateParameters

#: a host that takes nothing for this long is gone (a hang guard: a host may compile the
#: simulation for a minute on a loaded machine)
SEND_TIMEOUT_S = HANG_S


@dataclass(frozen=True)
class Raw:
    """A frame of any type and payload (``seq`` None: the next one)."""

    type: int
    payload: bytes
    seq: int | None = None


@dataclass(frozen=True)
class Bytes:
    """Bytes on the wire as they are (a torn or oversized frame)."""

    data: bytes


@dataclass(kw_only=True)
class Trial:
    """What a fault may read: the configuration, the trial's frames and its numbers."""

    number: int
    trial_id: int
    cfg: wire.Configure
    n: int
    events: dict[int, int]  # kind -> sample, those the trial reached
    frames: list = field(default_factory=list)


Fault = Callable[[list, Trial], Iterable]


class FakeDevice:
    def __init__(self, *, faults: dict[int, Fault] | None = None, hello: dict | None = None,
                 plate: PlateParameters | None = None):
        self.faults = dict(faults or {})
        self.hello = dict(hello or {})
        self.plate = plate or PlateParameters()
        self.received: list[int] = []  # message types the host sent, in order
        self.errors: list[str] = []  # what went wrong in the fake itself (a test's bug)
        self.trials = 0
        self._rng = np.random.default_rng(0)
        self._computed: dict = {}  # (CONFIGURE, SIM_TRIAL) -> the trial (the fuzz repeats it)
        self._stop = threading.Event()
        self._server = socket.create_server(("127.0.0.1", 0))
        self._server.settimeout(0.05)
        self.url = f"socket://127.0.0.1:{self._server.getsockname()[1]}"
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=HANG_S)
        self._server.close()

    def __enter__(self) -> FakeDevice:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ the server

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                sock, _ = self._server.accept()
            except TimeoutError:
                continue
            with sock:
                sock.settimeout(SEND_TIMEOUT_S)
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                try:
                    _Connection(self, sock).serve()
                except OSError:
                    pass  # the host went away: the next connection
                except Exception as exc:  # noqa: BLE001 - kept for the test to assert on
                    self.errors.append(f"{type(exc).__name__}: {exc}")


class _Connection:
    def __init__(self, device: FakeDevice, sock: socket.socket):
        self.dev, self.sock = device, sock
        self.reader = wire.FrameReader()
        self.tx = 0
        self.cfg = self.sim = None
        self._out: list[bytes] = []

    def serve(self) -> None:
        while not self.dev._stop.is_set():
            if not select.select([self.sock], [], [], 0.05)[0]:
                continue
            data = self.sock.recv(1 << 16)
            if not data:
                return
            for body in self.reader.feed(data):
                self._handle(body)

    def _poll(self) -> None:
        """What the host sent while a trial streams (its ABORT), recorded."""
        while select.select([self.sock], [], [], 0)[0]:
            data = self.sock.recv(1 << 16)
            if not data:
                raise OSError("the host closed the connection")
            for body in self.reader.feed(data):
                if isinstance(body, bytes):
                    self.dev.received.append(wire.decode_frame(body)[0])

    def send(self, item, *, flush: bool = True) -> None:
        """Queue an item's bytes; ``flush``: write what is queued (frames go out in batches,
        as the emulator's do)."""
        if isinstance(item, Bytes):
            self._out.append(item.data)
        else:
            if isinstance(item, Raw):
                msg_type, payload, seq = item.type, item.payload, item.seq
            else:
                msg_type, payload, seq = item.TYPE, item.pack(), None
            if seq is None:
                seq, self.tx = self.tx, (self.tx + 1) & 0xFFFF
            self._out.append(wire.encode_frame(msg_type, seq, payload))
        if flush:
            data, self._out = b"".join(self._out), []
            self.sock.sendall(data)

    def _handle(self, body) -> None:
        if isinstance(body, wire.FrameError):
            return
        msg_type, seq, payload = wire.decode_frame(body)
        self.dev.received.append(msg_type)
        msg = wire.decode_message(msg_type, payload)
        if isinstance(msg, wire.Hello):
            fields = {"major": 1, "minor": 0, "max_frame_bytes": wire.MAX_FRAME_BYTES,
                      "capabilities": CAPABILITIES, "sample_rate_hz": 10_000,
                      "firmware_id": "fake", "plate": plate_tuple(self.dev.plate)}
            fields.update({k: v for k, v in self.dev.hello.items() if k != "seq"})
            self.tx = 0
            self.send(Raw(wire.HELLO_INFO, wire.HelloInfo(**fields).pack(),
                          self.dev.hello.get("seq", 0)))
            self.tx = 1
            return
        if isinstance(msg, wire.Configure):
            self.cfg = msg
        elif isinstance(msg, wire.SimTrial):
            self.sim = msg
        elif isinstance(msg, wire.Ping):
            self.send(wire.Heartbeat(token=msg.token, uptime_ms=0, state=0))
            return
        elif isinstance(msg, wire.Arm):
            self._trial(msg.trial_id, seq)  # computed first, as the emulator does
            return
        self.send(wire.Ack(acked_seq=seq, acked_type=msg_type))

    def _trial(self, trial_id: int, arm_seq: int) -> None:
        dev = self.dev
        dev.trials += 1
        cfg, sim, self.sim = self.cfg, self.sim, None
        key = (cfg, sim) if sim is not None else None
        tr = dev._computed.get(key)
        if tr is None:
            tr = compute_trial(trial_id, cfg, spec_from_config(cfg, dev.plate), sim,
                               dev.plate, dev._rng)
            if key is not None:
                dev._computed = {key: tr}
        self.send(wire.Ack(acked_seq=arm_seq, acked_type=wire.ARM))
        trial = Trial(number=dev.trials, trial_id=trial_id, cfg=cfg, n=tr.n,
                      events={kind: k for k, kind in tr.pending_events})
        trial.frames = frames_of(tr, trial_id)
        fault = dev.faults.get(trial.number)
        items = trial.frames if fault is None else fault(trial.frames, trial)
        for i, item in enumerate(items):
            self.send(item, flush=i % 16 == 15)
            if i % 16 == 15:
                self._poll()
        self.send(Bytes(b""))


def frames_of(tr, trial_id: int) -> list:
    """The frames of a computed trial (as trial ``trial_id``), as the emulator streams them."""
    out, pos, per = [], 0, tr.per_frame
    pending = list(tr.pending_events)
    while pos < tr.records.shape[0]:
        b = min(pos + per, tr.records.shape[0])
        out.append(wire.Samples(trial_id=trial_id, first_sample=pos * tr.stride,
                                stride=tr.stride, channels=tr.channels,
                                values=tr.records[pos:b].copy()))
        last = (b - 1) * tr.stride
        while pending and pending[0][0] <= last:
            k, kind = pending.pop(0)
            out.append(wire.Event(trial_id=trial_id, sample_index=k, kind=kind))
        pos = b
    ks = {kind: k for k, kind in tr.pending_events}
    k1, k2, kr = (ks.get(kind, -1) for kind in (wire.EV_F1, wire.EV_F2, wire.EV_RELEASE))
    flags = (3 if k1 < 0 else (2 if k2 < 0 else 0) | (4 if kr < 0 else 0))
    out.append(wire.Summary(trial_id=trial_id, n_samples=tr.n, k_f1=k1, k_f2=k2,
                            k_release=kr, flags=flags, end_reason=tr.end_reason, overruns=0,
                            busy_mean_us=1.0, busy_max_us=2.0, late_max_us=0.0))
    return out


# ------------------------------------------------------------- helpers for the faults


def samples(frames: list) -> list[wire.Samples]:
    return [f for f in frames if isinstance(f, wire.Samples)]


def summary(frames: list) -> wire.Summary:
    return next(f for f in frames if isinstance(f, wire.Summary))


def set_value(frames: list, sample: int, column: int, value: float) -> list:
    """The frames with record column ``column`` of device sample ``sample`` set (stride 1)."""
    for f in samples(frames):
        if f.first_sample <= sample < f.first_sample + f.values.shape[0] * f.stride:
            f.values[(sample - f.first_sample) // f.stride, column] = value
            return frames
    raise IndexError(sample)


def map_column(frames: list, column: int, fn, *, from_sample: int = 0) -> list:
    """The frames with ``fn`` applied to column ``column`` from a device sample on."""
    for f in samples(frames):
        k = f.first_sample + np.arange(f.values.shape[0]) * f.stride
        rows = k >= from_sample
        f.values[rows, column] = fn(f.values[rows, column])
    return frames


def with_summary(frames: list, **changes) -> list:
    return [replace(f, **changes) if isinstance(f, wire.Summary) else f for f in frames]


def without(frames: list, cls) -> list:
    return [f for f in frames if not isinstance(f, cls)]
