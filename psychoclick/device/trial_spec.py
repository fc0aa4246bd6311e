"""Conditions and trial specifications: what the DSP does during one press (paper section 4).

Conditions are data, not code. A :class:`Condition` says which mode switches on at which
force threshold and whether U_B inverts at f2; C0, C1 and C2 of the paper are three
instances (:data:`PAPER_CONDITIONS`), and a protocol can define others (C1 with U_B != U_L,
a 60 deg ellipse, an inversion later than f2, ...).

Set-points (paper section 3.1, paper-notes section 3): the longitudinal vector lies on d,
U_L = (U_Ld, U_Lq) = (U_L, 0); the bending vector leads it by the ellipse phase phi,
U_B = U_B (cos phi, sin phi), so phi = 90 deg gives the paper's U_Bq = U_B, U_Bd = 0.
Inverting the ellipse flips the bending vector's sign (U_Bq := -U_B).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from psychoclick.errors import require
from psychoclick.physics.controller import ControllerSettings
from psychoclick.physics.plate import PAPER_DRIVE_FREQUENCY_HZ

Threshold = Literal["f1", "f2", "never"]
#: the default gap between the thresholds: f2 = f1 + 0.3 N (paper section 4)
F2_ABOVE_F1_N = 0.3
#: trial parameters a design may vary (a parametric factor, an adaptive procedure);
#: u_m_s sets U_B = U_L, f2_minus_f1_n sets f2 = f1 + level
STIMULUS_PARAMETERS: tuple[str, ...] = ("u_b_m_s", "u_l_m_s", "u_m_s", "f2_minus_f1_n",
                                        "ellipse_phase_deg", "drive_frequency_hz", "f1_n",
                                        "inversion_delay_s")
THRESHOLDS: tuple[str, ...] = ("f1", "f2", "never")

#: The two controllers psychoclick ships, by name. "paper": the paper's PI in the (d,q)
#: frame (section 3), nothing else, which is what its study ran. "psychoclick": the same PI
#: with the feed-forward decoupling of the d/q cross-coupling and the finger-load
#: compensation (ours, :mod:`psychoclick.physics.controller`), which restore 2 ms off
#: resonance and under load. The paper's is the default everywhere, so a simulation
#: reproduces the published study unless asked otherwise.
CONTROLLERS: dict[str, ControllerSettings] = {
    "paper": ControllerSettings(decoupling=False, load_compensation=False),
    "psychoclick": ControllerSettings(decoupling=True, load_compensation=True),
}
DEFAULT_CONTROLLER = "paper"


@dataclass(frozen=True, kw_only=True)
class Condition:
    """Device behaviour during a press.

    bending_on / longitudinal_on: the threshold at which each mode switches on ("never":
    stays off). invert_bending_at: the threshold at which U_B changes sign ("never": no
    inversion). catch: a catch trial, whose correct answer is "no" (the paper's C0).
    """

    name: str
    bending_on: Threshold = "never"
    longitudinal_on: Threshold = "never"
    invert_bending_at: Threshold = "never"
    catch: bool = False

    def __post_init__(self) -> None:
        for f in ("bending_on", "longitudinal_on", "invert_bending_at"):
            v = getattr(self, f)
            require(v in THRESHOLDS, f"'{f}' must be one of {THRESHOLDS} (got {f}={v!r})")
        require(bool(self.name), "'name' must be a non-empty string (got name='')")
        if self.invert_bending_at != "never":
            rank = {"f1": 1, "f2": 2, "never": 3}
            require(rank[self.bending_on] < rank[self.invert_bending_at],
                    f"'invert_bending_at' must come after 'bending_on' (got "
                    f"bending_on={self.bending_on!r}, invert_bending_at={self.invert_bending_at!r})")



C0 = Condition(name="C0", catch=True)
C1 = Condition(name="C1", bending_on="f1", longitudinal_on="f1", invert_bending_at="f2")
C2 = Condition(name="C2", bending_on="f2")
PAPER_CONDITIONS: dict[str, Condition] = {"C0": C0, "C1": C1, "C2": C2}


@dataclass(frozen=True, kw_only=True)
class TrialSpec:
    """Everything the device needs to run one press. Defaults: the paper's study.

    u_b_m_s, u_l_m_s: set-point amplitudes (paper Fig. 11: 0.3 m/s). ellipse_phase_deg: the
    phase of U_B ahead of U_L. f1_n, f2_n: force thresholds (paper: 0.4 N and f1 + 0.3 N).
    release_n: the device turns off when the force falls below it (below f1, for hysteresis).
    inversion_delay_s: the inversion fires this long after its threshold (0 in the paper).
    controller: the (d,q) controller's settings; default the paper's PI as published
    (``CONTROLLERS["paper"]``: no decoupling, no load compensation), the controller of the
    paper's study. ``CONTROLLERS["psychoclick"]`` adds both feed-forwards.
    open_loop: drive the voltages the nominal plate needs without a finger, no feedback.
    """

    condition: Condition = C1
    u_b_m_s: float = 0.3
    u_l_m_s: float = 0.3
    ellipse_phase_deg: float = 90.0
    f1_n: float = 0.4
    f2_n: float | None = None
    release_n: float = 0.2
    inversion_delay_s: float = 0.0
    drive_frequency_hz: float = PAPER_DRIVE_FREQUENCY_HZ
    controller: ControllerSettings = field(
        default_factory=lambda: CONTROLLERS[DEFAULT_CONTROLLER])
    open_loop: bool = False
    fidelity: Literal["averaged", "carrier"] = "averaged"

    def __post_init__(self) -> None:
        if self.f2_n is None:
            object.__setattr__(self, "f2_n", self.f1_n + F2_ABOVE_F1_N)
        require(self.f1_n > 0, f"'f1_n' must be > 0 (got f1_n={self.f1_n})")
        require(self.f2_n > self.f1_n,
                f"'f2_n' must be greater than 'f1_n' (got f1_n={self.f1_n}, f2_n={self.f2_n})")
        require(0 <= self.release_n < self.f1_n,
                f"'release_n' must be in [0, f1_n) (got f1_n={self.f1_n}, release_n={self.release_n})")
        require(self.u_b_m_s >= 0, f"'u_b_m_s' must be >= 0 (got u_b_m_s={self.u_b_m_s})")
        require(self.u_l_m_s >= 0, f"'u_l_m_s' must be >= 0 (got u_l_m_s={self.u_l_m_s})")
        require(self.inversion_delay_s >= 0,
                f"'inversion_delay_s' must be >= 0 (got inversion_delay_s={self.inversion_delay_s})")
        require(self.fidelity in ("averaged", "carrier"),
                f"'fidelity' must be 'averaged' or 'carrier' (got fidelity={self.fidelity!r})")

    @property
    def bending_setpoint(self) -> complex:
        # rounded so that 90 deg gives exactly U_Bd = 0 (cos(pi/2) is 6e-17 in floating point)
        phi = math.radians(self.ellipse_phase_deg)
        return self.u_b_m_s * complex(round(math.cos(phi), 15), round(math.sin(phi), 15))

    @property
    def longitudinal_setpoint(self) -> complex:
        return complex(self.u_l_m_s, 0.0)


def apply_level(spec: TrialSpec, parameter: str, level: float) -> TrialSpec:
    """``spec`` with the design's varied ``parameter`` at ``level``: the one definition, for
    the levels of a constant-stimuli factor and for adaptive procedures.

    u_m_s sets U_B = U_L; f2_minus_f1_n sets f2 = f1 + level; f1_n moves f2 with it (the
    gap f2 - f1 is kept: vary f2_minus_f1_n to change the gap)."""
    from dataclasses import replace

    if parameter == "u_m_s":
        return replace(spec, u_b_m_s=level, u_l_m_s=level)
    if parameter == "f2_minus_f1_n":
        return replace(spec, f2_n=spec.f1_n + level)
    if parameter == "f1_n":
        return replace(spec, f1_n=level, f2_n=level + (spec.f2_n - spec.f1_n))
    require(parameter in STIMULUS_PARAMETERS,
            f"'parameter' must be one of {STIMULUS_PARAMETERS} (got parameter={parameter!r})")
    return replace(spec, **{parameter: level})
