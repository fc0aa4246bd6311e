"""The stepped-sine sweep of one mode, and the instrument that measures it (paper section 2.3).

The experiment of the paper: drive one mode alone with a constant voltage V = V_d (open
loop), step the frequency through its resonance, and record the steady (U_d, U_q) the
lock-in measures. The plate under test is seen only through an :class:`Instrument` (the
simulator's :class:`SimulatedInstrument` wraps :func:`sweep`), so identification never reads
its parameters.

Sweep design (:class:`SweepSettings`), and why a stepped sine rather than a chirp:

* eq. 9 holds in steady state only. A chirp lags the envelope by about tau and biases the
  circle along the sweep; to keep that below 0.5 Hz with tau = 8 ms it must sweep slower than
  ~60 Hz/s, which makes it no faster than the stepped sweep (and our simulator, like the
  DSP's lock-in, holds one frequency per trial). A stepped sine is exact at every point and
  lets the lock-in output be averaged;
* the dwell at each frequency is 10 tau of the slowest plausible mode, which we take as a
  full bandwidth of 250 rad/s (tau = 8 ms; 2/3 of the paper's narrower mode, ours): 80 ms.
  Each frequency is simulated from rest (one trial per frequency, all in one batch), so the
  start-up transient, a fraction e^(-t/tau) of the response, is the worst case of a real
  stepped sweep; averaging over the last 20 % of the dwell ([8, 10] tau) leaves a bias below
  1.5e-4 of the response at resonance and averages the carrier model's beat;
* the step is 4 Hz: the narrowest plausible -3 dB band (250 rad/s = 40 Hz) holds 10 points,
  and the paper's 34.00-34.48 kHz span is 121 points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from psychoclick.errors import require
from psychoclick.physics.controller import SAMPLE_PERIOD_S, VOLTAGE_LIMIT_V, ControllerSettings
from psychoclick.physics.loop import FIDELITIES, Fidelity, simulate
from psychoclick.physics.plate import PlateParameters

MODE_NAMES = ("bending", "longitudinal")
#: The paper's sweep (section 2.3): 34 to 34.48 kHz at V = 60 V.
DEFAULT_FROM_HZ = 34_000.0
DEFAULT_TO_HZ = 34_480.0
DEFAULT_VOLTAGE_V = 60.0
#: Narrowest full -3 dB bandwidth we plan for (ours): 2/3 of the paper's 377 rad/s.
PLAUSIBLE_MIN_BANDWIDTH_RAD_S = 250.0
DEFAULT_STEP_HZ = 4.0
#: 10 tau of the slowest plausible mode (tau = 2 / bandwidth).
DEFAULT_DWELL_S = 10 * 2 / PLAUSIBLE_MIN_BANDWIDTH_RAD_S
DEFAULT_AVERAGE_FRACTION = 0.2
#: Default measurement noise of ``psychoclick identify`` (ours): 0.7-0.8 % of the radii.
DEFAULT_NOISE_M_S = 0.01
#: Upper bound on the points of one sweep (memory: points x dwell samples x 4 doubles).
MAX_POINTS = 4000


@dataclass(frozen=True, kw_only=True)
class SweepSettings:
    """One stepped-sine sweep of one mode (module docstring for the defaults).

    Frequencies from_hz, from_hz + step_hz, ... up to to_hz (included when on the grid),
    each held for dwell_s at voltage_v (V_d, open loop); the measured point is the mean of
    the lock-in output over the last average_fraction of the dwell, plus Gaussian noise of
    noise_m_s (m/s, each of U_d and U_q). fidelity: the simulator's plate model.
    """

    from_hz: float = DEFAULT_FROM_HZ
    to_hz: float = DEFAULT_TO_HZ
    step_hz: float = DEFAULT_STEP_HZ
    voltage_v: float = DEFAULT_VOLTAGE_V
    dwell_s: float = DEFAULT_DWELL_S
    average_fraction: float = DEFAULT_AVERAGE_FRACTION
    noise_m_s: float = 0.0
    fidelity: Fidelity = "averaged"

    def __post_init__(self) -> None:
        for name in ("from_hz", "to_hz", "step_hz", "voltage_v", "dwell_s"):
            value = getattr(self, name)
            require(isinstance(value, int | float) and math.isfinite(value) and value > 0,
                    f"'{name}' must be a positive finite number (got {name}={value!r})")
        require(self.to_hz > self.from_hz,
                f"'to_hz' must be greater than 'from_hz' "
                f"(got from_hz={self.from_hz}, to_hz={self.to_hz})")
        # the drive clips |V| at the controller's limit: a clipped sweep would bias the gain
        require(self.voltage_v <= VOLTAGE_LIMIT_V,
                f"'voltage_v' must be at most the drive limit {VOLTAGE_LIMIT_V} V "
                f"(got voltage_v={self.voltage_v})")
        require(0 < self.average_fraction <= 1,
                f"'average_fraction' must be in (0, 1] (got average_fraction={self.average_fraction})")
        require(self.dwell_s * self.average_fraction >= SAMPLE_PERIOD_S,
                f"'dwell_s' * 'average_fraction' must cover at least one control period "
                f"(got dwell_s={self.dwell_s}, average_fraction={self.average_fraction})")
        require(math.isfinite(self.noise_m_s) and self.noise_m_s >= 0,
                f"'noise_m_s' must be a finite number >= 0 (got noise_m_s={self.noise_m_s})")
        require(self.fidelity in FIDELITIES,
                f"'fidelity' must be one of {FIDELITIES} (got fidelity={self.fidelity!r})")
        n = self.n_points
        require(n <= MAX_POINTS,
                f"a sweep must have at most {MAX_POINTS} points (got {n} from from_hz="
                f"{self.from_hz}, to_hz={self.to_hz}, step_hz={self.step_hz})")

    @property
    def n_points(self) -> int:
        return int(math.floor((self.to_hz - self.from_hz) / self.step_hz + 1e-9)) + 1

    def frequencies_hz(self) -> np.ndarray:
        return self.from_hz + self.step_hz * np.arange(self.n_points)


@dataclass(frozen=True, kw_only=True)
class SweepData:
    """Measured steady (U_d, U_q) of one mode against frequency, sorted by frequency."""

    mode: int
    voltage_v: float
    noise_m_s: float
    fidelity: str
    frequency_hz: np.ndarray
    u_d_m_s: np.ndarray
    u_q_m_s: np.ndarray

    @property
    def u(self) -> np.ndarray:
        return self.u_d_m_s + 1j * self.u_q_m_s

    def merged(self, other: SweepData) -> SweepData:
        """This sweep and another of the same mode and drive, as one, sorted by frequency."""
        require(other.mode == self.mode and other.voltage_v == self.voltage_v,
                f"can only merge sweeps of the same mode and voltage (got mode={self.mode}, "
                f"{other.mode}; voltage_v={self.voltage_v}, {other.voltage_v})")
        f = np.concatenate([self.frequency_hz, other.frequency_hz])
        order = np.argsort(f, kind="stable")
        return replace(self, frequency_hz=f[order],
                       u_d_m_s=np.concatenate([self.u_d_m_s, other.u_d_m_s])[order],
                       u_q_m_s=np.concatenate([self.u_q_m_s, other.u_q_m_s])[order])

    def to_dict(self) -> dict:
        return {"mode": MODE_NAMES[self.mode], "voltage_v": self.voltage_v,
                "noise_m_s": self.noise_m_s, "fidelity": self.fidelity,
                "frequency_hz": self.frequency_hz.tolist(), "u_d_m_s": self.u_d_m_s.tolist(),
                "u_q_m_s": self.u_q_m_s.tolist()}


def sweep(true_plate: PlateParameters, mode: int, settings: SweepSettings,
          rng: np.random.Generator) -> SweepData:
    """Measure one stepped-sine sweep of ``mode`` (0 bending, 1 longitudinal) on the simulator.

    The mode is driven alone (the other disabled), open loop, with V_d = voltage_v from
    rest at each frequency (one trial per frequency, one batch); the point is the mean of the
    measured (d,q) velocity, through :func:`~psychoclick.physics.loop.simulate`'s lock-in
    path, over the last average_fraction of the dwell, plus N(0, noise_m_s^2) per component.
    Why a stepped sine, and the dwell: module docstring.
    """
    require(mode in (0, 1), f"'mode' must be 0 (bending) or 1 (longitudinal) (got mode={mode!r})")
    freqs = settings.frequencies_hz()
    period = ControllerSettings().sample_period_s
    steps = int(round(settings.dwell_s / period))
    tail = max(1, int(round(settings.average_fraction * steps)))
    command = np.zeros((freqs.size, steps, 4))
    command[:, :, 2 * mode] = settings.voltage_v
    enable = np.zeros((steps, 2), dtype=bool)
    enable[:, mode] = True
    res = simulate(true_plate, command, enable=enable, drive_frequency_hz=freqs,
                   closed_loop=False, fidelity=settings.fidelity)
    u = res.u_m_s[:, -tail:, 2 * mode: 2 * mode + 2].mean(axis=1)
    if settings.noise_m_s > 0:
        u = u + rng.normal(0.0, settings.noise_m_s, size=u.shape)
    return SweepData(mode=mode, voltage_v=float(settings.voltage_v),
                     noise_m_s=float(settings.noise_m_s), fidelity=settings.fidelity,
                     frequency_hz=freqs, u_d_m_s=u[:, 0].copy(), u_q_m_s=u[:, 1].copy())


class Instrument(Protocol):
    """What identification sees of a plate: sweeps of one mode at a time."""

    def sweep(self, mode: int, settings: SweepSettings,
              rng: np.random.Generator) -> SweepData: ...


@dataclass(frozen=True)
class SimulatedInstrument:
    """The simulated plate under test, measured through :func:`sweep` only."""

    plate: PlateParameters = field(repr=False)

    def sweep(self, mode: int, settings: SweepSettings,
              rng: np.random.Generator) -> SweepData:
        return sweep(self.plate, mode, settings, rng)
