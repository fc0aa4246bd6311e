"""Identification of both modes from sweeps (issue 8; paper section 2.3, Fig. 5)."""

import pytest
from physics.identification.support import (
    EDGE_PLATE,
    PAPER,
    circle_points,
    one_percent_noise,
    perturbed_plate,
)

from psychoclick.errors import IdentificationError
from psychoclick.physics.control_experiments import closed_loop_resonance
from psychoclick.physics.identification import (
    IdentificationSettings,
    SimulatedInstrument,
    SweepData,
    SweepSettings,
    identify,
)
from psychoclick.physics.plate import PlateParameters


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
