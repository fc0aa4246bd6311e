"""The wire protocol's frames and messages (docs/wire-protocol.md), the host's link on
pyserial's loop://, and the emulator's answers, in-process over a socket pair."""

from __future__ import annotations

import zlib

import numpy as np
import pytest
from device.emulation import (
    Pair,
    check_a_live_setpoint_applies_from_the_next_sample,
    errors_until_ack,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from psychoclick.device import wire
from psychoclick.device.emulator import parse_faults
from psychoclick.device.press_model import PressProfile
from psychoclick.device.serial_backend import Link, SerialDevice, configure_message, open_port
from psychoclick.device.trial_spec import C1, TrialSpec
from psychoclick.errors import DeviceError, ParameterError
from psychoclick.physics.finger import FingerLoad

PRESS = PressProfile(peak_force_n=1.2, press_rate_n_s=8.0, hold_s=0.05, release_rate_n_s=10.0)
#: bytes SLIP must escape, over-represented
SPECIAL = st.binary(max_size=300) | st.lists(st.sampled_from([0xC0, 0xDB, 0xDC, 0xDD, 0x00]),
                                             max_size=300).map(bytes)


def test_crc_is_crc32_iso_hdlc():
    assert zlib.crc32(b"123456789") == 0xCBF43926  # the catalogue's check value


@settings(max_examples=200, deadline=None)
@given(payload=SPECIAL, seq=st.integers(0, 0xFFFF), cuts=st.lists(st.integers(0, 700)))
def test_frames_survive_any_bytes_and_any_chunking(payload, seq, cuts):
    frame = wire.encode_frame(wire.SAMPLES, seq, payload)
    assert frame[:1] == frame[-1:] == wire.END and wire.END not in frame[1:-1]
    assert len(frame) <= 2 * (len(payload) + 8) + 2
    stream = frame * 2
    reader, bodies, start = wire.FrameReader(), [], 0
    for cut in sorted(c for c in cuts if c < len(stream)) + [len(stream)]:
        bodies += reader.feed(stream[start:cut])
        start = cut
    assert [wire.decode_frame(b) for b in bodies] == [(wire.SAMPLES, seq, payload)] * 2


def test_a_flipped_bit_fails_the_crc():
    frame = bytearray(wire.encode_frame(wire.ARM, 3, wire.Arm(trial_id=7).pack()))
    frame[6] ^= 0x10
    [body] = wire.FrameReader().feed(bytes(frame))
    with pytest.raises(wire.FrameError, match="CRC mismatch") as exc:
        wire.decode_frame(body)
    assert exc.value.code == wire.E_CRC


def test_message_layouts_are_the_documented_sizes():
    sizes = {wire.Hello: 4, wire.Configure: 128, wire.SimTrial: 44, wire.Arm: 4, wire.Abort: 4,
             wire.Setpoint: 32, wire.Ping: 4, wire.Ack: 4, wire.Event: 12, wire.Summary: 40,
             wire.Heartbeat: 12}
    assert {m: m._FORMAT.size for m in sizes} == sizes
    assert wire.HelloInfo._FORMAT.size == 48 and wire.Samples._FORMAT.size == 16
    assert wire.Error._FORMAT.size == 6
    assert wire.max_samples_per_frame(wire.CH_FORCE | wire.CH_VELOCITY | wire.CH_VOLTAGE) == 113
    assert wire.max_samples_per_frame(sum(wire.CHANNEL_WIDTHS)) == 72


def test_messages_round_trip():
    cfg = configure_message(TrialSpec(condition=C1, inversion_delay_s=0.0015), FingerLoad(),
                            sample_period_s=1e-4, channels=7, decimation=2,
                            samples_per_frame=10, tail_samples=1000, max_samples=300_000)
    assert (cfg.u_bd_m_s, cfg.u_bq_m_s, cfg.u_ld_m_s, cfg.u_lq_m_s) == (0.0, 0.3, 0.3, 0.0)
    assert (cfg.bending_on, cfg.invert_bending_at, cfg.inversion_delay_samples) == (0, 1, 15)
    info = wire.HelloInfo(major=1, minor=0, max_frame_bytes=1024, capabilities=3,
                          sample_rate_hz=10_000, firmware_id="stm32f405 v2",
                          plate=tuple(float(i) for i in range(8)))
    values = np.arange(30, dtype="<f4").reshape(3, 10)
    msgs = [cfg, info, wire.HelloInfo(**{**info.__dict__, "plate": None}),
            wire.SimTrial(seed=2**64 - 1, peak_force_n=1.0, press_rate_n_s=2.0, hold_s=0.1,
                          release_rate_n_s=3.0, fidelity=1),
            wire.Error(code=wire.E_UNSUPPORTED, ref_seq=9, ref_type=wire.SIM_TRIAL,
                       text="no simulation on hardware"),
            wire.Summary(trial_id=1, n_samples=9000, k_f1=100, k_f2=-1, k_release=800,
                         flags=2, end_reason=wire.END_RELEASED, overruns=0, busy_mean_us=1.5,
                         busy_max_us=9.0, late_max_us=0.25)]
    for m in msgs:
        assert wire.decode_message(m.TYPE, m.pack()) == m
    s = wire.decode_message(wire.SAMPLES, wire.Samples.payload(4, 50, 2, 23, values))
    assert (s.trial_id, s.first_sample, s.stride, s.channels) == (4, 50, 2, 23)
    assert np.array_equal(s.values, values)
    with pytest.raises(wire.FrameError, match="unknown message type 0x7f"):
        wire.decode_message(0x7F, b"")
    with pytest.raises(wire.FrameError, match="Arm has 3 payload bytes"):
        wire.decode_message(wire.ARM, b"abc")


def test_a_hello_of_another_major_version_is_reported_before_anything_else():
    payload = bytes([99, 4]) + b"whatever the layout of version 99 is"
    with pytest.raises(DeviceError, match=r"host speaks 1\.0, the device 99\.4"):
        wire.HelloInfo.unpack(payload)


def test_sequence_gaps_wrap_around():
    assert wire.seq_gap(0xFFFF, 1) == 2 and wire.seq_gap(5, 5) == 0


def test_loop_url_echoes_and_no_device_answers():
    port = open_port("loop://", timeout_s=0.2)
    link = Link(port, timeout_s=0.2)
    seq = link.send(wire.Ping(token=5))
    assert link.receive_frame() == (wire.PING, seq, wire.Ping(token=5).pack())
    link.close()
    with pytest.raises(DeviceError, match="loop://: the link echoes what the host sends"):
        SerialDevice(url="loop://", timeout_s=0.2)


def test_bad_urls_are_one_line_device_errors():
    with pytest.raises(DeviceError, match="unknown serial URL option 'speed'"):
        open_port("serial:///dev/null?speed=9", timeout_s=0.1)
    with pytest.raises(DeviceError, match=r"socket://127.0.0.1:1: cannot open \(.*refused"):
        SerialDevice(url="socket://127.0.0.1:1", timeout_s=0.2)


def test_fault_flags_parse():
    assert parse_faults(["drop-after=5", "version=99"]).drop_after == 5
    with pytest.raises(ParameterError, match="KEY=N"):
        parse_faults(["explode=1"])


# ------------------------------------------------------- the emulator's protocol, in-process


@pytest.fixture
def pair():
    p = Pair()
    yield p
    p.close()


def test_the_emulator_refuses_commands_out_of_order(pair):
    link = pair.link
    seq = link.send(wire.Arm(trial_id=1))  # before HELLO
    err = wire.Error.unpack(link.receive_frame()[2])
    assert (err.name, err.ref_seq, err.text) == ("bad_state", seq, "send HELLO first")
    hello = link.handshake()
    assert hello.capabilities & wire.CAP_SIMULATION and hello.sample_rate_hz == 10_000
    [err] = errors_until_ack(link, link.send(wire.Arm(trial_id=1)))
    assert err.name == "bad_state" and "CONFIGURE" in err.text
    [err] = errors_until_ack(link, link.send(wire.Ack(acked_seq=0, acked_type=1)))
    assert err.name == "unknown_type"
    spec = TrialSpec(condition=C1)
    bad = configure_message(spec, FingerLoad(), sample_period_s=1e-4, channels=7, decimation=1,
                            samples_per_frame=25, tail_samples=0, max_samples=10)
    from dataclasses import replace

    [err] = errors_until_ack(link, link.send(replace(bad, f2_n=0.1)))
    assert (err.name, err.text) == ("bad_value", "'f2_n' must be in ('f1_n', 100] N (got "
                                                 "f1_n=0.4, f2_n=0.1)")
    [err] = errors_until_ack(link, link.send(replace(bad, debounce_samples=3)))
    assert err.name == "unsupported"
    # a host frame lost on the way: the device reports the gap
    link.tx_seq += 1
    [err] = errors_until_ack(link, link.send(wire.Ping(token=1)))
    assert err.name == "sequence_gap"


@pytest.fixture
def realtime_pair():
    p = Pair(speed="realtime")
    yield p
    p.close()


def test_a_live_setpoint_applies_from_the_next_sample(realtime_pair):
    """Paced in real time, so the command arrives while the press is on."""
    check_a_live_setpoint_applies_from_the_next_sample(realtime_pair.link)


def _run(link, cfg, seed=1):
    sim = wire.SimTrial(seed=seed, peak_force_n=1.2, press_rate_n_s=8.0, hold_s=0.05,
                        release_rate_n_s=10.0)
    for m in (cfg, sim, wire.Arm(trial_id=1)):
        assert errors_until_ack(link, link.send(m)) == []
    n = 0
    while not isinstance(m := link.receive(), wire.Summary):
        n += m.values.shape[0] if isinstance(m, wire.Samples) else 0
    return m, n


def test_a_trial_ends_at_the_tail_after_the_release_or_at_max_samples(pair):
    link = pair.link
    link.handshake()
    base = configure_message(TrialSpec(condition=C1), FingerLoad(), sample_period_s=1e-4,
                             channels=wire.CH_FORCE, decimation=1, samples_per_frame=25,
                             tail_samples=wire.NO_LIMIT, max_samples=wire.NO_LIMIT)
    from dataclasses import replace

    whole, n = _run(link, base)
    assert whole.end_reason == wire.END_PRESS_OVER and n == whole.n_samples
    tail, n = _run(link, replace(base, tail_samples=100))
    assert tail.end_reason == wire.END_RELEASED and n == tail.n_samples == tail.k_release + 101
    short, n = _run(link, replace(base, max_samples=500))
    assert short.end_reason == wire.END_MAX_SAMPLES and n == 500 and short.k_f1 == -1
    # the flags of what streamed (click.detect_events' rule)
    assert whole.flags == 0 and short.flags == 1 | 2
