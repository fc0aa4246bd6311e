"""Circle fits of (U_d, U_q) points (paper eq. 11)."""

import math

import numpy as np
import pytest
from physics.identification.support import circle_points

from psychoclick.errors import IdentificationError
from psychoclick.physics.identification import fit_circle


def test_fit_circle_recovers_eq11_circle_exactly():
    f = np.linspace(33_900, 34_300, 81)
    z = circle_points(0.05, 4e-3, 34_120, 60.0, f)
    c = fit_circle(z.real, z.imag)
    assert c.origin_radius_m_s == pytest.approx(1.5, rel=1e-9)
    assert (c.centre_d_m_s, c.centre_q_m_s, c.radius_m_s) == pytest.approx((1.5, 0, 1.5), abs=1e-9)
    assert c.origin_offset_m_s == pytest.approx(0, abs=1e-9)
    assert c.algebraic_radius_m_s == pytest.approx(1.5, rel=1e-9)  # Kasa is exact without noise
    np.testing.assert_allclose(c.residual_m_s, 0, atol=1e-9)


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
