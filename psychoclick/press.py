"""The finger press: normal force over a trial (approach, press, hold, release).

A press is a minimum-jerk rise from 0 to the peak force, a hold, and a minimum-jerk fall
back to 0, preceded by an approach and followed by a tail, so the trace runs from before
the press to well after the release (>= 50 ms). Its four numbers vary between participants
(each has a typical press) and between presses (each press differs), both log-normally:

| parameter | median | between participants (sigma of ln) | within (sigma of ln) |
|---|---|---|---|
| peak force | 1.5 N | 0.25 | 0.20 |
| press rate (peak of dF/dt) | 5 N/s | 0.30 | 0.20 |
| hold time | 0.30 s | 0.30 | 0.25 |
| release rate | 8 N/s | 0.30 | 0.20 |

These are estimates (ours) for a deliberate index-finger press on a stiff key: forces of
1-2 N and rates of a few N/s, as in keyswitch studies (e.g. Rempel et al. 1997 report
0.5-2 N peaks on light keys). With them, P(peak < f2 = 0.7 N) is about 1 %: a press
exceeds f2 nearly always, but not always. The force sensor (10 kHz) adds white Gaussian
noise of 5 mN rms (estimate, a 10 N load cell at 0.05 % of range).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .controller import SAMPLE_PERIOD_S
from .errors import require

APPROACH_S = 0.05
TAIL_S = 0.10


@dataclass(frozen=True, kw_only=True)
class PressProfile:
    """One press. Rates are the peak slopes of the minimum-jerk ramps."""

    peak_force_n: float
    press_rate_n_s: float
    hold_s: float
    release_rate_n_s: float

    def __post_init__(self) -> None:
        for f in ("peak_force_n", "press_rate_n_s", "release_rate_n_s"):
            require(getattr(self, f) > 0, f"'{f}' must be > 0 (got {f}={getattr(self, f)})")
        require(self.hold_s >= 0, f"'hold_s' must be >= 0 (got hold_s={self.hold_s})")

    @property
    def rise_s(self) -> float:
        # a minimum-jerk ramp of height P and duration D has peak slope 15 P / (8 D)
        return 15 * self.peak_force_n / (8 * self.press_rate_n_s)

    @property
    def fall_s(self) -> float:
        return 15 * self.peak_force_n / (8 * self.release_rate_n_s)

    @property
    def duration_s(self) -> float:
        return APPROACH_S + self.rise_s + self.hold_s + self.fall_s + TAIL_S


@dataclass(frozen=True, kw_only=True)
class PressModel:
    """Population of presses (module docstring). Medians and log-sigmas, SI units."""

    peak_force_median_n: float = 1.5
    peak_force_between_sigma: float = 0.25
    peak_force_within_sigma: float = 0.20
    press_rate_median_n_s: float = 5.0
    press_rate_between_sigma: float = 0.30
    press_rate_within_sigma: float = 0.20
    hold_median_s: float = 0.30
    hold_between_sigma: float = 0.30
    hold_within_sigma: float = 0.25
    release_rate_median_n_s: float = 8.0
    release_rate_between_sigma: float = 0.30
    release_rate_within_sigma: float = 0.20
    sensor_noise_n: float = 0.005

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            require(value >= 0, f"'{name}' must be >= 0 (got {name}={value})")
        for name in ("peak_force_median_n", "press_rate_median_n_s", "hold_median_s",
                     "release_rate_median_n_s"):
            require(getattr(self, name) > 0, f"'{name}' must be > 0 (got {name}={getattr(self, name)})")

    def participant_typical(self, rng: np.random.Generator) -> PressProfile:
        """A participant's typical press (the between-participant draw)."""
        z = rng.standard_normal(4)
        return PressProfile(
            peak_force_n=self.peak_force_median_n * np.exp(self.peak_force_between_sigma * z[0]),
            press_rate_n_s=self.press_rate_median_n_s * np.exp(self.press_rate_between_sigma * z[1]),
            hold_s=self.hold_median_s * np.exp(self.hold_between_sigma * z[2]),
            release_rate_n_s=self.release_rate_median_n_s * np.exp(self.release_rate_between_sigma * z[3]),
        )

    def press(self, typical: PressProfile, rng: np.random.Generator) -> PressProfile:
        """One press of a participant whose typical press is ``typical``."""
        z = rng.standard_normal(4)
        return PressProfile(
            peak_force_n=typical.peak_force_n * np.exp(self.peak_force_within_sigma * z[0]),
            press_rate_n_s=typical.press_rate_n_s * np.exp(self.press_rate_within_sigma * z[1]),
            hold_s=typical.hold_s * np.exp(self.hold_within_sigma * z[2]),
            release_rate_n_s=typical.release_rate_n_s * np.exp(self.release_rate_within_sigma * z[3]),
        )


def _min_jerk(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10 - 15 * x + 6 * x**2)


def force_trace(press: PressProfile, *, sample_period_s: float = SAMPLE_PERIOD_S) -> np.ndarray:
    """The true normal force of a press, sampled from t = 0 (approach) to the tail, in N."""
    n = int(np.ceil(press.duration_s / sample_period_s))
    t = np.arange(n) * sample_period_s
    k_up = int(np.searchsorted(t, APPROACH_S))
    k_hold = int(np.searchsorted(t, APPROACH_S + press.rise_s))
    k_down = int(np.searchsorted(t, APPROACH_S + press.rise_s + press.hold_s))
    k_end = int(np.searchsorted(t, APPROACH_S + press.rise_s + press.hold_s + press.fall_s))
    f = np.zeros(n)
    # only the ramps need the polynomial: 0 before, the peak during the hold, 0 after
    f[k_up:k_hold] = _min_jerk((t[k_up:k_hold] - APPROACH_S) / press.rise_s)
    f[k_hold:k_down] = 1.0
    f[k_down:k_end] = 1.0 - _min_jerk((t[k_down:k_end] - t[0] - APPROACH_S - press.rise_s
                                       - press.hold_s) / press.fall_s)
    return press.peak_force_n * f


def sensor_reading(force_n: np.ndarray, noise_n: float, rng: np.random.Generator) -> np.ndarray:
    """What the 10 kHz force sensor reports: the force plus white noise."""
    return force_n + noise_n * rng.standard_normal(force_n.shape)
