"""Matplotlib figures of the device's traces (paper Figs. 6, 8-11). Headless (Agg)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from psychoclick.physics.components import COMPONENTS  # noqa: E402

LABELS = {"bd": "$U_{Bd}$", "bq": "$U_{Bq}$", "ld": "$U_{Ld}$", "lq": "$U_{Lq}$"}
VLABELS = {"bd": "$V_{Bd}$", "bq": "$V_{Bq}$", "ld": "$V_{Ld}$", "lq": "$V_{Lq}$"}
COLORS = {"bd": "tab:blue", "bq": "tab:cyan", "ld": "tab:red", "lq": "tab:orange"}


def plot_experiment(exp, path: Path) -> Path:
    """Velocities (with targets) and voltages against time, like the paper's figures."""
    res = exp.result
    t_ms = (res.t_s - exp.t_step_s) * 1e3
    fig, (ax_u, ax_v) = plt.subplots(2, 1, figsize=(7, 6), sharex=True, layout="constrained")
    used = sorted({c for m in (0, 1) for c in (2 * m, 2 * m + 1)
                   if np.any(res.enable[0, :, m]) and
                   (np.any(exp.target[:, 2 * m: 2 * m + 2]) or np.any(res.v_v[0, :, 2 * m: 2 * m + 2]))})
    for j in used:
        c = COMPONENTS[j]
        ax_u.plot(t_ms, res.u_m_s[0, :, j], color=COLORS[c], label=LABELS[c])
        ax_u.plot(t_ms, exp.target[:, j], color=COLORS[c], ls=":", lw=1)
        ax_v.plot(t_ms, res.v_v[0, :, j], color=COLORS[c], label=VLABELS[c])
    m = exp.metrics
    ax_u.set_title(f"{exp.title}\nsettling {m.settling_time_s * 1e3:.2f} ms (5 % band, "
                   f"{m.slowest_component}), overshoot {m.overshoot_pct:.1f} %", fontsize=10)
    ax_u.set_ylabel("velocity (m/s)")
    ax_v.set_ylabel("voltage (V)")
    ax_v.set_xlabel("time from step (ms)")
    for ax in (ax_u, ax_v):
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        ax.axvline(0, color="k", lw=0.5)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_dq_vectors(exp, path: Path) -> Path:
    """Fig. 10: steady-state velocity and voltage vectors of both modes in the (d,q) plane."""
    res = exp.result
    tail = slice(int(0.9 * res.u_m_s.shape[1]), None)
    u = res.u_m_s[0, tail].mean(0)
    v = res.v_v[0, tail].mean(0)
    fig, axes = plt.subplots(1, 2, figsize=(8, 4), layout="constrained")
    for ax, vec, unit, title in ((axes[0], u, "m/s", "a) velocity"), (axes[1], v, "V", "b) voltage")):
        lim = 1.2 * max(np.abs(vec).max(), 1e-9)
        for m, (name, color) in enumerate((("B", "tab:blue"), ("L", "tab:red"))):
            d, q = vec[2 * m], vec[2 * m + 1]
            ax.annotate("", xy=(d, q), xytext=(0, 0),
                        arrowprops=dict(arrowstyle="->", color=color, lw=2))
            ax.text(d, q, f" {name}", color=color)
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.axhline(0, color="k", lw=0.5)
        ax.axvline(0, color="k", lw=0.5)
        ax.set_xlabel(f"d ({unit})")
        ax.set_ylabel(f"q ({unit})")
        ax.set_title(title)
    fig.suptitle(f"Fig. 10: (d,q) vectors at {exp.drive_frequency_hz / 1e3:.2f} kHz, steady state")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
