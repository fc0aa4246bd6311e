"""The device's side of the protocol, for one connection: sequence numbers, the session,
the commands, and the streaming of a trial paced in real time or as fast as the host reads
(docs/wire-protocol.md, sections 2-6)."""

from __future__ import annotations

import math
import select
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from psychoclick.device import wire
from psychoclick.device.emulator.connection import Connection, ConnectionClosed
from psychoclick.device.emulator.settings import EmulatorSettings, corrupt
from psychoclick.device.emulator.trials import (
    CAPABILITIES,
    StreamedTrial,
    Unsupported,
    apply_setpoint,
    check_setpoint,
    compute_trial,
    press_of,
    spec_from_config,
    summary,
)
from psychoclick.device.serial_backend import plate_tuple
from psychoclick.device.trial_spec import TrialSpec
from psychoclick.errors import PsychoclickError
from psychoclick.physics.controller import SAMPLE_PERIOD_S

HEARTBEAT_S = 0.25
#: a frame begun and not ended within this is discarded (resynchronises on a torn frame)
PARTIAL_FRAME_S = 0.1
#: a frame that leaves later than this after its last sample counts as an overrun
OVERRUN_S = 1e-3
#: at max speed, frames written at once (then the host's frames are read)
MAX_BATCH_FRAMES = 16
#: the host -> device types (docs/wire-protocol.md section 3); any other is unknown_type
COMMANDS = frozenset((wire.CONFIGURE, wire.SIM_TRIAL, wire.ARM, wire.ABORT, wire.SETPOINT,
                      wire.PING))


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
        self.in_session = self.version_ok = self.host_newer = False
        self.config: wire.Configure | None = None
        self.spec: TrialSpec | None = None
        self.sim: wire.SimTrial | None = None
        self.trial: StreamedTrial | None = None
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
                    if data == b"":
                        return
                    if data:
                        self.last_rx = self.clock()
                        for item in self.reader.feed(data):
                            self._handle(item)
                elif self.reader.pending and self.clock() - self.last_rx > PARTIAL_FRAME_S:
                    self.reader.discard()
                try:
                    self._tick(self.clock())
                except ConnectionClosed:
                    raise
                except Exception as exc:  # noqa: BLE001 - reported; the device lives on
                    self.trial = None
                    self.config = self.spec = self.sim = None
                    self._error(wire.E_INTERNAL, wire.printable(
                        f"{type(exc).__name__}: {exc}".replace("\n", " ")))
                self._flush()
        except ConnectionClosed:
            return

    def _wake_time(self, now: float) -> float:
        tr = self.trial
        if tr is not None:
            return self._due(tr) if self.realtime else now
        wake = self.next_heartbeat if self.in_session else now + 1.0
        return min(wake, self.last_rx + PARTIAL_FRAME_S) if self.reader.pending else wake

    def _due(self, tr: StreamedTrial) -> float:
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
            raise ConnectionClosed
        if (f.stall_after is not None and k > f.stall_after) or k - 1 == f.drop_after:
            return
        data = wire.encode_frame(msg_type, seq, payload)
        if k - 1 == f.corrupt_after:
            data = corrupt(data)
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
        """One host frame, answered once (docs/wire-protocol.md section 3). A bug of the
        emulator is ERROR internal and a fresh state, never its death: later hosts must
        still find a device."""
        try:
            self._frame(item)
        except ConnectionClosed:
            raise
        except Exception as exc:  # noqa: BLE001 - the last line of defence, reported
            self._abort()
            self.config = self.spec = self.sim = None
            self._error(wire.E_INTERNAL, wire.printable(
                f"{type(exc).__name__}: {exc}".replace("\n", " ")))

    def _frame(self, item: bytes | wire.FrameError) -> None:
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
        if msg_type not in COMMANDS:
            self._error(wire.E_UNKNOWN_TYPE, f"type {msg_type:#04x} is not a command", seq,
                        msg_type)
            return
        try:
            self._command(msg_type, seq, payload)
        except wire.FrameError as exc:
            self._error(exc.code, str(exc), seq, msg_type)
        except PsychoclickError as exc:
            if msg_type in (wire.CONFIGURE, wire.SIM_TRIAL):
                # an ARM sent after it must not run an older configuration, or a press the
                # host did not send: the device is unconfigured
                self.config = self.spec = self.sim = None
            code = wire.E_UNSUPPORTED if isinstance(exc, Unsupported) else wire.E_BAD_VALUE
            self._error(code, wire.printable(str(exc)), seq, msg_type)

    def _hello(self, seq: int, payload: bytes) -> None:
        """HELLO_INFO with seq 0, whatever the HELLO's seq (it is frame 0 of the new
        session: the host's next frame is 1); a longer HELLO of a newer minor is taken."""
        try:
            hello = wire.Hello.unpack(payload, newer=True)
        except wire.FrameError as exc:
            self._error(exc.code, str(exc), seq, wire.HELLO)
            return
        self._abort()
        self.tx_seq, self.rx_expected = 0, 1
        self.in_session = True
        self.version_ok = hello.major == self.major
        self.host_newer = hello.minor > wire.PROTOCOL_MINOR
        self.config = self.spec = self.sim = None
        self._send(wire.HelloInfo(major=self.major, minor=wire.PROTOCOL_MINOR,
                                  max_frame_bytes=wire.MAX_FRAME_BYTES, capabilities=CAPABILITIES,
                                  sample_rate_hz=round(1 / SAMPLE_PERIOD_S),
                                  firmware_id=f"{self.settings.firmware_id} "
                                              f"({self.settings.speed})",
                                  plate=plate_tuple(self.settings.plate)))
        if not self.version_ok:
            self._error(wire.E_VERSION, f"the device speaks protocol {self.major}", seq,
                        wire.HELLO)

    def _command(self, msg_type: int, seq: int, payload: bytes) -> None:
        """One command, answered with exactly one ACK or ERROR (an ERROR is raised to
        :meth:`_frame` as ParameterError, Unsupported or FrameError)."""
        msg = wire.decode_message(msg_type, payload, newer=self.host_newer)
        streaming = self.trial is not None
        if isinstance(msg, wire.Configure):
            if streaming:
                return self._error(wire.E_BAD_STATE, "CONFIGURE during a trial", seq, msg_type)
            # (refused: _frame unconfigures the device)
            self.spec, self.config = spec_from_config(msg, self.settings.plate), msg
        elif isinstance(msg, wire.SimTrial):
            press_of(msg)  # validates
            self.sim = msg
        elif isinstance(msg, wire.Arm):
            if streaming or self.config is None:
                return self._error(wire.E_BAD_STATE, "ARM needs a CONFIGURE and no trial "
                                   "streaming", seq, msg_type)
            # the answers so far leave before the trial is computed (up to a second for
            # the longest trial, more the first time a controller setting is compiled)
            self._flush()
            trial = compute_trial(msg.trial_id, self.config, self.spec, self.sim,
                                  self.settings.plate, self.rng)
            self.sim = None  # a SIM_TRIAL is for the next trial only
            self._send(wire.Ack(acked_seq=seq, acked_type=msg_type))
            trial.t0 = self.clock()
            self.trial = trial
            return
        elif isinstance(msg, wire.Abort):
            # another trial (none streaming, one already over): acknowledged, nothing done
            if streaming and msg.trial_id == self.trial.trial_id:
                self._finish(wire.END_ABORTED)
        elif isinstance(msg, wire.Setpoint):
            check_setpoint(msg)
            if streaming:
                # its EVENT setpoint_applied and its one ACK
                return self._live_setpoint(msg, seq)
            if self.config is not None:
                cfg = replace(self.config, u_bd_m_s=msg.u_bd_m_s, u_bq_m_s=msg.u_bq_m_s,
                              u_ld_m_s=msg.u_ld_m_s, u_lq_m_s=msg.u_lq_m_s)
                self.spec, self.config = spec_from_config(cfg, self.settings.plate), cfg
        elif isinstance(msg, wire.Ping):
            self._send(wire.Heartbeat(token=msg.token, uptime_ms=self._uptime_ms(),
                                      state=wire.STATE_STREAMING if streaming else
                                      wire.STATE_CONFIGURED if self.config else wire.STATE_IDLE))
            return
        self._send(wire.Ack(acked_seq=seq, acked_type=msg_type))

    # ------------------------------------------------------------------ trials

    def _stream(self, now: float) -> None:
        """Send the frames that are due (realtime) or a batch of frames (max); the time from
        the first frame to the written batch is the work of its sample periods."""
        tr = self.trial
        start, periods = self.clock(), 0
        while not tr.done:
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
        if tr.done:
            self._finish(tr.end_reason)

    def _finish(self, end_reason: int) -> None:
        tr, self.trial = self.trial, None
        self.next_heartbeat = self.clock() + HEARTBEAT_S
        self._send(summary(tr, end_reason))

    def _abort(self) -> None:
        if self.trial is not None:
            self._finish(wire.END_ABORTED)

    def _live_setpoint(self, msg: wire.Setpoint, seq: int) -> None:
        """From the next sample not yet measured (at max speed: not yet sent)."""
        tr = self.trial
        if tr.spec.open_loop:
            return self._error(wire.E_UNSUPPORTED, "live set-points in open loop", seq,
                               wire.SETPOINT)
        k = tr.pos * tr.stride
        if self.realtime:
            k = max(k, math.floor((self.clock() - tr.t0) / SAMPLE_PERIOD_S) + 1)
        cfg = replace(self.config, u_bd_m_s=msg.u_bd_m_s, u_bq_m_s=msg.u_bq_m_s,
                      u_ld_m_s=msg.u_ld_m_s, u_lq_m_s=msg.u_lq_m_s)
        spec = spec_from_config(cfg, self.settings.plate)
        if k < tr.n:
            apply_setpoint(tr, spec, k)
            self._send(wire.Event(trial_id=tr.trial_id, sample_index=k,
                                  kind=wire.EV_SETPOINT_APPLIED, ref_seq=seq))
        # (after the trial's last sample they are for the next trials only: no EVENT)
        # they stay the configured set-points for the next trials
        self.config, self.spec = cfg, spec
        self._send(wire.Ack(acked_seq=seq, acked_type=wire.SETPOINT))
