"""Fig. 5 of the paper: the measured (U_d, U_q) sweep and the fitted circle. Headless (Agg)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

if TYPE_CHECKING:
    from psychoclick.physics.identification.procedure import ModeIdentification


def plot_circle_fit(mode: ModeIdentification, path: Path) -> Path:
    """One mode's sweep (points coloured by frequency), the eq. 11 circle and the free
    circle, drawn to the PNG ``path``."""
    data, circle = mode.data, mode.circle
    fig, ax = plt.subplots(figsize=(6, 6), layout="constrained")
    sc = ax.scatter(data.u_d_m_s, data.u_q_m_s, c=data.frequency_hz / 1e3, s=12,
                    cmap="viridis", label="measured", zorder=3)
    fig.colorbar(sc, ax=ax, label="frequency (kHz)")
    t = np.linspace(0, 2 * np.pi, 361)
    r = circle.origin_radius_m_s
    ax.plot(r + r * np.cos(t), r * np.sin(t), color="tab:red", lw=1.5,
            label="eq. 11 fit (through the origin)")
    ax.plot(circle.centre_d_m_s + circle.radius_m_s * np.cos(t),
            circle.centre_q_m_s + circle.radius_m_s * np.sin(t), color="k", ls="--", lw=0.8,
            label="free circle fit (check)")
    ax.plot([2 * r], [0], marker="x", color="tab:red", ms=9, mew=2, ls="none",
            label=f"resonance {mode.resonance_hz:.1f} Hz")
    ax.axhline(0, color="k", lw=0.5)
    ax.axvline(0, color="k", lw=0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("$U_d$ (m/s)")
    ax.set_ylabel("$U_q$ (m/s)")
    verdict = "reliable" if mode.reliable else "UNRELIABLE"
    ax.set_title(
        f"Fig. 5: {mode.name} mode, V = {data.voltage_v:g} V ({verdict})\n"
        f"f0 = {mode.resonance_hz:.1f} $\\pm$ {mode.resonance_std_hz:.2f} Hz, "
        f"D/M = {mode.bandwidth_rad_s:.0f} $\\pm$ {mode.bandwidth_std_rad_s:.1f} rad/s, "
        f"radius = {r:.3f} m/s", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, fontsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
