"""The host build of the firmware as the device (firmware/build/host/psychoclick-fw on
127.0.0.1): the DeviceBackend conformance checks, the paper's trials equal to the in-process
simulation (events, flags and the float32 force exactly; velocities, voltages and features
within float32 rounding), its answers to commands out of order, a decimated stream, a pty,
a stored plate, the real-time figures of --speed realtime, and the sanitizer build."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from device import test_backend_conformance as conformance
from device.emulation import check_a_live_setpoint_applies_from_the_next_sample, errors_until_ack

from psychoclick.device import wire
from psychoclick.device.backends import open_backend
from psychoclick.device.press_model import PressProfile
from psychoclick.device.serial_backend import Link, SerialDevice, configure_message, open_port
from psychoclick.device.simulated import SimulatedDevice
from psychoclick.device.trial_spec import C1, CONTROLLERS, TrialSpec
from psychoclick.errors import DeviceError
from psychoclick.physics.finger import FingerLoad

PRESS = PressProfile(peak_force_n=1.5, press_rate_n_s=5.0, hold_s=0.3, release_rate_n_s=8.0)
SPEC = TrialSpec(condition=C1)
EXACT_F32 = ("force_n", "force_true_n")
#: float32 loops against float64 ones: the traces' differences, relative to their scale
TRACE_RTOL = 2e-5


def _f32(a):
    return a.astype(np.float32).astype(np.float64)


def test_the_backend_conformance_checks_pass(host_fw):
    # the host's press on the firmware's simulated plate: reproducible
    conformance.test_backend_conformance((SerialDevice(url=host_fw.url), True))


def test_hello(host_fw):
    with SerialDevice(url=host_fw.url) as dev:
        h = dev.hello
    assert h.firmware_id.startswith("psychoclick-fw") and (h.major, h.minor) == (1, 0)
    assert h.capabilities == (wire.CAP_SIMULATION | wire.CAP_LIVE_SETPOINT | wire.CAP_OPEN_LOOP
                              | wire.CAP_SETPOINT_CHANNEL)
    assert h.sample_rate_hz == 10_000 and h.max_frame_bytes == 4096
    assert h.plate == (34100.0, 440.0, 2 * 1.4 / 60, 0.007, 34250.0, 377.0, 2 * 1.2 / 60, 0.007)


def compare(expected, got, worst: dict[str, float] | None = None) -> None:
    """One trial of the firmware against the simulation's (the largest differences into
    ``worst``)."""
    assert got.spec == expected.spec and got.seed == expected.seed
    assert got.events == expected.events
    for name in EXACT_F32:
        assert np.array_equal(getattr(got, name), _f32(getattr(expected, name))), name
    assert np.array_equal(got.state, expected.state)
    assert np.array_equal(got.setpoints_m_s, expected.setpoints_m_s)
    for name in ("u_m_s", "v_v", "friction_coefficient", "lateral_force_n"):
        a, b = getattr(got, name), getattr(expected, name)
        scale = max(float(np.abs(b).max()), 1e-30)
        d = float(np.abs(a - b).max())
        assert d <= TRACE_RTOL * scale + 1e-12, (name, d, scale)
        if worst is not None:
            worst[name] = max(worst.get(name, 0.0), d / scale)
    fe, fg = expected.features.to_dict(), got.features.to_dict()
    assert fg["t_stimulus_s"] == fe["t_stimulus_s"]
    for name, value in fe.items():
        if value is not None:
            assert fg[name] == pytest.approx(value, rel=1e-5, abs=1e-7), name


def test_the_paper_trials_equal_the_simulation(host_fw):
    specs, presses, seeds = conformance._paper_trials(30)
    assert {s.condition.name for s in specs} == {"C0", "C1", "C2"}
    expected = SimulatedDevice().run_batch(specs, presses, seeds)
    with open_backend(host_fw.url) as dev:
        got = dev.run_batch(specs, presses, seeds)
    worst: dict[str, float] = {}
    for e, g in zip(expected, got, strict=True):
        compare(e, g, worst)
    print("largest differences relative to each trace's scale:",
          {k: f"{v:.1e}" for k, v in worst.items()})


@pytest.mark.parametrize("controller", ["psychoclick", "open_loop", "delay"])
def test_other_controllers_equal_the_simulation(host_fw, controller):
    """Decoupling with load compensation (the firmware compensates with the force it measures,
    the simulation with the true force: the difference is the sensor noise's), open loop and
    the computation delay."""
    if controller == "psychoclick":
        spec = replace(SPEC, controller=CONTROLLERS["psychoclick"])
    elif controller == "open_loop":
        spec = replace(SPEC, open_loop=True)
    else:
        spec = replace(SPEC, controller=replace(SPEC.controller, computation_delay=True))
    expected = SimulatedDevice().run_trial(spec, PRESS, seed=11)
    with SerialDevice(url=host_fw.url) as dev:
        got = dev.run_trial(spec, PRESS, seed=11)
    assert got.events == expected.events
    rtol = 2e-3 if controller == "psychoclick" else TRACE_RTOL
    for name in ("u_m_s", "v_v"):
        a, b = getattr(got, name), getattr(expected, name)
        assert np.abs(a - b).max() <= rtol * np.abs(b).max(), name


@pytest.mark.parametrize("program", ["delayed", "bending_f1_longitudinal_f2", "longitudinal_only"])
def test_condition_programs_equal_the_simulation(host_fw, program):
    """Which mode switches on at which event, and the inversion's delay (section 4)."""
    from psychoclick.device.trial_spec import Condition

    if program == "delayed":
        spec = TrialSpec(condition=C1, inversion_delay_s=0.0123)
    elif program == "bending_f1_longitudinal_f2":
        spec = TrialSpec(condition=Condition(name="X", bending_on="f1", longitudinal_on="f2",
                                             invert_bending_at="f2"), ellipse_phase_deg=60.0)
    else:
        spec = TrialSpec(condition=Condition(name="L", longitudinal_on="f2"), u_l_m_s=0.5)
    expected = SimulatedDevice().run_trial(spec, PRESS, seed=21)
    with SerialDevice(url=host_fw.url) as dev:
        got = dev.run_trial(spec, PRESS, seed=21)
    compare(expected, got)


def test_a_decimated_stream_keeps_exact_event_times(host_fw):
    expected = SimulatedDevice().run_trial(SPEC, PRESS, seed=5)
    with SerialDevice(url=host_fw.url, decimation=5) as dev:
        got = dev.run_trial(SPEC, PRESS, seed=5)
    n = expected.force_n.size
    assert got.sample_period_s == 5e-4 and got.force_n.size == math.ceil(n / 5)
    assert got.events == expected.events
    assert np.array_equal(got.force_n, _f32(expected.force_n[::5]))
    np.testing.assert_allclose(got.u_m_s, expected.u_m_s[::5], rtol=0, atol=1e-5)


def test_a_pty_is_the_devices_serial_port(firmwares):
    fw = firmwares("host", pty=True, speed="max")
    assert fw.url.startswith("serial:///dev/")
    with SerialDevice(url=f"{fw.url}?baudrate=115200") as dev:
        got = dev.run_trial(SPEC, PRESS, seed=4)
    assert got.events == SimulatedDevice().run_trial(SPEC, PRESS, seed=4).events
    with SerialDevice(url=fw.url) as dev:  # the firmware keeps its end open: opened again
        assert dev.hello.firmware_id.startswith("psychoclick-fw")


def test_the_stored_plate_is_the_one_it_was_started_with(firmwares):
    from psychoclick.device.serial_backend import plate_tuple
    from psychoclick.physics.plate import PlateParameters

    paper = PlateParameters()
    plate = replace(paper, bending=replace(paper.bending, resonance_hz=34_120.0))
    fw = firmwares("host", speed="max", plate=plate_tuple(plate))
    with SerialDevice(url=fw.url, plate=plate) as dev:
        got = dev.run_trial(SPEC, PRESS, seed=6)
    expected = SimulatedDevice(plate=plate).run_trial(SPEC, PRESS, seed=6)
    compare(expected, got)
    with pytest.raises(DeviceError, match=r"bending.resonance_hz is 34120 on the device, 34100"):
        SerialDevice(url=fw.url, plate=paper)


@pytest.fixture
def link(host_fw):
    port = open_port(host_fw.url, timeout_s=5.0)
    lk = Link(port, timeout_s=5.0)
    yield lk
    lk.close()


def test_commands_out_of_order_get_their_errors(link):
    seq = link.send(wire.Arm(trial_id=1))  # before HELLO
    err = wire.Error.unpack(link.receive_frame()[2])
    assert (err.name, err.ref_seq, err.text) == ("bad_state", seq, "send HELLO first")
    link.handshake()
    [err] = errors_until_ack(link, link.send(wire.Arm(trial_id=1)))
    assert err.name == "bad_state" and "CONFIGURE" in err.text
    [err] = errors_until_ack(link, link.send(wire.Ack(acked_seq=0, acked_type=1)))
    assert err.name == "unknown_type"
    cfg = configure_message(SPEC, FingerLoad(), sample_period_s=1e-4, channels=7, decimation=1,
                            samples_per_frame=25, tail_samples=0, max_samples=10)
    [err] = errors_until_ack(link, link.send(replace(cfg, f2_n=0.1)))
    assert err.name == "bad_value" and err.text == ("'f2_n' must be in ('f1_n', 100] N (got "
                                                    "f1_n=0.4, f2_n=0.1)")
    [err] = errors_until_ack(link, link.send(replace(cfg, f1_n=math.nan)))
    assert (err.name, err.text) == ("bad_value", "'f1_n' must be in (0, 100] N (got f1_n=nan)")
    [err] = errors_until_ack(link, link.send(replace(cfg, drive_frequency_hz=0.0)))
    assert err.text == ("'drive_frequency_hz' must be in the plate's band [33959.94, 34370.00] "
                        "Hz (got drive_frequency_hz=0.0)")
    # a refused CONFIGURE unconfigures the device: the ARM sent after it is refused
    [err] = errors_until_ack(link, link.send(wire.Arm(trial_id=1)))
    assert err.name == "bad_state"
    # the firmware debounces over any count and drives U_L on q too
    assert errors_until_ack(link, link.send(replace(cfg, debounce_samples=3, u_lq_m_s=0.1))) == []
    [err] = errors_until_ack(link, link.send(wire.SimTrial(
        seed=1, peak_force_n=1.0, press_rate_n_s=5.0, hold_s=0.1, release_rate_n_s=5.0,
        fidelity=1)))
    assert err.name == "unsupported" and "averaged" in err.text
    link.tx_seq += 1  # a host frame lost on the way: the device reports the gap
    [err] = errors_until_ack(link, link.send(wire.Ping(token=1)))
    assert err.name == "sequence_gap"


def test_hellos_short_long_and_of_another_seq(link):
    """A HELLO is frame 0 whatever its seq; one too short to read is answered bad_length
    and changes nothing; a newer minor's longer HELLO and longer payloads are taken."""
    import zlib

    def send_raw(msg_type, seq, payload):
        body = bytes([msg_type, 0]) + seq.to_bytes(2, "little") + payload
        body += zlib.crc32(body).to_bytes(4, "little")
        link.port.write(b"\xc0" + body.replace(b"\xdb", b"\xdb\xdd").replace(b"\xc0", b"\xdb\xdc")
                        + b"\xc0")

    send_raw(wire.HELLO, 0, b"\x01")
    err = wire.Error.unpack(link.receive_frame()[2])
    assert (err.name, err.text) == ("bad_length", "Hello has 1 payload bytes, not 4 or more")
    send_raw(wire.HELLO, 77, bytes([1, 3, 0, 0, 9, 9]))  # 1.3, two more bytes
    t, seq, _ = link.receive_frame()
    assert (t, seq) == (wire.HELLO_INFO, 0)
    send_raw(wire.PING, 1, (42).to_bytes(4, "little") + b"newer")  # expected seq 1
    t, seq, payload = link.receive_frame()
    assert t == wire.HEARTBEAT and seq == 1 and wire.Heartbeat.unpack(payload).token == 42


def test_a_trial_ends_at_the_tail_after_the_release_or_at_max_samples(link):
    link.handshake()
    base = configure_message(SPEC, FingerLoad(), sample_period_s=1e-4, channels=wire.CH_FORCE,
                             decimation=1, samples_per_frame=25, tail_samples=wire.NO_LIMIT,
                             max_samples=wire.NO_LIMIT)

    def run(cfg):
        sim = wire.SimTrial(seed=1, peak_force_n=1.2, press_rate_n_s=8.0, hold_s=0.05,
                            release_rate_n_s=10.0)
        for m in (cfg, sim, wire.Arm(trial_id=1)):
            assert errors_until_ack(link, link.send(m)) == []
        n = 0
        while not isinstance(m := link.receive(), wire.Summary):
            n += m.values.shape[0] if isinstance(m, wire.Samples) else 0
        return m, n

    whole, n = run(base)
    assert whole.end_reason == wire.END_PRESS_OVER and n == whole.n_samples
    tail, n = run(replace(base, tail_samples=100))
    assert tail.end_reason == wire.END_RELEASED and n == tail.n_samples == tail.k_release + 101
    short, n = run(replace(base, max_samples=500))
    assert short.end_reason == wire.END_MAX_SAMPLES and n == 500 and short.k_f1 == -1
    assert whole.flags == 0 and short.flags == 1 | 2


def test_a_live_setpoint_applies_from_the_next_period(firmwares):
    """Paced in real time, so the SETPOINT arrives while the press is on: the emulator's
    check (tests/device/emulation.py) on the firmware."""
    fw = firmwares("host", speed="realtime")
    lk = Link(open_port(fw.url, timeout_s=5.0), timeout_s=5.0)
    try:
        check_a_live_setpoint_applies_from_the_next_sample(lk)
    finally:
        lk.close()


def test_realtime_streams_at_10_khz_and_measures_its_periods(firmwares):
    """--speed realtime: the SUMMARY's figures are measurements of the tick (busy: its work,
    late: a frame's last sample to the link, overruns: periods whose work ended after their
    deadline). No timing is asserted: the machine may be loaded; they are printed."""
    import time

    fw = firmwares("host", speed="realtime")
    expected = SimulatedDevice().run_trial(SPEC, PRESS, seed=2)
    with SerialDevice(url=fw.url) as dev:
        t0 = time.monotonic()
        got = dev.run_trial(SPEC, PRESS, seed=2)
        wall = time.monotonic() - t0
        s = dev.last_summary
    print(f"realtime: {got.force_n.size} samples in {wall:.3f} s; busy mean {s.busy_mean_us:.2f} "
          f"max {s.busy_max_us:.1f} us, late max {s.late_max_us:.0f} us, {s.overruns} overruns")
    assert s.end_reason == wire.END_PRESS_OVER and s.n_samples == got.force_n.size
    assert s.busy_mean_us > 0 and s.busy_max_us >= s.busy_mean_us and s.late_max_us > 0
    assert wall >= got.force_n.size * 1e-4 * 0.99  # never ahead of its clock
    compare(expected, got)


def test_the_sanitizer_build_serves_trials_cleanly(firmwares):
    fw = firmwares("host", speed="max", sanitize=True)
    specs, presses, seeds = conformance._paper_trials(6)
    expected = SimulatedDevice().run_batch(specs, presses, seeds)
    with SerialDevice(url=fw.url) as dev:
        got = dev.run_batch(specs, presses, seeds)
    for e, g in zip(expected, got, strict=True):
        compare(e, g)
    assert fw.proc.poll() is None
