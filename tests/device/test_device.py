"""The simulated click device (issue 3): backend conformance, click logic, tactile stimulus."""

from dataclasses import replace

import numpy as np
import pytest

from psychoclick.device.backend import DeviceBackend, TrialResult
from psychoclick.device.press_model import PressModel, PressProfile
from psychoclick.device.simulated import SimulatedDevice, click
from psychoclick.device.trial_spec import C0, C1, C2, CONTROLLERS, Condition, TrialSpec
from psychoclick.errors import DeviceError, ParameterError
from psychoclick.physics.controller import ControllerSettings

PRESS = PressProfile(peak_force_n=1.5, press_rate_n_s=5.0, hold_s=0.3, release_rate_n_s=8.0)
T = 1e-4

BACKENDS = [SimulatedDevice]  # a hardware backend joins this list


@pytest.fixture(scope="module")
def device():
    with SimulatedDevice() as d:
        d.reset(seed=0)
        yield d


@pytest.fixture(scope="module")
def results(device):
    return {c.name: device.run_trial(TrialSpec(condition=c), PRESS, seed=11) for c in (C0, C1, C2)}


@pytest.mark.parametrize("backend", BACKENDS)
def test_backend_conformance(backend):
    """Every backend: Protocol, context manager, seeded reset, frozen results, same seed
    same result, closed device refuses work."""
    with backend() as dev:
        assert isinstance(dev, DeviceBackend)
        dev.reset(seed=5)
        r1 = dev.run_trial(TrialSpec(condition=C1), PRESS, seed=3)
        r2 = dev.run_trial(TrialSpec(condition=C1), PRESS, seed=3)
        assert isinstance(r1, TrialResult) and r1.equals(r2)
        with pytest.raises(AttributeError):
            r1.seed = 4  # frozen
        df = r1.to_pandas()
        assert {"t_s", "force_n", "state", "u_bq_m_s", "v_bq_v", "friction_coefficient",
                "lateral_force_n"} <= set(df.columns)
        assert len(df) == r1.force_n.size
        dev.reset(seed=5)
        a = dev.run_trial(TrialSpec(condition=C0), PRESS)
        dev.reset(seed=5)
        b = dev.run_trial(TrialSpec(condition=C0), PRESS)
        assert a.equals(b)
    with pytest.raises(DeviceError):
        dev.run_trial(TrialSpec(condition=C1), PRESS, seed=1)


def _first_crossing(force, threshold):
    return int(np.argmax(force > threshold))


def _first_debounced_crossing(force, threshold):
    above = force > threshold
    return int(np.flatnonzero(above[:-1] & above[1:])[0])


def test_c1_switches_on_within_one_sample_of_f1(results):
    r = results["C1"]
    # with sensor noise: the crossing is the first of the readings past f1 that stay past it
    k_cross = _first_debounced_crossing(r.force_n, r.spec.f1_n)
    k_on = int(np.argmax(np.abs(r.v_v).sum(axis=1) > 0))
    assert 0 <= k_on - k_cross <= 1
    assert r.setpoints_m_s[k_on, 2] == pytest.approx(0.3) and r.setpoints_m_s[k_on, 1] == pytest.approx(0.3)
    # with a noise-free sensor: within one sample of the first reading past f1
    quiet = SimulatedDevice(press_model=PressModel(sensor_noise_n=0.0))
    quiet.reset(seed=0)
    q = quiet.run_trial(TrialSpec(condition=C1), PRESS, seed=11)
    k_on = int(np.argmax(np.abs(q.v_v).sum(axis=1) > 0))
    assert 0 <= k_on - _first_crossing(q.force_n, 0.4) <= 1


def test_c1_reversal_at_f2(results, device):
    r = results["C1"]
    k2 = round(r.events.t_f2_s / T)
    kr = round(r.events.t_release_s / T)
    after = slice(k2 + 22, kr)
    # the paper's 2 ms design (5 % of the 0.6 m/s step), which off resonance only the
    # decoupled, load-compensated controller keeps (the paper's PI leaves the d/q coupling
    # to the integrators: paper Fig. 9) ...
    ours = device.run_trial(TrialSpec(condition=C1, controller=CONTROLLERS["psychoclick"]),
                            PRESS, seed=11)
    assert np.all(np.abs(ours.u_m_s[after, 1] + 0.3) <= 0.05 * 0.6)
    # ... and within 5 % of U_B itself from 2.2 ms needs t_r <= 1.79 ms (first-order loop)
    fast = device.run_trial(TrialSpec(condition=C1, controller=ControllerSettings(
        decoupling=True, load_compensation=True, response_time_s=1.75e-3)), PRESS, seed=11)
    assert np.all(np.abs(fast.u_m_s[after, 1] + 0.3) <= 0.05 * 0.3)
    # the lateral force reverses sign at f2
    assert r.lateral_force_n[k2 - 5] > 0.01 and r.lateral_force_n[k2 + 30] < -0.01
    # friction is lower while the plate vibrates; during the reversal the bending vector
    # passes through zero (each component moves on a straight line), so friction comes
    # back up for ~2 ms around f2
    k1 = round(r.events.t_f1_s / T)
    mu = r.friction_coefficient
    vibrating = np.r_[k1 + 50: k2, k2 + 50: kr]
    assert mu[vibrating].max() < 0.5 * mu[:k1].min()
    assert mu[k2: k2 + 30].max() > 0.6
    assert r.features.lateral_step_n > 0.05


def test_c2_bending_only_from_f2_no_lateral_force(results):
    from psychoclick.device.tactile import TactileModel, tactile_traces

    r = results["C2"]
    k2 = round(r.events.t_f2_s / T)
    assert np.all(r.v_v[:, 2:] == 0) and np.all(r.u_m_s[:, 2:] == 0)
    assert np.all(r.v_v[:k2] == 0)
    assert np.abs(r.v_v[k2:k2 + 5, :2]).max() > 0
    # a standing wave pushes nothing: the recorded tangential force is the released shear
    m = TactileModel()
    mu, push, _ = tactile_traces(r.u_m_s, r.force_true_n, r.spec.drive_frequency_hz, m)
    assert np.all(push == 0)
    released = m.shear_coefficient * np.asarray(r.force_true_n, float) * (1 - mu / m.mu0)
    np.testing.assert_allclose(r.lateral_force_n, released, rtol=1e-6, atol=1e-9)
    assert np.all(r.lateral_force_n[:k2] == 0) and r.lateral_force_n[k2 + 30] > 0.01
    assert r.features.friction_drop > 0.5  # the friction drop releases the stored shear
    assert 0 < r.features.lateral_step_n < results["C1"].features.lateral_step_n


def test_c0_everything_zero(results):
    r = results["C0"]
    assert np.all(r.setpoints_m_s == 0) and np.all(r.u_m_s == 0) and np.all(r.v_v == 0)
    assert r.features.lateral_step_n == 0 and r.features.friction_drop == 0


def test_trace_runs_past_release(results):
    r = results["C1"]
    assert r.t_s[-1] - r.events.t_release_s >= 0.05
    assert r.force_true_n[0] == 0


@pytest.mark.parametrize("peak, flags", [(0.3, ("no_f1", "no_f2")), (0.55, ("no_f2",))])
def test_presses_below_thresholds_are_flagged_not_errors(device, peak, flags):
    r = device.run_trial(TrialSpec(condition=C1), replace(PRESS, peak_force_n=peak), seed=2)
    assert r.events.flags == flags
    assert r.events.t_f2_s is None
    assert r.features.lateral_step_n == 0
    if "no_f1" in flags:
        assert np.all(r.v_v == 0)
    else:
        assert r.events.t_release_s is not None and np.abs(r.v_v).max() > 0


def test_high_sensor_noise_never_double_triggers():
    noisy = SimulatedDevice(press_model=PressModel(sensor_noise_n=0.05))
    noisy.reset(seed=1)
    for seed in range(20):
        r = noisy.run_trial(TrialSpec(condition=C1), PRESS, seed=seed)
        changes = np.flatnonzero(np.diff(r.state.astype(int)) != 0)
        assert len(changes) <= 3  # idle -> on -> after f2 -> released, each once
        assert np.all(np.diff(r.state.astype(int)) >= 0)
        # the click inverted exactly once: the bending set-point changes sign once
        sign = np.sign(r.setpoints_m_s[:, 1])
        assert np.count_nonzero(np.diff(sign[sign != 0])) == 1


def test_debounce_ignores_a_single_spike():
    f = np.zeros(100)
    f[10] = 1.0
    ev = click.detect_events(f, f1_n=0.4, f2_n=0.7, release_n=0.2)
    assert ev.k_f1 is None and ev.flags == ("no_f1", "no_f2")


def test_batched_equals_one_at_a_time(device):
    specs = [TrialSpec(condition=c) for c in (C1, C2, C0, C1)]
    presses = [replace(PRESS, peak_force_n=p) for p in (1.2, 1.6, 0.9, 2.0)]
    batch = device.run_batch(specs, presses, [1, 2, 3, 4])
    for s, p, sd, b in zip(specs, presses, [1, 2, 3, 4], batch, strict=True):
        assert device.run_trial(s, p, seed=sd).equals(b)


def test_user_defined_conditions():
    # a 60 deg ellipse gives less lateral force than 90 deg; U_B != U_L less than equal
    dev = SimulatedDevice()
    dev.reset(seed=0)
    base = dev.run_trial(TrialSpec(condition=C1), PRESS, seed=1).features.lateral_step_n
    phase60 = dev.run_trial(TrialSpec(condition=C1, ellipse_phase_deg=60), PRESS, seed=1)
    unequal = dev.run_trial(TrialSpec(condition=C1, u_b_m_s=0.15), PRESS, seed=1)
    late = dev.run_trial(TrialSpec(condition=C1, inversion_delay_s=0.05), PRESS, seed=1)
    assert phase60.features.lateral_step_n < base
    assert unequal.features.lateral_step_n < base
    k2 = round(late.events.t_f2_s / T)
    assert late.setpoints_m_s[k2 + 10, 1] > 0 and late.setpoints_m_s[k2 + 510, 1] < 0
    custom = Condition(name="L_only", longitudinal_on="f1")
    r = dev.run_trial(TrialSpec(condition=custom), PRESS, seed=1)
    assert np.all(r.v_v[:, :2] == 0) and np.abs(r.v_v[:, 2:]).max() > 0


@pytest.mark.parametrize("kw, field", [({"f1_n": 0.7, "f2_n": 0.4}, "f2_n"),
                                       ({"release_n": 0.5}, "release_n"),
                                       ({"u_b_m_s": -1}, "u_b_m_s")])
def test_spec_validation_names_the_field(kw, field):
    with pytest.raises(ParameterError, match=f"'{field}'"):
        TrialSpec(**kw)


def test_condition_validation():
    with pytest.raises(ParameterError, match="invert_bending_at"):
        Condition(name="bad", bending_on="f2", invert_bending_at="f1")


def test_press_cli(tmp_path):
    import json

    import pandas as pd

    from psychoclick.cli.main import main

    assert main(["press", "--condition", "C1", "--seed", "4", "--out", str(tmp_path)]) == 0
    df = pd.read_csv(tmp_path / "trace.csv")
    assert list(df.columns) == ["t_s", "force_n", "state", "u_bd_m_s", "u_bq_m_s", "u_ld_m_s",
                                "u_lq_m_s", "v_bd_v", "v_bq_v", "v_ld_v", "v_lq_v",
                                "friction_coefficient", "lateral_force_n"]
    ev = json.loads((tmp_path / "events.json").read_text())
    assert df.t_s.iloc[-1] >= ev["t_release_s"] + 0.05
    assert ev["features"]["lateral_step_n"] > 0
    assert (tmp_path / "press.png").stat().st_size > 10_000


def test_tactile_traces_follow_the_documented_formulas():
    from psychoclick.device.tactile import TactileModel, tactile_traces

    rng = np.random.default_rng(0)
    u = rng.normal(0, 0.3, (50, 4))
    f = rng.uniform(-0.1, 1.5, 50)
    m = TactileModel()
    mu, lat, stim = tactile_traces(u, f, 34_200.0, m)
    w = 2 * np.pi * 34_200.0
    ub, ul = u[:, 0] + 1j * u[:, 1], u[:, 2] + 1j * u[:, 3]
    a = 2 * np.abs(ub) / w
    mu_ref = m.mu0 * (1 - m.friction_reduction * (1 - np.exp(-a / m.friction_amplitude_m)))
    e = 2 * np.imag(np.conj(ul) * ub) / (np.abs(ub) ** 2 + np.abs(ul) ** 2)
    fn = np.maximum(f, 0)
    lat_ref = m.lateral_gain * m.mu0 * fn * e * (1 - np.exp(-a / m.lateral_amplitude_m))
    np.testing.assert_allclose(mu, mu_ref, rtol=1e-12)
    np.testing.assert_allclose(lat, lat_ref, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(stim, lat_ref + m.shear_coefficient * fn * (1 - mu_ref / m.mu0),
                               rtol=1e-10, atol=1e-15)
    # quadrature at equal amplitudes: +1; reversed: -1; one mode alone: 0
    quad = np.array([[0, 0.3, 0.3, 0], [0, -0.3, 0.3, 0], [0, 0.3, 0, 0]], float)
    _, lat_q, _ = tactile_traces(quad, np.ones(3), 34_200.0, m)
    assert lat_q[0] > 0 and lat_q[1] == pytest.approx(-lat_q[0]) and lat_q[2] == 0


def test_feature_path_equals_full_simulation():
    """run_features (what replications use) gives the events and features of run_batch,
    for presses of every kind (below f1, between f1 and f2, normal) and every condition."""
    dev = SimulatedDevice()
    dev.reset(seed=0)
    model = PressModel()
    rng = np.random.default_rng(7)
    specs, presses, seeds = [], [], []
    for k in range(36):
        typical = model.participant_typical(rng)
        press = model.press(typical, rng)
        if k % 6 == 0:
            press = replace(press, peak_force_n=0.3)
        elif k % 6 == 1:
            press = replace(press, peak_force_n=0.6)
        cond = (C0, C1, C2, Condition(name="late", bending_on="f1", longitudinal_on="f1",
                                      invert_bending_at="f2"))[k % 4]
        specs.append(TrialSpec(condition=cond, open_loop=(k % 5 == 0)))
        presses.append(press)
        seeds.append(int(rng.integers(2**63)))
    full = dev.run_batch(specs, presses, seeds)
    fast = dev.run_features(specs, presses, seeds)
    for a, b in zip(full, fast, strict=True):
        assert a.events == b.events
        assert a.features == b.features
        assert a.peak_force_n == b.peak_force_n



def test_sensor_reading_is_the_segmented_numpy_noise():
    from psychoclick.device.force import SensorNoise, force_trace, segment_bounds, sensor_reading

    f = force_trace(PRESS)
    bounds = segment_bounds(PRESS, 0.2, 0.005)
    ref = f + SensorNoise(seed=123456789, noise_n=0.005, bounds=bounds).full()
    np.testing.assert_array_equal(sensor_reading(f, PRESS, 0.005, 123456789, 0.2), ref)


@pytest.mark.parametrize("max_samples", [1, 2, 2582, 2600, 11_659, 11_660, 13_641, 10**6])
def test_a_press_cut_at_max_samples_is_the_first_samples_of_the_whole(max_samples):
    """The emulator's cut (issue 23): every stage is causal, so the first samples of a
    trial do not depend on how long it goes on."""
    dev = SimulatedDevice()
    whole = dev.run_trial(TrialSpec(condition=C1), PRESS, seed=3)
    cut = dev.run_trial(TrialSpec(condition=C1), PRESS, seed=3, max_samples=max_samples)
    k = min(max_samples, whole.force_n.size)
    assert cut.force_n.size == k
    for name in ("force_true_n", "force_n", "state", "setpoints_m_s", "u_m_s", "v_v"):
        assert np.array_equal(getattr(cut, name), getattr(whole, name)[:k]), name
    # the events are those among the first k samples
    for name in ("t_f1_s", "t_f2_s", "t_release_s"):
        t = getattr(whole.events, name)
        assert getattr(cut.events, name) == (t if t is not None and t < k * 1e-4 - 1e-12
                                             else None)
