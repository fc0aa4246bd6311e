"""The two-mode plate: modal parameters (paper eqs. 1-3, 12-13) and the plate file.

Each mode i in {bending B, longitudinal L} is ``M w'' + D w' + K w = N v`` (paper eqs. 1-2).
The paper identifies only ratios (section 2.3): the resonance, the bandwidth D/M (eq. 12,
read as the full -3 dB width in rad/s) and the static gain N/D (circle diameter / V, eq. 11).
Absolute values need a modal mass, which the paper does not give: ``modal_mass_kg`` defaults
to 7 g, half of the 14.4 g aluminium beam (our estimate, paper-notes section 2). It matters
only for the finger load, which adds damping in N s/m.

Known inconsistency of the paper (paper-notes section 2): with tau = 2M/D = 2/(D/M) the
open-loop 5 % settling time is 3 tau = 13.6 ms (B) and 15.9 ms (L), not the 8 ms / 7 ms the
paper reports for Fig. 6. Reading the bandwidths as half-widths D/(2M) with B and L swapped
would fit 8/7 ms. We follow the stated identification (eq. 12); the reading lives in
:func:`ModeParameters.tau_s` alone, so the other is a one-line change.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

from psychoclick.errors import PlateFileError, require

#: The paper's identification (section 2.3): f0, D/M, and 1.4 / 1.2 m/s circle radius at 60 V.
PAPER_BENDING = dict(resonance_hz=34_100.0, bandwidth_rad_s=440.0, gain_m_s_per_v=2 * 1.4 / 60)
PAPER_LONGITUDINAL = dict(resonance_hz=34_250.0, bandwidth_rad_s=377.0, gain_m_s_per_v=2 * 1.2 / 60)
#: Estimate (ours): half of the 148 x 18 x 2 mm aluminium beam, 14.4 g.
DEFAULT_MODAL_MASS_KG = 0.007
#: The paper's operating frequency, between the two resonances.
PAPER_DRIVE_FREQUENCY_HZ = 34_200.0


@dataclass(frozen=True, kw_only=True)
class ModeParameters:
    """One vibration mode, in the paper's identified quantities.

    resonance_hz: f_i0 (eq. 3). bandwidth_rad_s: D/M, the full -3 dB width (eq. 12).
    gain_m_s_per_v: N/D, velocity per volt at resonance in steady state (eq. 13 at s=0).
    modal_mass_kg: M, needed only to convert the finger's damping (N s/m) into a rate.
    """

    resonance_hz: float
    bandwidth_rad_s: float
    gain_m_s_per_v: float
    modal_mass_kg: float = DEFAULT_MODAL_MASS_KG

    def __post_init__(self) -> None:
        for name in ("resonance_hz", "bandwidth_rad_s", "gain_m_s_per_v", "modal_mass_kg"):
            value = getattr(self, name)
            require(
                isinstance(value, int | float) and math.isfinite(value) and value > 0,
                f"'{name}' must be a positive finite number (got {name}={value!r})",
            )
        # The averaged model (eq. 8) needs a high quality factor: Q = w0 / (D/M).
        require(
            self.quality_factor > 10,
            f"'bandwidth_rad_s' must be small against the resonance (Q > 10) for the (d,q) "
            f"model of eq. 8 (got bandwidth_rad_s={self.bandwidth_rad_s}, Q={self.quality_factor:.1f})",
        )

    @property
    def omega0_rad_s(self) -> float:
        return 2 * math.pi * self.resonance_hz

    @property
    def tau_s(self) -> float:
        """Envelope time constant tau = 2M/D = 2/(D/M) (eq. 13)."""
        return 2.0 / self.bandwidth_rad_s

    @property
    def damping_n_s_m(self) -> float:
        """D = (D/M) M."""
        return self.bandwidth_rad_s * self.modal_mass_kg

    @property
    def force_factor_n_per_v(self) -> float:
        """N = (N/D) D."""
        return self.gain_m_s_per_v * self.damping_n_s_m

    @property
    def stiffness_n_per_m(self) -> float:
        """K = M w0^2 (eq. 3)."""
        return self.modal_mass_kg * self.omega0_rad_s**2

    @property
    def quality_factor(self) -> float:
        return self.omega0_rad_s / self.bandwidth_rad_s

    def detuning_rad_s(self, drive_frequency_hz: float) -> float:
        """dw_i = w - w_i0, positive above resonance (paper eq. 8)."""
        return 2 * math.pi * (drive_frequency_hz - self.resonance_hz)

    def steady_velocity(self, voltage_v: complex, drive_frequency_hz: float) -> complex:
        """Steady state of eq. 8: U = G V / (1 + j tau dw) (the circle of eq. 11)."""
        dw = self.detuning_rad_s(drive_frequency_hz)
        return self.gain_m_s_per_v * voltage_v / (1 + 1j * self.tau_s * dw)


@dataclass(frozen=True, kw_only=True)
class PlateParameters:
    """The beam's two modes (paper section 2). Defaults are the paper's identification."""

    bending: ModeParameters = field(default_factory=lambda: ModeParameters(**PAPER_BENDING))
    longitudinal: ModeParameters = field(
        default_factory=lambda: ModeParameters(**PAPER_LONGITUDINAL)
    )

    @property
    def modes(self) -> tuple[ModeParameters, ModeParameters]:
        return (self.bending, self.longitudinal)

    def band_hz(self) -> tuple[float, float]:
        """The frequencies where the plate can be driven: both modes within a few bandwidths.

        From the lower resonance minus two full bandwidths to the upper plus two; outside it
        the needed voltage grows beyond any practical limit (|1 + j tau dw| > 9).
        """
        lo = min(m.resonance_hz - 2 * m.bandwidth_rad_s / (2 * math.pi) for m in self.modes)
        hi = max(m.resonance_hz + 2 * m.bandwidth_rad_s / (2 * math.pi) for m in self.modes)
        return lo, hi

    def to_dict(self) -> dict:
        return {"bending": asdict(self.bending), "longitudinal": asdict(self.longitudinal)}


_MODE_KEYS = {"resonance_hz", "bandwidth_rad_s", "gain_m_s_per_v", "modal_mass_kg"}


def _shown(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _number(where: str, key: str, value: object) -> float:
    """A finite number (not a bool, not text) as a float."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise PlateFileError(f"{where}'{key}' must be a number (got {key}={_shown(value)})")
    try:
        x = float(value)
    except OverflowError:  # an integer beyond the float range
        x = math.inf
    if not math.isfinite(x):
        raise PlateFileError(f"{where}'{key}' must be a finite number (got {key}={_shown(value)})")
    return x


def plate_from_dict(data: object, *, source: str = "<dict>") -> PlateParameters:
    """Build a plate from the plate-file mapping, with errors naming the file and field."""
    if not isinstance(data, dict):
        raise PlateFileError(f"{source}: a plate file must be a mapping with 'bending' and "
                             f"'longitudinal' (got {type(data).__name__})")
    unknown = sorted(map(repr, set(data) - {"bending", "longitudinal"}))
    if unknown:
        raise PlateFileError(f"{source}: unknown key(s) [{', '.join(unknown)}]; a plate file has "
                             f"exactly 'bending' and 'longitudinal'")
    modes = {}
    for name in ("bending", "longitudinal"):
        if name not in data:
            raise PlateFileError(f"{source}: missing mode '{name}'")
        entry = data[name]
        if not isinstance(entry, dict):
            raise PlateFileError(f"{source}: '{name}' must be a mapping (got {entry!r})")
        missing = {"resonance_hz", "bandwidth_rad_s", "gain_m_s_per_v"} - set(entry)
        if missing:
            raise PlateFileError(f"{source}: '{name}' is missing {sorted(missing)}")
        bad = sorted(map(repr, set(entry) - _MODE_KEYS))
        if bad:
            raise PlateFileError(f"{source}: '{name}' has unknown key(s) [{', '.join(bad)}]; "
                                 f"allowed: {sorted(_MODE_KEYS)}")
        where = f"{source}: '{name}': "
        try:
            modes[name] = ModeParameters(**{k: _number(where, k, v) for k, v in entry.items()})
        except PlateFileError:
            raise
        except (TypeError, ValueError) as exc:
            raise PlateFileError(f"{where}{exc}") from exc
    return PlateParameters(**modes)


def load_plate(path: str | Path) -> PlateParameters:
    """Read a plate file (YAML, the shape of :func:`save_plate`), bounded like every file
    psychoclick reads (:mod:`psychoclick.yaml_lines`: size, nesting, aliases,
    duplicate keys)."""
    from psychoclick.yaml_lines import load_yaml_with_lines, shown_path

    path = Path(path)
    data, _ = load_yaml_with_lines(path, what="plate", error=PlateFileError)
    return plate_from_dict(data, source=shown_path(path))


def save_plate(plate: PlateParameters, path: str | Path) -> Path:
    """Write the plate file: ``bending: {resonance_hz: .., bandwidth_rad_s: .., ...}``."""
    path = Path(path)
    def entry(mode: ModeParameters) -> str:
        items = asdict(mode)
        if mode.modal_mass_kg == DEFAULT_MODAL_MASS_KG:
            items.pop("modal_mass_kg")  # optional: written only when it is not the default
        return "{" + ", ".join(f"{k}: {float(v)!r}" for k, v in items.items()) + "}"

    text = f"bending:      {entry(plate.bending)}\nlongitudinal: {entry(plate.longitudinal)}\n"
    path.write_text(text)
    return path
