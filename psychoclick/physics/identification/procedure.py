"""Identification of both modes from sweeps, with uncertainties and a verdict (paper Fig. 5).

For each mode, driven alone: sweep it through an :class:`~.sweeps.Instrument`, fit the eq. 11
circle (:mod:`.circle_fit`: gain_m_s_per_v = diameter / V) and the phase about its centre
(:mod:`.phase_fit`: resonance_hz, bandwidth_rad_s = 2 / tau), then estimate the
uncertainties (standard deviations) by a residual bootstrap: the complex residuals of the
fitted model are resampled onto the fitted points and the whole fit is repeated.
:func:`identify` never reads the plate's parameters. The modal mass cannot be identified
from a sweep (only ratios are, paper-notes section 2): the identified plate carries the
default 7 g.

When a resonance is near the edge of the default span (:class:`IdentificationSettings`),
the sweep widens itself: after each fit, if the fitted tau dw at an end of the span has not
reached ``min_coverage`` (2, i.e. one full bandwidth beyond the resonance) the sweep is
continued on that side in 100 Hz chunks, up to ``max_extension_hz`` (500 Hz) beyond the
paper's span. The decision uses only the measurements. A range given by the user
(``--from-hz`` / ``--to-hz``) is measured as given, without extension. A sweep that still
does not cover the resonance, or whose noise leaves the parameters uncertain, is flagged
unreliable with its reasons (:attr:`ModeIdentification.reasons`); ``psychoclick identify``
then writes ``identification.json`` and ``identified.UNRELIABLE.yaml`` (never
``identified.yaml``, :mod:`.outputs`) and exits with an
:class:`~psychoclick.errors.IdentificationError`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from psychoclick.errors import IdentificationError, ParameterError, require
from psychoclick.physics.identification.circle_fit import CircleFit, fit_circle, fit_origin_radius
from psychoclick.physics.identification.phase_fit import PhaseFit, fit_phase
from psychoclick.physics.identification.sweeps import (
    MODE_NAMES,
    Instrument,
    SweepData,
    SweepSettings,
)
from psychoclick.physics.plate import ModeParameters, PlateParameters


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
        radius, _ = fit_origin_radius(x, y, radius_start)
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

