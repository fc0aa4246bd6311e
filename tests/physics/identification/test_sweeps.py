"""The simulated stepped-sine sweep and its settings."""

from dataclasses import replace

import numpy as np
import pytest
from physics.identification.support import PAPER

from psychoclick.errors import ParameterError
from psychoclick.physics.identification import SweepSettings, sweep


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


def test_merged_sweeps_are_sorted_by_frequency():
    low = sweep(PAPER, 1, SweepSettings(from_hz=34_000, to_hz=34_040, step_hz=10),
                np.random.default_rng(0))
    high = sweep(PAPER, 1, SweepSettings(from_hz=34_050, to_hz=34_090, step_hz=10),
                 np.random.default_rng(0))
    both = high.merged(low)
    np.testing.assert_array_equal(both.frequency_hz, np.arange(34_000, 34_091, 10))
    np.testing.assert_array_equal(both.u, np.concatenate([low.u, high.u]))
    with pytest.raises(ParameterError, match="same mode and voltage"):
        low.merged(sweep(PAPER, 0, SweepSettings(from_hz=34_000, to_hz=34_040, step_hz=10),
                         np.random.default_rng(0)))
