"""System identification of the plate from frequency sweeps (paper section 2.3, Fig. 5).

The experiment of the paper: drive one mode alone with a constant voltage V = V_d (open
loop), step the frequency through its resonance, and plot the steady (U_d, U_q) the lock-in
measures. With eq. 8 in steady state (eq. 9) the response is

    U = G V / (1 + j tau dw),   tau = 2M/D,  G = N/D,  dw = w - w0

(paper-notes section 1; eq. 10 corrected to 2 M dw = -D U_q / U_d, i.e. tau dw = -U_q/U_d),
a circle through the origin with centre (G V/2, 0) and radius G V/2 (eq. 11, with the
paper's N_L in the bending formula read as N_B). From a sweep we estimate:

* gain_m_s_per_v = diameter / V, from a geometric least-squares fit of eq. 11 (a circle
  through the origin centred on the d axis), started from the algebraic (Kasa) fit. A general
  circle (free centre and radius) is fitted as well, as a check of the model: it must pass
  through the origin and have its centre on the d axis;
* resonance_hz and bandwidth_rad_s = 2/tau from the phase. A point on the eq. 11 circle
  seen from the centre c = (r, 0) has the angle theta = -2 atan(tau dw) (z - c = r (1 - jX) /
  (1 + jX) with X = tau dw), so tau dw = tan(-theta/2) = -U_q/U_d on the circle. We fit
  tau dw = 2 pi tau (f - f0), linear in f, by least squares on the angle theta: its noise
  is sigma / r at every frequency, while -U_q/U_d from the raw components has a variance
  growing as (1 + X^2)^3 away from resonance (and flips sign near the origin);
* uncertainties (standard deviations) by a residual bootstrap: the complex residuals of the
  fitted model are resampled onto the fitted points and the whole fit is repeated.

The plate under test is seen only through an :class:`Instrument` (the simulator's
:class:`SimulatedInstrument` wraps :func:`sweep`); :func:`identify` never reads its
parameters. The modal mass cannot be identified from a sweep (only ratios are, paper-notes
section 2): the identified plate carries the default 7 g.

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

When a resonance is near the edge of the default span (:class:`IdentificationSettings`),
the sweep widens itself: after each fit, if the fitted tau dw at an end of the span has not
reached ``min_coverage`` (2, i.e. one full bandwidth beyond the resonance) the sweep is
continued on that side in 100 Hz chunks, up to ``max_extension_hz`` (500 Hz) beyond the
paper's span. The decision uses only the measurements. A range given by the user
(``--from-hz`` / ``--to-hz``) is measured as given, without extension. A sweep that still
does not cover the resonance, or whose noise leaves the parameters uncertain, is flagged
unreliable with its reasons (:attr:`ModeIdentification.reasons`); ``psychoclick identify``
then writes ``identification.json`` and ``identified.UNRELIABLE.yaml`` (never
``identified.yaml``) and exits with an :class:`~psychoclick.errors.IdentificationError`.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Protocol

import numpy as np
from scipy.optimize import least_squares

from psychoclick.errors import IdentificationError, ParameterError, require
from psychoclick.physics.controller import SAMPLE_PERIOD_S, VOLTAGE_LIMIT_V, ControllerSettings
from psychoclick.physics.loop import FIDELITIES, Fidelity, simulate
from psychoclick.physics.plate import ModeParameters, PlateParameters, load_plate, save_plate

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
PLATE_FILE = "identified.yaml"
UNRELIABLE_PLATE_FILE = "identified.UNRELIABLE.yaml"
JSON_FILE = "identification.json"


# --------------------------------------------------------------------------- settings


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
class IdentificationSettings:
    """How sweeps are analysed and when a result is trusted (module docstring).

    max_extension_hz: how far beyond the sweep's span it may widen itself (0: never);
    extension_chunk_hz: the widening per step. min_coverage: |tau dw| the sweep must reach
    at each end. min_points_in_band: points needed within the -3 dB band (|tau dw| <= 1).
    bootstrap_samples: resamples for the uncertainties. A mode is reliable when the standard
    deviation of gain and bandwidth is at most max_relative_uncertainty of the value, that of
    the resonance at most max_resonance_uncertainty_hz, and the rms distance of the points
    from the circle at most max_noise_fraction of its radius.
    """

    sweep: SweepSettings = field(default_factory=SweepSettings)
    max_extension_hz: float = 500.0
    extension_chunk_hz: float = 100.0
    min_coverage: float = 2.0
    min_points_in_band: int = 5
    bootstrap_samples: int = 200
    max_relative_uncertainty: float = 0.01
    max_resonance_uncertainty_hz: float = 2.5
    max_noise_fraction: float = 0.15

    def __post_init__(self) -> None:
        require(self.max_extension_hz >= 0,
                f"'max_extension_hz' must be >= 0 (got max_extension_hz={self.max_extension_hz})")
        require(self.extension_chunk_hz >= self.sweep.step_hz,
                f"'extension_chunk_hz' must be at least 'step_hz' (got extension_chunk_hz="
                f"{self.extension_chunk_hz}, step_hz={self.sweep.step_hz})")
        require(self.min_coverage > 0,
                f"'min_coverage' must be > 0 (got min_coverage={self.min_coverage})")
        require(self.bootstrap_samples >= 10,
                f"'bootstrap_samples' must be at least 10 (got bootstrap_samples={self.bootstrap_samples})")
        for name in ("max_relative_uncertainty", "max_resonance_uncertainty_hz",
                     "max_noise_fraction"):
            require(getattr(self, name) > 0, f"'{name}' must be > 0 (got {name}={getattr(self, name)})")


# --------------------------------------------------------------------------- measuring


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


# --------------------------------------------------------------------------- fitting


def _covariance(res, n: int) -> np.ndarray:
    """Parameter covariance of a least-squares fit: (J^T J)^-1 * SSR / (n - p)."""
    jac = np.atleast_2d(res.jac)
    p = jac.shape[1]
    if n <= p:
        return np.full((p, p), np.nan)
    s2 = 2 * res.cost / (n - p)
    return np.linalg.pinv(jac.T @ jac) * s2


@dataclass(frozen=True, kw_only=True)
class CircleFit:
    """Circle fits of the (U_d, U_q) points, all in m/s.

    algebraic_*: the Kasa fit (linear least squares on x^2 + y^2 + a x + b y + c = 0),
    the start of the geometric fits. centre_*/radius: the general circle, geometric least
    squares with free centre and radius (the model check). origin_radius: eq. 11, a circle
    through the origin centred at (r, 0), geometric least squares; its diameter is G V.
    residual_m_s: each point's distance from the eq. 11 circle (signed, outside positive).
    """

    algebraic_centre_d_m_s: float
    algebraic_centre_q_m_s: float
    algebraic_radius_m_s: float
    centre_d_m_s: float
    centre_q_m_s: float
    radius_m_s: float
    centre_d_std_m_s: float
    centre_q_std_m_s: float
    radius_std_m_s: float
    origin_offset_std_m_s: float
    origin_radius_m_s: float
    origin_radius_std_m_s: float
    residual_m_s: np.ndarray

    @property
    def origin_offset_m_s(self) -> float:
        """How far the general circle passes from the origin (0 on eq. 11)."""
        return float(math.hypot(self.centre_d_m_s, self.centre_q_m_s) - self.radius_m_s)

    @property
    def rms_residual_m_s(self) -> float:
        return float(np.sqrt(np.mean(self.residual_m_s**2)))

    def to_dict(self) -> dict:
        d = {k: v for k, v in asdict(self).items() if k != "residual_m_s"}
        d["origin_offset_m_s"] = self.origin_offset_m_s
        d["rms_residual_m_s"] = self.rms_residual_m_s
        return d


def _origin_circle_radius(x: np.ndarray, y: np.ndarray, start: float) -> tuple[float, float]:
    """Geometric least squares of eq. 11: |z - r| = r. Returns (r, std r)."""
    res = least_squares(lambda p: np.hypot(x - p[0], y) - p[0], [start], method="lm")
    r = float(res.x[0])
    return r, float(np.sqrt(_covariance(res, x.size)[0, 0]))


def fit_circle(u_d_m_s: np.ndarray, u_q_m_s: np.ndarray) -> CircleFit:
    """Fit eq. 11 and a general circle to measured (U_d, U_q) points (class docstring).

    Raises IdentificationError when the points do not define a circle (fewer than 4,
    collinear, or all at the origin).
    """
    x = np.asarray(u_d_m_s, dtype=float)
    y = np.asarray(u_q_m_s, dtype=float)
    require(x.shape == y.shape and x.ndim == 1,
            f"'u_d_m_s' and 'u_q_m_s' must be 1-D of equal length (got {x.shape}, {y.shape})")
    if x.size < 4 or not np.all(np.isfinite(x) & np.isfinite(y)):
        raise IdentificationError(f"a circle fit needs at least 4 finite points (got {x.size})")
    # Kasa: x^2 + y^2 + a x + b y + c = 0 is linear in (a, b, c)
    a_mat = np.column_stack([x, y, np.ones_like(x)])
    sol, _, rank, _ = np.linalg.lstsq(a_mat, -(x**2 + y**2), rcond=None)
    xc0, yc0 = -sol[0] / 2, -sol[1] / 2
    r0_sq = xc0**2 + yc0**2 - sol[2]
    if rank < 3 or not r0_sq > 0:
        raise IdentificationError("the measured points do not define a circle (collinear or "
                                  "coincident): is the mode driven at all?")
    r0 = math.sqrt(r0_sq)
    gen = least_squares(lambda p: np.hypot(x - p[0], y - p[1]) - p[2], [xc0, yc0, r0],
                        method="lm")
    xc, yc, r = (float(v) for v in gen.x)
    cov = _covariance(gen, x.size)
    rho = math.hypot(xc, yc)
    grad = np.array([xc / rho, yc / rho, -1.0]) if rho > 0 else np.array([0.0, 0.0, -1.0])
    offset_std = float(np.sqrt(max(grad @ cov @ grad, 0.0))) if np.all(np.isfinite(cov)) else math.nan
    # eq. 11 start: the algebraic form x^2 + y^2 = 2 r x is linear in r
    denom = 2 * float(np.sum(x**2))
    start = float(np.sum(x * (x**2 + y**2)) / denom) if denom > 0 else r
    ro, ro_std = _origin_circle_radius(x, y, start if start > 0 else abs(r))
    if not ro > 0:
        raise IdentificationError(f"the circle through the origin fits with radius {ro:.3g} "
                                  f"m/s <= 0: the points are not on the d > 0 side")
    residual = np.hypot(x - ro, y) - ro
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    return CircleFit(
        algebraic_centre_d_m_s=float(xc0), algebraic_centre_q_m_s=float(yc0),
        algebraic_radius_m_s=float(r0), centre_d_m_s=xc, centre_q_m_s=yc, radius_m_s=abs(r),
        centre_d_std_m_s=float(std[0]), centre_q_std_m_s=float(std[1]),
        radius_std_m_s=float(std[2]), origin_offset_std_m_s=offset_std,
        origin_radius_m_s=ro, origin_radius_std_m_s=ro_std, residual_m_s=residual,
    )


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
    cov = _covariance(res, f.size)
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    return PhaseFit(resonance_hz=float(res.x[0] + f_ref), tau_s=float(res.x[1] * tau_scale),
                    resonance_std_hz=float(std[0]), tau_std_s=float(std[1] * tau_scale),
                    residual_rad=resid(res.x))


# --------------------------------------------------------------------------- identifying


@dataclass(frozen=True, kw_only=True)
class ModeIdentification:
    """The identified mode: estimates, standard deviations (bootstrap), fits and verdict.

    residual_*: measured minus fitted model G V / (1 + j tau dw) at each point, m/s.
    coverage_low/high: fitted tau dw at the sweep's lowest and highest frequency.
    extended_low_hz/high_hz: how far the sweep widened itself beyond its settings.
    """

    mode: int
    resonance_hz: float
    bandwidth_rad_s: float
    gain_m_s_per_v: float
    resonance_std_hz: float
    bandwidth_std_rad_s: float
    gain_std_m_s_per_v: float
    circle: CircleFit
    phase: PhaseFit
    data: SweepData
    residual_d_m_s: np.ndarray
    residual_q_m_s: np.ndarray
    coverage_low: float
    coverage_high: float
    extended_low_hz: float
    extended_high_hz: float
    reasons: tuple[str, ...]

    @property
    def name(self) -> str:
        return MODE_NAMES[self.mode]

    @property
    def reliable(self) -> bool:
        return not self.reasons

    def to_mode_parameters(self) -> ModeParameters:
        """The estimates as plate-file parameters (default modal mass: not identifiable)."""
        try:
            return ModeParameters(resonance_hz=self.resonance_hz,
                                  bandwidth_rad_s=self.bandwidth_rad_s,
                                  gain_m_s_per_v=self.gain_m_s_per_v)
        except ParameterError as exc:
            raise IdentificationError(f"{self.name}: the estimates are not a valid mode: {exc}",
                                      [str(exc)]) from exc

    def to_dict(self) -> dict:
        return {
            "reliable": self.reliable,
            "reasons": list(self.reasons),
            "estimates": {"resonance_hz": self.resonance_hz,
                          "bandwidth_rad_s": self.bandwidth_rad_s,
                          "gain_m_s_per_v": self.gain_m_s_per_v,
                          "tau_s": self.phase.tau_s,
                          "radius_m_s": self.circle.origin_radius_m_s},
            "uncertainties": {"method": "residual bootstrap, standard deviation",
                              "resonance_std_hz": self.resonance_std_hz,
                              "bandwidth_std_rad_s": self.bandwidth_std_rad_s,
                              "gain_std_m_s_per_v": self.gain_std_m_s_per_v},
            "circle_fit": self.circle.to_dict(),
            "phase_fit": {"resonance_hz": self.phase.resonance_hz, "tau_s": self.phase.tau_s,
                          "resonance_std_hz": self.phase.resonance_std_hz,
                          "tau_std_s": self.phase.tau_std_s},
            "coverage": {"tau_dw_at_lowest_frequency": self.coverage_low,
                         "tau_dw_at_highest_frequency": self.coverage_high,
                         "extended_low_hz": self.extended_low_hz,
                         "extended_high_hz": self.extended_high_hz},
            "residuals": {"model_d_m_s": self.residual_d_m_s.tolist(),
                          "model_q_m_s": self.residual_q_m_s.tolist(),
                          "circle_radial_m_s": self.circle.residual_m_s.tolist(),
                          "phase_rad": self.phase.residual_rad.tolist(),
                          "rms_model_m_s": float(np.sqrt(np.mean(
                              self.residual_d_m_s**2 + self.residual_q_m_s**2) / 2))},
            "sweep": self.data.to_dict(),
        }


@dataclass(frozen=True, kw_only=True)
class PlateIdentification:
    """Both modes, the settings used and the seed."""

    bending: ModeIdentification
    longitudinal: ModeIdentification
    settings: IdentificationSettings
    seed: int | None

    @property
    def modes(self) -> tuple[ModeIdentification, ModeIdentification]:
        return (self.bending, self.longitudinal)

    @property
    def reliable(self) -> bool:
        return all(m.reliable for m in self.modes)

    @property
    def reasons(self) -> list[str]:
        return [f"{m.name}: {r}" for m in self.modes for r in m.reasons]

    def to_plate(self, *, allow_unreliable: bool = False) -> PlateParameters:
        """The identified plate; IdentificationError if unreliable (unless allowed)."""
        if not self.reliable and not allow_unreliable:
            raise IdentificationError("identification unreliable: " + "; ".join(self.reasons),
                                      self.reasons)
        return PlateParameters(bending=self.bending.to_mode_parameters(),
                               longitudinal=self.longitudinal.to_mode_parameters())

    def to_dict(self) -> dict:
        return {"seed": self.seed, "reliable": self.reliable, "reasons": self.reasons,
                "settings": asdict(self.settings),
                "modal_mass_kg": "not identifiable from a sweep: the plate file carries the "
                                 "default",
                "modes": {m.name: m.to_dict() for m in self.modes}}


def _fit(data: SweepData, start: tuple[float, float] | None = None,
         radius_start: float | None = None) -> tuple[float, PhaseFit]:
    """eq. 11 radius and phase fit, the step repeated by the bootstrap."""
    x, y = data.u_d_m_s, data.u_q_m_s
    if radius_start is None:
        circle = fit_circle(x, y)
        radius = circle.origin_radius_m_s
    else:
        radius, _ = _origin_circle_radius(x, y, radius_start)
    return radius, fit_phase(data.frequency_hz, x, y, radius, start=start)


def _coverage_needs(data: SweepData, settings: IdentificationSettings) -> tuple[bool, bool]:
    """Whether the sweep must widen below / above (module docstring), from the data alone."""
    try:
        _, phase = _fit(data)
    except IdentificationError:
        return True, True
    if not (phase.tau_s > 0 and math.isfinite(phase.resonance_hz)):
        return True, True
    c = settings.min_coverage
    return (bool(phase.tau_dw(data.frequency_hz[0]) > -c),
            bool(phase.tau_dw(data.frequency_hz[-1]) < c))


def _measure_with_extension(instrument: Instrument, mode: int, settings: IdentificationSettings,
                            rng: np.random.Generator) -> SweepData:
    sw = settings.sweep
    data = instrument.sweep(mode, sw, rng)
    lowest = sw.from_hz - settings.max_extension_hz
    highest = sw.to_hz + settings.max_extension_hz
    chunk_steps = int(math.floor(settings.extension_chunk_hz / sw.step_hz + 1e-9))
    while settings.max_extension_hz > 0:
        need_low, need_high = _coverage_needs(data, settings)
        f_lo, f_hi = float(data.frequency_hz[0]), float(data.frequency_hz[-1])
        n_low = min(chunk_steps, int(math.floor((f_lo - lowest) / sw.step_hz + 1e-9)))
        n_high = min(chunk_steps, int(math.floor((highest - f_hi) / sw.step_hz + 1e-9)))
        extended = False
        # the extensions continue the step grid: f_lo - n step ... f_lo - step
        if need_low and n_low > 0:
            part = replace(sw, from_hz=f_lo - n_low * sw.step_hz, to_hz=f_lo - sw.step_hz / 2)
            data = data.merged(instrument.sweep(mode, part, rng))
            extended = True
        if need_high and n_high > 0:
            part = replace(sw, from_hz=f_hi + sw.step_hz, to_hz=f_hi + (n_high + 0.5) * sw.step_hz)
            data = data.merged(instrument.sweep(mode, part, rng))
            extended = True
        if not extended:
            break
    return data


def identify_mode(instrument: Instrument, mode: int, settings: IdentificationSettings,
                  rng: np.random.Generator) -> ModeIdentification:
    """Sweep one mode (widening as needed), fit, bootstrap, and judge the result.

    rng: the noise of the sweeps is drawn from it; the bootstrap uses a child spawned first,
    so its stream does not depend on how often the sweep widened.
    """
    boot_rng = rng.spawn(1)[0]
    data = _measure_with_extension(instrument, mode, settings, rng)
    sw = settings.sweep
    circle = fit_circle(data.u_d_m_s, data.u_q_m_s)
    radius = circle.origin_radius_m_s
    phase = fit_phase(data.frequency_hz, data.u_d_m_s, data.u_q_m_s, radius)
    v = data.voltage_v
    gain = 2 * radius / v
    bandwidth = 2 / phase.tau_s if phase.tau_s != 0 else math.inf
    model = 2 * radius / (1 + 1j * phase.tau_dw(data.frequency_hz))
    resid = data.u - model

    # residual bootstrap over the whole fit (circle radius, then phase)
    boot = np.empty((settings.bootstrap_samples, 3))
    start = (phase.resonance_hz, phase.tau_s)
    for b in range(settings.bootstrap_samples):
        z = model + resid[boot_rng.integers(0, resid.size, resid.size)]
        fake = replace(data, u_d_m_s=z.real, u_q_m_s=z.imag)
        try:
            r_b, ph_b = _fit(fake, start=start, radius_start=radius)
            boot[b] = (ph_b.resonance_hz, 2 / ph_b.tau_s, 2 * r_b / v)
        except (IdentificationError, ZeroDivisionError, np.linalg.LinAlgError):
            boot[b] = np.nan
    std = np.nanstd(boot, axis=0, ddof=1) if np.isfinite(boot).all(axis=1).sum() > 2 \
        else np.full(3, np.inf)

    cov_low = float(phase.tau_dw(data.frequency_hz[0]))
    cov_high = float(phase.tau_dw(data.frequency_hz[-1]))
    reasons = _judge(circle, phase, data, gain, bandwidth, std, cov_low, cov_high, settings)
    return ModeIdentification(
        mode=mode, resonance_hz=phase.resonance_hz, bandwidth_rad_s=bandwidth,
        gain_m_s_per_v=gain, resonance_std_hz=float(std[0]), bandwidth_std_rad_s=float(std[1]),
        gain_std_m_s_per_v=float(std[2]), circle=circle, phase=phase, data=data,
        residual_d_m_s=resid.real, residual_q_m_s=resid.imag,
        coverage_low=cov_low, coverage_high=cov_high,
        extended_low_hz=max(0.0, sw.from_hz - float(data.frequency_hz[0])),
        extended_high_hz=max(0.0, float(data.frequency_hz[-1]) - sw.to_hz),
        reasons=tuple(reasons),
    )


def _judge(circle: CircleFit, phase: PhaseFit, data: SweepData, gain: float, bandwidth: float,
           std: np.ndarray, cov_low: float, cov_high: float,
           settings: IdentificationSettings) -> list[str]:
    """Every reason not to trust the estimates (empty: reliable)."""
    reasons = []
    c = settings.min_coverage
    f_lo, f_hi = float(data.frequency_hz[0]), float(data.frequency_hz[-1])
    valid = phase.tau_s > 0 and math.isfinite(phase.resonance_hz)
    half = 1 / (2 * np.pi * phase.tau_s) if valid else math.nan  # Hz per unit of tau dw
    if not valid:
        reasons.append(f"the phase does not fall with frequency as a resonance's does "
                       f"(fitted tau_s={phase.tau_s:.3g}): no resonance in "
                       f"{f_lo:.0f}-{f_hi:.0f} Hz")
    else:
        if cov_low > -c:
            reasons.append(
                f"the sweep does not reach below the resonance: tau*dw = {cov_low:+.2f} at its "
                f"lowest frequency {f_lo:.0f} Hz (needs <= {-c:g}); start it below "
                f"{phase.resonance_hz - (c + 1) * half:.0f} Hz")
        if cov_high < c:
            reasons.append(
                f"the sweep does not reach above the resonance: tau*dw = {cov_high:+.2f} at its "
                f"highest frequency {f_hi:.0f} Hz (needs >= {c:g}); end it above "
                f"{phase.resonance_hz + (c + 1) * half:.0f} Hz")
        in_band = int(np.sum(np.abs(phase.tau_dw(data.frequency_hz)) <= 1))
        # (a sweep that misses the resonance has said so above)
        if cov_low <= -c and cov_high >= c and in_band < settings.min_points_in_band:
            reasons.append(f"only {in_band} point(s) within the -3 dB band (needs "
                           f">= {settings.min_points_in_band}): use a finer frequency step")
    radius = circle.origin_radius_m_s
    noise = circle.rms_residual_m_s / radius
    if noise > settings.max_noise_fraction:
        reasons.append(f"measurement noise too large for a meaningful fit: the points are "
                       f"{circle.rms_residual_m_s:.3g} m/s rms from the circle, "
                       f"{noise:.0%} of its radius (limit {settings.max_noise_fraction:.0%})")
    # eq. 11 check: the general circle must pass through the origin, centre on the d axis
    tol = 0.02 * radius
    off, off_std = circle.origin_offset_m_s, circle.origin_offset_std_m_s
    if math.isfinite(off_std) and abs(off) > 3 * off_std + tol:
        reasons.append(f"the free circle fit misses the origin by {off:+.3g} m/s "
                       f"(+-{off_std:.2g}); eq. 11 predicts a circle through it: not a "
                       f"single-mode response")
    if math.isfinite(circle.centre_q_std_m_s) and \
            abs(circle.centre_q_m_s) > 3 * circle.centre_q_std_m_s + tol:
        reasons.append(f"the free circle's centre is off the d axis (U_q = "
                       f"{circle.centre_q_m_s:+.3g} m/s); eq. 11 puts it at (G V/2, 0): is the "
                       f"drive's phase reference right?")
    rel = settings.max_relative_uncertainty
    for name, value, s, unit in (("gain_m_s_per_v", gain, std[2], "m/s/V"),
                                 ("bandwidth_rad_s", bandwidth, std[1], "rad/s")):
        if not (math.isfinite(s) and math.isfinite(value) and s <= rel * abs(value)):
            reasons.append(f"'{name}' is uncertain: std {s:.3g} {unit} of {value:.4g} "
                           f"(limit {rel:.1%})")
    if not (math.isfinite(std[0]) and std[0] <= settings.max_resonance_uncertainty_hz):
        reasons.append(f"'resonance_hz' is uncertain: std {std[0]:.3g} Hz (limit "
                       f"{settings.max_resonance_uncertainty_hz:g} Hz)")
    try:
        ModeParameters(resonance_hz=phase.resonance_hz, bandwidth_rad_s=bandwidth,
                       gain_m_s_per_v=gain)
    except ParameterError as exc:
        reasons.append(f"the estimates are not a valid mode: {exc}")
    return reasons


def identify(instrument: Instrument, settings: IdentificationSettings = IdentificationSettings(),
             *, seed: int | None = 0) -> PlateIdentification:
    """Identify both modes, one after the other, each driven alone.

    seed: root of the generator tree (one child per mode, so a mode's noise does not depend
    on the other's sweep).
    """
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2)]
    modes = [identify_mode(instrument, m, settings, rngs[m]) for m in (0, 1)]
    return PlateIdentification(bending=modes[0], longitudinal=modes[1], settings=settings,
                               seed=seed)


# --------------------------------------------------------------------------- files and CLI


def write_outputs(result: PlateIdentification, out: str | Path, *,
                  measured_plate: str = "paper default") -> dict[str, Path]:
    """identification.json, one Fig. 5 PNG per mode, and the plate file.

    The plate file is ``identified.yaml`` when the result is reliable and
    ``identified.UNRELIABLE.yaml`` when not (and only when its estimates make a valid plate);
    the other name, left by an earlier run in ``out``, is removed so the directory never
    holds a plate file that contradicts its identification.json.
    """
    from psychoclick.physics.identification_figures import plot_circle_fit

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    good, bad = out / PLATE_FILE, out / UNRELIABLE_PLATE_FILE
    for stale in (bad, good):
        stale.unlink(missing_ok=True)
    plate_file = None
    try:
        plate = result.to_plate(allow_unreliable=True)
    except IdentificationError:
        plate = None
    if plate is not None:
        target = good if result.reliable else bad
        paths["plate"] = save_plate(plate, target)
        plate_file = target.name
    for m in result.modes:
        paths[m.name] = plot_circle_fit(m, out / f"identification_{m.name}.png")
    doc = {"command": "identify", "psychoclick_version": __import__("psychoclick").__version__,
           "measured_plate": measured_plate, "plate_file": plate_file, **result.to_dict()}
    paths["json"] = out / JSON_FILE
    paths["json"].write_text(json.dumps(_finite(doc), indent=2, allow_nan=False) + "\n")
    return paths


def _finite(obj):
    """The document with NaN/inf (e.g. the std of a failed fit) as null: strict JSON."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def settings_from_args(args: argparse.Namespace) -> IdentificationSettings:
    """The sweep of the command line; a user-given range is measured as given (no widening)."""
    user_range = args.from_hz is not None or args.to_hz is not None
    sw = SweepSettings(
        from_hz=DEFAULT_FROM_HZ if args.from_hz is None else args.from_hz,
        to_hz=DEFAULT_TO_HZ if args.to_hz is None else args.to_hz,
        voltage_v=args.voltage_v, noise_m_s=args.noise_m_s, fidelity=args.fidelity)
    return IdentificationSettings(sweep=sw, max_extension_hz=0.0 if user_range else 500.0)


def run_identify(args: argparse.Namespace) -> int:
    """``psychoclick identify``: sweep the simulated plate, fit, write DIR's files.

    Raises IdentificationError (exit code 1 through the CLI) after writing
    identification.json when the result is unreliable.
    """
    true_plate = load_plate(args.plate) if args.plate else PlateParameters()
    settings = settings_from_args(args)
    result = identify(SimulatedInstrument(true_plate), settings, seed=args.seed)
    paths = write_outputs(result, args.out, measured_plate=args.plate or "paper default")
    for m in result.modes:
        print(f"{m.name:>12}: f0 = {m.resonance_hz:.1f} +- {m.resonance_std_hz:.2f} Hz, "
              f"D/M = {m.bandwidth_rad_s:.1f} +- {m.bandwidth_std_rad_s:.2f} rad/s, "
              f"N/D = {m.gain_m_s_per_v:.5f} +- {m.gain_std_m_s_per_v:.5f} m/s/V"
              + ("" if m.reliable else "  UNRELIABLE"))
    print(f"wrote {', '.join(str(p) for p in paths.values())}")
    if not result.reliable:
        raise IdentificationError(
            "identification unreliable, no identified.yaml written: " + "; ".join(result.reasons),
            result.reasons)
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``psychoclick identify`` on an argparse sub-parsers object."""
    p = subparsers.add_parser(
        "identify", help="identify the plate's modes from frequency sweeps (paper Fig. 5)",
        description="Sweep each mode of the simulated plate alone (open loop, stepped sine), "
                    "fit the circle of eq. 11 and write DIR/identified.yaml (the plate file "
                    "'psychoclick control --plate' tunes from), DIR/identification.json and "
                    "a Fig. 5 PNG per mode. An unreliable result writes "
                    f"{UNRELIABLE_PLATE_FILE} instead and exits with status 1.")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--plate", help="plate file of the simulated plate measured "
                                   "(default: the paper's)")
    p.add_argument("--noise-m-s", type=float, default=DEFAULT_NOISE_M_S,
                   help=f"Gaussian noise per measured component, m/s (default {DEFAULT_NOISE_M_S})")
    p.add_argument("--seed", type=int, default=0, help="seed of the noise (default 0)")
    p.add_argument("--fidelity", choices=FIDELITIES, default="averaged",
                   help="plate model simulated (default averaged)")
    p.add_argument("--from-hz", type=float, default=None,
                   help=f"lowest frequency (default {DEFAULT_FROM_HZ:.0f}, widened as needed; "
                        f"a given range is not widened)")
    p.add_argument("--to-hz", type=float, default=None,
                   help=f"highest frequency (default {DEFAULT_TO_HZ:.0f}, widened as needed)")
    p.add_argument("--voltage-v", type=float, default=DEFAULT_VOLTAGE_V,
                   help=f"drive amplitude V_d, V (default {DEFAULT_VOLTAGE_V:g})")
    p.set_defaults(func=run_identify)
    return p
