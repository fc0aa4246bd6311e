"""The finger as a mechanical load on the plate (paper-notes section 4; estimates, ours).

The fingertip is mainly a resistive load: it adds damping to the modes, more to the bending
mode (normal motion, the pulp is squeezed) than to the longitudinal mode (in-plane motion,
the pulp is sheared). Added mass is neglected: 0.1 g would shift the modes by more than their
150 Hz spacing, which the paper's Fig. 11 does not show. The damping grows with the normal
force as the contact area grows: b = b1 (F_N / 1 N)^a.

Constants (estimates from the fingertip impedance literature, e.g. Wiertlewski & Hayward
2012, and Monnoyer et al. WHC 2017): b1 = 3 N s/m on bending, 1 N s/m on longitudinal,
a = 0.5 (the contact area of a fingertip grows roughly as the square root of the force).
With the 7 g modal mass, 0.7 N adds 2.5 N s/m to the bending mode's 3.1 N s/m: the
open-loop amplitude at resonance drops by 45 %, and the closed loop must raise V_Bq
(paper Fig. 11).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

from dataclasses import dataclass

from psychoclick.errors import require


@dataclass(frozen=True, kw_only=True)
class FingerLoad:
    """Added modal damping b = b1 (F / 1 N)^a per mode, in N s/m."""

    bending_damping_n_s_m_at_1n: float = 3.0
    longitudinal_damping_n_s_m_at_1n: float = 1.0
    force_exponent: float = 0.5

    def __post_init__(self) -> None:
        require(self.bending_damping_n_s_m_at_1n >= 0,
                f"'bending_damping_n_s_m_at_1n' must be >= 0 (got {self.bending_damping_n_s_m_at_1n})")
        require(self.longitudinal_damping_n_s_m_at_1n >= 0,
                f"'longitudinal_damping_n_s_m_at_1n' must be >= 0 "
                f"(got {self.longitudinal_damping_n_s_m_at_1n})")
        require(0 < self.force_exponent <= 2,
                f"'force_exponent' must be in (0, 2] (got {self.force_exponent})")

    def damping_n_s_m(self, force_n: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(b_B, b_L) for a normal force in N; a negative reading (noise) counts as 0."""
        import numpy as np  # kept out of the module: a protocol check needs no numpy

        scale = np.maximum(np.asarray(force_n, dtype=float), 0.0) ** self.force_exponent
        return (self.bending_damping_n_s_m_at_1n * scale,
                self.longitudinal_damping_n_s_m_at_1n * scale)


NO_FINGER = FingerLoad(bending_damping_n_s_m_at_1n=0.0, longitudinal_damping_n_s_m_at_1n=0.0)
