"""Resonance and bandwidth from the phase of a sweep's points on the eq. 11 circle.

A point on the eq. 11 circle seen from the centre c = (r, 0) has the angle
theta = -2 atan(tau dw) (z - c = r (1 - jX) / (1 + jX) with X = tau dw), so
tau dw = tan(-theta/2) = -U_q/U_d on the circle (paper-notes section 1; eq. 10 corrected to
2 M dw = -D U_q / U_d). We fit tau dw = 2 pi tau (f - f0), linear in f, by least squares on
the angle theta: its noise is sigma / r at every frequency, while -U_q/U_d from the raw
components has a variance growing as (1 + X^2)^3 away from resonance (and flips sign near
the origin). bandwidth_rad_s = 2 / tau.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from psychoclick.physics.identification.covariance import fit_covariance


@dataclass(frozen=True, kw_only=True)
class PhaseFit:
    """tau dw = 2 pi tau (f - f0), fitted on the angle about the eq. 11 centre.

    residual_rad: measured minus fitted angle theta = -2 atan(tau dw), wrapped to (-pi, pi].
    """

    resonance_hz: float
    tau_s: float
    resonance_std_hz: float
    tau_std_s: float
    residual_rad: np.ndarray

    def tau_dw(self, frequency_hz: np.ndarray | float) -> np.ndarray:
        return 2 * np.pi * self.tau_s * (np.asarray(frequency_hz) - self.resonance_hz)


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * a))


def fit_phase(frequency_hz: np.ndarray, u_d_m_s: np.ndarray, u_q_m_s: np.ndarray,
              radius_m_s: float, *, start: tuple[float, float] | None = None) -> PhaseFit:
    """Resonance and tau from the phase of the points about the eq. 11 centre (radius_m_s, 0).

    start: (resonance_hz, tau_s) to start from; by default a weighted line through
    tan(-theta/2) = tau dw (weights 1/(1 + X^2), the angle's error propagated), which is the
    paper's eq. 10 read on the circle.
    """
    f = np.asarray(frequency_hz, dtype=float)
    theta = np.angle((np.asarray(u_d_m_s) - radius_m_s) + 1j * np.asarray(u_q_m_s))
    f_ref = float(f.mean())
    if start is None:
        x_meas = np.tan(np.clip(-theta / 2, -1.5, 1.5))  # |X| <= 14: drop the flip-prone tail
        slope, intercept = np.polyfit(f - f_ref, x_meas, 1, w=1 / (1 + x_meas**2))
        if slope > 0:
            start = (f_ref - intercept / slope, slope / (2 * np.pi))
        else:  # no usable slope: the top of the circle and a typical width
            amp = np.hypot(u_d_m_s, u_q_m_s)
            start = (float(f[np.argmax(amp)]), 2 / 400.0)
    f0_start, tau_start = start
    tau_scale = 1e-3  # fit tau in ms so both parameters are O(1-100)

    def resid(p):
        return _wrap(theta + 2 * np.arctan(2 * np.pi * p[1] * tau_scale * (f - f_ref - p[0])))

    res = least_squares(resid, [f0_start - f_ref, tau_start / tau_scale], method="lm")
    cov = fit_covariance(res, f.size)
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    return PhaseFit(resonance_hz=float(res.x[0] + f_ref), tau_s=float(res.x[1] * tau_scale),
                    resonance_std_hz=float(std[0]), tau_std_s=float(std[1] * tau_scale),
                    residual_rad=resid(res.x))
