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
"""

from __future__ import annotations

import math
import select
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Self
from urllib.parse import urlsplit

import numpy as np

from psychoclick.device import click, wire
from psychoclick.device.backend import TrialResult, trial_events, trial_result
from psychoclick.device.press_model import PressProfile
from psychoclick.device.tactile import TactileModel
from psychoclick.device.trial_spec import TrialSpec
from psychoclick.device.urls import serial_options
from psychoclick.errors import DeviceError
from psychoclick.physics.finger import FingerLoad
from psychoclick.physics.plate import PlateParameters

_READ_BYTES = 1 << 16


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
        return wire.decode_frame(body)

    def receive(self, timeout_s: float | None = None):
        """The next message, its sequence number checked against the last one."""
        msg_type, seq, payload = self.receive_frame(timeout_s)
        if self.rx_expected is not None and seq != self.rx_expected:
            gap = wire.seq_gap(self.rx_expected, seq)
            raise DeviceError(f"sequence gap: expected frame {self.rx_expected}, got {seq} "
                              f"({gap} frame(s) lost)")
        self.rx_expected = (seq + 1) & 0xFFFF
        return wire.decode_message(msg_type, payload)

    def handshake(self) -> wire.HelloInfo:
        """HELLO -> HELLO_INFO: restarts both sequence counters. What arrives before the
        answer (heartbeats of an earlier session, a torn frame) is discarded."""
        self.port.reset_input_buffer()
        self.reader.discard()
        self._frames.clear()
        self.tx_seq, self.rx_expected = 0, None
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
                self.rx_expected = (seq + 1) & 0xFFFF
                hello = wire.HelloInfo.unpack(payload)
                if hello.sample_rate_hz <= 0 or wire.max_samples_per_frame(
                        wire.CH_FORCE | wire.CH_VELOCITY | wire.CH_VOLTAGE,
                        hello.max_frame_bytes) < 1:
                    raise DeviceError(f"the device's hello is not usable (sample rate "
                                      f"{hello.sample_rate_hz} Hz, frames of at most "
                                      f"{hello.max_frame_bytes} bytes)")
                return hello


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
class SerialDevice:
    """A device behind the wire protocol (firmware over USB, or ``psychoclick emulate``).

    plate: the protocol's plate, checked against the one the device stores (None: no check).
    finger: the controller's finger model (load compensation), sent with every trial.
    timeout_s: the longest silence of the device before a trial fails. decimation: stream
    every k-th sample (traces at k x 100 us; 1 for sessions: the features need 10 kHz).
    tail_s / max_trial_s: the device ends a trial this long after the release, or after
    max_trial_s in any case (an emulator given the host's press runs it to its end, as the
    simulation does). simulate_press: give an emulator the host's press and seed.
    """

    url: str
    plate: PlateParameters | None = None
    finger: FingerLoad = field(default_factory=FingerLoad)
    tactile: TactileModel = field(default_factory=TactileModel)
    timeout_s: float = 1.0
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
        if not (self.timeout_s > 0 and math.isfinite(self.timeout_s)):
            raise DeviceError(f"'timeout_s' must be > 0 (got timeout_s={self.timeout_s})")
        if not 1 <= self.decimation <= 1000:
            raise DeviceError(f"'decimation' must be in [1, 1000] (got {self.decimation})")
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
            raise DeviceError(f"{self.url}: {exc}") from exc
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
        return self.run_batch([spec], [press], [seed])[0]

    def run_batch(self, specs: Sequence[TrialSpec], presses: Sequence[PressProfile],
                  seeds: Sequence[int | None]) -> list[TrialResult]:
        """The trials one after the other (a device runs one press at a time); seeds drawn
        as :class:`~psychoclick.device.simulated.SimulatedDevice` draws them."""
        if self._closed:
            raise DeviceError("the device is closed: call reset() before running trials")
        if not (len(specs) == len(presses) == len(seeds)):
            raise DeviceError(f"run_batch needs as many presses and seeds as specs (got "
                              f"{len(specs)}, {len(presses)}, {len(seeds)})")
        seeds = [int(self._rng.integers(2**63)) if s is None else int(s) for s in seeds]
        return [self._run_one(sp, pr, sd) for sp, pr, sd in zip(specs, presses, seeds,
                                                               strict=True)]

    def _run_one(self, spec: TrialSpec, press: PressProfile, seed: int) -> TrialResult:
        if self.link is None:
            try:
                self._connect()
            except DeviceError as exc:
                raise DeviceError(f"{exc} (reconnecting for trial {self._trial_id + 1})") from exc
        self._trial_id += 1
        progress = [0]
        try:
            return self._trial(spec, press, seed, self._trial_id, progress)
        except DeviceError as exc:
            # the link's state is unknown after a failure: the next trial starts afresh
            self._disconnect()
            raise DeviceError(f"{self.url}: trial {self._trial_id}: {exc} (after "
                              f"{progress[0]} sample(s))") from exc

    def _request(self, *msgs) -> None:
        """Send commands back to back and wait for their ACKs, in order (one round trip,
        which on USB is a millisecond or more); heartbeats pass, the first ERROR fails."""
        pending = deque((self.link.send(m), type(m).__name__) for m in msgs)
        while pending:
            reply = self.link.receive()
            if isinstance(reply, wire.Ack) and reply.acked_seq == pending[0][0]:
                pending.popleft()
            elif isinstance(reply, wire.Error):
                raise _device_error(reply)
            elif not isinstance(reply, wire.Heartbeat):
                raise DeviceError(f"unexpected {type(reply).__name__} in answer to "
                                  f"{pending[0][1]}")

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
            max_samples=int(round(self.max_trial_s / period)))
        commands = [cfg]
        if sim:
            commands.append(wire.SimTrial(
                seed=seed, peak_force_n=press.peak_force_n, press_rate_n_s=press.press_rate_n_s,
                hold_s=press.hold_s, release_rate_n_s=press.release_rate_n_s,
                fidelity=wire.FIDELITIES.index(spec.fidelity)))
        self._request(*commands, wire.Arm(trial_id=trial_id))
        blocks, events, summary = self._stream(trial_id, cfg, progress)
        self.last_summary = summary
        return self._result(spec, press, seed, cfg, np.concatenate(blocks) if blocks else
                            np.zeros((0, wire.record_width(channels)), np.float32),
                            events, summary)

    def _stream(self, trial_id: int, cfg: wire.Configure, progress: list[int]):
        blocks, events, expected = [], {}, 0
        while True:
            msg = self.link.receive()
            if isinstance(msg, wire.Heartbeat | wire.Ack):
                continue
            if isinstance(msg, wire.Error):
                raise _device_error(msg)
            if getattr(msg, "trial_id", trial_id) != trial_id:
                raise DeviceError(f"a {type(msg).__name__} of trial {msg.trial_id} arrived "
                                  f"during trial {trial_id}")
            if isinstance(msg, wire.Samples):
                if (msg.first_sample, msg.stride, msg.channels) != (expected, cfg.decimation,
                                                                    cfg.channels):
                    raise DeviceError(f"samples out of order: expected sample {expected} "
                                      f"(stride {cfg.decimation}, channels {cfg.channels:#x}), "
                                      f"got {msg.first_sample} (stride {msg.stride}, "
                                      f"channels {msg.channels:#x})")
                blocks.append(msg.values)
                expected += msg.values.shape[0] * cfg.decimation
                progress[0] = expected
            elif isinstance(msg, wire.Event):
                events[msg.kind] = msg.sample_index
            elif isinstance(msg, wire.Summary):
                return blocks, events, msg
            else:
                raise DeviceError(f"unexpected {type(msg).__name__} during a trial")

    def _result(self, spec, press, seed, cfg: wire.Configure, data: np.ndarray,
                events: dict[int, int], summary: wire.Summary) -> TrialResult:
        d, period = cfg.decimation, self.sample_period_s
        n = summary.n_samples
        if data.shape[0] != -(-n // d):
            raise DeviceError(f"the summary counts {n} samples, {data.shape[0]} records "
                              f"arrived (stride {d})")
        ks = {wire.EV_F1: summary.k_f1, wire.EV_F2: summary.k_f2,
              wire.EV_RELEASE: summary.k_release}
        for kind, k in ks.items():
            if events.get(kind, -1) != k:
                raise DeviceError(f"event {kind} at sample {events.get(kind)} disagrees with "
                                  f"the summary ({k})")
        ev = click.ClickEvents(k_f1=_k(summary.k_f1), k_f2=_k(summary.k_f2),
                               k_release=_k(summary.k_release),
                               flags=click.flags_from_bits(summary.flags))
        cols = wire.channel_columns(cfg.channels)
        force = data[:, cols[wire.CH_FORCE]].astype(np.float64).ravel()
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


def _k(k: int) -> int | None:
    return None if k < 0 else int(k)


def _device_error(err: wire.Error) -> DeviceError:
    text = f": {err.text}" if err.text else ""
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
