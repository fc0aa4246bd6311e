"""The host-device wire protocol of docs/wire-protocol.md: frames and messages.

A frame is ``type u8 | flags u8 | seq u16 | payload | crc32 u32``, SLIP-encoded (RFC 1055)
between two END bytes. SLIP rather than COBS because its encoder and decoder are two
``bytes.replace`` calls here (C speed for 10 kHz of samples) and a byte loop on the DSP;
its worst case doubles a frame, which the bandwidth budget in the doc allows for. The CRC is
CRC-32/ISO-HDLC (``zlib.crc32``; check value 0xCBF43926) over type to payload.

Messages are frozen dataclasses whose fields, in order, are their little-endian layout
(``_FORMAT``); the variable parts (the hello's plate, the samples, the error text) are
packed by hand. This module is the protocol only: no I/O, no clock.
"""

from __future__ import annotations

import functools
import struct
import zlib
from dataclasses import astuple, dataclass, field, fields
from typing import ClassVar

import numpy as np

from psychoclick.errors import DeviceError

PROTOCOL_MAJOR = 1
PROTOCOL_MINOR = 0
#: the largest frame before SLIP encoding (header + payload + CRC); encoded, at most
#: 2 * MAX_FRAME_BYTES + 2
MAX_FRAME_BYTES = 4096
#: tail_samples / max_samples of CONFIGURE: no limit (the emulator: until the press is over)
NO_LIMIT = 0xFFFFFFFF
#: the device's cap on a trial's samples (60 s at 10 kHz): what max_samples NO_LIMIT means
DEVICE_MAX_SAMPLES = 600_000
HEADER = struct.Struct("<BBH")
CRC = struct.Struct("<I")
END, ESC, ESC_END, ESC_ESC = b"\xc0", b"\xdb", b"\xdb\xdc", b"\xdb\xdd"

# message types: host -> device 0x01-0x3f, device -> host 0x81-0xbf
HELLO, CONFIGURE, SIM_TRIAL, ARM, ABORT, SETPOINT, PING = range(0x01, 0x08)
HELLO_INFO, ACK, SAMPLES, EVENT, SUMMARY, ERROR, HEARTBEAT = range(0x81, 0x88)

# capability bits of HELLO_INFO
CAP_SIMULATION = 1  # an emulator: SIM_TRIAL and the TRUE_FORCE channel are accepted
CAP_LIVE_SETPOINT = 2  # SETPOINT is accepted while a trial streams
CAP_OPEN_LOOP = 4
CAP_SETPOINT_CHANNEL = 8

# channel bits of CONFIGURE and SAMPLES, in record order, and their float32 counts
CH_FORCE, CH_VELOCITY, CH_VOLTAGE, CH_SETPOINT, CH_TRUE_FORCE = 1, 2, 4, 8, 16
CHANNEL_WIDTHS = {CH_FORCE: 1, CH_VELOCITY: 4, CH_VOLTAGE: 4, CH_SETPOINT: 4, CH_TRUE_FORCE: 1}

# thresholds of the condition program (click.THRESHOLD_CODES)
AT_F1, AT_F2, NEVER = 0, 1, 2
# controller flag bits of CONFIGURE
FLAG_DECOUPLING, FLAG_LOAD_COMPENSATION, FLAG_COMPUTATION_DELAY, FLAG_ANTI_WINDUP, \
    FLAG_OPEN_LOOP = 1, 2, 4, 8, 16
FIDELITIES = ("averaged", "carrier")

# EVENT kinds
EV_F1, EV_F2, EV_RELEASE, EV_SETPOINT_APPLIED = 1, 2, 3, 4
# SUMMARY end reasons
END_RELEASED, END_MAX_SAMPLES, END_ABORTED, END_PRESS_OVER = 0, 1, 2, 3
# HEARTBEAT states
STATE_IDLE, STATE_CONFIGURED, STATE_STREAMING = 0, 1, 2

#: ERROR codes and what they mean (the doc's table)
ERROR_CODES = {
    1: "crc", 2: "sequence_gap", 3: "version_mismatch", 4: "unknown_type", 5: "bad_length",
    6: "bad_value", 7: "unsupported", 8: "bad_state", 9: "overrun", 10: "sensor",
    11: "tx_overflow", 12: "internal",
}
E_CRC, E_SEQUENCE_GAP, E_VERSION, E_UNKNOWN_TYPE, E_BAD_LENGTH, E_BAD_VALUE, \
    E_UNSUPPORTED, E_BAD_STATE, E_OVERRUN, E_SENSOR, E_TX_OVERFLOW, E_INTERNAL = range(1, 13)


class FrameError(DeviceError):
    """A frame that cannot be trusted (CRC, length, escape); ``code`` is its ERROR code."""

    def __init__(self, message: str, code: int):
        super().__init__(message)
        self.code = code


# ---------------------------------------------------------------------------- frames


def encode_frame(msg_type: int, seq: int, payload: bytes) -> bytes:
    """The SLIP-encoded frame of a message, END bytes included."""
    body = HEADER.pack(msg_type, 0, seq & 0xFFFF) + payload
    body += CRC.pack(zlib.crc32(body))
    # ESC first: escaping END afterwards adds ESC bytes that must stay unescaped
    return END + body.replace(ESC, ESC_ESC).replace(END, ESC_END) + END


def decode_frame(body: bytes, max_bytes: int = MAX_FRAME_BYTES) -> tuple[int, int, bytes]:
    """(type, seq, payload) of one frame (SLIP-decoded, END bytes stripped). A body over
    ``max_bytes`` (at most :data:`MAX_FRAME_BYTES`) is refused before its CRC is computed."""
    if len(body) < HEADER.size + CRC.size:
        raise FrameError(f"a frame of {len(body)} byte(s) is shorter than its header and CRC",
                         E_BAD_LENGTH)
    if len(body) > min(max_bytes, MAX_FRAME_BYTES):
        raise FrameError(f"a frame of {len(body)} bytes: frame bodies must be at most "
                         f"{min(max_bytes, MAX_FRAME_BYTES)} bytes", E_BAD_LENGTH)
    (crc,) = CRC.unpack_from(body, len(body) - CRC.size)
    if zlib.crc32(memoryview(body)[:-CRC.size]) != crc:
        raise FrameError(f"CRC mismatch in a {len(body)}-byte frame (corrupted bytes on the "
                         f"link)", E_CRC)
    msg_type, _flags, seq = HEADER.unpack_from(body)
    return msg_type, seq, body[HEADER.size:-CRC.size]


class FrameReader:
    """Splits a byte stream into frames: feed bytes, get the SLIP-decoded frame bodies."""

    def __init__(self) -> None:
        self._tail = b""

    @property
    def pending(self) -> int:
        """Bytes of a frame begun but not ended."""
        return len(self._tail)

    def discard(self) -> None:
        """Forget a partial frame (a receiver that waited too long for its end)."""
        self._tail = b""

    def feed(self, data: bytes) -> list[bytes | FrameError]:
        """The frames completed by ``data``, in order (their CRC is not checked yet); an
        overlong partial frame is a :class:`FrameError` at the end."""
        parts = (self._tail + data).split(END)
        self._tail = parts.pop()
        out: list[bytes | FrameError] = []
        for p in parts:
            if not p:
                continue  # back-to-back END bytes: an empty frame, ignored
            # an invalid escape is left as it is and fails the CRC: no separate check
            out.append(p.replace(ESC_END, END).replace(ESC_ESC, ESC) if ESC in p else p)
        if len(self._tail) > 2 * MAX_FRAME_BYTES + 2:
            self._tail = b""
            out.append(FrameError(f"no frame end within {2 * MAX_FRAME_BYTES + 2} bytes (is "
                                  f"this a psychoclick device?)", E_BAD_LENGTH))
        return out


def seq_gap(expected: int, got: int) -> int:
    """Frames missing between the expected sequence number and the one received (mod 2^16)."""
    return (got - expected) & 0xFFFF


def printable(text: str, limit: int = 200) -> str:
    """A peer's text (firmware id, ERROR text) as one line of at most ``limit`` characters:
    anything not printable escaped, so a message that quotes it stays one line."""
    text = text[:limit]
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else ascii(c)[1:-1] for c in text)


# -------------------------------------------------------------------------- messages


@dataclass(frozen=True, kw_only=True)
class Message:
    """A fixed-layout message: fields in ``_FORMAT`` order."""

    TYPE: ClassVar[int]
    _FORMAT: ClassVar[struct.Struct]

    def pack(self) -> bytes:
        return self._FORMAT.pack(*astuple(self))

    @classmethod
    def unpack(cls, payload: bytes, *, newer: bool = False):
        """The message of a payload; ``newer``: the peer speaks a newer minor version, whose
        payloads may carry fields after ours (ignored)."""
        n = cls._FORMAT.size
        if len(payload) < n or (len(payload) > n and not newer):
            raise FrameError(f"{cls.__name__} has {len(payload)} payload bytes, not {n}",
                             E_BAD_LENGTH)
        return cls(**dict(zip(_names(cls), cls._FORMAT.unpack_from(payload), strict=True)))


def _names(cls) -> list[str]:
    return [f.name for f in fields(cls)]


@dataclass(frozen=True, kw_only=True)
class Hello(Message):
    """Host -> device: start (or restart) a session; resets both sequence counters."""

    TYPE = HELLO
    _FORMAT = struct.Struct("<BBH")
    major: int = PROTOCOL_MAJOR
    minor: int = PROTOCOL_MINOR
    reserved: int = 0

    @classmethod
    def unpack(cls, payload: bytes, *, newer: bool = False) -> Hello:
        """A HELLO of 4 bytes or more (a newer minor appends fields: ignored); bytes 0-1 are
        the version in every version, so a HELLO of another major needs only those."""
        if len(payload) < 2 or (payload[0] == PROTOCOL_MAJOR and len(payload) < cls._FORMAT.size):
            raise FrameError(f"Hello has {len(payload)} payload bytes, not "
                             f"{cls._FORMAT.size} or more", E_BAD_LENGTH)
        if len(payload) < cls._FORMAT.size:
            return cls(major=payload[0], minor=payload[1])
        return cls(**dict(zip(_names(cls), cls._FORMAT.unpack_from(payload), strict=True)))


@dataclass(frozen=True, kw_only=True)
class HelloInfo:
    """Device -> host: who the device is. ``plate``: 8 float64 (bending then longitudinal:
    resonance_hz, bandwidth_rad_s, gain_m_s_per_v, modal_mass_kg) or None."""

    TYPE: ClassVar[int] = HELLO_INFO
    _FORMAT: ClassVar[struct.Struct] = struct.Struct("<BBHII32sB3x")
    _PLATE: ClassVar[struct.Struct] = struct.Struct("<8d")
    major: int
    minor: int
    max_frame_bytes: int
    capabilities: int
    sample_rate_hz: int
    firmware_id: str
    plate: tuple[float, ...] | None = None

    def pack(self) -> bytes:
        head = self._FORMAT.pack(self.major, self.minor, self.max_frame_bytes, self.capabilities,
                                 self.sample_rate_hz, self.firmware_id.encode()[:32],
                                 self.plate is not None)
        return head + (self._PLATE.pack(*self.plate) if self.plate is not None else b"")

    @classmethod
    def unpack(cls, payload: bytes, *, newer: bool = False) -> HelloInfo:
        """The hello of a device of our major; a newer minor may append fields after the
        plate (or after byte 48 without one), which are ignored."""
        if len(payload) < 2:
            raise FrameError("HelloInfo is shorter than its version", E_BAD_LENGTH)
        if payload[0] != PROTOCOL_MAJOR:
            # bytes 0-1 are the version in every version: report it, parse nothing else
            raise DeviceError(f"protocol version mismatch: the host speaks {PROTOCOL_MAJOR}."
                              f"{PROTOCOL_MINOR}, the device {payload[0]}.{payload[1]} "
                              f"(update psychoclick or the firmware)")
        n = cls._FORMAT.size
        has_plate = len(payload) >= n and payload[n - 4]
        size = n + (cls._PLATE.size if has_plate else 0)
        if len(payload) < size or (len(payload) > size and payload[1] <= PROTOCOL_MINOR):
            raise FrameError(f"HelloInfo has {len(payload)} payload bytes, not {size}",
                             E_BAD_LENGTH)
        major, minor, mfb, caps, rate, fw, _ = cls._FORMAT.unpack_from(payload)
        plate = cls._PLATE.unpack_from(payload, n) if has_plate else None
        firmware = printable(fw.rstrip(b"\0").decode(errors="replace"))
        return cls(major=major, minor=minor, max_frame_bytes=mfb, capabilities=caps,
                   sample_rate_hz=rate, firmware_id=firmware, plate=plate)


@dataclass(frozen=True, kw_only=True)
class Configure(Message):
    """Host -> device: the next trial (thresholds in N, set-points in m/s, condition program,
    controller, the controller's finger model, stream). 128 bytes."""

    TYPE = CONFIGURE
    _FORMAT = struct.Struct("<3d4dd2d3d3I4BBBHHH")
    f1_n: float
    f2_n: float
    release_n: float
    u_bd_m_s: float
    u_bq_m_s: float
    u_ld_m_s: float
    u_lq_m_s: float
    drive_frequency_hz: float
    response_time_s: float
    voltage_limit_v: float
    finger_bending_n_s_m_at_1n: float
    finger_longitudinal_n_s_m_at_1n: float
    finger_force_exponent: float
    inversion_delay_samples: int
    tail_samples: int
    max_samples: int
    bending_on: int
    longitudinal_on: int
    invert_bending_at: int
    debounce_samples: int
    controller_flags: int
    reserved: int = 0
    channels: int = CH_FORCE | CH_VELOCITY | CH_VOLTAGE
    decimation: int = 1
    samples_per_frame: int = 20


@dataclass(frozen=True, kw_only=True)
class SimTrial(Message):
    """Host -> emulator: the next trial's device seed, press and fidelity (simulation only;
    firmware answers ERROR unsupported)."""

    TYPE = SIM_TRIAL
    _FORMAT = struct.Struct("<Q4dB3x")
    seed: int
    peak_force_n: float
    press_rate_n_s: float
    hold_s: float
    release_rate_n_s: float
    fidelity: int = 0


@dataclass(frozen=True, kw_only=True)
class Arm(Message):
    """Host -> device: start the configured trial now; its frames carry ``trial_id``."""

    TYPE = ARM
    _FORMAT = struct.Struct("<I")
    trial_id: int


@dataclass(frozen=True, kw_only=True)
class Abort(Message):
    TYPE = ABORT
    _FORMAT = struct.Struct("<I")
    trial_id: int


@dataclass(frozen=True, kw_only=True)
class Setpoint(Message):
    """Host -> device: new set-points (m/s) from the next control period on."""

    TYPE = SETPOINT
    _FORMAT = struct.Struct("<4d")
    u_bd_m_s: float
    u_bq_m_s: float
    u_ld_m_s: float
    u_lq_m_s: float


@dataclass(frozen=True, kw_only=True)
class Ping(Message):
    TYPE = PING
    _FORMAT = struct.Struct("<I")
    token: int


@dataclass(frozen=True, kw_only=True)
class Ack(Message):
    """Device -> host: the frame ``acked_seq`` (of type ``acked_type``) was accepted."""

    TYPE = ACK
    _FORMAT = struct.Struct("<HBx")
    acked_seq: int
    acked_type: int


@dataclass(frozen=True, kw_only=True, eq=False)
class Samples:
    """Device -> host: ``values`` (count, width) float32 of device samples first_sample,
    first_sample + stride, ...; columns in channel-bit order."""

    TYPE: ClassVar[int] = SAMPLES
    _FORMAT: ClassVar[struct.Struct] = struct.Struct("<IIHHH2x")
    trial_id: int
    first_sample: int
    stride: int
    channels: int
    values: np.ndarray = field(repr=False)

    @staticmethod
    def payload(trial_id: int, first_sample: int, stride: int, channels: int,
                block: np.ndarray) -> bytes:
        """The payload of a block (count, width) of little-endian float32 records."""
        return (Samples._FORMAT.pack(trial_id, first_sample, block.shape[0], stride, channels)
                + block.tobytes())

    def pack(self) -> bytes:
        return self.payload(self.trial_id, self.first_sample, self.stride, self.channels,
                            np.ascontiguousarray(self.values, dtype="<f4"))

    @classmethod
    def unpack(cls, payload: bytes, *, newer: bool = False) -> Samples:
        n = cls._FORMAT.size
        if len(payload) < n:
            raise FrameError("Samples is shorter than its header", E_BAD_LENGTH)
        trial, first, count, stride, channels = cls._FORMAT.unpack_from(payload)
        width = record_width(channels)
        if len(payload) != n + 4 * count * width:
            raise FrameError(f"Samples of {count} x {width} values has {len(payload)} payload "
                             f"bytes", E_BAD_LENGTH)
        values = np.frombuffer(payload, dtype="<f4", offset=n).reshape(count, width)
        return cls(trial_id=trial, first_sample=first, stride=stride, channels=channels,
                   values=values)


@dataclass(frozen=True, kw_only=True)
class Event(Message):
    """Device -> host: an event of the click logic at a device sample (``ref_seq``: the
    SETPOINT frame an EV_SETPOINT_APPLIED answers)."""

    TYPE = EVENT
    _FORMAT = struct.Struct("<IIBxH")
    trial_id: int
    sample_index: int
    kind: int
    ref_seq: int = 0


@dataclass(frozen=True, kw_only=True)
class Summary(Message):
    """Device -> host: the end of a trial, its events (-1: not reached), flags
    (click.FLAG_BITS) and the real-time figures of its control loop."""

    TYPE = SUMMARY
    _FORMAT = struct.Struct("<IIiiiBBxxIfff")
    trial_id: int
    n_samples: int
    k_f1: int
    k_f2: int
    k_release: int
    flags: int
    end_reason: int
    overruns: int
    busy_mean_us: float
    busy_max_us: float
    late_max_us: float


@dataclass(frozen=True, kw_only=True)
class Error:
    """Device -> host: ``code`` (:data:`ERROR_CODES`) about the frame ``ref_seq``/``ref_type``
    (0 if none) and one line of UTF-8 text."""

    TYPE: ClassVar[int] = ERROR
    _FORMAT: ClassVar[struct.Struct] = struct.Struct("<HHBx")
    code: int
    ref_seq: int = 0
    ref_type: int = 0
    text: str = ""

    def pack(self) -> bytes:
        return self._FORMAT.pack(self.code, self.ref_seq, self.ref_type) + self.text.encode()[:200]

    @classmethod
    def unpack(cls, payload: bytes, *, newer: bool = False) -> Error:
        if len(payload) < cls._FORMAT.size:
            raise FrameError("Error is shorter than its header", E_BAD_LENGTH)
        code, ref_seq, ref_type = cls._FORMAT.unpack_from(payload)
        return cls(code=code, ref_seq=ref_seq, ref_type=ref_type,
                   text=printable(payload[cls._FORMAT.size:].decode(errors="replace")))

    @property
    def name(self) -> str:
        return ERROR_CODES.get(self.code, f"code {self.code}")


@dataclass(frozen=True, kw_only=True)
class Heartbeat(Message):
    """Device -> host: alive (every 250 ms when not streaming, and the answer to PING)."""

    TYPE = HEARTBEAT
    _FORMAT = struct.Struct("<IIB3x")
    token: int
    uptime_ms: int
    state: int


MESSAGES = {m.TYPE: m for m in (Hello, HelloInfo, Configure, SimTrial, Arm, Abort, Setpoint,
                                Ping, Ack, Samples, Event, Summary, Error, Heartbeat)}


@functools.cache
def record_width(channels: int) -> int:
    """float32 values per sample record of a channel mask."""
    if channels & ~sum(CHANNEL_WIDTHS) or not channels:
        raise FrameError(f"channel mask {channels:#x} has unknown or no channels", E_BAD_VALUE)
    return sum(w for bit, w in CHANNEL_WIDTHS.items() if channels & bit)


def channel_columns(channels: int) -> dict[int, slice]:
    """The record columns of each channel present in the mask."""
    out, k = {}, 0
    for bit, w in CHANNEL_WIDTHS.items():
        if channels & bit:
            out[bit] = slice(k, k + w)
            k += w
    return out


def max_samples_per_frame(channels: int, max_frame_bytes: int = MAX_FRAME_BYTES) -> int:
    """The most records a SAMPLES frame of this channel mask holds within a frame size."""
    room = min(max_frame_bytes, MAX_FRAME_BYTES) - HEADER.size - CRC.size - Samples._FORMAT.size
    return max(room // (4 * record_width(channels)), 0)


def decode_message(msg_type: int, payload: bytes, *, newer: bool = False):
    """The message object of a frame's type and payload (``newer``: from a peer of a newer
    minor version, whose fixed payloads may be longer)."""
    cls = MESSAGES.get(msg_type)
    if cls is None:
        raise FrameError(f"unknown message type {msg_type:#04x}", E_UNKNOWN_TYPE)
    return cls.unpack(payload, newer=newer)
