"""Plates and closed-form sweeps shared by the identification tests."""

import numpy as np

from psychoclick.physics.plate import ModeParameters, PlateParameters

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


def circle_points(gain, tau_s, f0_hz, voltage_v, f_hz):
    """eq. 9 in steady state: U = G V / (1 + j tau dw) at the frequencies f_hz."""
    return gain * voltage_v / (1 + 1j * tau_s * 2 * np.pi * (f_hz - f0_hz))
