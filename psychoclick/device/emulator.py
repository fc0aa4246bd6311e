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

Faults (test only, ``--fault``): ``corrupt-after=N`` (frame N+1 has a flipped byte),
``drop-after=N`` (frame N+1 is not sent, its sequence number is used), ``stall-after=N``
(nothing is sent after frame N, the connection stays open), ``close-after=N`` (the
connection is closed after frame N), ``version=V`` (the hello says protocol V). Frames are
counted over the process's life, so a fault strikes once and a host that reconnects after
it finds the device as it was (a stall or a close lasts, as a dead device does).
"""

from __future__ import annotations

import math
import os
import select
import socket
import threading
import time
import tty
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from psychoclick.device import click, wire
from psychoclick.device.press_model import PressModel, PressProfile
from psychoclick.device.serial_backend import plate_tuple
from psychoclick.device.simulated import SimulatedDevice
from psychoclick.device.trial_spec import Condition, TrialSpec
from psychoclick.errors import ParameterError, PsychoclickError
from psychoclick.physics.controller import SAMPLE_PERIOD_S, ControllerSettings
from psychoclick.physics.finger import FingerLoad
from psychoclick.physics.loop import simulate
from psychoclick.physics.plate import PlateParameters

HEARTBEAT_S = 0.25
#: a frame begun and not ended within this is discarded (resynchronises on a torn frame)
PARTIAL_FRAME_S = 0.1
#: a frame that leaves later than this after its last sample counts as an overrun
OVERRUN_S = 1e-3
#: at max speed, frames written at once (then the host's frames are read)
MAX_BATCH_FRAMES = 16
THRESHOLDS = ("f1", "f2", "never")
FAULT_KEYS = ("corrupt-after", "drop-after", "stall-after", "close-after", "version")


@dataclass(frozen=True, kw_only=True)
class Faults:
    """Injected faults (module docstring); None: off."""

    corrupt_after: int | None = None
    drop_after: int | None = None
    stall_after: int | None = None
    close_after: int | None = None
    version: int | None = None


def parse_faults(texts: Sequence[str]) -> Faults:
    """``["drop-after=50", ...]`` -> :class:`Faults` (ParameterError naming a bad one)."""
    values = {}
    for text in texts:
        key, _, value = text.partition("=")
        if key not in FAULT_KEYS or not value.isdigit():
            raise ParameterError(f"'--fault' must be KEY=N with KEY one of {FAULT_KEYS} "
                                 f"(got {text!r})")
        values[key.replace("-", "_")] = int(value)
    return Faults(**values)


@dataclass(frozen=True, kw_only=True)
class EmulatorSettings:
    plate: PlateParameters = field(default_factory=PlateParameters)
    speed: Literal["realtime", "max"] = "realtime"
    faults: Faults = field(default_factory=Faults)
    firmware_id: str = "psychoclick-emulator"


class Unsupported(ParameterError):
    """A valid configuration the emulator cannot run (ERROR unsupported)."""


class _Closed(Exception):
    """The connection ended (the host closed it, or a close-after fault)."""


class Connection:
    """A byte stream to the host: a TCP socket or a pty master."""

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
            raise _Closed from exc


@dataclass(kw_only=True, eq=False)
class _Trial:
    """A trial being streamed: the simulated traces and how far they went out."""

    trial_id: int
    spec: TrialSpec
    device: SimulatedDevice
    events: click.ClickEvents
    force_true_n: np.ndarray
    setpoints_m_s: np.ndarray
    records: np.ndarray  # (ceil(n / stride), width) float32, what goes on the wire
    n: int  # device samples streamed
    stride: int
    per_frame: int
    channels: int
    end_reason: int
    pending_events: list[tuple[int, int]]  # (sample, kind), in order
    sent_events: dict[int, int] = field(default_factory=dict)
    pos: int = 0  # next record to send
    t0: float = 0.0
    busy_s: float = 0.0
    busy_max_s: float = 0.0
    late_max_s: float = 0.0
    overruns: int = 0


class DeviceSession:
    """One connection's protocol state: sequence counters, configured trial, streaming."""

    def __init__(self, conn: Connection, settings: EmulatorSettings, *,
                 frames_sent: list[int] | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.conn, self.settings, self.clock = conn, settings, clock
        # frames sent by the process (the faults count them): shared by its connections
        self._count = [0] if frames_sent is None else frames_sent
        self.realtime = settings.speed == "realtime"
        self.major = settings.faults.version or wire.PROTOCOL_MAJOR
        self.reader = wire.FrameReader()
        self.tx_seq, self.rx_expected = 0, None
        self._out: list[bytes] = []
        self.in_session = self.version_ok = False
        self.config: wire.Configure | None = None
        self.spec: TrialSpec | None = None
        self.sim: wire.SimTrial | None = None
        self.trial: _Trial | None = None
        self.rng = np.random.default_rng()
        self.started = clock()
        self.next_heartbeat = self.last_rx = self.started

    # ------------------------------------------------------------------ the loop

    def serve(self) -> None:
        """Until the host closes the connection."""
        try:
            while True:
                now = self.clock()
                wait = max(0.0, self._wake_time(now) - now)
                if select.select([self.conn], [], [], wait)[0]:
                    data = self.conn.recv()
                    if not data:
                        return
                    self.last_rx = self.clock()
                    for item in self.reader.feed(data):
                        self._handle(item)
                elif self.reader.pending and self.clock() - self.last_rx > PARTIAL_FRAME_S:
                    self.reader.discard()
                self._tick(self.clock())
                self._flush()
        except _Closed:
            return

    def _wake_time(self, now: float) -> float:
        tr = self.trial
        if tr is not None:
            return self._due(tr) if self.realtime else now
        wake = self.next_heartbeat if self.in_session else now + 1.0
        return min(wake, self.last_rx + PARTIAL_FRAME_S) if self.reader.pending else wake

    def _due(self, tr: _Trial) -> float:
        """When the next frame may leave: once its last sample's period is over."""
        last = (min(tr.pos + tr.per_frame, tr.records.shape[0]) - 1) * tr.stride
        return tr.t0 + (last + 1) * SAMPLE_PERIOD_S

    def _tick(self, now: float) -> None:
        if self.trial is not None:
            self._stream(now)
        elif self.in_session and now >= self.next_heartbeat:
            self.next_heartbeat = now + HEARTBEAT_S
            state = wire.STATE_CONFIGURED if self.config else wire.STATE_IDLE
            self._send(wire.Heartbeat(token=0, uptime_ms=self._uptime_ms(), state=state))

    def _uptime_ms(self) -> int:
        return int((self.clock() - self.started) * 1000) & 0xFFFFFFFF

    # ------------------------------------------------------------------ sending

    def _send(self, msg) -> None:
        self._send_payload(msg.TYPE, msg.pack())

    def _send_payload(self, msg_type: int, payload: bytes) -> None:
        f = self.settings.faults
        seq, self.tx_seq = self.tx_seq, (self.tx_seq + 1) & 0xFFFF
        self._count[0] += 1
        k = self._count[0]
        if f.close_after is not None and k > f.close_after:
            self._flush()
            raise _Closed
        if (f.stall_after is not None and k > f.stall_after) or k - 1 == f.drop_after:
            return
        data = wire.encode_frame(msg_type, seq, payload)
        if k - 1 == f.corrupt_after:
            data = _corrupt(data)
        self._out.append(data)

    def _flush(self) -> None:
        """Send the frames of this turn of the loop in one write (fewer system calls)."""
        if self._out:
            data, self._out = b"".join(self._out), []
            self.conn.send(data)

    def _error(self, code: int, text: str, ref_seq: int = 0, ref_type: int = 0) -> None:
        self._send(wire.Error(code=code, ref_seq=ref_seq, ref_type=ref_type, text=text))

    # ------------------------------------------------------------------ receiving

    def _handle(self, item: bytes | wire.FrameError) -> None:
        try:
            if isinstance(item, wire.FrameError):
                raise item
            msg_type, seq, payload = wire.decode_frame(item)
        except wire.FrameError as exc:
            # the frame is lost and may have been a command: a streaming trial stops
            self._error(exc.code, str(exc))
            self._abort()
            return
        if msg_type == wire.HELLO:
            self._hello(seq, payload)
            return
        if not self.in_session:
            self._error(wire.E_BAD_STATE, "send HELLO first", seq, msg_type)
            return
        if seq != self.rx_expected:
            self._error(wire.E_SEQUENCE_GAP, f"expected frame {self.rx_expected}, got {seq}",
                        seq, msg_type)
            self._abort()
            self.config = self.spec = self.sim = None
        self.rx_expected = (seq + 1) & 0xFFFF
        if not self.version_ok:
            self._error(wire.E_VERSION, f"the device speaks protocol {self.major}", seq, msg_type)
            return
        try:
            self._command(msg_type, seq, payload)
        except wire.FrameError as exc:
            self._error(exc.code, str(exc), seq, msg_type)
        except Unsupported as exc:
            self._error(wire.E_UNSUPPORTED, str(exc), seq, msg_type)
        except PsychoclickError as exc:
            self._error(wire.E_BAD_VALUE, str(exc), seq, msg_type)

    def _hello(self, seq: int, payload: bytes) -> None:
        hello = wire.Hello.unpack(payload) if len(payload) == 4 else None
        self._abort()
        self.tx_seq, self.rx_expected = 0, (seq + 1) & 0xFFFF
        self.in_session = True
        self.version_ok = hello is not None and hello.major == self.major
        self.config = self.spec = self.sim = None
        caps = (wire.CAP_SIMULATION | wire.CAP_LIVE_SETPOINT | wire.CAP_OPEN_LOOP
                | wire.CAP_SETPOINT_CHANNEL)
        self._send(wire.HelloInfo(major=self.major, minor=wire.PROTOCOL_MINOR,
                                  max_frame_bytes=wire.MAX_FRAME_BYTES, capabilities=caps,
                                  sample_rate_hz=round(1 / SAMPLE_PERIOD_S),
                                  firmware_id=f"{self.settings.firmware_id} "
                                              f"({self.settings.speed})",
                                  plate=plate_tuple(self.settings.plate)))
        if not self.version_ok:
            self._error(wire.E_VERSION, f"the device speaks protocol {self.major}", seq,
                        wire.HELLO)

    def _command(self, msg_type: int, seq: int, payload: bytes) -> None:
        msg = wire.decode_message(msg_type, payload)
        streaming = self.trial is not None
        if isinstance(msg, wire.Configure):
            if streaming:
                return self._error(wire.E_BAD_STATE, "CONFIGURE during a trial", seq, msg_type)
            self.spec, self.config = _spec_from_config(msg), msg
        elif isinstance(msg, wire.SimTrial):
            if msg.fidelity >= len(wire.FIDELITIES):
                return self._error(wire.E_BAD_VALUE, f"fidelity {msg.fidelity}", seq, msg_type)
            _press(msg)  # validates
            self.sim = msg
        elif isinstance(msg, wire.Arm):
            if streaming or self.config is None:
                return self._error(wire.E_BAD_STATE, "ARM needs a CONFIGURE and no trial "
                                   "streaming", seq, msg_type)
            trial = self._compute(msg.trial_id)
            self._send(wire.Ack(acked_seq=seq, acked_type=msg_type))
            trial.t0 = self.clock()
            self.trial = trial
            return
        elif isinstance(msg, wire.Abort):
            if streaming and msg.trial_id == self.trial.trial_id:
                self._finish(wire.END_ABORTED)
        elif isinstance(msg, wire.Setpoint):
            if streaming:
                self._live_setpoint(msg, seq)
            elif self.config is not None:
                cfg = replace(self.config, u_bd_m_s=msg.u_bd_m_s, u_bq_m_s=msg.u_bq_m_s,
                              u_ld_m_s=msg.u_ld_m_s, u_lq_m_s=msg.u_lq_m_s)
                self.spec, self.config = _spec_from_config(cfg), cfg
        elif isinstance(msg, wire.Ping):
            self._send(wire.Heartbeat(token=msg.token, uptime_ms=self._uptime_ms(),
                                      state=wire.STATE_STREAMING if streaming else
                                      wire.STATE_CONFIGURED if self.config else wire.STATE_IDLE))
            return
        else:
            return self._error(wire.E_UNKNOWN_TYPE, f"{type(msg).__name__} is not a command",
                               seq, msg_type)
        self._send(wire.Ack(acked_seq=seq, acked_type=msg_type))

    # ------------------------------------------------------------------ trials

    def _compute(self, trial_id: int) -> _Trial:
        cfg, sim = self.config, self.sim
        self.sim = None  # a SIM_TRIAL is for the next trial only
        if sim is not None:
            seed, press = sim.seed, _press(sim)
            spec = replace(self.spec, fidelity=wire.FIDELITIES[sim.fidelity])
        else:  # nobody said how the emulated finger presses: a typical press of the model
            pm = PressModel()
            seed = int(self.rng.integers(2**63))
            press = pm.press(pm.participant_typical(self.rng), self.rng)
            spec = self.spec
        finger = FingerLoad(bending_damping_n_s_m_at_1n=cfg.finger_bending_n_s_m_at_1n,
                            longitudinal_damping_n_s_m_at_1n=cfg.finger_longitudinal_n_s_m_at_1n,
                            force_exponent=cfg.finger_force_exponent)
        device = SimulatedDevice(plate=self.settings.plate, finger=finger)
        r = device.run_trial(spec, press, seed=seed)
        k = {name: None if t is None else int(round(t / SAMPLE_PERIOD_S))
             for name, t in (("k_f1", r.events.t_f1_s), ("k_f2", r.events.t_f2_s),
                             ("k_release", r.events.t_release_s))}
        # the trial ends when the emulated press is over, or tail_samples after the
        # release, or after max_samples, whichever comes first
        n, end_reason = r.force_n.size, wire.END_PRESS_OVER
        if k["k_release"] is not None and cfg.tail_samples != wire.NO_LIMIT:
            if k["k_release"] + 1 + cfg.tail_samples < n:
                n, end_reason = k["k_release"] + 1 + cfg.tail_samples, wire.END_RELEASED
        if cfg.max_samples < n:
            n, end_reason = cfg.max_samples, wire.END_MAX_SAMPLES
        events = click.ClickEvents(**k, flags=r.events.flags)
        pending = sorted((v, kind) for kind, v in ((wire.EV_F1, k["k_f1"]),
                                                   (wire.EV_F2, k["k_f2"]),
                                                   (wire.EV_RELEASE, k["k_release"]))
                         if v is not None and v < n)
        columns = {wire.CH_FORCE: r.force_n[:, None], wire.CH_VELOCITY: r.u_m_s,
                   wire.CH_VOLTAGE: r.v_v, wire.CH_SETPOINT: r.setpoints_m_s,
                   wire.CH_TRUE_FORCE: r.force_true_n[:, None]}
        d = cfg.decimation
        records = np.ascontiguousarray(np.hstack(
            [columns[bit][:n:d] for bit in wire.CHANNEL_WIDTHS if cfg.channels & bit]),
            dtype="<f4")
        return _Trial(trial_id=trial_id, spec=spec, device=device, events=events,
                      force_true_n=r.force_true_n, setpoints_m_s=r.setpoints_m_s.copy(),
                      records=records, n=n, stride=d, channels=cfg.channels,
                      per_frame=min(cfg.samples_per_frame,
                                    wire.max_samples_per_frame(cfg.channels)),
                      end_reason=end_reason,
                      pending_events=pending)

    def _stream(self, now: float) -> None:
        """Send the frames that are due (realtime) or a batch of frames (max); the time from
        the first frame to the written batch is the work of its sample periods."""
        tr = self.trial
        start, periods = self.clock(), 0
        while tr.pos < tr.records.shape[0]:
            due = self._due(tr)
            if self.realtime:
                late = self.clock() - due
                if late < 0:
                    break
                tr.late_max_s = max(tr.late_max_s, late)
                tr.overruns += late > OVERRUN_S
            elif len(self._out) >= MAX_BATCH_FRAMES:
                break  # the host's frames are read between two batches
            b = min(tr.pos + tr.per_frame, tr.records.shape[0])
            self._send_payload(wire.SAMPLES, wire.Samples.payload(
                tr.trial_id, tr.pos * tr.stride, tr.stride, tr.channels, tr.records[tr.pos:b]))
            last = (b - 1) * tr.stride
            while tr.pending_events and tr.pending_events[0][0] <= last:
                k, kind = tr.pending_events.pop(0)
                tr.sent_events[kind] = k
                self._send(wire.Event(trial_id=tr.trial_id, sample_index=k, kind=kind))
            periods += (b - tr.pos) * tr.stride
            tr.pos = b
        self._flush()
        if periods:
            busy = self.clock() - start
            tr.busy_s += busy
            tr.busy_max_s = max(tr.busy_max_s, busy / periods)
        if tr.pos >= tr.records.shape[0]:
            self._finish(tr.end_reason)

    def _finish(self, end_reason: int) -> None:
        tr, self.trial = self.trial, None
        self.next_heartbeat = self.clock() + HEARTBEAT_S
        sent = (tr.pos - 1) * tr.stride + 1 if tr.pos else 0
        n = tr.n if tr.pos == tr.records.shape[0] else sent
        # the flags of the events that streamed, as click.detect_events sets them (no f1:
        # no_f1 and no_f2 only); for a whole trial, the simulation's own flags
        bits = dict(click.FLAG_BITS)
        sent_ev = tr.sent_events
        if wire.EV_F1 not in sent_ev:
            flags = bits["no_f1"] | bits["no_f2"]
        else:
            flags = ((bits["no_f2"] if wire.EV_F2 not in sent_ev else 0)
                     | (bits["no_release"] if wire.EV_RELEASE not in sent_ev else 0))
        self._send(wire.Summary(
            trial_id=tr.trial_id, n_samples=n, k_f1=sent_ev.get(wire.EV_F1, -1),
            k_f2=sent_ev.get(wire.EV_F2, -1), k_release=sent_ev.get(wire.EV_RELEASE, -1),
            flags=flags,
            end_reason=end_reason, overruns=tr.overruns,
            busy_mean_us=1e6 * tr.busy_s / max(n, 1), busy_max_us=1e6 * tr.busy_max_s,
            late_max_us=1e6 * tr.late_max_s))

    def _abort(self) -> None:
        if self.trial is not None:
            self._finish(wire.END_ABORTED)

    def _live_setpoint(self, msg: wire.Setpoint, seq: int) -> None:
        """Re-simulate the trial with the new set-points from the next unmeasured sample."""
        tr = self.trial
        if tr.spec.open_loop:
            return self._error(wire.E_UNSUPPORTED, "live set-points in open loop", seq,
                               wire.SETPOINT)
        k = tr.pos * tr.stride
        if self.realtime:
            k = max(k, math.floor((self.clock() - tr.t0) / SAMPLE_PERIOD_S) + 1)
        cfg = replace(self.config, u_bd_m_s=msg.u_bd_m_s, u_bq_m_s=msg.u_bq_m_s,
                      u_ld_m_s=msg.u_ld_m_s, u_lq_m_s=msg.u_lq_m_s)
        new = _spec_from_config(cfg)
        n_full = tr.force_true_n.size
        cmd_new, enable = click.drive_commands(new, tr.events, n_full, SAMPLE_PERIOD_S)
        tr.setpoints_m_s[k:] = cmd_new[k:]
        dev = tr.device
        res = simulate(dev.plate, tr.setpoints_m_s, enable=enable, force_n=tr.force_true_n,
                       drive_frequency_hz=tr.spec.drive_frequency_hz, settings=tr.spec.controller,
                       finger=dev.finger, fidelity=tr.spec.fidelity, parallel=False)
        columns = {wire.CH_FORCE: None, wire.CH_VELOCITY: res.u_m_s[0],
                   wire.CH_VOLTAGE: res.v_v[0], wire.CH_SETPOINT: tr.setpoints_m_s,
                   wire.CH_TRUE_FORCE: None}
        r0 = -(-k // tr.stride)  # the first record at or after sample k
        for bit, cols in wire.channel_columns(tr.channels).items():
            if columns[bit] is not None:
                tr.records[r0:, cols] = columns[bit][r0 * tr.stride:tr.n:tr.stride]
        self.config, self.spec = cfg, replace(new, fidelity=tr.spec.fidelity)
        tr.spec = self.spec
        self._send(wire.Event(trial_id=tr.trial_id, sample_index=k,
                              kind=wire.EV_SETPOINT_APPLIED, ref_seq=seq))
        self._send(wire.Ack(acked_seq=seq, acked_type=wire.SETPOINT))


def _press(sim: wire.SimTrial) -> PressProfile:
    return PressProfile(peak_force_n=sim.peak_force_n, press_rate_n_s=sim.press_rate_n_s,
                        hold_s=sim.hold_s, release_rate_n_s=sim.release_rate_n_s)


def _spec_from_config(cfg: wire.Configure) -> TrialSpec:
    """The TrialSpec the emulator runs for a CONFIGURE (ParameterError if it is invalid).

    U_B = |U_B| at its own phase reproduces TrialSpec.bending_setpoint (exactly at 90 deg);
    TrialSpec puts U_L on the d axis, so a q component of U_L is refused."""
    if cfg.debounce_samples != click.DEBOUNCE_SAMPLES:
        raise Unsupported(f"the emulator debounces over {click.DEBOUNCE_SAMPLES} samples "
                             f"(got debounce_samples={cfg.debounce_samples})")
    if cfg.u_lq_m_s != 0 or cfg.u_ld_m_s < 0:
        raise Unsupported(f"the emulator drives U_L on +d only (got U_Ld={cfg.u_ld_m_s}, "
                             f"U_Lq={cfg.u_lq_m_s})")
    for name in ("bending_on", "longitudinal_on", "invert_bending_at"):
        if getattr(cfg, name) >= len(THRESHOLDS):
            raise ParameterError(f"'{name}' must be 0 (f1), 1 (f2) or 2 (never) "
                                 f"(got {getattr(cfg, name)})")
    if cfg.channels & ~sum(wire.CHANNEL_WIDTHS) or not cfg.channels & wire.CH_FORCE:
        raise ParameterError(f"'channels' must include force and no unknown bit "
                             f"(got {cfg.channels:#x})")
    if not 1 <= cfg.decimation <= 1000 or cfg.samples_per_frame < 1:
        raise ParameterError(f"'decimation' must be in [1, 1000] and 'samples_per_frame' >= 1 "
                             f"(got {cfg.decimation}, {cfg.samples_per_frame})")
    f = cfg.controller_flags
    controller = ControllerSettings(
        response_time_s=cfg.response_time_s, sample_period_s=SAMPLE_PERIOD_S,
        voltage_limit_v=cfg.voltage_limit_v, decoupling=bool(f & wire.FLAG_DECOUPLING),
        load_compensation=bool(f & wire.FLAG_LOAD_COMPENSATION),
        computation_delay=bool(f & wire.FLAG_COMPUTATION_DELAY),
        anti_windup=bool(f & wire.FLAG_ANTI_WINDUP))
    condition = Condition(name="wire", bending_on=THRESHOLDS[cfg.bending_on],
                          longitudinal_on=THRESHOLDS[cfg.longitudinal_on],
                          invert_bending_at=THRESHOLDS[cfg.invert_bending_at])
    return TrialSpec(
        condition=condition, u_b_m_s=math.hypot(cfg.u_bd_m_s, cfg.u_bq_m_s),
        ellipse_phase_deg=math.degrees(math.atan2(cfg.u_bq_m_s, cfg.u_bd_m_s)),
        u_l_m_s=cfg.u_ld_m_s, f1_n=cfg.f1_n, f2_n=cfg.f2_n, release_n=cfg.release_n,
        inversion_delay_s=cfg.inversion_delay_samples * SAMPLE_PERIOD_S,
        drive_frequency_hz=cfg.drive_frequency_hz, controller=controller,
        open_loop=bool(f & wire.FLAG_OPEN_LOOP))


def _corrupt(frame: bytes) -> bytes:
    """The frame with one bit flipped in its middle, never making or breaking a SLIP byte."""
    data = bytearray(frame)
    special = (0xC0, 0xDB, 0xDC, 0xDD)
    i = len(data) // 2
    while data[i] in special or data[i] ^ 1 in special or data[i - 1] == 0xDB:
        i += 1
    data[i] ^= 1
    return bytes(data)


def warm_up(settings: EmulatorSettings) -> None:
    """Load the compiled kernels before the first host arrives (the first trial would
    otherwise take a second)."""
    from psychoclick.device.trial_spec import C1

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
                sock.settimeout(None)
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                DeviceSession(Connection(sock=sock), settings, frames_sent=frames_sent).serve()


def serve_pty(settings: EmulatorSettings, announce: Callable[[str], None]) -> None:
    """A pseudo-terminal that is the device's serial port, forever. The emulator keeps the
    port's end open, so a host may close and reopen it (each HELLO starts anew)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    announce(f"listening on serial://{os.ttyname(slave)}")
    DeviceSession(Connection(fd=master), settings).serve()
