"""The closed-loop kernel against closed forms and invariants (issue 2)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from physics import kernel_digests
from scipy.linalg import expm

from psychoclick.physics import kernel
from psychoclick.physics.controller import ControllerSettings
from psychoclick.physics.finger import FingerLoad
from psychoclick.physics.loop import kernel_arguments, simulate
from psychoclick.physics.plate import PlateParameters

PLATE = PlateParameters()
T = 100e-6


def test_zoh_step_invariance_averaged_open_loop():
    """A ZOH-discretised step equals the continuous step at the samples (scipy's own test idea)."""
    m = PLATE.bending
    f = 34_200.0
    steps = 200
    cmd = np.zeros((steps, 4))
    cmd[:, 0] = 30.0  # V_Bd from t = 0
    res = simulate(PLATE, cmd, drive_frequency_hz=f, closed_loop=False)
    t = np.arange(steps) * T
    lam = 1 / m.tau_s + 1j * m.detuning_rad_s(f)
    exact = m.gain_m_s_per_v * 30.0 / (m.tau_s * lam) * (1 - np.exp(-lam * t))
    got = res.u_m_s[0, :, 0] + 1j * res.u_m_s[0, :, 1]
    np.testing.assert_allclose(got, exact, rtol=0, atol=1e-12)


@pytest.mark.parametrize("fidelity", ["averaged", "carrier"])
def test_frequency_sweep_steady_state_traces_the_circle_of_eq_11(fidelity):
    freqs = np.linspace(34_000, 34_480, 9)
    steps = 800  # 80 ms > 10 tau: steady
    cmd = np.zeros((freqs.size, steps, 4))
    cmd[:, :, 0] = 60.0
    cmd[:, :, 2] = 60.0
    res = simulate(PLATE, cmd, drive_frequency_hz=freqs, closed_loop=False, fidelity=fidelity)
    for m, mode in enumerate(PLATE.modes):
        r = mode.gain_m_s_per_v * 60 / 2
        u = res.u_m_s[:, -1, 2 * m] + 1j * res.u_m_s[:, -1, 2 * m + 1]
        # centre (G V / 2, 0), radius G V / 2 (paper eq. 11, corrected)
        np.testing.assert_allclose(np.abs(u - r), r, rtol=2e-3 if fidelity == "carrier" else 1e-6)
        expected = np.array([mode.steady_velocity(60.0, f) for f in freqs])
        np.testing.assert_allclose(u, expected, rtol=0, atol=(3e-3 if fidelity == "carrier" else 1e-6) * r)


def test_carrier_step_matches_block_triangular_matrix_exponential():
    """One control period of the carrier model equals expm of [[A, B V],[0, Omega]] (Van Loan),
    and the lock-in output equals the four-sample demodulation of that exact solution."""
    mode = PLATE.bending
    f = 34_200.0
    w = 2 * np.pi * f
    M, D, K, N = mode.modal_mass_kg, mode.damping_n_s_m, mode.stiffness_n_per_m, mode.force_factor_n_per_v
    rng = np.random.default_rng(3)
    steps = 30
    vd, vq = rng.uniform(-50, 50, steps), rng.uniform(-50, 50, steps)
    cmd = np.zeros((steps, 4))
    cmd[:, 0], cmd[:, 1] = vd, vq
    res = simulate(PLATE, cmd, drive_frequency_hz=f, closed_loop=False, fidelity="carrier")
    x = np.array([0.0, 0.0, 0.0, 1.0])  # w, w', sin(wt), cos(wt) at t = 0
    for k in range(steps - 1):
        A = np.array([[0, 1, 0, 0], [-K / M, -D / M, N * vd[k] / M, N * vq[k] / M],
                      [0, 0, 0, w], [0, 0, -w, 0]])
        taus = T - np.arange(4) * (2 * np.pi / w) / 4
        samples = [expm(A * tau) @ x for tau in taus]
        ud = 0.5 * sum(s[1] * s[2] for s in samples)
        uq = 0.5 * sum(s[1] * s[3] for s in samples)
        x = expm(A * T) @ x
        assert res.u_m_s[0, k + 1, 0] == pytest.approx(ud, abs=1e-9)
        assert res.u_m_s[0, k + 1, 1] == pytest.approx(uq, abs=1e-9)


@pytest.mark.parametrize("fidelity", ["averaged", "carrier"])
def test_compiled_kernel_equals_plain_python(fidelity):
    rng = np.random.default_rng(0)
    steps = 300
    cmd = np.zeros((2, steps, 4))
    cmd[:, 20:, 1] = 0.3
    cmd[:, 20:, 2] = 0.3
    cmd[:, 150:, 1] = -0.3
    force = np.clip(rng.normal(0.7, 0.2, (2, steps)), 0, None)
    enable = np.ones((2, steps, 2), bool)
    enable[1, 250:, :] = False
    args = dict(enable=enable, force_n=force, finger=FingerLoad(), fidelity=fidelity,
                settings=ControllerSettings(decoupling=True, load_compensation=True,
                                            computation_delay=True))
    res = simulate(PLATE, cmd, **args)
    # the kernel inputs simulate() builds, run by the interpreter twin
    a, kw = kernel_arguments(PLATE, cmd, **args)
    u, v = kernel.run_python(*a, **kw)
    np.testing.assert_allclose(u, res.u_m_s, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(v, res.v_v, rtol=1e-12, atol=1e-12)


def test_batched_trials_equal_one_at_a_time():
    rng = np.random.default_rng(1)
    cmd = np.zeros((3, 200, 4))
    cmd[:, 10:, 1] = rng.uniform(0.1, 0.4, (3, 1))
    cmd[:, 10:, 2] = 0.3
    force = rng.uniform(0, 1, (3, 200))
    batch = simulate(PLATE, cmd, force_n=force, finger=FingerLoad())
    for i in range(3):
        one = simulate(PLATE, cmd[i], force_n=force[i], finger=FingerLoad())
        np.testing.assert_array_equal(one.u_m_s[0], batch.u_m_s[i])


def test_drive_off_means_zero_voltage_and_free_decay():
    cmd = np.zeros((400, 4))
    cmd[:, 0] = 0.3
    enable = np.ones((400, 2), bool)
    enable[200:] = False
    res = simulate(PLATE, cmd, enable=enable, drive_frequency_hz=34_100)
    assert np.all(res.v_v[0, 200:] == 0)
    u = res.u_m_s[0, 200:, 0]
    # free decay of the envelope with tau = 2M/D
    assert u[100] / u[0] == pytest.approx(np.exp(-100 * T / PLATE.bending.tau_s), rel=1e-9)


def _kernel_inputs(fidelity, n=2, steps=2600):
    """simulate()'s kernel arguments for a click-like run (finger, reversal, drive off)."""
    rng = np.random.default_rng(4)
    cmd = np.zeros((n, steps, 4))
    cmd[:, 20:, 1] = 0.3
    cmd[:, 20:, 2] = 0.3
    cmd[:, 1500:, 1] = -0.3
    force = np.clip(rng.normal(0.7, 0.2, (n, steps)), 0, None)
    enable = np.ones((n, steps, 2), bool)
    enable[1, 2200:, :] = False
    return kernel_arguments(
        PLATE, cmd, enable=enable, force_n=force, finger=FingerLoad(), fidelity=fidelity,
        settings=ControllerSettings(decoupling=True, load_compensation=True,
                                    computation_delay=True))


@pytest.mark.parametrize("fidelity", ["averaged", "carrier"])
def test_traces_are_stored_only_where_asked_at_the_asked_precision(fidelity):
    a, kw = _kernel_inputs(fidelity)
    u64, v64 = kernel.run_batch(*a, **kw)
    u32, v32 = kernel.run_batch(*a, **{**kw, "dtype": np.float32})
    # the loop runs in float64 either way: float32 traces are the float64 ones rounded
    assert u32.dtype == v32.dtype == np.float32
    np.testing.assert_array_equal(u32, u64.astype(np.float32))
    np.testing.assert_array_equal(v32, v64.astype(np.float32))
    u_only, none = kernel.run_batch(*a, **{**kw, "keep_v": False})
    assert none is None
    np.testing.assert_array_equal(u_only, u64)
    none_u, v_only = kernel.run_batch(*a, **{**kw, "keep_u": False})
    assert none_u is None
    np.testing.assert_array_equal(v_only, v64)
    assert kernel.run_batch(*a, **{**kw, "keep_u": False, "keep_v": False}) == (None, None)
    # the interpreter twin stores the same way
    pu, pv = kernel.run_python(*a, **{**kw, "dtype": np.float32, "keep_v": False})
    assert pv is None
    np.testing.assert_allclose(pu, u32, rtol=1e-6, atol=1e-9)


def test_simulate_keeps_float32_and_velocities_only_on_request():
    cmd = np.zeros((300, 4))
    cmd[10:, 1] = 0.3
    full = simulate(PLATE, cmd)
    lean = simulate(PLATE, cmd, trace_dtype=np.float32, voltages=False)
    assert lean.v_v is None and lean.u_m_s.dtype == np.float32
    np.testing.assert_array_equal(lean.u_m_s, full.u_m_s.astype(np.float32))
    with pytest.raises(ValueError, match="'trace_dtype' must be float64 or float32"):
        simulate(PLATE, cmd, trace_dtype=np.int32)


SWITCHES = ("closed_loop", "decouple", "load_comp", "delay", "anti_windup")


@pytest.mark.parametrize("flipped", [None, *SWITCHES])
def test_each_switch_setting_gives_the_interpreter_twins_traces(flipped):
    """Each setting of the compile-time switches is its own compiled kernel, and delay and
    anti-windup are run-time flags of it: each switch flipped from the run's setting, serial
    and parallel, agrees with the plain-Python twin of the same code. (One at a time: every
    setting of a compile-time switch costs a compilation.)"""
    a, kw = _kernel_inputs("averaged", steps=600)
    if flipped:
        kw = {**kw, flipped: not kw[flipped]}
    want_u, want_v = kernel.run_python(*a, **kw)
    for parallel in (False, True):
        u, v = kernel.run_batch(*a, **{**kw, "parallel": parallel})
        np.testing.assert_allclose(u, want_u, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(v, want_v, rtol=1e-9, atol=1e-9)


_CACHE_PROBE = """
import numpy as np
from psychoclick.physics import kernel
from psychoclick.physics.loop import kernel_arguments, simulate
from psychoclick.physics.plate import PlateParameters
simulate(PlateParameters(), np.zeros((1, 10, 4)))  # the serial build, compiled and cached
simulate(PlateParameters(), np.zeros((2, 10, 4)))  # the parallel build: must not load it
flags = (True, False, False, False, True, True)  # closed loop, averaged, u and v stored
serial, parallel = kernel._batch_kernel(*flags, False), kernel._batch_kernel(*flags, True)
print(sum(serial.stats.cache_hits.values()), sum(parallel.stats.cache_hits.values()),
      parallel.targetoptions.get("parallel"))
"""


def test_the_parallel_kernel_is_not_the_serial_one_from_the_cache(tmp_path):
    """numba keys its on-disk cache by a function's code and closure, not by njit's options:
    one function jitted serial and parallel used to load the first build cached for both."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", _CACHE_PROBE], env=env, check=True,
                         capture_output=True, text=True).stdout.split()
    assert out == ["0", "0", "True"], out


def test_every_switch_setting_gives_the_pinned_traces_bit_for_bit():
    """The 36 settings of the switches (both fidelities) give the traces pinned in
    kernel_digests.json (sha256 of the serial float64 batch): what the kernel computed before
    issue 27 (the pins were made then), and must keep computing while only the way it is
    compiled changes. The digests hold for one CPU and compiler (fused multiply-adds);
    elsewhere ``python tests/physics/kernel_digests.py`` prints them, to compare before and
    after a change."""
    pins = json.loads(kernel_digests.PINS.read_text())
    if pins["host"] != kernel_digests.host():
        pytest.skip("the digests were made on another CPU or with another numba, llvmlite or "
                    "numpy")
    assert kernel_digests.digests() == pins["digests"]
