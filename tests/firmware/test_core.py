"""The firmware's C core, loaded as a shared library (firmware/host/testlib.c), against
psychoclick's Python: the framing and CRC bit for bit, the sensor-noise stream (numpy's seed
tree and ziggurat) bit for bit, the click logic sample for sample on the same float32 force
readings, the PI tuning to float32 rounding, and the float32 loops step by step and on the
paper's control experiments (Figs. 8-11) within float32 rounding and 1 % of every metric."""

from __future__ import annotations

import subprocess
import sys
import zlib

import numpy as np
import pytest
from firmware.fwlib import c_simulate, flags_of

from psychoclick.device import click, wire
from psychoclick.device.force import force_samples, n_samples, segment_bounds, sensor_reading
from psychoclick.device.press_model import PressModel, PressProfile
from psychoclick.device.simulated import SimulatedDevice
from psychoclick.device.trial_spec import TrialSpec
from psychoclick.physics import control_experiments, kernel, loop
from psychoclick.physics.controller import ControllerSettings, tune
from psychoclick.physics.finger import FingerLoad
from psychoclick.physics.plate import PlateParameters

RNG = np.random.default_rng(20)


def test_generated_tables_are_current():
    r = subprocess.run([sys.executable, "firmware/tools/gen_tables.py", "--check"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_crc32_is_zlibs(lib):
    assert lib.crc32(b"123456789") == 0xCBF43926
    for n in (0, 1, 7, 100, 4096):
        data = RNG.integers(0, 256, n, dtype=np.uint8).tobytes()
        assert lib.crc32(data) == zlib.crc32(data)


def test_slip_is_the_hosts(lib):
    # the doc's examples, then random bodies full of END and ESC bytes
    body = bytes.fromhex("0400C000DB000000") + (0x01D5F1BF).to_bytes(4, "little")
    assert lib.slip_encode(body).hex() == "c00400dbdc00dbdd000000bff1d501c0"
    reader = wire.FrameReader()
    for _ in range(300):
        n = int(RNG.integers(1, 300))
        b = RNG.choice(np.array([0xC0, 0xDB, 0xDC, 0xDD, 1, 2], np.uint8), n).tobytes()
        enc = lib.slip_encode(b)
        assert enc == b"\xc0" + b.replace(b"\xdb", b"\xdb\xdd").replace(b"\xc0", b"\xdb\xdc") + b"\xc0"
        assert lib.slip_frames(enc) == [(1, b)] and reader.feed(enc) == [b]
    # a noisy stream: the same frames as the host's reader (invalid escapes kept as they are)
    for _ in range(300):
        s = RNG.choice(np.array([0xC0, 0xDB, 0xDC, 0xDD, 7], np.uint8),
                       int(RNG.integers(1, 400))).tobytes()
        got = [body for kind, body in lib.slip_frames(s + b"\xc0") if kind == 1]
        assert got == wire.FrameReader().feed(s + b"\xc0")


def test_pcg64_and_the_normals_are_numpys(lib):
    for a, b in ((2**64 - 1, 2**64 - 1), (0x9E3779B97F4A7C15, 0xDEADBEEF), (1, 2**63)):
        assert lib.fw_mulhi64(a, b) == (a * b) >> 64
    for seed, key in ((0, ()), (2020, ()), (2**63 + 5, ()), (7, (0,)), (123456789, (2,)),
                      (2**40 + 3, (1, 5)), (2**64 - 1, (2**64 - 1,))):
        raw, dbl, nor = lib.draws(seed, key, 20_000)
        ss = np.random.SeedSequence(seed, spawn_key=key)
        assert np.array_equal(raw, np.random.PCG64(ss).random_raw(20_000))
        assert np.array_equal(dbl, np.random.default_rng(ss).random(20_000))
        assert np.array_equal(nor, np.random.default_rng(ss).standard_normal(20_000))
    # a sensor segment's generator is the trial seed's spawned child
    child = np.random.SeedSequence(99).spawn(3)[2]
    assert np.array_equal(lib.draws(99, (2,), 1000)[2],
                          np.random.default_rng(child).standard_normal(1000))


PRESSES = [PressProfile(peak_force_n=1.5, press_rate_n_s=5.0, hold_s=0.3, release_rate_n_s=8.0),
           PressProfile(peak_force_n=0.65, press_rate_n_s=3.1, hold_s=0.0, release_rate_n_s=12.0),
           PressProfile(peak_force_n=0.21, press_rate_n_s=1.0, hold_s=0.5, release_rate_n_s=0.5),
           PressProfile(peak_force_n=4.0, press_rate_n_s=40.0, hold_s=0.05, release_rate_n_s=30.0)]


def _arr(p: PressProfile) -> np.ndarray:
    return np.array([p.peak_force_n, p.press_rate_n_s, p.hold_s, p.release_rate_n_s])


@pytest.mark.parametrize("press", PRESSES, ids=range(len(PRESSES)))
def test_the_press_and_the_sensor_are_the_hosts(lib, press):
    n = n_samples(press)
    assert lib.press_samples(_arr(press)) == n
    assert np.array_equal(lib.force(_arr(press), n), force_samples(press, 0, n))
    for release in (0.0, 0.2, 0.5):
        assert lib.segments(_arr(press), release, 0.005) == segment_bounds(press, release, 0.005)
    seed = int(RNG.integers(2**63))
    reading, true = lib.sensor(_arr(press), seed, 0.2, n)
    f_true = force_samples(press, 0, n)
    assert np.array_equal(true, f_true.astype(np.float32))
    assert np.array_equal(reading, sensor_reading(f_true, press, 0.005, seed, 0.2).astype(np.float32))


def test_the_simulated_fingers_own_press_is_the_press_models(lib):
    pm = PressModel()
    for counter in (1, 2, 77):
        press, seed = lib.default_press(counter)
        rng = np.random.default_rng(counter)
        want = pm.press(pm.participant_typical(rng), rng)
        np.testing.assert_allclose(press, _arr(want), rtol=1e-14)
        assert seed == int(rng.integers(2**63))


def test_thresholds_round_so_that_float32_comparisons_are_exact(lib):
    for t in np.concatenate([RNG.uniform(0, 100, 2000), [0.0, 0.2, 0.4, 0.7, 1.0, 100.0]]):
        up, down = lib.fw_threshold_above(t), lib.fw_threshold_below(t)
        # every float32 near t compares as in double precision
        x = np.float32(t)
        near = [np.nextafter(x, np.float32(-np.inf)), x, np.nextafter(x, np.float32(np.inf))]
        for xf in near:
            assert (xf > np.float32(up)) == (float(xf) > t)
            assert (xf < np.float32(down)) == (float(xf) < t)


def _events(force64: np.ndarray, f1, f2, release, debounce):
    ev = click.detect_events(force64, f1_n=f1, f2_n=f2, release_n=release, debounce=debounce)
    bits = sum(b for name, b in click.FLAG_BITS if name in ev.flags)
    return tuple(-1 if k is None else k for k in (ev.k_f1, ev.k_f2, ev.k_release)) + (bits,)


def test_the_click_logic_fires_on_the_same_samples(lib):
    """On the same float32 readings (what the firmware measures and streams), the C events
    are click.detect_events' for every debounce, on presses and on chattering traces."""
    cases = 0
    for i in range(1500):
        debounce = int(RNG.integers(1, 6))
        f1 = float(RNG.uniform(0.1, 1.0))
        f2 = f1 + float(RNG.uniform(1e-6, 0.6))
        release = float(RNG.uniform(0.0, f1 - 1e-6))
        if i % 3 == 0:
            press = PRESSES[i % len(PRESSES)]
            n = n_samples(press)
            x = (force_samples(press, 0, n) + RNG.normal(0, 0.005 * (1 + i % 7), n))
        else:  # readings jumping between the thresholds: runs broken by noise
            levels = np.array([release - 1e-3, release, (release + f1) / 2, f1, f1 + 1e-7,
                               (f1 + f2) / 2, f2, f2 + 1e-3])
            x = RNG.choice(levels, int(RNG.integers(1, 400)))
            x = x + RNG.normal(0, 1e-4, x.size) * (i % 2)
        x32 = x.astype(np.float32)
        assert lib.click(x32, f1, f2, release, debounce) == _events(
            x32.astype(np.float64), f1, f2, release, debounce), (i, f1, f2, release, debounce)
        cases += 1
    assert cases == 1500


SETTINGS = [ControllerSettings(), ControllerSettings(decoupling=True, load_compensation=True),
            ControllerSettings(computation_delay=True, anti_windup=False),
            ControllerSettings(voltage_limit_v=20.0, response_time_s=5e-4)]


@pytest.mark.parametrize("settings", SETTINGS, ids=range(len(SETTINGS)))
def test_the_gains_are_the_controllers(lib, settings):
    plate = PlateParameters()
    for hz in (34_100.0, 34_200.0, 34_250.0):
        got = lib.tune(plate, hz, settings.response_time_s, settings.voltage_limit_v)
        gains = tune(plate, settings)
        for m, (mode, g) in enumerate(zip(plate.modes, gains, strict=True)):
            want = [g.kp_v_s_per_m, g.ki_t_v_s_per_m,
                    mode.tau_s * (2 * np.pi * hz - mode.omega0_rad_s) / mode.gain_m_s_per_v,
                    1.0 / mode.force_factor_n_per_v]
            assert np.array_equal(got[m], np.array(want, np.float32)), (hz, m)


def test_the_open_loop_voltages_are_the_simulations(lib):
    spec = TrialSpec()
    rows = np.array([[0.0, 0.3, 0.3, 0.0], [0.1, -0.2, -0.25, 0.05]])
    for hz in (34_150.0, 34_200.0):
        want = SimulatedDevice()._open_loop_voltages(
            TrialSpec(drive_frequency_hz=hz, condition=spec.condition), rows)
        for r in range(2):
            for m, mode in enumerate(PlateParameters().modes):
                got = lib.open_loop_voltage(mode, hz, rows[r, 2 * m:2 * m + 2])
                np.testing.assert_allclose(got, want[r, 2 * m:2 * m + 2], rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("settings", SETTINGS, ids=range(len(SETTINGS)))
@pytest.mark.parametrize("closed", [True, False], ids=["closed", "open"])
def test_the_loops_step_by_step_equal_the_kernel(lib, settings, closed):
    """Random set-points (or voltages), drive switching and finger force: the float32 core
    on the double plate against the kernel's interpreter twin, within float32 rounding of
    the traces' scale (the largest difference is printed)."""
    plate = PlateParameters()
    n = 3000
    scale = 0.5 if closed else 30.0
    cmd = np.repeat(RNG.uniform(-scale, scale, (n // 250, 4)), 250, axis=0)
    enable = np.repeat(RNG.random((n // 500, 2)) < 0.8, 500, axis=0)
    force = np.abs(np.cumsum(RNG.normal(0, 0.01, n))) + 0.3 * (np.arange(n) > 1000)
    finger = FingerLoad()
    args, kwargs = loop.kernel_arguments(plate, cmd, enable=enable, force_n=force,
                                         settings=settings, finger=finger, closed_loop=closed)
    u_py, v_py = kernel.run_python(*args, **kwargs)
    sim = c_simulate(lib)
    res = sim(plate, cmd, enable=enable, force_n=force, settings=settings, finger=finger,
              closed_loop=closed)
    du = np.abs(res.u_m_s[0] - u_py[0]).max() / np.abs(u_py).max()
    dv = np.abs(res.v_v[0] - v_py[0]).max() / np.abs(v_py).max()
    print(f"flags {flags_of(settings, closed)}: largest |du|/max|u| {du:.2e}, "
          f"|dv|/max|v| {dv:.2e}")
    assert du < 2e-5 and dv < 2e-5


def test_the_control_experiments_give_the_same_metrics(lib, monkeypatch):
    """Figs. 6, 8, 9 and 11 (averaged plate) with the firmware's loops: every metric within
    1 % of psychoclick's (or 0.01 percentage points for those near 0)."""
    plate = PlateParameters()
    experiments = [
        lambda: control_experiments.open_loop(plate, 0),
        lambda: control_experiments.open_loop(plate, 1),
        lambda: control_experiments.closed_loop_resonance(plate, 0),
        lambda: control_experiments.closed_loop_resonance(plate, 1),
        lambda: control_experiments.off_resonance(plate, decoupling=False),
        lambda: control_experiments.off_resonance(plate, decoupling=True),
        lambda: control_experiments.reversal(plate, finger_force_n=0.0),
        lambda: control_experiments.reversal(plate, finger_force_n=0.7),
        lambda: control_experiments.reversal(plate, finger_force_n=0.7,
                                             settings=ControllerSettings(decoupling=True)),
    ]
    want = [e() for e in experiments]
    monkeypatch.setattr(control_experiments, "simulate", c_simulate(lib))
    got = [e() for e in experiments]
    worst = 0.0
    for w, g in zip(want, got, strict=True):
        mw, mg = w.metrics.to_dict(), g.metrics.to_dict()
        assert mg["slowest_component"] == mw["slowest_component"], w.name
        for key in ("settling_time_s", "overshoot_pct", "steady_state_error_pct",
                    "peak_voltage_v", "steady_voltage_v"):
            a, b = mw[key], mg[key]
            floor = 0.01 if key.endswith("pct") else 0.0
            assert abs(a - b) <= max(0.01 * abs(a), floor), (w.name, key, a, b)
            if abs(a) > floor:
                worst = max(worst, abs(a - b) / abs(a))
    print(f"control experiments: largest relative metric difference {worst:.2e}")
