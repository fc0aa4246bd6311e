"""One simulated press as a figure (``press.png``) and its events as JSON-ready data
(``events.json``), as ``psychoclick press`` writes them.

The figure has three columns: the whole press (about 1.4 s), and zooms of 14 ms around f1
and around f2, where the 2 ms transitions of the controller happen (invisible at the scale
of the press). Its rows: the normal force with the thresholds; the (d,q) velocities and
their set-points; the voltages; the tangential forces the participant model reads (the
lateral push, the released shear and their sum, the stimulus F_t of
:mod:`psychoclick.device.tactile`); the friction coefficient. Sampled signals are drawn as
steps (the DSP holds each value for a sample period), and every legend sits outside the
axes, to the right of the f2 zoom, so that none covers a trace.
"""

from __future__ import annotations

import math
from pathlib import Path

from psychoclick.device.backend import TrialResult
from psychoclick.device.tactile import TactileModel, tactile_traces
from psychoclick.record.format import COMPONENTS

#: the zooms around f1 and f2: from 2 ms before to 12 ms after the event (ms)
ZOOM_MS = (-2.0, 12.0)
ROWS = ("force", "velocity", "voltage", "tangential", "friction")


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


def press_figure(r: TrialResult, tactile: TactileModel | None = None):
    """The figure of one press (module docstring), a matplotlib Figure with ``len(ROWS)`` x 3
    axes; ``tactile`` is the model that computed the press's features (default: the
    device's default)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from psychoclick.physics.figures import COLORS, LABELS, VLABELS

    tactile = tactile or TactileModel()
    t = r.t_s * 1e3
    _, lateral, stim = tactile_traces(r.u_m_s, r.force_true_n, r.spec.drive_frequency_hz,
                                      tactile, parallel=False)
    released = stim - lateral  # c_s F_N (1 - mu / mu0), module docstring of device.tactile
    fig, axes = plt.subplots(len(ROWS), 3, figsize=(13, 11), sharex="col",
                             gridspec_kw={"width_ratios": (2.2, 1, 1)}, layout="constrained")
    steps = {"drawstyle": "steps-post"}
    for col in range(3):
        ax = axes[0, col]
        ax.plot(t, r.force_n, lw=0.6, color="0.5", label="measured", **steps)
        ax.plot(t, r.force_true_n, lw=1.2, color="k", label="true", **steps)
        for name, val in (("f1", r.spec.f1_n), ("f2", r.spec.f2_n),
                          ("release", r.spec.release_n)):
            ax.axhline(val, ls="--", lw=0.8, color="tab:green" if name != "release"
                       else "tab:purple", label=f"{name} = {val:g} N")
        for j, c in enumerate(COMPONENTS):
            axes[1, col].plot(t, r.u_m_s[:, j], color=COLORS[c], label=LABELS[c], **steps)
            axes[1, col].plot(t, r.setpoints_m_s[:, j], color=COLORS[c], ls=":", lw=1.0,
                              label=f"{LABELS[c]} set-point", **steps)
            axes[2, col].plot(t, r.v_v[:, j], color=COLORS[c], label=VLABELS[c], **steps)
        ax = axes[3, col]
        ax.plot(t, lateral * 1e3, color="tab:brown", label="lateral push $F_{lat}$", **steps)
        ax.plot(t, released * 1e3, color="tab:olive", label="released shear $F_{rel}$",
                **steps)
        ax.plot(t, stim * 1e3, color="k", lw=1.0, label="stimulus $F_t = F_{lat} + F_{rel}$",
                **steps)
        axes[4, col].plot(t, r.friction_coefficient, color="tab:gray",
                          label="friction coefficient", **steps)
    events = (("f1", r.events.t_f1_s, "tab:green"), ("f2", r.events.t_f2_s, "tab:green"),
              ("release", r.events.t_release_s, "tab:purple"))
    for col, (name, ev) in enumerate((("f1", r.events.t_f1_s), ("f2", r.events.t_f2_s)), 1):
        for a in axes[:, col]:
            if ev is None:
                a.text(0.5, 0.5, f"{name} not reached", transform=a.transAxes, ha="center")
            else:
                a.set_xlim(ev * 1e3 + ZOOM_MS[0], ev * 1e3 + ZOOM_MS[1])
        axes[0, col].set_title(f"around {name}" if ev is None
                               else f"around {name} ({ev * 1e3:.1f} ms)", fontsize=10)
    for a in axes.flat:
        for _, ev, color in events:
            if ev is not None:
                a.axvline(ev * 1e3, color=color, lw=0.8, alpha=0.6)
        a.grid(alpha=0.3)
    for row, label in enumerate(("normal force (N)", "velocity (m/s)", "voltage (V)",
                                 "tangential force (mN)", "friction coefficient")):
        axes[row, 0].set_ylabel(label)
        for col in (1, 2):
            _fit_y(axes[row, col], t.size)
        axes[row, 2].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                            borderaxespad=0)
    for col in range(3):
        axes[-1, col].set_xlabel("time (ms)")
    f = r.features
    axes[0, 0].set_title(
        f"{r.spec.condition.name}: one press (seed {r.seed}); flags: "
        f"{', '.join(r.events.flags) or 'none'}; change at f1 {f.onset_step_n * 1e3:.1f} mN, "
        f"at f2 {f.lateral_step_n * 1e3:.1f} mN", fontsize=10)
    return fig


def _fit_y(ax, n: int) -> None:
    """Scale a zoom's y axis to the traces (lines of n samples) within its x range."""
    import numpy as np

    lo, hi = ax.get_xlim()
    ys = [np.asarray(line.get_ydata(), float)[(x >= lo) & (x <= hi)]
          for line in ax.get_lines() if len(x := np.asarray(line.get_xdata(), float)) == n]
    ys = [y for y in ys if y.size]
    if not ys:
        return
    y0, y1 = min(y.min() for y in ys), max(y.max() for y in ys)
    pad = 0.08 * (y1 - y0) or 0.05 * max(abs(y0), 1e-3)
    ax.set_ylim(y0 - pad, y1 + pad)


def plot_press(r: TrialResult, path: Path, tactile: TactileModel | None = None) -> Path:
    """:func:`press_figure`, written to ``path`` (PNG)."""
    import matplotlib.pyplot as plt

    fig = press_figure(r, tactile)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
