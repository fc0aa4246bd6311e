"""System identification from frequency sweeps (issue 8; paper section 2.3, Fig. 5)."""

import argparse
import json
import math
from dataclasses import replace

import numpy as np
import pytest

from psychoclick.errors import IdentificationError, ParameterError
from psychoclick.physics.control_experiments import closed_loop_resonance
from psychoclick.physics.identification import (
    PLATE_FILE,
    UNRELIABLE_PLATE_FILE,
    IdentificationSettings,
    SimulatedInstrument,
    SweepData,
    SweepSettings,
    add_parser,
    fit_circle,
    fit_phase,
    identify,
    settings_from_args,
    sweep,
)
from psychoclick.physics.plate import ModeParameters, PlateParameters, load_plate, save_plate

PAPER = PlateParameters()


def perturbed_plate(seed: int) -> PlateParameters:
    """Resonances within +-250 Hz, bandwidths and gains within +-25 % of the paper's."""
    rng = np.random.default_rng(seed)
    modes = [ModeParameters(resonance_hz=m.resonance_hz + rng.uniform(-250, 250),
                            bandwidth_rad_s=m.bandwidth_rad_s * rng.uniform(0.75, 1.25),
                            gain_m_s_per_v=m.gain_m_s_per_v * rng.uniform(0.75, 1.25))
             for m in PAPER.modes]
    return PlateParameters(bending=modes[0], longitudinal=modes[1])


#: Both resonances at the +-250 Hz limits, just outside the paper's 34.00-34.48 kHz span
#: once their bandwidths are counted: the default sweep must widen on both sides.
EDGE_PLATE = PlateParameters(
    bending=ModeParameters(resonance_hz=33_850.0, bandwidth_rad_s=550.0, gain_m_s_per_v=0.0583),
    longitudinal=ModeParameters(resonance_hz=34_500.0, bandwidth_rad_s=300.0,
                                gain_m_s_per_v=0.05),
)


def one_percent_noise(plate: PlateParameters, voltage_v: float = 60.0) -> float:
    """1 % of the larger circle radius G V / 2 (so each mode gets at least 1 %)."""
    return 0.01 * max(m.gain_m_s_per_v * voltage_v / 2 for m in plate.modes)


def assert_accurate(result, plate: PlateParameters) -> None:
    assert result.reliable, result.reasons
    for got, true in zip(result.modes, plate.modes, strict=True):
        assert abs(got.resonance_hz - true.resonance_hz) <= 5.0
        assert got.bandwidth_rad_s == pytest.approx(true.bandwidth_rad_s, rel=0.02)
        assert got.gain_m_s_per_v == pytest.approx(true.gain_m_s_per_v, rel=0.02)


def assert_controller_meets_targets(true_plate, identified, fidelity="averaged") -> None:
    for mode in (0, 1):
        m = closed_loop_resonance(true_plate, mode, controller_plate=identified,
                                  fidelity=fidelity).metrics
        assert m.settling_time_s == pytest.approx(2e-3, rel=0.10), (mode, m)
        assert m.overshoot_pct <= 1.0, (mode, m)
        assert m.steady_state_error_pct <= 0.5, (mode, m)


# --------------------------------------------------------------------------- fits


def circle_points(gain, tau_s, f0_hz, voltage_v, f_hz):
    return gain * voltage_v / (1 + 1j * tau_s * 2 * np.pi * (f_hz - f0_hz))


def test_fit_circle_recovers_eq11_circle_exactly():
    f = np.linspace(33_900, 34_300, 81)
    z = circle_points(0.05, 4e-3, 34_120, 60.0, f)
    c = fit_circle(z.real, z.imag)
    assert c.origin_radius_m_s == pytest.approx(1.5, rel=1e-9)
    assert (c.centre_d_m_s, c.centre_q_m_s, c.radius_m_s) == pytest.approx((1.5, 0, 1.5), abs=1e-9)
    assert c.origin_offset_m_s == pytest.approx(0, abs=1e-9)
    assert c.algebraic_radius_m_s == pytest.approx(1.5, rel=1e-9)  # Kasa is exact without noise
    ph = fit_phase(f, z.real, z.imag, c.origin_radius_m_s)
    assert ph.resonance_hz == pytest.approx(34_120, abs=1e-6)
    assert ph.tau_s == pytest.approx(4e-3, rel=1e-9)


def test_free_circle_detects_a_circle_off_the_origin():
    t = np.linspace(0, 2 * np.pi, 50, endpoint=False)
    x, y = 1.0 + 0.7 * np.cos(t), 0.5 + 0.7 * np.sin(t)
    c = fit_circle(x, y)
    assert (c.centre_d_m_s, c.centre_q_m_s, c.radius_m_s) == pytest.approx((1, 0.5, 0.7), abs=1e-9)
    assert c.origin_offset_m_s == pytest.approx(math.hypot(1, 0.5) - 0.7, abs=1e-9)


@pytest.mark.parametrize("x, y", [([1.0, 2.0, 3.0], [0.0, 1.0, 0.0]),
                                  ([0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 2.0, 3.0])])
def test_fit_circle_refuses_points_that_define_no_circle(x, y):
    with pytest.raises(IdentificationError):
        fit_circle(np.array(x), np.array(y))


# --------------------------------------------------------------------------- sweep


def test_sweep_measures_the_closed_form_steady_state():
    """Noise-free points are U = G V / (1 + j tau dw) (averaged) and N V / (D + j M (w^2 -
    w0^2) / w), the exact steady state of eqs. 1-2, with the carrier."""
    settings = SweepSettings(from_hz=33_950, to_hz=34_250, step_hz=10)
    for mode, m in enumerate(PAPER.modes):
        avg = sweep(PAPER, mode, settings, np.random.default_rng(0))
        f = avg.frequency_hz
        expected = np.array([m.steady_velocity(60.0, fi) for fi in f])
        np.testing.assert_allclose(avg.u, expected, atol=1e-5)
        car = sweep(PAPER, mode, replace(settings, fidelity="carrier"), np.random.default_rng(0))
        w = 2 * np.pi * f
        exact = m.force_factor_n_per_v * 60 / (
            m.damping_n_s_m + 1j * m.modal_mass_kg * (w**2 - m.omega0_rad_s**2) / w)
        np.testing.assert_allclose(car.u, exact, atol=1e-5)


def test_sweep_noise_is_seeded_and_of_the_given_size():
    settings = SweepSettings(noise_m_s=0.02)
    a = sweep(PAPER, 0, settings, np.random.default_rng(7))
    b = sweep(PAPER, 0, settings, np.random.default_rng(7))
    c = sweep(PAPER, 0, settings, np.random.default_rng(8))
    clean = sweep(PAPER, 0, replace(settings, noise_m_s=0.0), np.random.default_rng(7))
    np.testing.assert_array_equal(a.u, b.u)
    assert not np.array_equal(a.u, c.u)
    noise = np.concatenate([a.u_d_m_s - clean.u_d_m_s, a.u_q_m_s - clean.u_q_m_s])
    assert noise.std() == pytest.approx(0.02, rel=0.15)
    assert a.frequency_hz[0] == 34_000 and a.frequency_hz[-1] == 34_480 and a.frequency_hz.size == 121


@pytest.mark.parametrize("kwargs, words", [
    (dict(from_hz=34_500, to_hz=34_000), "'to_hz' must be greater than 'from_hz'"),
    (dict(voltage_v=200.0), "'voltage_v' must be at most"),
    (dict(noise_m_s=-1.0), "'noise_m_s'"),
    (dict(step_hz=0.0), "'step_hz'"),
    (dict(fidelity="exact"), "'fidelity'"),
])
def test_sweep_settings_are_validated(kwargs, words):
    with pytest.raises(ParameterError, match=words):
        SweepSettings(**kwargs)


# --------------------------------------------------------------------------- identification


def test_default_plate_is_identified_and_the_tuned_controller_meets_the_targets():
    settings = IdentificationSettings(sweep=SweepSettings(noise_m_s=one_percent_noise(PAPER)))
    result = identify(SimulatedInstrument(PAPER), settings, seed=0)
    assert_accurate(result, PAPER)
    # the paper's span covers both modes: no widening
    assert all(m.extended_low_hz == m.extended_high_hz == 0 for m in result.modes)
    assert_controller_meets_targets(PAPER, result.to_plate())
    again = identify(SimulatedInstrument(PAPER), settings, seed=0)
    assert again.to_dict() == result.to_dict()  # determinism


@pytest.mark.parametrize("plate", [perturbed_plate(0), perturbed_plate(2), perturbed_plate(3),
                                   EDGE_PLATE], ids=["seed0", "seed2", "seed3", "edges"])
def test_perturbed_plates_are_identified_within_2_percent_and_5_hz(plate):
    settings = IdentificationSettings(sweep=SweepSettings(noise_m_s=one_percent_noise(plate)))
    result = identify(SimulatedInstrument(plate), settings, seed=11)
    assert_accurate(result, plate)
    assert_controller_meets_targets(plate, result.to_plate())
    if plate is EDGE_PLATE:
        assert result.bending.extended_low_hz > 0 and result.longitudinal.extended_high_hz > 0


def test_carrier_fidelity_identifies_a_perturbed_plate():
    plate = perturbed_plate(1)
    settings = IdentificationSettings(sweep=SweepSettings(noise_m_s=one_percent_noise(plate),
                                                          fidelity="carrier"))
    result = identify(SimulatedInstrument(plate), settings, seed=5)
    assert_accurate(result, plate)
    assert_controller_meets_targets(plate, result.to_plate(), fidelity="carrier")


class ClosedFormInstrument:
    """A plate known only by its closed-form circle: identification needs no PlateParameters."""

    def __init__(self, modes):
        self.modes = modes  # (gain, tau_s, f0_hz) per mode

    def sweep(self, mode, settings, rng):
        f = settings.frequencies_hz()
        z = circle_points(*self.modes[mode], settings.voltage_v, f)
        return SweepData(mode=mode, voltage_v=settings.voltage_v, noise_m_s=0.0,
                         fidelity="closed form", frequency_hz=f, u_d_m_s=z.real, u_q_m_s=z.imag)


def test_identification_sees_only_the_instruments_measurements():
    inst = ClosedFormInstrument([(0.05, 4e-3, 34_080.0), (0.03, 6e-3, 34_300.0)])
    result = identify(inst, IdentificationSettings(bootstrap_samples=20), seed=None)
    plate = result.to_plate()
    assert plate.bending.resonance_hz == pytest.approx(34_080, abs=1e-6)
    assert plate.bending.bandwidth_rad_s == pytest.approx(500, rel=1e-9)
    assert plate.longitudinal.gain_m_s_per_v == pytest.approx(0.03, rel=1e-9)


def test_a_sweep_that_misses_the_resonance_is_flagged_unreliable():
    # 34.3-34.48 kHz for the 34.1 kHz bending mode, as given (no widening)
    settings = IdentificationSettings(
        sweep=SweepSettings(from_hz=34_300, noise_m_s=one_percent_noise(PAPER)),
        max_extension_hz=0.0)
    result = identify(SimulatedInstrument(PAPER), settings, seed=0)
    assert not result.bending.reliable
    assert any("does not reach below the resonance" in r for r in result.bending.reasons)
    assert not result.reliable
    with pytest.raises(IdentificationError, match="bending: the sweep does not reach below"):
        result.to_plate()


def test_noise_too_large_for_a_meaningful_fit_is_flagged_unreliable():
    settings = IdentificationSettings(sweep=SweepSettings(noise_m_s=0.3), bootstrap_samples=50)
    result = identify(SimulatedInstrument(PAPER), settings, seed=0)
    for m in result.modes:
        assert not m.reliable
        assert any("noise too large" in r for r in m.reasons)
        assert any("uncertain" in r for r in m.reasons)


# --------------------------------------------------------------------------- command line


def parse(argv):
    parser = argparse.ArgumentParser(prog="psychoclick")
    add_parser(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(argv)


def test_cli_writes_a_plate_file_the_controller_tunes_from(tmp_path):
    true_plate = perturbed_plate(4)
    plate_path = save_plate(true_plate, tmp_path / "true.yaml")
    out = tmp_path / "id"
    args = parse(["identify", "--out", str(out), "--plate", str(plate_path), "--seed", "3",
                  "--noise-m-s", str(one_percent_noise(true_plate))])
    assert args.func(args) == 0
    identified = load_plate(out / PLATE_FILE)
    for got, true in zip(identified.modes, true_plate.modes, strict=True):
        assert abs(got.resonance_hz - true.resonance_hz) <= 5.0
        assert got.bandwidth_rad_s == pytest.approx(true.bandwidth_rad_s, rel=0.02)
        assert got.gain_m_s_per_v == pytest.approx(true.gain_m_s_per_v, rel=0.02)
    doc = json.loads((out / "identification.json").read_text())
    assert doc["reliable"] is True and doc["reasons"] == [] and doc["seed"] == 3
    assert doc["plate_file"] == PLATE_FILE
    bend = doc["modes"]["bending"]
    assert set(bend) >= {"estimates", "uncertainties", "residuals", "sweep", "reliable", "reasons"}
    assert len(bend["sweep"]["frequency_hz"]) == len(bend["residuals"]["model_d_m_s"])
    for name in ("bending", "longitudinal"):
        assert (out / f"identification_{name}.png").stat().st_size > 10_000
    assert not (out / UNRELIABLE_PLATE_FILE).exists()


def test_cli_unreliable_run_writes_no_identified_yaml(tmp_path):
    out = tmp_path / "id"
    out.mkdir()
    (out / PLATE_FILE).write_text("stale")  # left by an earlier run
    args = parse(["identify", "--out", str(out), "--from-hz", "34300"])
    assert settings_from_args(args).max_extension_hz == 0  # a given range is not widened
    with pytest.raises(IdentificationError, match="unreliable"):
        args.func(args)
    assert not (out / PLATE_FILE).exists()
    assert (out / UNRELIABLE_PLATE_FILE).exists()
    doc = json.loads((out / "identification.json").read_text())
    assert doc["reliable"] is False and doc["plate_file"] == UNRELIABLE_PLATE_FILE
    assert any(r.startswith("bending: the sweep does not reach below") for r in doc["reasons"])
