"""Fuzzing both sides of the wire (issue 23, item 10), counted in the fuzz table
(tests/support.py FUZZ):

* "emulator frames": random and mutated frames and field values sent to a real
  ``psychoclick emulate`` process on 127.0.0.1. Each gets the documented answer (ACK, or
  the ERROR docs/wire-protocol.md names, judged by this file's own reading of the ranges
  table, not by psychoclick.device.ranges), exactly one per command; the process never
  dies, never writes a traceback, and its memory stays bounded (an hour's hold included);
* "device values": a fake device (device/fake_device.py) sends a real trial with random
  and mutated values, events, summaries and frames; the host accepts it or fails it in one
  line (a DeviceError), never with another exception, never hanging.

A hang is a wait far past any normal one (HANG_S); no assertion reads a clock.
"""

from __future__ import annotations

import math
import re
import struct
import threading
from dataclasses import fields, replace

import numpy as np
import pytest
from device.emulation import EmulatorProcess
from device.fake_device import Bytes, FakeDevice, Raw, samples
from support import FUZZ, HANG_S

from psychoclick.device import wire
from psychoclick.device.press_model import PressProfile
from psychoclick.device.serial_backend import (
    Link,
    LinkTimeout,
    SerialDevice,
    configure_message,
    open_port,
)
from psychoclick.device.trial_spec import C1, C2, TrialSpec
from psychoclick.errors import DeviceError
from psychoclick.physics.finger import FingerLoad

NAN, INF = math.nan, math.inf
BAND = (33959.943650079134, 34370.00282709129)  # the paper's plate (docs: [33959.94, 34370])
PRESS = PressProfile(peak_force_n=1.5, press_rate_n_s=5.0, hold_s=0.3, release_rate_n_s=8.0)
CFG = configure_message(TrialSpec(condition=C1), FingerLoad(), sample_period_s=1e-4,
                        channels=wire.CH_FORCE | wire.CH_TRUE_FORCE, decimation=1,
                        samples_per_frame=100, tail_samples=wire.NO_LIMIT, max_samples=3000)
SIM = wire.SimTrial(seed=1, peak_force_n=1.2, press_rate_n_s=8.0, hold_s=0.05,
                    release_rate_n_s=10.0)
SETPOINT = wire.Setpoint(u_bd_m_s=0.0, u_bq_m_s=0.3, u_ld_m_s=0.3, u_lq_m_s=0.0)
COMMANDS = (wire.CONFIGURE, wire.SIM_TRIAL, wire.ARM, wire.ABORT, wire.SETPOINT, wire.PING)
#: a fuzzed trial longer than this (in frames) is not armed: the fuzz stays minutes long
MAX_TRIAL_FRAMES = 5000
#: the answer of bytes that are not a frame the device can number (a flipped bit, a body
#: over 4096 bytes, no END): one ERROR about no frame (ref_seq 0), and the frame is lost
REF0 = "an ERROR about no frame"


# ------------------------------------------------- the doc's ranges, read independently


def _within(v, lo, hi, *, lo_open=False, hi_open=False) -> bool:
    if not math.isfinite(v):
        return False
    return (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)


def doc_configure(c: wire.Configure) -> str:
    """What docs/wire-protocol.md's CONFIGURE table says the emulator answers."""
    u = (c.u_bd_m_s, c.u_bq_m_s, c.u_ld_m_s, c.u_lq_m_s)
    ok = (_within(c.f1_n, 0, 100, lo_open=True)
          and math.isfinite(c.f2_n) and c.f1_n < c.f2_n <= 100
          and math.isfinite(c.release_n) and 0 <= c.release_n < c.f1_n
          and all(_within(x, -10, 10) for x in u)
          and _within(c.drive_frequency_hz, *BAND)
          and _within(c.response_time_s, 2e-4, 1)
          and _within(c.voltage_limit_v, 0, 1000, lo_open=True)
          and _within(c.finger_bending_n_s_m_at_1n, 0, 1000)
          and _within(c.finger_longitudinal_n_s_m_at_1n, 0, 1000)
          and _within(c.finger_force_exponent, 0, 2, lo_open=True)
          and c.inversion_delay_samples <= 100_000
          and (c.tail_samples <= 600_000 or c.tail_samples == 0xFFFFFFFF)
          and (1 <= c.max_samples <= 600_000 or c.max_samples == 0xFFFFFFFF)
          and max(c.bending_on, c.longitudinal_on, c.invert_bending_at) <= 2
          and (c.invert_bending_at == 2 or (c.invert_bending_at == 1 and c.bending_on == 0))
          and 1 <= c.debounce_samples
          and not c.controller_flags & ~0x1F
          and c.channels & 1 and not c.channels & ~0x1F
          and 1 <= c.decimation <= 1000 and c.samples_per_frame >= 1)
    if not ok:
        return "bad_value"
    # the emulator's own limits (the ERROR table's `unsupported`)
    if c.debounce_samples != 2 or c.u_lq_m_s != 0 or c.u_ld_m_s < 0:
        return "unsupported"
    return "ack"


def doc_sim(s: wire.SimTrial) -> str:
    ok = (_within(s.peak_force_n, 0, 500, lo_open=True) and _within(s.press_rate_n_s, 1e-3, 1e6)
          and _within(s.hold_s, 0, 3600) and _within(s.release_rate_n_s, 1e-3, 1e6)
          and s.fidelity in (0, 1))
    return "ack" if ok else "bad_value"


def doc_setpoint(s: wire.Setpoint) -> str:
    u = (s.u_bd_m_s, s.u_bq_m_s, s.u_ld_m_s, s.u_lq_m_s)
    if not all(_within(x, -10, 10) for x in u):
        return "bad_value"
    return "unsupported" if s.u_lq_m_s != 0 or s.u_ld_m_s < 0 else "ack"


def trial_frames(c: wire.Configure) -> float:
    """How many SAMPLES frames an ARM of this configuration may stream, at most."""
    cap = 600_000 if c.max_samples == 0xFFFFFFFF else c.max_samples
    fit = wire.max_samples_per_frame(c.channels)
    return cap / c.decimation / max(1, min(c.samples_per_frame, fit))


# ----------------------------------------------------------------- value generators

SPECIAL_F64 = [NAN, INF, -INF, 0.0, -0.0, -1.0, 5e-324, 1e-300, 1e300, 1e30, 0.1, 2e-4,
               1.5e-4, 1.0, 1.01, 2.0, 10.0, 10.0000001, 100.0, 100.5, 500.0, 501.0,
               999.9, 1000.0, 1000.1, 3600.0, 3601.0, 1e6, 2e6, 1e-3, 9e-4,
               BAND[0], BAND[1], BAND[0] - 0.01, BAND[1] + 0.01, 34_200.0]
INT_POOL = [0, 1, 2, 3, 254, 255, 1000, 1001, 65535, 100_000, 100_001, 600_000, 600_001,
            0xFFFFFFFF, 0x1F, 0x20, 0x17, 0x07, 0x10, 0x08]
#: a valid controller_flags or fidelity compiles a kernel the first time it runs (seconds
#: each): the fuzz keeps to the shipped controllers and averaged/carrier, and invalid ones
CHOICES = {"controller_flags": [0x08, 0x0B, 0x20, 0x28, 0x80, 0xFF],
           "fidelity": [0, 1, 2, 255]}
_BITS = {"B": 8, "H": 16, "I": 32, "Q": 64, "i": -32}


def _f64(rng) -> float:
    r = rng.random()
    if r < 0.6:
        return float(rng.choice(SPECIAL_F64))
    if r < 0.8:
        return float(rng.normal(0, 10) * 10.0 ** int(rng.integers(-3, 4)))
    return struct.unpack("<d", rng.bytes(8))[0]  # any bit pattern


def _f32(rng) -> float:
    """Any float32: special values, ordinary ones, any bit pattern."""
    r = rng.random()
    if r < 0.5:
        return float(rng.choice([NAN, INF, -INF, 0.0, -1.0, 1e30, -1e30, 3.4e38, 1e-45]))
    if r < 0.75:
        return float(np.float32(rng.normal(0, 10)))
    return struct.unpack("<f", rng.bytes(4))[0]


def _int(rng, bits: int) -> int:
    if bits < 0:  # signed
        return int(rng.choice([-1, -2, 0, 1, 2**31 - 1, -(2**31)])) if rng.random() < 0.5 \
            else int(rng.integers(-(2**31), 2**31))
    top = (1 << bits) - 1
    if rng.random() < 0.7:
        return int(rng.choice([v for v in INT_POOL if v <= top]))
    return int(rng.integers(0, top + 1, dtype=np.uint64))


def _widths(cls) -> dict[str, str]:
    """Each field's struct code, from the message's layout."""
    codes = re.findall(r"(\d*)([a-zA-Z])", cls._FORMAT.format.lstrip("<"))
    expanded = [c for n, c in codes if c != "x" for _ in range(int(n or 1))]
    return {f.name: c for f, c in zip(fields(cls), expanded, strict=False)}


def mutate(msg, rng, n_fields: int):
    """The message with ``n_fields`` fields given fuzzed values of their type."""
    codes = _widths(type(msg))
    names = [f.name for f in fields(msg) if f.name != "reserved"]
    changes = {}
    for name in rng.choice(names, size=min(n_fields, len(names)), replace=False):
        code = codes[name]
        if name in CHOICES:
            changes[name] = int(rng.choice(CHOICES[name]))
        elif code == "d":
            changes[name] = _f64(rng)
        elif code == "f":
            changes[name] = _f32(rng)
        else:
            changes[name] = _int(rng, _BITS[code])
    return replace(msg, **changes)


# --------------------------------------------------------- "emulator frames": the fuzzer


def _rss_mb(pid: int, key: str) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith(key):
                return int(line.split()[1]) / 1024
    raise AssertionError(key)


class EmulatorFuzz:
    """Sends cases to an emulator and checks each answer against the doc's reading."""

    KIND = "emulator frames"

    def __init__(self, link: Link):
        self.link = link
        self.configured = False
        self.token = 1000
        self.problems: list[str] = []

    def _write(self, msgs, advance) -> list[int | None]:
        """Frames in one write; a frame whose ``advance`` is False is one the device does
        not count (it cannot read its seq)."""
        seqs, data = [], b""
        for m, adv in zip(msgs, advance, strict=True):
            if isinstance(m, bytes):
                seqs.append(None)
                data += m
                continue
            seq = self.link.tx_seq if getattr(m, "seq", None) is None else m.seq
            msg_type, payload = (m.type, m.payload) if isinstance(m, Raw) else (m.TYPE, m.pack())
            data += wire.encode_frame(msg_type, seq, payload)
            if adv:
                self.link.tx_seq = (self.link.tx_seq + 1) & 0xFFFF
            seqs.append(seq)
        self.link.port.write(data)
        return seqs

    def exchange(self, msgs, expected: list[str | None], *, advance=None) -> list:
        """Send ``msgs`` and a PING in one write; check each frame's answer against
        ``expected`` ("ack", an ERROR name, "hello_info", REF0; None: whatever it is, once);
        a trial that an ARM starts is read to its SUMMARY. Each frame is counted in the
        fuzz table."""
        self.token += 1
        ref0_errors = expected.count(REF0)
        if advance is None:
            advance = [w != REF0 for w in expected]
        seqs = self._write([*msgs, wire.Ping(token=self.token)], [*advance, True])[:-1]
        answers: dict[int, list[str]] = {}
        ref0, streaming, got_ping, frames = [], False, False, []
        while not got_ping or streaming:
            try:
                msg_type, seq, payload = self.link.receive_frame(HANG_S)
            except LinkTimeout:
                for _ in msgs:
                    FUZZ.tried(self.KIND, "hang")
                raise
            m = wire.decode_message(msg_type, payload)
            frames.append(m)
            if isinstance(m, wire.Heartbeat) and m.token == self.token:
                got_ping = True
            elif isinstance(m, wire.HelloInfo):
                answers.setdefault(seqs[0], []).append("hello_info")
            elif isinstance(m, wire.Ack):
                answers.setdefault(m.acked_seq, []).append("ack")
                streaming = streaming or m.acked_type == wire.ARM
            elif isinstance(m, wire.Error):
                if "\n" in m.text or len(m.text.encode()) > 200:
                    self.problems.append(f"an ERROR text that is not one line: {m.text!r}")
                if m.name == "internal":
                    self.problems.append(f"ERROR internal: {m.text}")
                if m.ref_seq == 0 and m.name in ("crc", "bad_length") and ref0_errors:
                    ref0.append(m.name)
                else:
                    answers.setdefault(m.ref_seq, []).append(m.name)
            elif isinstance(m, wire.Summary):
                streaming = False
        for msg, seq, want in zip(msgs, seqs, expected, strict=True):
            got = [] if seq is None else [a for a in answers.get(seq, [])
                                          if a != "sequence_gap"]
            if want == REF0:
                outcome = "one-line error"  # counted in ref0 below
            elif isinstance(msg, wire.Ping) or (isinstance(msg, Raw) and msg.type == wire.PING
                                                and want is None and not got):
                outcome = None  # answered by its HEARTBEAT
            else:
                if (want is not None and got != [want]) or len(got) != 1:
                    self.problems.append(f"{type(msg).__name__} (frame {seq}): expected "
                                         f"[{want or 'one answer'}], got {got}")
                outcome = None if got and got[0] in ("ack", "hello_info") else "one-line error"
            FUZZ.tried(self.KIND, outcome)
        if len(ref0) != ref0_errors:
            self.problems.append(f"expected {ref0_errors} ERROR(s) about no frame, got {ref0}")
        return frames

    # the cases -------------------------------------------------------------------

    def configure(self, cfg) -> str:
        want = doc_configure(cfg)
        self.exchange([cfg], [want])
        self.configured = want == "ack"
        return want

    def sim_trial(self, sim) -> None:
        want = doc_sim(sim)
        self.exchange([sim], [want])
        if want != "ack":
            self.configured = False  # a refused SIM_TRIAL unconfigures the device

    def arm(self, trial_id: int) -> wire.Summary | None:
        frames = self.exchange([wire.Arm(trial_id=trial_id)],
                               ["ack" if self.configured else "bad_state"])
        summaries = [f for f in frames if isinstance(f, wire.Summary)]
        if not self.configured:
            return None
        recs = [f for f in frames if isinstance(f, wire.Samples)]
        rows = sum(f.values.shape[0] for f in recs)
        stride = recs[0].stride if recs else 1
        if len(summaries) != 1 or summaries[0].trial_id != trial_id or \
                rows != -(-summaries[0].n_samples // stride):
            self.problems.append(f"ARM {trial_id}: {rows} records, summaries {summaries}")
            return None
        return summaries[0]

    def raw(self, rng) -> None:
        """Any type, any payload (of a command's length or not); the doc's answer where
        the payload parses, else its length or type error."""
        t = int(rng.integers(0, 256))
        if t in (wire.HELLO, wire.ARM):
            t = wire.PING  # HELLO and ARM have their own cases
        size = wire.MESSAGES[t]._FORMAT.size if t in COMMANDS else None
        n = int(rng.choice([size or 4, size or 0, int(rng.integers(0, 300))]))
        payload = rng.bytes(n)
        want = None
        if t not in COMMANDS:
            want = "unknown_type"
        elif n != size:
            want = "bad_length"
        elif t == wire.CONFIGURE:
            want = doc_configure(wire.Configure.unpack(payload))
        elif t == wire.SIM_TRIAL:
            want = doc_sim(wire.SimTrial.unpack(payload))
        elif t == wire.SETPOINT:
            # configured or not, only the set-points change: the rest stays valid
            want = doc_setpoint(wire.Setpoint.unpack(payload))
        elif t == wire.ABORT:
            want = "ack"
        self.exchange([Raw(t, payload)], [want])
        if t == wire.CONFIGURE and n == size:
            self.configured = want == "ack"
        if t in (wire.CONFIGURE, wire.SIM_TRIAL) and want != "ack":
            self.configured = False


@pytest.fixture(scope="module")
def emulator():
    e = EmulatorProcess("--speed", "max")
    yield e
    e.kill()


def test_the_emulator_answers_every_fuzzed_frame_as_documented(emulator):
    rng = np.random.default_rng(23)
    url, pid = emulator.url, emulator.proc.pid
    link = Link(open_port(url, timeout_s=HANG_S), timeout_s=HANG_S)
    link.handshake()
    fz = EmulatorFuzz(link)
    fz.configure(CFG)
    fz.arm(1)  # the kernels are loaded: the memory from here on is the fuzz's
    rss0 = _rss_mb(pid, "VmRSS")
    try:
        for i in range(300):
            _one_case(fz, rng, link, i)
        # an hour's hold, twice: simulated only up to the device's cap (600000 samples)
        for j in range(2):
            fz.configure(replace(CFG, max_samples=wire.NO_LIMIT, channels=1,
                                 samples_per_frame=1000))
            fz.sim_trial(replace(SIM, hold_s=3600.0))
            s = fz.arm(900 + j)
            assert s is not None and (s.n_samples, s.end_reason) == (600_000,
                                                                     wire.END_MAX_SAMPLES)
    except DeviceError:
        FUZZ.tried(EmulatorFuzz.KIND, "traceback")  # the emulator died or hung up
        raise
    peak, now = _rss_mb(pid, "VmHWM"), _rss_mb(pid, "VmRSS")
    assert fz.problems == []
    assert emulator.proc.poll() is None, "the emulator died"
    # bounded: the longest trial's arrays (~150 MB), not an hour of samples; no growth
    assert peak < rss0 + 400 and now < rss0 + 150, (rss0, peak, now)
    link.close()
    with SerialDevice(url=url) as dev:  # and it still runs a trial as the simulation does
        assert dev.run_trial(TrialSpec(condition=C2), PRESS, seed=3).events.t_f2_s is not None
    emulator.proc.kill()
    emulator.proc.wait(timeout=HANG_S)
    err = emulator.proc.stderr.read()
    if "Traceback" in err:
        FUZZ.tried(EmulatorFuzz.KIND, "traceback")
    FUZZ.lost(0, EmulatorFuzz.KIND)
    assert "Traceback" not in err, err


def _one_case(fz: EmulatorFuzz, rng, link: Link, i: int) -> None:
    r = rng.random()
    if r < 0.28:  # a CONFIGURE with fields fuzzed, then (if short enough) its trial
        base = CFG if rng.random() < 0.8 else replace(CFG, channels=0x1F, samples_per_frame=70)
        cfg = mutate(base, rng, int(rng.integers(1, 4)))
        fz.configure(cfg)
        if rng.random() < 0.4 and (not fz.configured or trial_frames(cfg) < MAX_TRIAL_FRAMES):
            fz.arm(i + 2)
    elif r < 0.40:  # a SIM_TRIAL with fields fuzzed, then ARM
        fz.configure(CFG)
        fz.sim_trial(mutate(SIM, rng, int(rng.integers(1, 3))))
        fz.arm(i + 2)
    elif r < 0.50:  # a SETPOINT with fields fuzzed, between trials
        sp = mutate(SETPOINT, rng, int(rng.integers(1, 3)))
        fz.exchange([sp], [doc_setpoint(sp)])
    elif r < 0.62:
        fz.raw(rng)
    elif r < 0.68:  # a bit flipped: one ERROR crc about no frame, and the frame is lost
        frame = bytearray(wire.encode_frame(wire.PING, link.tx_seq, wire.Ping(token=5).pack()))
        frame[int(rng.integers(1, len(frame) - 1))] ^= 1 << int(rng.integers(0, 8))
        if 0xC0 not in frame[1:-1]:  # (a flip that makes an END splits the frame: skipped)
            fz.exchange([bytes(frame)], [REF0])
    elif r < 0.73:  # a body over 4096 bytes, or bytes that never end a frame
        if rng.random() < 0.5:
            body = Raw(wire.CONFIGURE, b"\x00" * int(rng.integers(4089, 6000)))
            fz.exchange([body], [REF0])
        else:
            junk = bytes(rng.integers(0, 0xC0, size=8195, dtype=np.uint8))
            fz.exchange([junk + wire.END], [REF0])
    elif r < 0.80:  # HELLO: longer (a newer minor) with any seq, too short, or plain
        kind = int(rng.integers(0, 3))
        if kind == 0:
            extra = rng.bytes(int(rng.integers(1, 40)))
            hello = Raw(wire.HELLO, bytes([1, int(rng.integers(1, 9)), 0, 0]) + extra,
                        seq=int(rng.integers(0, 65536)))
            link.tx_seq = 0  # the HELLO is frame 0 whatever its seq field: the PING is 1
            fz.exchange([hello], ["hello_info"])
            fz.configured = False
        elif kind == 1:
            fz.exchange([Raw(wire.HELLO, rng.bytes(int(rng.integers(0, 2))))], ["bad_length"],
                        advance=[False])
        else:
            link.handshake()
            fz.configured = False
    elif r < 0.90:  # ABORT of the streaming trial, or of another
        fz.configure(CFG)
        other = bool(rng.random() < 0.5)
        frames = fz.exchange([wire.Arm(trial_id=77), wire.Abort(trial_id=78 if other else 77)],
                             ["ack", "ack"])
        [s] = [f for f in frames if isinstance(f, wire.Summary)]
        if other and s.end_reason == wire.END_ABORTED:
            fz.problems.append(f"an ABORT of another trial ended trial 77: {s}")
    elif rng.random() < 0.5:
        fz.exchange([wire.Ping(token=int(rng.integers(0, 2**32)))], [None])
    else:
        fz.arm(i + 2)  # in whatever state the device is


# ------------------------------------------------------------- "device values": the host


def _fuzz_trial(rng):
    """A fault for the fake device: random and mutated values, events, summary, frames."""

    def fault(frames, t):
        frames = list(frames)
        recs = samples(frames)
        for _ in range(int(rng.integers(1, 4))):
            r = rng.random()
            if r < 0.35:  # values in the records
                f = recs[int(rng.integers(len(recs)))]
                i, j = int(rng.integers(f.values.shape[0])), int(rng.integers(f.values.shape[1]))
                x = float(f.values[i, j])
                with np.errstate(over="ignore", invalid="ignore"):
                    f.values[i, j] = rng.choice([_f32(rng), x * (1 + 1e-7), -x, x + 0.01, 0.0])
            elif r < 0.55:  # the summary's fields (if an earlier change left it)
                for k, f in enumerate(frames):
                    if isinstance(f, wire.Summary):
                        frames[k] = mutate(f, rng, int(rng.integers(1, 3)))
            elif r < 0.65:  # an event's fields
                evs = [n for n, f in enumerate(frames) if isinstance(f, wire.Event)]
                if evs:
                    k = evs[int(rng.integers(len(evs)))]
                    frames[k] = mutate(frames[k], rng, 1)
            elif r < 0.80 and frames:  # a frame dropped, doubled or moved
                k = int(rng.integers(len(frames)))
                f = frames.pop(k)
                if rng.random() < 0.5:
                    frames.insert(int(rng.integers(len(frames) + 1)), f)
                    if rng.random() < 0.5:
                        frames.insert(k, f)
            elif r < 0.90:  # a frame of any type and payload
                t_ = int(rng.choice([int(rng.integers(0, 256)), *range(0x81, 0x88)]))
                frames.insert(int(rng.integers(len(frames) + 1)),
                              Raw(t_, rng.bytes(int(rng.integers(0, 300)))))
            elif r < 0.95:  # bytes that are not a frame (END bytes included)
                frames.insert(int(rng.integers(len(frames) + 1)),
                              Bytes(rng.bytes(int(rng.integers(1, 300)))))
            elif frames:  # the stream stops somewhere: silence
                frames = frames[:int(rng.integers(len(frames)))]
        return frames

    return fault


def test_the_host_takes_any_device_values_or_refuses_them_in_one_line(monkeypatch):
    import types

    from serial.urlhandler import protocol_socket

    # pyserial's socket close sleeps 0.3 s "in case of quick reconnects"; the host
    # reconnects after each refused trial, and the fake device needs no such pause
    monkeypatch.setattr(protocol_socket, "time", types.SimpleNamespace(sleep=lambda s: None))
    kind = "device values"
    rng = np.random.default_rng(2023)
    with FakeDevice() as fake, SerialDevice(url=fake.url, timeout_s=0.3) as dev:
        problems = []
        for _ in range(200):
            fake.faults[fake.trials + 1] = _fuzz_trial(rng)
            outcome: dict = {}

            def run(outcome=outcome):
                try:
                    dev.run_trial(TrialSpec(condition=C1), PRESS, seed=1)
                    outcome["ok"] = True
                except DeviceError as exc:
                    outcome["error"] = str(exc)
                except Exception as exc:  # noqa: BLE001 - what the fuzz looks for
                    outcome["traceback"] = f"{type(exc).__name__}: {exc}"

            thread = threading.Thread(target=run, daemon=True)
            thread.start()
            thread.join(HANG_S)
            if thread.is_alive():
                FUZZ.tried(kind, "hang")
                problems.append("hang")
                break
            if "traceback" in outcome:
                FUZZ.tried(kind, "traceback")
                problems.append(outcome["traceback"])
            elif "error" in outcome:
                FUZZ.tried(kind, "one-line error")
                text = outcome["error"]
                if "\n" in text or not text.startswith(f"{fake.url}: "):
                    problems.append(f"not one line naming the device: {text!r}")
            else:
                FUZZ.tried(kind)
        FUZZ.lost(0, kind)
        assert problems == [] and fake.errors == []
