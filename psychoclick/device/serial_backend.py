"""The device over a byte stream: :class:`SerialDevice` speaks docs/wire-protocol.md.

URLs (pyserial's, plus ``serial://``): ``serial:///dev/ttyACM0?baudrate=115200`` (USB CDC:
the baud rate is ignored by the link but accepted), ``socket://127.0.0.1:PORT`` (an emulator
or a network bridge), ``loop://`` (pyserial's loopback, for tests: no device answers).

A trial is CONFIGURE, SIM_TRIAL (only when the device is an emulator), ARM, then the device
streams SAMPLES and EVENT frames until its SUMMARY. The host rebuilds what the device does
not stream (the state and the set-points, from the events and the configuration, with the
click logic of :mod:`psychoclick.device.click`) and computes friction, lateral force and
tactile features with :func:`psychoclick.device.backend.trial_result`, as the simulation
does. Every failure of the link is a :class:`~psychoclick.errors.DeviceError` of one line
that names the URL, the trial and what happened; the next trial reconnects.

The device is untrusted input: before a trial's result exists, every value it sent is
checked (:mod:`psychoclick.device.stream_checks`: finite, within the sensor's and the
actuator's ranges, events that the streamed force reproduces, a summary consistent with
both), and the host's waits and memory are bounded by the trial's ``max_samples``: a
device that never ends a trial is sent ABORT and fails it. A value that breaks a rule is a
:class:`~psychoclick.device.ranges.DeviceDataError`.
"""

from __future__ import annotations

import math
import select
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Self
from urllib.parse import urlsplit

import numpy as np

from psychoclick.device import click, ranges, stream_checks, wire
from psychoclick.device.backend import BackendBase, TrialResult, trial_events, trial_result
from psychoclick.device.press_model import PressProfile
from psychoclick.device.ranges import DeviceDataError
from psychoclick.device.tactile import TactileModel
from psychoclick.device.trial_spec import TrialSpec
from psychoclick.device.urls import serial_options
from psychoclick.errors import DeviceError, ParameterError
from psychoclick.physics.finger import FingerLoad
from psychoclick.physics.plate import ModeParameters, PlateParameters

_READ_BYTES = 1 << 16
#: the smallest max_frame_bytes a hello may give: one record of the hardware stream
MIN_FRAME_BYTES = 64


def open_port(url: str, *, timeout_s: float):
    """A pyserial port for a URL (checked as :func:`psychoclick.device.urls.check_device_url`
    checks it, ``loop://`` allowed), non-blocking reads (the link waits with select)."""
    import serial

    options = serial_options(url)
    try:
        if urlsplit(url).scheme == "serial":
            return serial.Serial(urlsplit(url).path, timeout=0, write_timeout=timeout_s,
                                 exclusive=True, **options)
        return serial.serial_for_url(url, timeout=0, write_timeout=timeout_s)
    except (serial.SerialException, ValueError, OSError) as exc:
        reason = str(exc).removeprefix(f"Could not open port {url}: ")
        raise DeviceError(f"{url}: cannot open ({reason})") from exc


class LinkTimeout(DeviceError):
    """No frame arrived in time."""


class Link:
    """One connection: frames out with sequence numbers, frames in checked (CRC, sequence).

    ``bytes_in`` / ``bytes_out`` count the wire bytes, for the bandwidth figures."""

    def __init__(self, port, *, timeout_s: float):
        self.port = port
        self.timeout_s = timeout_s
        self.reader = wire.FrameReader()
        self._frames: deque[bytes | wire.FrameError] = deque()
        self.tx_seq = 0
        self.rx_expected: int | None = None
        #: the largest body the device may send (its hello's max_frame_bytes)
        self.max_frame_bytes = wire.MAX_FRAME_BYTES
        #: the device speaks a newer minor version: its payloads may be longer than ours
        self.newer = False
        self.bytes_in = self.bytes_out = 0
        try:
            self._fd = port.fileno()
        except (AttributeError, OSError, NotImplementedError):
            self._fd = None  # loop:// has no descriptor: poll it

    def close(self) -> None:
        self.port.close()

    def send(self, msg) -> int:
        """Send a message; returns its sequence number."""
        import serial

        seq = self.tx_seq
        self.tx_seq = (seq + 1) & 0xFFFF
        data = wire.encode_frame(msg.TYPE, seq, msg.pack())
        try:
            self.port.write(data)
        except serial.SerialTimeoutException as exc:
            raise DeviceError(f"the device took no data for {self.timeout_s:g} s (stalled)"
                              ) from exc
        except (serial.SerialException, OSError) as exc:
            raise DeviceError(f"the connection was lost while sending ({exc})") from exc
        self.bytes_out += len(data)
        return seq

    def _read(self, timeout_s: float) -> bytes:
        import serial

        try:
            if self._fd is None:
                self.port.timeout = timeout_s
                data = self.port.read(1)
                return data + self.port.read(self.port.in_waiting) if data else data
            if not select.select([self._fd], [], [], timeout_s)[0]:
                return b""
            data = self.port.read(_READ_BYTES)
        except (serial.SerialException, OSError) as exc:
            raise DeviceError(f"the device closed the connection ({exc})") from exc
        return data

    def receive_frame(self, timeout_s: float | None = None) -> tuple[int, int, bytes]:
        """The next frame as (type, seq, payload), CRC-checked but not sequence-checked."""
        wait = self.timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + wait
        while not self._frames:
            left = deadline - time.monotonic()
            if left <= 0:
                raise LinkTimeout(f"the device stalled: no frame for {wait:g} s")
            data = self._read(left)
            self.bytes_in += len(data)
            self._frames.extend(self.reader.feed(data))
        body = self._frames.popleft()
        if isinstance(body, wire.FrameError):
            raise body
        return wire.decode_frame(body, self.max_frame_bytes)

    def receive(self, timeout_s: float | None = None):
        """The next message, its sequence number checked against the last one."""
        msg_type, seq, payload = self.receive_frame(timeout_s)
        if self.rx_expected is not None and seq != self.rx_expected:
            gap = wire.seq_gap(self.rx_expected, seq)
            raise DeviceError(f"sequence gap: expected frame {self.rx_expected}, got {seq} "
                              f"({gap} frame(s) lost)")
        self.rx_expected = (seq + 1) & 0xFFFF
        return wire.decode_message(msg_type, payload, newer=self.newer)

    def handshake(self) -> wire.HelloInfo:
        """HELLO -> HELLO_INFO: restarts both sequence counters. What arrives before the
        answer (heartbeats of an earlier session, a torn frame) is discarded."""
        self.port.reset_input_buffer()
        self.reader.discard()
        self._frames.clear()
        self.tx_seq, self.rx_expected = 0, None
        self.max_frame_bytes, self.newer = wire.MAX_FRAME_BYTES, False
        self.send(wire.Hello())
        deadline = time.monotonic() + self.timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise DeviceError(f"no answer to HELLO within {self.timeout_s:g} s (is a "
                                  f"psychoclick device there?)")
            try:
                msg_type, seq, payload = self.receive_frame(left)
            except (LinkTimeout, wire.FrameError):
                continue  # a torn frame from before; a timeout is reported above
            if msg_type == wire.HELLO:
                raise DeviceError("the link echoes what the host sends (loop:// or a port in "
                                  "echo mode): no device answers")
            if msg_type == wire.HELLO_INFO:
                hello = wire.HelloInfo.unpack(payload)
                if seq != 0:
                    raise DeviceDataError(f"the device's HELLO_INFO carries seq {seq}, not 0 "
                                          f"(a HELLO restarts both counters)")
                check_hello(hello)
                self.rx_expected = 1
                self.max_frame_bytes = hello.max_frame_bytes
                self.newer = hello.minor > wire.PROTOCOL_MINOR
                return hello


def check_hello(hello: wire.HelloInfo) -> None:
    """A hello the host can trust (docs/wire-protocol.md, HELLO_INFO): frames of 64 to 4096
    bytes, a sample rate, a stored plate that is a plate."""
    if not MIN_FRAME_BYTES <= hello.max_frame_bytes <= wire.MAX_FRAME_BYTES:
        raise DeviceDataError(f"the device's hello gives max_frame_bytes "
                              f"{hello.max_frame_bytes}: must be in [{MIN_FRAME_BYTES}, "
                              f"{wire.MAX_FRAME_BYTES}]")
    if not 1 <= hello.sample_rate_hz <= 1_000_000:
        raise DeviceDataError(f"the device's hello gives sample_rate_hz "
                              f"{hello.sample_rate_hz}: must be in [1, 1000000]")
    if hello.plate is not None:
        stored_plate(hello.plate)


def stored_plate(numbers: tuple[float, ...]) -> PlateParameters:
    """The plate of HELLO_INFO's 8 numbers (DeviceDataError if they are not a plate)."""
    keys = ("resonance_hz", "bandwidth_rad_s", "gain_m_s_per_v", "modal_mass_kg")
    try:
        b, lo = (ModeParameters(**dict(zip(keys, numbers[i:i + 4], strict=True)))
                 for i in (0, 4))
        return PlateParameters(bending=b, longitudinal=lo)
    except ParameterError as exc:
        raise DeviceDataError(f"the device's stored plate is not a plate: {exc}") from exc


def plate_tuple(plate: PlateParameters) -> tuple[float, ...]:
    """The 8 numbers of a plate in HELLO_INFO order."""
    return tuple(float(getattr(m, k)) for m in plate.modes
                 for k in ("resonance_hz", "bandwidth_rad_s", "gain_m_s_per_v", "modal_mass_kg"))


def configure_message(spec: TrialSpec, finger: FingerLoad, *, sample_period_s: float,
                      channels: int, decimation: int, samples_per_frame: int,
                      tail_samples: int, max_samples: int) -> wire.Configure:
    """CONFIGURE for a trial spec (the device's own click logic then runs it)."""
    ub, ul = spec.bending_setpoint, spec.longitudinal_setpoint
    c, codes = spec.controller, click.THRESHOLD_CODES
    flags = ((wire.FLAG_DECOUPLING if c.decoupling else 0)
             | (wire.FLAG_LOAD_COMPENSATION if c.load_compensation else 0)
             | (wire.FLAG_COMPUTATION_DELAY if c.computation_delay else 0)
             | (wire.FLAG_ANTI_WINDUP if c.anti_windup else 0)
             | (wire.FLAG_OPEN_LOOP if spec.open_loop else 0))
    return wire.Configure(
        f1_n=spec.f1_n, f2_n=spec.f2_n, release_n=spec.release_n,
        u_bd_m_s=ub.real, u_bq_m_s=ub.imag, u_ld_m_s=ul.real, u_lq_m_s=ul.imag,
        drive_frequency_hz=spec.drive_frequency_hz, response_time_s=c.response_time_s,
        voltage_limit_v=c.voltage_limit_v,
        finger_bending_n_s_m_at_1n=finger.bending_damping_n_s_m_at_1n,
        finger_longitudinal_n_s_m_at_1n=finger.longitudinal_damping_n_s_m_at_1n,
        finger_force_exponent=finger.force_exponent,
        inversion_delay_samples=int(round(spec.inversion_delay_s / sample_period_s)),
        tail_samples=tail_samples, max_samples=max_samples,
        bending_on=codes[spec.condition.bending_on],
        longitudinal_on=codes[spec.condition.longitudinal_on],
        invert_bending_at=codes[spec.condition.invert_bending_at],
        debounce_samples=click.DEBOUNCE_SAMPLES, controller_flags=flags, channels=channels,
        decimation=decimation, samples_per_frame=samples_per_frame)


@dataclass(kw_only=True, eq=False)
class SerialDevice(BackendBase):
    """A device behind the wire protocol (firmware over USB, or ``psychoclick emulate``).

    plate: the protocol's plate, checked against the one the device stores (None: no check;
    the stored one then bounds the streamed velocities). finger: the controller's finger
    model (load compensation), sent with every trial. timeout_s: the longest silence of the
    device before a trial fails (and between two SAMPLES frames of a trial). ack_timeout_s:
    the longest wait for the answers to a trial's CONFIGURE, SIM_TRIAL and ARM (an emulator
    computes the trial before it acknowledges ARM, and compiles a controller setting the
    first time it runs one). decimation: stream every k-th sample (traces at k x 100 us; 1
    for sessions: the features need 10 kHz). tail_s / max_trial_s: the device ends a trial
    this long after the release, or after max_trial_s in any case (at most 60 s, the
    device's cap; an emulator given the host's press runs it to its end, as the simulation
    does). simulate_press: give an emulator the host's press and seed.
    """

    url: str
    plate: PlateParameters | None = None
    finger: FingerLoad = field(default_factory=FingerLoad)
    tactile: TactileModel = field(default_factory=TactileModel)
    timeout_s: float = 1.0
    ack_timeout_s: float = 30.0
    decimation: int = 1
    samples_per_frame: int = 100
    tail_s: float = 0.1
    max_trial_s: float = 30.0
    simulate_press: bool = True
    name: str = "serial"
    hello: wire.HelloInfo | None = field(default=None, init=False)
    link: Link | None = field(default=None, init=False, repr=False)
    #: the device's SUMMARY of the last trial (events, end reason, real-time figures)
    last_summary: wire.Summary | None = field(default=None, init=False, repr=False)
    _rng: np.random.Generator = field(default_factory=np.random.default_rng, init=False,
                                      repr=False)
    _closed: bool = field(default=False, init=False, repr=False)
    _trial_id: int = field(default=0, init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("timeout_s", "ack_timeout_s"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise DeviceError(f"'{name}' must be > 0 (got {name}={v})")
        if not 1 <= self.decimation <= 1000:
            raise DeviceError(f"'decimation' must be in [1, 1000] (got {self.decimation})")
        if not 1 <= self.samples_per_frame <= 0xFFFF:
            raise DeviceError(f"'samples_per_frame' must be in [1, 65535] (got "
                              f"{self.samples_per_frame})")
        cap_s = wire.DEVICE_MAX_SAMPLES * 1e-4
        for name in ("tail_s", "max_trial_s"):
            v = getattr(self, name)
            if not (0 <= v <= cap_s) or (name == "max_trial_s" and v <= 0):
                raise DeviceError(f"'{name}' must be in {'(' if name == 'max_trial_s' else '['}"
                                  f"0, {cap_s:g}] s, the device's cap (got {name}={v})")
        self._connect()

    @property
    def sample_period_s(self) -> float:
        return 1.0 / self.hello.sample_rate_hz

    @property
    def reproducible(self) -> bool:
        """An emulator given the host's press and seed repeats a trial; hardware cannot."""
        return self.simulate_press and bool(self.hello.capabilities & wire.CAP_SIMULATION)

    def _connect(self) -> None:
        link = Link(open_port(self.url, timeout_s=self.timeout_s), timeout_s=self.timeout_s)
        try:
            hello = link.handshake()
            _check_plate(self.plate, hello.plate)
        except DeviceError as exc:
            link.close()
            raise _same_kind(exc, f"{self.url}: {exc}") from exc
        self.link, self.hello = link, hello

    def _disconnect(self) -> None:
        if self.link is not None:
            self.link.close()
            self.link = None

    def reset(self, *, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)
        self._closed = False
        self._disconnect()
        self._connect()

    def close(self) -> None:
        self._closed = True
        self._disconnect()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def run_trial(self, spec: TrialSpec, press: PressProfile, *, seed: int | None = None
                  ) -> TrialResult:
        """One trial (a device runs one press at a time: ``run_batch`` is
        :class:`~psychoclick.device.backend.BackendBase`'s, one trial after the other);
        a seed drawn as :class:`~psychoclick.device.simulated.SimulatedDevice` draws it."""
        self.check_open()
        return self._run_one(spec, press, self.trial_seed(seed))

    def _run_one(self, spec: TrialSpec, press: PressProfile, seed: int) -> TrialResult:
        if self.link is None:
            try:
                self._connect()
            except DeviceError as exc:
                raise _same_kind(exc, f"{exc} (reconnecting for trial {self._trial_id + 1})") from exc
        self._trial_id += 1
        progress = [0]
        try:
            return self._trial(spec, press, seed, self._trial_id, progress)
        except DeviceError as exc:
            # the link's state is unknown after a failure: the next trial starts afresh
            self._disconnect()
            raise _same_kind(exc, f"{self.url}: trial {self._trial_id}: {exc} (after "
                            f"{progress[0]} sample(s))") from exc

    def _request(self, *msgs) -> None:
        """Send commands back to back and wait for their ACKs, in order (one round trip,
        which on USB is a millisecond or more), at most ``ack_timeout_s`` in all;
        heartbeats pass (without extending that), the first ERROR fails."""
        pending = deque((self.link.send(m), m) for m in msgs)
        deadline = time.monotonic() + self.ack_timeout_s
        while pending:
            left = deadline - time.monotonic()
            try:
                reply = self.link.receive(max(left, 0.0)) if left > 0 else None
            except LinkTimeout:
                reply = None
            if reply is None:
                raise DeviceError(f"no answer to {type(pending[0][1]).__name__} within "
                                  f"{self.ack_timeout_s:g} s (the device stalled)")
            seq, msg = pending[0]
            if isinstance(reply, wire.Ack) and reply.acked_seq == seq:
                if reply.acked_type != msg.TYPE:
                    raise DeviceDataError(f"the ACK of frame {seq} says type "
                                          f"{reply.acked_type:#04x}, the frame was "
                                          f"{type(msg).__name__} ({msg.TYPE:#04x})")
                pending.popleft()
            elif isinstance(reply, wire.Error):
                raise _device_error(reply)
            elif not isinstance(reply, wire.Heartbeat):
                what = (f"ACK of frame {reply.acked_seq}" if isinstance(reply, wire.Ack)
                        else type(reply).__name__)
                raise DeviceDataError(f"unexpected {what} in answer to {type(msg).__name__} "
                                      f"(frame {seq}): each command has one answer, in order")

    def _trial(self, spec: TrialSpec, press: PressProfile, seed: int, trial_id: int,
               progress: list[int]) -> TrialResult:
        hello, period = self.hello, self.sample_period_s
        if not math.isclose(spec.controller.sample_period_s, period, rel_tol=1e-9):
            raise DeviceError(f"the device samples at {hello.sample_rate_hz} Hz; the spec's "
                              f"controller.sample_period_s is {spec.controller.sample_period_s}")
        if spec.open_loop and not hello.capabilities & wire.CAP_OPEN_LOOP:
            raise DeviceError("the device has no open-loop drive (capability open_loop)")
        sim = self.reproducible
        channels = (wire.CH_FORCE | wire.CH_VELOCITY | wire.CH_VOLTAGE
                    | (wire.CH_TRUE_FORCE if sim else 0))
        cfg = configure_message(
            spec, self.finger, sample_period_s=period, channels=channels,
            decimation=self.decimation,
            samples_per_frame=min(self.samples_per_frame, wire.max_samples_per_frame(
                channels, hello.max_frame_bytes)),
            # an emulator runs the press to its end, as the simulation does
            tail_samples=wire.NO_LIMIT if sim else int(round(self.tail_s / period)),
            max_samples=max(1, int(round(self.max_trial_s / period))))
        plate = self._plate()
        commands = [cfg]
        if sim:
            commands.append(wire.SimTrial(
                seed=seed, peak_force_n=press.peak_force_n, press_rate_n_s=press.press_rate_n_s,
                hold_s=press.hold_s, release_rate_n_s=press.release_rate_n_s,
                fidelity=wire.FIDELITIES.index(spec.fidelity)))
        self._check_commands(commands, plate)
        self._request(*commands, wire.Arm(trial_id=trial_id))
        data, events, summary = self._stream(trial_id, cfg, progress)
        self.last_summary = summary
        return self._result(spec, press, seed, cfg, data, events, summary, plate)

    def _plate(self) -> PlateParameters | None:
        """The plate the trial runs on: the protocol's, else the one the device stores."""
        if self.plate is not None or self.hello.plate is None:
            return self.plate
        return stored_plate(self.hello.plate)

    def _check_commands(self, commands, plate: PlateParameters | None) -> None:
        """The host's own commands within the ranges the device checks (docs/wire-protocol.md
        section 4): a spec outside them fails here, naming the field, rather than as the
        device's ERROR bad_value."""
        try:
            for m in commands:
                if isinstance(m, wire.Configure):
                    band = plate.band_hz() if plate is not None else (0.0, math.inf)
                    ranges.check_configure(m, band_hz=band,
                                           sample_rate_hz=self.hello.sample_rate_hz,
                                           capabilities=self.hello.capabilities)
                else:
                    ranges.check_sim_trial(m)
        except ParameterError as exc:
            raise DeviceError(f"the host will not send {type(m).__name__}: {exc}") from exc

    def _stream(self, trial_id: int, cfg: wire.Configure, progress: list[int]):
        """The trial's records (one array), its EVENT frames (kind -> sample) and SUMMARY,
        each frame checked as it arrives (docs/wire-protocol.md section 6). At most
        ``max_samples`` samples are accepted; at most ``timeout_s`` passes between two
        SAMPLES frames, and after the last sample the device may send, before its SUMMARY."""
        d, link = cfg.decimation, self.link
        cap = ranges.effective_max_samples(cfg.max_samples)
        per_frame = cfg.samples_per_frame
        blocks, events, expected = [], {}, 0
        deadline = time.monotonic() + self.timeout_s
        others = set()  # what arrived since the last SAMPLES frame
        while True:
            left = deadline - time.monotonic()
            try:
                msg = link.receive(left) if left > 0 else None
            except LinkTimeout:
                msg = None
            if msg is None:
                if expected >= cap:
                    self._abort(trial_id)
                    raise DeviceDataError(f"no SUMMARY within {self.timeout_s:g} s of sample "
                                          f"{cap}, the last that max_samples allows (ABORT "
                                          f"sent)")
                if others:  # alive, but not streaming: told to stop
                    self._abort(trial_id)
                    raise DeviceError(f"the device stalled: no samples for {self.timeout_s:g} "
                                      f"s (only {', '.join(sorted(others))}; ABORT sent)")
                raise DeviceError(f"the device stalled: no frame for {self.timeout_s:g} s")
            others.add(type(msg).__name__.upper())
            if isinstance(msg, wire.Heartbeat):
                continue  # not a sign of the stream's life: the deadline stays
            if isinstance(msg, wire.Error):
                raise _device_error(msg)
            if isinstance(msg, wire.Ack):
                raise DeviceDataError(f"an ACK of frame {msg.acked_seq} during the trial: each "
                                      f"command has one answer (the ARM had its ACK)")
            if getattr(msg, "trial_id", trial_id) != trial_id:
                raise DeviceDataError(f"a {type(msg).__name__} of trial {msg.trial_id} arrived "
                                      f"during trial {trial_id}")
            if isinstance(msg, wire.Samples):
                count = msg.values.shape[0]
                if (msg.first_sample, msg.stride, msg.channels) != (expected, d, cfg.channels):
                    raise DeviceDataError(f"samples out of order: expected sample {expected} "
                                          f"(stride {d}, channels {cfg.channels:#x}), got "
                                          f"{msg.first_sample} (stride {msg.stride}, channels "
                                          f"{msg.channels:#x})")
                if not 1 <= count <= per_frame:
                    raise DeviceDataError(f"a SAMPLES frame of {count} records: must hold 1 to "
                                          f"samples_per_frame = {per_frame}")
                if expected + (count - 1) * d >= cap:
                    self._abort(trial_id)
                    raise DeviceDataError(f"the device streamed past max_samples = {cap} "
                                          f"samples (ABORT sent)")
                blocks.append(msg.values)
                expected += count * d
                progress[0] = expected
                deadline = time.monotonic() + self.timeout_s
                others.clear()
            elif isinstance(msg, wire.Event):
                _check_event(msg, events, expected)
                events[msg.kind] = msg.sample_index
            elif isinstance(msg, wire.Summary):
                data = (np.concatenate(blocks) if blocks else
                        np.zeros((0, wire.record_width(cfg.channels)), np.float32))
                return data, events, msg
            else:
                raise DeviceDataError(f"unexpected {type(msg).__name__} during a trial")

    def _abort(self, trial_id: int) -> None:
        """ABORT a trial the device does not end, and wait up to ``timeout_s`` for its ACK,
        what arrives meanwhile discarded (closing the link at once could lose the ABORT:
        a TCP reset drops what the device had not read). Best effort: the trial fails."""
        try:
            seq = self.link.send(wire.Abort(trial_id=trial_id))
            deadline = time.monotonic() + self.timeout_s
            while (left := deadline - time.monotonic()) > 0:
                reply = self.link.receive(left)
                if isinstance(reply, wire.Ack) and reply.acked_seq == seq:
                    return
        except DeviceError:
            pass

    def _result(self, spec, press, seed, cfg: wire.Configure, data: np.ndarray,
                events: dict[int, int], summary: wire.Summary,
                plate: PlateParameters | None) -> TrialResult:
        d, period = cfg.decimation, self.sample_period_s
        n = summary.n_samples
        # every value checked before any result exists (docs/wire-protocol.md section 6)
        stream_checks.check_summary(summary, events, data.shape[0] * d, cfg,
                                    self.hello.capabilities)
        stream_checks.check_values(data, cfg.channels, d, stream_checks.stream_limits(cfg, plate))
        cols = wire.channel_columns(cfg.channels)
        force = data[:, cols[wire.CH_FORCE]].astype(np.float64).ravel()
        if d == 1:  # a decimated stream does not hold every reading the device compared
            stream_checks.check_events(force, summary.k_f1, summary.k_f2, summary.k_release,
                                       f1_n=cfg.f1_n, f2_n=cfg.f2_n, release_n=cfg.release_n,
                                       debounce=cfg.debounce_samples)
        ev = click.ClickEvents(k_f1=_k(summary.k_f1), k_f2=_k(summary.k_f2),
                               k_release=_k(summary.k_release),
                               flags=click.flags_from_bits(summary.flags))
        true = (data[:, cols[wire.CH_TRUE_FORCE]].astype(np.float64).ravel()
                if wire.CH_TRUE_FORCE in cols else force)
        u = data[:, cols[wire.CH_VELOCITY]].astype(np.float64)
        v = data[:, cols[wire.CH_VOLTAGE]].astype(np.float64)
        # the device ran this configuration's click logic: its set-points follow the events
        setpoints = click.drive_commands(spec, ev, n, period)[0][::d]
        if d == 1:
            return trial_result(spec=spec, press=press, seed=seed, sample_period_s=period,
                                events=ev, force_true_n=true, force_n=force,
                                setpoints_m_s=setpoints, u_m_s=u, v_v=v, tactile=self.tactile)
        # decimated: the traces and features at k x 100 us, the event times exact
        ev_d = click.ClickEvents(**{k: None if getattr(ev, k) is None else getattr(ev, k) // d
                                    for k in ("k_f1", "k_f2", "k_release")}, flags=ev.flags)
        res = trial_result(spec=spec, press=press, seed=seed, sample_period_s=period * d,
                           events=ev_d, force_true_n=true, force_n=force,
                           setpoints_m_s=setpoints, u_m_s=u, v_v=v, tactile=self.tactile)
        from dataclasses import replace

        return replace(res, events=trial_events(ev, period))


def _check_event(msg: wire.Event, events: dict[int, int], received: int) -> None:
    """An EVENT in its place: a known kind, once, in the order f1, f2, release at later
    samples, after the SAMPLES frame that holds its sample."""
    names = stream_checks._EVENT_NAMES
    name = names.get(msg.kind)
    if msg.kind not in (wire.EV_F1, wire.EV_F2, wire.EV_RELEASE):
        raise DeviceDataError(f"an EVENT of kind {msg.kind}"
                              + (f" ({name}: the host sent no SETPOINT)" if name else "")
                              + ": must be 1 (f1), 2 (f2) or 3 (release)")
    if msg.kind in events:
        raise DeviceDataError(f"event {name} twice (samples {events[msg.kind]} and "
                              f"{msg.sample_index}): each fires once per trial")
    if msg.kind != wire.EV_F1 and wire.EV_F1 not in events:
        raise DeviceDataError(f"event {name} at sample {msg.sample_index} before any f1")
    if msg.kind == wire.EV_F2 and wire.EV_RELEASE in events:
        raise DeviceDataError(f"event f2 at sample {msg.sample_index} after the release")
    last = max(events.values(), default=-1)
    if msg.sample_index <= last:
        raise DeviceDataError(f"event {name} at sample {msg.sample_index}: must come after "
                              f"the events before it (sample {last})")
    if msg.sample_index >= received:
        raise DeviceDataError(f"event {name} at sample {msg.sample_index} arrived before its "
                              f"sample ({received} streamed): an EVENT follows the SAMPLES "
                              f"frame that holds it")


def _same_kind(exc: DeviceError, text: str) -> DeviceError:
    """A failure said again with its context (URL, trial): a DeviceDataError stays one, so
    a caller can tell a device that broke a rule from a link that failed."""
    return (DeviceDataError if isinstance(exc, DeviceDataError) else DeviceError)(text)


def _k(k: int) -> int | None:
    return None if k < 0 else int(k)


def _device_error(err: wire.Error) -> DeviceError:
    text = f": {wire.printable(err.text)}" if err.text else ""
    return DeviceError(f"the device reported {err.name}{text}")


def _check_plate(expected: PlateParameters | None, stored: tuple[float, ...] | None) -> None:
    """A device that stores its plate must store the protocol's (the session records it)."""
    if expected is None or stored is None:
        return
    want = plate_tuple(expected)
    names = [f"{m}.{k}" for m in ("bending", "longitudinal")
             for k in ("resonance_hz", "bandwidth_rad_s", "gain_m_s_per_v", "modal_mass_kg")]
    for name, a, b in zip(names, want, stored, strict=True):
        if a != b:
            raise DeviceError(f"the device's stored plate differs from the protocol's: {name} "
                              f"is {b:g} on the device, {a:g} in the protocol")


def open_serial(url: str, *, plate: PlateParameters | None = None,
                finger: FingerLoad | None = None, **options) -> SerialDevice:
    """The ``serial`` entry point of ``psychoclick.backends``."""
    return SerialDevice(url=url, plate=plate, finger=finger or FingerLoad(), **options)
