"""The phase fit about the eq. 11 centre: resonance and tau."""

import numpy as np
import pytest
from physics.identification.support import circle_points

from psychoclick.physics.identification import fit_circle, fit_phase


def test_fit_phase_recovers_the_resonance_and_tau_of_the_eq11_circle_exactly():
    f = np.linspace(33_900, 34_300, 81)
    z = circle_points(0.05, 4e-3, 34_120, 60.0, f)
    c = fit_circle(z.real, z.imag)
    ph = fit_phase(f, z.real, z.imag, c.origin_radius_m_s)
    assert ph.resonance_hz == pytest.approx(34_120, abs=1e-6)
    assert ph.tau_s == pytest.approx(4e-3, rel=1e-9)
    np.testing.assert_allclose(ph.residual_rad, 0, atol=1e-9)
    # tau dw is 0 at the resonance and +-1 at the -3 dB edges f0 +- 1 / (2 pi tau)
    edge_hz = 1 / (2 * np.pi * 4e-3)
    assert ph.tau_dw(np.array([34_120 - edge_hz, 34_120, 34_120 + edge_hz])) == \
        pytest.approx([-1, 0, 1], abs=1e-6)


def test_fit_phase_from_a_given_start_reaches_the_same_optimum():
    f = np.linspace(33_900, 34_300, 81)
    z = circle_points(0.05, 4e-3, 34_120, 60.0, f)
    ph = fit_phase(f, z.real, z.imag, 1.5, start=(34_100.0, 5e-3))
    assert ph.resonance_hz == pytest.approx(34_120, abs=1e-6)
    assert ph.tau_s == pytest.approx(4e-3, rel=1e-9)
