"""One simulated press as a figure (``press.png``) and its events as JSON-ready data
(``events.json``), as ``psychoclick press`` writes them."""

from __future__ import annotations

import math
from pathlib import Path

from psychoclick.device.backend import TrialResult
from psychoclick.session.format import COMPONENTS


def _json_safe(x):
    # JSON has no NaN or infinity: a feature that is undefined for this press is null
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def events_dict(r: TrialResult) -> dict:
    """The press's threshold crossings (s from the trial start), flags, peak force (N), seed
    and tactile features, JSON-safe."""
    return {"t_f1_s": r.events.t_f1_s, "t_f2_s": r.events.t_f2_s,
            "t_release_s": r.events.t_release_s, "flags": list(r.events.flags),
            "peak_force_n": r.peak_force_n, "seed": r.seed,
            "features": {k: _json_safe(v) for k, v in r.features.to_dict().items()}}


def plot_press(r: TrialResult, path: Path) -> Path:
    """Force, velocities with their set-points, voltages, lateral force and friction of one
    press, with f1, f2 and the release marked; written to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from psychoclick.physics.figures import COLORS, LABELS, VLABELS

    t = r.t_s * 1e3
    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True, layout="constrained")
    ax = axes[0]
    ax.plot(t, r.force_n, lw=0.6, color="0.4", label="measured")
    ax.plot(t, r.force_true_n, lw=1.2, color="k", label="true")
    for name, val, ev in (("f1", r.spec.f1_n, r.events.t_f1_s), ("f2", r.spec.f2_n, r.events.t_f2_s)):
        ax.axhline(val, ls="--", lw=0.8, color="tab:green")
        ax.text(t[0], val, f" {name} = {val:g} N", va="bottom", fontsize=8)
        if ev is not None:
            for a in axes:
                a.axvline(ev * 1e3, color="tab:green", lw=0.8, alpha=0.6)
    if r.events.t_release_s is not None:
        for a in axes:
            a.axvline(r.events.t_release_s * 1e3, color="tab:purple", lw=0.8, alpha=0.6)
    ax.set_ylabel("normal force (N)")
    ax.legend(fontsize=8)
    ax.set_title(f"{r.spec.condition.name}: one press (seed {r.seed}); flags: "
                 f"{', '.join(r.events.flags) or 'none'}", fontsize=10)
    for j, c in enumerate(COMPONENTS):
        axes[1].plot(t, r.u_m_s[:, j], color=COLORS[c], label=LABELS[c])
        axes[1].plot(t, r.setpoints_m_s[:, j], color=COLORS[c], ls=":", lw=0.8)
        axes[2].plot(t, r.v_v[:, j], color=COLORS[c], label=VLABELS[c])
    axes[1].set_ylabel("velocity (m/s)")
    axes[2].set_ylabel("voltage (V)")
    ax3 = axes[3]
    ax3.plot(t, r.lateral_force_n * 1e3, color="tab:brown", label="lateral force (mN)")
    ax3.set_ylabel("lateral force (mN)")
    ax3b = ax3.twinx()
    ax3b.plot(t, r.friction_coefficient, color="tab:gray", label="friction coefficient")
    ax3b.set_ylabel("friction coefficient")
    ax3.set_xlabel("time (ms)")
    for a in axes[1:3]:
        a.legend(fontsize=7, ncol=4)
    for a in axes:
        a.grid(alpha=0.3)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
