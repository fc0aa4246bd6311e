"""The finger press model: normal force over a trial (approach, press, hold, release).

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

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # numpy loads where it is used: `psychoclick validate` needs none
    import numpy as np

from dataclasses import dataclass

from psychoclick.errors import require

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
        import numpy as np

        z = rng.standard_normal(4)
        return PressProfile(
            peak_force_n=self.peak_force_median_n * np.exp(self.peak_force_between_sigma * z[0]),
            press_rate_n_s=self.press_rate_median_n_s * np.exp(self.press_rate_between_sigma * z[1]),
            hold_s=self.hold_median_s * np.exp(self.hold_between_sigma * z[2]),
            release_rate_n_s=self.release_rate_median_n_s * np.exp(self.release_rate_between_sigma * z[3]),
        )

    def press(self, typical: PressProfile, rng: np.random.Generator) -> PressProfile:
        """One press of a participant whose typical press is ``typical``."""
        import numpy as np

        return self.presses(np.array([[typical.peak_force_n, typical.press_rate_n_s,
                                       typical.hold_s, typical.release_rate_n_s]]),
                            rng.standard_normal(4).reshape(1, 4)).profile(0)

    def presses(self, typical: np.ndarray, z: np.ndarray) -> PressArrays:
        """Presses around typical ones: ``typical`` (n, 4) peak force, press rate, hold and
        release rate; ``z`` (n, 4) standard normals. Each value is the typical one times
        exp(within-participant sigma * z), element-wise: the one definition of a press
        draw, for a single trial and for a batch."""
        import numpy as np

        sigma = np.array([self.peak_force_within_sigma, self.press_rate_within_sigma,
                          self.hold_within_sigma, self.release_rate_within_sigma])
        x = typical * np.exp(sigma * z)
        return PressArrays(peak_force_n=x[:, 0].copy(), press_rate_n_s=x[:, 1].copy(),
                           hold_s=x[:, 2].copy(), release_rate_n_s=x[:, 3].copy())


@dataclass(frozen=True, kw_only=True, eq=False)
class PressArrays:
    """Many presses as arrays (one entry per press), the batch twin of :class:`PressProfile`."""

    peak_force_n: np.ndarray
    press_rate_n_s: np.ndarray
    hold_s: np.ndarray
    release_rate_n_s: np.ndarray

    @classmethod
    def from_profiles(cls, presses) -> PressArrays:
        import numpy as np

        a = np.array([(p.peak_force_n, p.press_rate_n_s, p.hold_s, p.release_rate_n_s)
                      for p in presses], dtype=np.float64).reshape(-1, 4)
        return cls(peak_force_n=a[:, 0].copy(), press_rate_n_s=a[:, 1].copy(),
                   hold_s=a[:, 2].copy(), release_rate_n_s=a[:, 3].copy())

    def __len__(self) -> int:
        return self.peak_force_n.size

    def profile(self, j: int) -> PressProfile:
        return PressProfile(peak_force_n=self.peak_force_n[j], press_rate_n_s=self.press_rate_n_s[j],
                            hold_s=self.hold_s[j], release_rate_n_s=self.release_rate_n_s[j])


