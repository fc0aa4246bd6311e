"""The emulator never dies and never grows without bound (issue 23, item 7): every CONFIGURE,
SIM_TRIAL and SETPOINT value outside docs/wire-protocol.md's ranges is ERROR bad_value (NaN
and a zero drive frequency included), a refused command unconfigures the device, one answer
per command, HELLO / HELLO_INFO carry seq 0, a longer HELLO of a newer minor is taken, a
press is simulated only up to max_samples, and a bug in handling a frame is ERROR internal.

In-process: an emulator session on a socket pair (device.emulation.Pair); the real process
is fuzzed in test_device_fuzz.py. "Answered" means: the frames the device sends until the
HEARTBEAT of a PING sent after the command (the device answers in order), so no test waits
for silence."""

from __future__ import annotations

import math
import struct
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from device.emulation import Pair

from psychoclick.device import wire
from psychoclick.device.press_model import PressProfile
from psychoclick.device.serial_backend import configure_message
from psychoclick.device.simulated import SimulatedDevice
from psychoclick.device.trial_spec import C1, TrialSpec
from psychoclick.physics.finger import FingerLoad

PRESS = PressProfile(peak_force_n=1.2, press_rate_n_s=8.0, hold_s=0.05, release_rate_n_s=10.0)
SIM = wire.SimTrial(seed=1, peak_force_n=1.2, press_rate_n_s=8.0, hold_s=0.05,
                    release_rate_n_s=10.0)
CFG = configure_message(TrialSpec(condition=C1), FingerLoad(), sample_period_s=1e-4,
                        channels=wire.CH_FORCE | wire.CH_TRUE_FORCE, decimation=1,
                        samples_per_frame=100, tail_samples=wire.NO_LIMIT, max_samples=300_000)
NAN, INF = math.nan, math.inf
# the paper's plate's band (docs/wire-protocol.md): [33959.94, 34370.00] Hz
BAND = (33959.943650079134, 34370.00282709129)


@pytest.fixture
def link():
    p = Pair()
    p.link.handshake()
    yield p.link
    p.close()


_token = [100]


def send_all(link, *msgs) -> list[int]:
    """``msgs`` in one write (so the device reads them together), as the link numbers them."""
    seqs, data = [], b""
    for m in msgs:
        seqs.append(link.tx_seq)
        data += wire.encode_frame(m.TYPE, link.tx_seq, m.pack())
        link.tx_seq = (link.tx_seq + 1) & 0xFFFF
    link.port.write(data)
    return seqs


def next_frame(link):
    """The next frame that is not an unsolicited HEARTBEAT: (type, seq, payload)."""
    while True:
        msg_type, seq, payload = link.receive_frame()
        if msg_type != wire.HEARTBEAT or wire.Heartbeat.unpack(payload).token != 0:
            return msg_type, seq, payload


def answered(link, *msgs) -> list:
    """Send ``msgs`` back to back, then a PING, in one write; everything the device sends
    until that PING's HEARTBEAT (unsolicited heartbeats left out), with each message's seq."""
    _token[0] += 1
    *seqs, _ = send_all(link, *msgs, wire.Ping(token=_token[0]))
    out = []
    while True:
        m = link.receive()
        if isinstance(m, wire.Heartbeat):
            if m.token == _token[0]:
                return seqs, out
            continue
        out.append(m)


def replies(out, seq):
    """The ACK / ERROR frames that answer frame ``seq``."""
    return [m for m in out if isinstance(m, wire.Ack | wire.Error)
            and (m.acked_seq if isinstance(m, wire.Ack) else m.ref_seq) == seq]


def one_answer(link, msg):
    """The one ACK or ERROR of a command (asserting there is exactly one)."""
    (seq,), out = answered(link, msg)
    [answer] = replies(out, seq)
    return answer


def refused(link, msg, name="bad_value") -> str:
    answer = one_answer(link, msg)
    assert isinstance(answer, wire.Error) and answer.name == name, answer
    assert "\n" not in answer.text
    return answer.text


@pytest.mark.parametrize(("field", "value", "says"), [
    ("f1_n", NAN, "'f1_n' must be in (0, 100] N (got f1_n=nan)"),
    ("f1_n", 0.0, "'f1_n' must be in (0, 100] N"),
    ("f1_n", -INF, "'f1_n' must be in (0, 100] N"),
    ("f2_n", 100.5, "'f2_n' must be in ('f1_n', 100] N (got f1_n=0.4, f2_n=100.5)"),
    ("f2_n", NAN, "'f2_n' must be in ('f1_n', 100] N"),
    ("release_n", 0.4, "'release_n' must be in [0, 'f1_n') N (got f1_n=0.4, release_n=0.4)"),
    ("release_n", -0.1, "'release_n' must be in [0, 'f1_n') N"),
    ("u_bq_m_s", 10.5, "'u_bq_m_s' must be in [-10, 10] m/s (got u_bq_m_s=10.5)"),
    ("u_bd_m_s", INF, "'u_bd_m_s' must be in [-10, 10] m/s"),
    ("u_ld_m_s", NAN, "'u_ld_m_s' must be in [-10, 10] m/s"),
    ("drive_frequency_hz", 0.0, "'drive_frequency_hz' must be in the plate's band [33959.94, "
                                "34370.00] Hz (got drive_frequency_hz=0.0)"),
    ("drive_frequency_hz", NAN, "'drive_frequency_hz' must be in the plate's band"),
    ("drive_frequency_hz", 34_400.0, "'drive_frequency_hz' must be in the plate's band"),
    ("response_time_s", 1.5e-4, "'response_time_s' must be at least two sample periods (0.0002 s)"),
    ("response_time_s", 1.01, "'response_time_s' must be in (0, 1] s"),
    ("response_time_s", NAN, "'response_time_s' must be in (0, 1] s"),
    ("voltage_limit_v", 0.0, "'voltage_limit_v' must be in (0, 1000] V"),
    ("voltage_limit_v", 1e30, "'voltage_limit_v' must be in (0, 1000] V"),
    ("finger_bending_n_s_m_at_1n", -1.0, "'finger_bending_n_s_m_at_1n' must be in [0, 1000] N s/m"),
    ("finger_longitudinal_n_s_m_at_1n", NAN, "'finger_longitudinal_n_s_m_at_1n' must be in"),
    ("finger_force_exponent", 0.0, "'finger_force_exponent' must be in (0, 2]"),
    ("finger_force_exponent", 2.5, "'finger_force_exponent' must be in (0, 2]"),
    ("inversion_delay_samples", 100_001, "'inversion_delay_samples' must be in [0, 100000]"),
    ("tail_samples", 600_001, "'tail_samples' must be in [0, 600000] or 0xFFFFFFFF"),
    ("max_samples", 0, "'max_samples' must be in [1, 600000] or 0xFFFFFFFF"),
    ("max_samples", 600_001, "'max_samples' must be in [1, 600000]"),
    ("bending_on", 3, "'bending_on' must be in [0, 2]"),
    ("longitudinal_on", 255, "'longitudinal_on' must be in [0, 2]"),
    ("invert_bending_at", 0, "'invert_bending_at' must be 2 (never), or 1 (f2) after "
                             "'bending_on' 0 (f1) (got bending_on=0, invert_bending_at=0)"),
    ("debounce_samples", 0, "'debounce_samples' must be in [1, 255]"),
    ("controller_flags", 0x28, "'controller_flags' must be bits 0-4 only (got "
                               "controller_flags=0x28)"),
    ("channels", 0x06, "'channels' must be bits 0-4 only, bit 0 (force) set"),
    ("channels", 0x21, "'channels' must be bits 0-4 only"),
    ("decimation", 0, "'decimation' must be in [1, 1000]"),
    ("decimation", 1001, "'decimation' must be in [1, 1000]"),
    ("samples_per_frame", 0, "'samples_per_frame' must be in [1, 65535]"),
])
def test_a_configure_value_out_of_its_range_is_bad_value_and_unconfigures(link, field, value,
                                                                          says):
    assert one_answer(link, CFG) == wire.Ack(acked_seq=link.tx_seq - 2, acked_type=wire.CONFIGURE)
    assert says in refused(link, replace(CFG, **{field: value}))
    # the refused CONFIGURE took the earlier one with it: an ARM sent after it runs nothing
    assert "ARM needs a CONFIGURE" in refused(link, wire.Arm(trial_id=1), "bad_state")


@pytest.mark.parametrize("values", [
    dict(f1_n=99.0, f2_n=100.0, release_n=0.0),
    dict(f1_n=1e-9, f2_n=2e-9, release_n=0.0),
    dict(u_bd_m_s=-10.0, u_bq_m_s=10.0, u_ld_m_s=10.0),
    dict(drive_frequency_hz=BAND[0]), dict(drive_frequency_hz=BAND[1]),
    dict(response_time_s=2e-4), dict(response_time_s=1.0),
    dict(voltage_limit_v=1000.0), dict(voltage_limit_v=1e-3),
    dict(finger_bending_n_s_m_at_1n=0.0, finger_longitudinal_n_s_m_at_1n=1000.0,
         finger_force_exponent=2.0),
    dict(inversion_delay_samples=100_000),
    dict(tail_samples=0), dict(tail_samples=600_000), dict(max_samples=1),
    dict(max_samples=600_000), dict(max_samples=wire.NO_LIMIT),
    dict(bending_on=1, invert_bending_at=2), dict(longitudinal_on=2),
    dict(controller_flags=0x1F), dict(channels=0x1F), dict(decimation=1000),
    dict(samples_per_frame=1), dict(samples_per_frame=0xFFFF),
])
def test_values_at_the_ends_of_their_ranges_are_accepted(link, values):
    assert isinstance(one_answer(link, replace(CFG, **values)), wire.Ack)


def test_what_the_emulator_cannot_run_is_unsupported(link):
    assert "debounces over 2 samples" in refused(link, replace(CFG, debounce_samples=3),
                                                 "unsupported")
    assert "U_L on +d only" in refused(link, replace(CFG, u_lq_m_s=0.1), "unsupported")
    assert "U_L on +d only" in refused(link, replace(CFG, u_ld_m_s=-0.1), "unsupported")


@pytest.mark.parametrize(("field", "value"), [
    ("peak_force_n", 0.0), ("peak_force_n", 501.0), ("peak_force_n", NAN),
    ("press_rate_n_s", 0.0), ("press_rate_n_s", INF), ("press_rate_n_s", 2e6),
    ("hold_s", -1e-9), ("hold_s", 3601.0), ("hold_s", NAN),
    ("release_rate_n_s", 1e-4), ("release_rate_n_s", -INF), ("fidelity", 2),
])
def test_a_sim_trial_value_out_of_its_range_is_bad_value_and_unconfigures(link, field, value):
    assert isinstance(one_answer(link, CFG), wire.Ack)
    assert f"'{field}' must be" in refused(link, replace(SIM, **{field: value}))
    assert "ARM needs a CONFIGURE" in refused(link, wire.Arm(trial_id=1), "bad_state")


@pytest.mark.parametrize("value", [NAN, INF, -10.5, 1e300])
def test_a_setpoint_out_of_range_is_bad_value_and_changes_nothing(link, value):
    assert isinstance(one_answer(link, CFG), wire.Ack)
    sp = wire.Setpoint(u_bd_m_s=0.0, u_bq_m_s=value, u_ld_m_s=0.3, u_lq_m_s=0.0)
    assert "'u_bq_m_s' must be in [-10, 10] m/s" in refused(link, sp)
    assert isinstance(one_answer(link, wire.Arm(trial_id=1)), wire.Ack)  # still configured


def _stream(link):
    """Frames until the SUMMARY."""
    out = []
    while not isinstance(m := link.receive(), wire.Summary):
        out.append(m)
    return out, m


def test_one_ack_per_command_a_live_setpoint_included(link):
    # CONFIGURE, SIM_TRIAL, ARM and a SETPOINT in one write: the trial streams when the
    # SETPOINT is handled (and cannot end before the host reads: all five channels, 760 kB)
    sp = wire.Setpoint(u_bd_m_s=0.0, u_bq_m_s=0.2, u_ld_m_s=0.1, u_lq_m_s=0.0)
    seqs, out = answered(link, replace(CFG, channels=0x1F, samples_per_frame=70), SIM,
                         wire.Arm(trial_id=7), sp)
    more, summary = _stream(link)
    out += more
    # one ACK each, in order; the SETPOINT's after its EVENT setpoint_applied
    assert [replies(out, s) for s in seqs] == [
        [wire.Ack(acked_seq=s, acked_type=t)] for s, t in zip(
            seqs, (wire.CONFIGURE, wire.SIM_TRIAL, wire.ARM, wire.SETPOINT), strict=True)]
    [ev] = [m for m in out if isinstance(m, wire.Event) and m.kind == 4]
    assert ev.ref_seq == seqs[3] and ev.sample_index < summary.n_samples
    assert out.index(ev) < out.index(replies(out, seqs[3])[0])
    # an ABORT of a trial that is not streaming: acknowledged, nothing else
    (seq,), out = answered(link, wire.Abort(trial_id=7))
    assert out == [wire.Ack(acked_seq=seq, acked_type=wire.ABORT)]


def test_hello_and_hello_info_carry_seq_0_and_a_longer_hello_is_taken():
    p = Pair()
    try:
        link = p.link
        # a HELLO whatever its seq field says is frame 0: HELLO_INFO has seq 0, and the
        # host's next frame is 1
        link.port.write(wire.encode_frame(wire.HELLO, 7, wire.Hello().pack()))
        msg_type, seq, payload = next_frame(link)
        assert (msg_type, seq) == (wire.HELLO_INFO, 0)
        link.tx_seq, link.rx_expected = 1, 1
        assert isinstance(one_answer(link, CFG), wire.Ack)
        # a newer minor's HELLO, with fields appended: taken, and so are its longer commands
        longer = bytes([wire.PROTOCOL_MAJOR, wire.PROTOCOL_MINOR + 1, 0, 0]) + b"12345678"
        link.port.write(wire.encode_frame(wire.HELLO, 0, longer))
        msg_type, seq, payload = next_frame(link)
        assert (msg_type, seq) == (wire.HELLO_INFO, 0)
        link.tx_seq, link.rx_expected = 1, 1
        (seq,), out = answered(link, _Longer(CFG))
        assert replies(out, seq) == [wire.Ack(acked_seq=seq, acked_type=wire.CONFIGURE)]
        # from a host of our own minor, a longer payload is bad_length; so is a short HELLO
        link.handshake()
        assert "Configure has 132 payload bytes, not 128" in refused(link, _Longer(CFG),
                                                                      "bad_length")
        for short in (b"\x01", bytes([wire.PROTOCOL_MAJOR, 0, 0])):
            link.port.write(wire.encode_frame(wire.HELLO, 0, short))
            msg_type, _, payload = next_frame(link)
            err = wire.Error.unpack(payload)
            assert (msg_type, err.name) == (wire.ERROR, "bad_length"), err
    finally:
        p.close()


class _Longer:
    """A message with 4 bytes a newer minor would append."""

    def __init__(self, msg):
        self.msg, self.TYPE = msg, msg.TYPE

    def pack(self):
        return self.msg.pack() + b"more"


def test_a_frame_body_over_4096_bytes_is_bad_length(link):
    link.port.write(wire.encode_frame(wire.CONFIGURE, link.tx_seq, b"\0" * 4200))
    err = wire.Error.unpack(next_frame(link)[2])
    assert err.name == "bad_length" and "must be at most 4096 bytes" in err.text


def test_a_bug_in_the_emulator_is_error_internal_and_the_device_goes_on(monkeypatch):
    from psychoclick.device.emulator import session

    def broken(*args):
        raise ZeroDivisionError("float division by zero")

    p = Pair()
    try:
        p.link.handshake()
        monkeypatch.setattr(session, "compute_trial", broken)
        seqs, out = answered(p.link, CFG, SIM, wire.Arm(trial_id=1))
        [err] = [m for m in out if isinstance(m, wire.Error)]
        assert (err.name, err.text) == ("internal", "ZeroDivisionError: float division by zero")
        monkeypatch.undo()
        seqs, out = answered(p.link, CFG, SIM, wire.Arm(trial_id=2))
        assert all(isinstance(m, wire.Ack) for s in seqs for m in replies(out, s))
        assert p.thread.is_alive()
    finally:
        p.close()


def _records(link, cfg, sim):
    seqs, out = answered(link, cfg, sim, wire.Arm(trial_id=3))
    more, summary = _stream(link)
    blocks = [m.values for m in out + more if isinstance(m, wire.Samples)]
    return np.concatenate(blocks), summary


def test_an_hour_long_hold_is_simulated_only_up_to_max_samples(link):
    hour = replace(SIM, hold_s=3600.0)
    records, s = _records(link, replace(CFG, max_samples=3000), hour)
    assert (s.n_samples, s.end_reason, s.flags) == (3000, wire.END_MAX_SAMPLES, 4)
    press = PressProfile(peak_force_n=1.2, press_rate_n_s=8.0, hold_s=3600.0,
                         release_rate_n_s=10.0)
    expected = SimulatedDevice().run_trial(TrialSpec(condition=C1), press, seed=1,
                                           max_samples=3000)
    assert np.array_equal(records[:, 0], expected.force_n.astype(np.float32))
    # max_samples 0xFFFFFFFF: the device's cap, 600000 samples (60 s)
    records, s = _records(link, replace(CFG, max_samples=wire.NO_LIMIT, channels=1,
                                        samples_per_frame=1000), hour)
    assert (s.n_samples, s.end_reason, records.shape) == (600_000, wire.END_MAX_SAMPLES,
                                                          (600_000, 1))


def test_the_trial_ends_on_the_release_sample_plus_the_tail(link):
    for tail in (0, 1, 250):
        _, s = _records(link, replace(CFG, tail_samples=tail), SIM)
        assert s.end_reason == wire.END_RELEASED and s.n_samples == s.k_release + 1 + tail


def test_arm_without_sim_trial_runs_a_typical_press(link):
    seqs, out = answered(link, CFG, wire.Arm(trial_id=4))
    assert all(isinstance(m, wire.Ack) for s in seqs for m in replies(out, s))
    _, s = _stream(link)
    assert s.end_reason in (wire.END_PRESS_OVER, wire.END_MAX_SAMPLES) and s.n_samples > 0


def test_the_ranges_table_of_the_doc_names_every_field():
    text = (Path(__file__).resolve().parents[2] / "docs" / "wire-protocol.md").read_text()
    from dataclasses import fields

    for name in (f.name for f in fields(wire.Configure)
                 if not f.name.startswith(("u_", "finger_", "reserved"))):
        assert f"| `{name}`" in text, name
    for name in ("bending_damping_n_s_m_at_1n", "longitudinal_damping_n_s_m_at_1n",
                 "force_exponent", "peak_force_n", "press_rate_n_s", "hold_s",
                 "release_rate_n_s", "fidelity"):
        assert f"`{name}`" in text, name
    assert struct.calcsize("<3d4dd2d3d3I4BBBHHH") == 128


def test_a_valid_configure_keeps_the_pending_sim_trial(link):
    """Only a refused CONFIGURE or SIM_TRIAL unconfigures: SIM_TRIAL then CONFIGURE is the
    host's press as well."""
    records, s = _records_in_order(link, SIM, replace(CFG, max_samples=wire.NO_LIMIT))
    expected = SimulatedDevice().run_trial(TrialSpec(condition=C1), PRESS, seed=1)
    assert s.n_samples == expected.force_n.size
    assert np.array_equal(records[:, 0], expected.force_n.astype(np.float32))


def _records_in_order(link, *msgs):
    seqs, out = answered(link, *msgs, wire.Arm(trial_id=5))
    more, summary = _stream(link)
    return np.concatenate([m.values for m in out + more if isinstance(m, wire.Samples)]), summary
