"""Matplotlib figures of the control experiments (paper Figs. 6, 8-11). Headless (Agg).

Every trace is a sampled signal: the DSP holds V[k] over [kT, (k+1)T] (zero-order hold) and
reads U[k] once a period, so the traces are drawn as steps (``drawstyle="steps-post"``), never
as straight lines between samples, which would show a step starting one period early.

A figure has one column per mode it drives (bending, longitudinal) and two rows, a) the
velocities with their set-points and b) the voltages, as the paper's figures. Colours tell
the (d,q) components apart, line styles the experiments overlaid in one figure (Fig. 11: with
and without a finger), and in a single experiment the q component is dashed over the solid d,
so no curve hides another. The title says which plate model (averaged (d,q) envelopes or the
carrier itself) and which controller made the figure.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from psychoclick.components import COMPONENTS  # noqa: E402
from psychoclick.errors import require  # noqa: E402

LABELS = {"bd": "$U_{Bd}$", "bq": "$U_{Bq}$", "ld": "$U_{Ld}$", "lq": "$U_{Lq}$"}
VLABELS = {"bd": "$V_{Bd}$", "bq": "$V_{Bq}$", "ld": "$V_{Ld}$", "lq": "$V_{Lq}$"}
COLORS = {"bd": "tab:blue", "bq": "tab:cyan", "ld": "tab:red", "lq": "tab:orange"}
MODE_NAMES = ("bending", "longitudinal")
FIDELITY_TEXT = {"averaged": "averaged (d,q) model (eq. 8)",
                 "carrier": "carrier-level model (eqs. 1-2)"}
#: (line style, width, z-order) of the 1st, 2nd, 3rd experiment of an overlay: later ones
#: thinner and on top, so an identical trace underneath still shows at its edges
OVERLAY_STYLES = (("-", 2.6, 3), ("--", 1.6, 4), (":", 1.6, 5))
#: a single experiment: d solid and wide, q dashed and narrow on top
SINGLE_STYLES = {"d": ("-", 2.2, 3), "q": ("--", 1.5, 4)}
DRAWSTYLE = "steps-post"


def controller_text(exp) -> str:
    """Which controller made the experiment: none, the paper's PI, or ours on top of it."""
    if not exp.result.closed_loop:
        return "open loop (no controller)"
    s = exp.settings
    extras = [name for name, on in (("decoupling", s.decoupling),
                                    ("load compensation", s.load_compensation),
                                    ("computation delay", s.computation_delay)) if on]
    base = "paper's PI (eqs. 14-15)"
    return base if not extras else f"{base} + {' + '.join(extras)}"


def describe(exp) -> str:
    """The caption line: plate model, controller and drive frequency."""
    return (f"{FIDELITY_TEXT[exp.fidelity]}; {controller_text(exp)}; "
            f"drive {exp.drive_frequency_hz / 1e3:.2f} kHz")


def _modes_used(exp) -> list[int]:
    res = exp.result
    return [m for m in (0, 1) if np.any(res.enable[0, :, m]) and
            (np.any(exp.target[:, 2 * m: 2 * m + 2]) or np.any(res.v_v[0, :, 2 * m: 2 * m + 2]))]


def main_components(exp) -> list[str]:
    """The components whose set-point the step changes (U_Bq for the reversal)."""
    k0 = int(np.searchsorted(exp.result.t_s, exp.t_step_s))
    change = exp.target[-1] - exp.target[max(k0 - 1, 0)]
    return [COMPONENTS[j] for j in range(4) if abs(change[j]) > 1e-12]


def _metrics_text(exp) -> str:
    m = exp.metrics
    text = f"settling {m.settling_time_s * 1e3:.2f} ms (5 % band, {m.slowest_component}"
    main = [c for c in main_components(exp) if c != m.slowest_component]
    if main and m.slowest_component not in main_components(exp):
        # the slowest is a component that should stay put: say how fast the driven ones are
        text += "; " + ", ".join(
            f"{c} {m.settling_time_by_component_s[c] * 1e3:.2f} ms" for c in main)
    return f"{text}), overshoot {m.overshoot_pct:.1f} %, V steady {m.steady_voltage_v:.1f} V"


def draw_experiments(exps: Sequence, *, title: str, labels: Sequence[str] | None = None,
                     xlim_ms: tuple[float, float] | None = None):
    """The figure of one experiment, or of several overlaid on the same axes (their set-points
    must be the same). labels: one per experiment, for the legend (overlays only); xlim_ms:
    the time window shown, in ms from the step (default: the whole run).
    Returns the matplotlib Figure (the caller saves and closes it)."""
    return draw_side_by_side([(None, exps, labels)], title=title, xlim_ms=xlim_ms)


def draw_side_by_side(panels: Sequence[tuple[str | None, Sequence, Sequence[str] | None]], *,
                      title: str, xlim_ms: tuple[float, float] | None = None):
    """Groups of experiments side by side, each a :func:`draw_experiments` figure of its own:
    ``panels`` holds (heading, experiments, overlay labels) per group, e.g. the same run under
    the paper's PI and under psychoclick's controller (Figs. 9 and 11). The y axes of a row
    are shared across groups, so the groups compare at a glance; each column says its group."""
    groups = []
    for heading, exps, labels in panels:
        exps = list(exps)
        overlay = len(exps) > 1
        require(not overlay or (labels is not None and len(labels) == len(exps)),
                f"an overlay of {len(exps)} experiments needs as many labels (got {labels!r})")
        require(len(exps) <= len(OVERLAY_STYLES),
                f"an overlay holds at most {len(OVERLAY_STYLES)} experiments (got {len(exps)})")
        require(all(np.array_equal(e.target, exps[0].target) for e in exps),
                f"overlaid experiments must share their set-points (got {[e.name for e in exps]})")
        captions = {describe(e) for e in exps}
        if len(captions) > 1:
            # different controllers in one panel: each legend entry says which
            labels = [f"{lab} [{controller_text(e)}]" for lab, e in zip(labels, exps, strict=True)]
        groups.append((heading, exps, labels, sorted({m for e in exps for m in _modes_used(e)})))
    every = [e for _, exps, _, _ in groups for e in exps]
    require(len({e.fidelity for e in every}) == 1,
            f"a figure must come from one plate model (got {sorted({e.fidelity for e in every})})")
    columns = sum(len(modes) for *_, modes in groups)
    fig, axes = plt.subplots(2, columns, figsize=(5.2 * columns + 1, 6.4), sharex=True,
                             sharey="row" if len(groups) > 1 else False, squeeze=False,
                             layout="constrained")
    col = 0
    lines = []
    for heading, exps, labels, modes in groups:
        overlay = len(exps) > 1
        first = exps[0]
        for m in modes:
            ax_u, ax_v = axes[0, col], axes[1, col]
            col += 1
            t_ms = (first.result.t_s - first.t_step_s) * 1e3
            for j in (2 * m, 2 * m + 1):
                # the set-point, wide and faint behind the traces
                ax_u.plot(t_ms, first.target[:, j], drawstyle=DRAWSTYLE,
                          color=COLORS[COMPONENTS[j]], lw=5, alpha=0.25, zorder=1,
                          label=f"set-point {LABELS[COMPONENTS[j]]}")
            for i, exp in enumerate(exps):
                t_ms = (exp.result.t_s - exp.t_step_s) * 1e3
                for j in (2 * m, 2 * m + 1):
                    c = COMPONENTS[j]
                    ls, lw, z = OVERLAY_STYLES[i] if overlay else SINGLE_STYLES[c[1]]
                    tag = f", {labels[i]}" if overlay else ""
                    ax_u.plot(t_ms, exp.result.u_m_s[0, :, j], drawstyle=DRAWSTYLE,
                              color=COLORS[c], ls=ls, lw=lw, zorder=z, label=LABELS[c] + tag)
                    ax_v.plot(t_ms, exp.result.v_v[0, :, j], drawstyle=DRAWSTYLE,
                              color=COLORS[c], ls=ls, lw=lw, zorder=z, label=VLABELS[c] + tag)
            lead = f"{heading}: " if heading else ""
            ax_u.set_title(f"{lead}a) velocity, {MODE_NAMES[m]}", fontsize=10)
            ax_v.set_title(f"{lead}b) voltage, {MODE_NAMES[m]}", fontsize=10)
            ax_u.set_ylabel("velocity (m/s)")
            ax_v.set_ylabel("voltage (V)")
            ax_v.set_xlabel("time from step (ms)")
            for ax in (ax_u, ax_v):
                ax.grid(alpha=0.3)
                ax.legend(loc="best", fontsize=7)
                ax.axvline(0, color="k", lw=0.5, zorder=0)
                if xlim_ms is not None:
                    ax.set_xlim(*xlim_ms)
        lead = f"{heading}: " if heading else ""
        if overlay:
            lines += [f"{lead}{lab}: {_metrics_text(e)}"
                      for lab, e in zip(labels, exps, strict=True)]
        else:
            lines.append(f"{lead}{_metrics_text(first)}")
    captions = {describe(e) for e in every}
    if len(captions) == 1:
        caption = captions.pop()
    else:
        first = every[0]
        caption = f"{FIDELITY_TEXT[first.fidelity]}; drive {first.drive_frequency_hz / 1e3:.2f} kHz"
        if len(groups) > 1:
            # what each heading means, unless it says so itself ("paper's PI")
            caption += "".join(
                f"; {heading}: {text}" for heading, exps, _, _ in groups
                if not (text := controller_text(exps[0])).startswith(str(heading)))
    fig.suptitle(f"{title}\n{caption}\n" + "\n".join(lines), fontsize=9)
    return fig


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def draw_dq_vectors(exp):
    """Fig. 10: steady-state velocity and voltage vectors of both modes in the (d,q) plane."""
    res = exp.result
    tail = slice(int(0.9 * res.u_m_s.shape[1]), None)
    u = res.u_m_s[0, tail].mean(0)
    v = res.v_v[0, tail].mean(0)
    fig, axes = plt.subplots(1, 2, figsize=(8, 4.4), layout="constrained")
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
    fig.suptitle(f"Fig. 10: (d,q) vectors at {exp.drive_frequency_hz / 1e3:.2f} kHz, steady "
                 f"state\n{describe(exp)}", fontsize=9)
    return fig


def plot_dq_vectors(exp, path: Path) -> Path:
    return _save(draw_dq_vectors(exp), path)


#: what each controller of ``psychoclick control`` is called in a figure
CONTROLLER_HEADINGS = {"paper": "paper's PI", "psychoclick": "psychoclick's controller"}
#: the reversal figures show the click, not the start-up 40 ms before it
REVERSAL_XLIM_MS = (-5.0, 20.0)


def _controller_of(name: str, prefix: str) -> str | None:
    rest = name.removeprefix(prefix)
    for controller in CONTROLLER_HEADINGS:
        if rest == controller or rest.startswith(f"{controller}_"):
            return controller
    return None


def figure_plan(exps: Sequence) -> list[tuple[str, list, str, tuple | None]]:
    """(file stem, panels, title, x window in ms or None) of every step-response figure,
    ``panels`` a list of (heading, experiments, overlay labels or None). One figure per
    experiment, but Fig. 9 (``off_resonance``) with the paper's PI and psychoclick's
    controller side by side, and Fig. 11 (``reversal``) likewise, each panel overlaying the
    run without and with a finger (as the paper's figure)."""
    plan: list[tuple[str, list, str, tuple | None]] = []
    fig9 = [(CONTROLLER_HEADINGS[c], [e], None) for e in exps
            if (c := _controller_of(e.name, "off_resonance_")) is not None]
    fig11 = []
    for controller, heading in CONTROLLER_HEADINGS.items():
        pair = [e for e in exps if e.name in (f"reversal_{controller}_no_finger",
                                              f"reversal_{controller}_finger")]
        if len(pair) == 2:
            force = float(pair[1].result.force_n[0].max())
            fig11.append((heading, pair, ["no finger", f"finger {force:g} N"]))
    in_groups = {e.name for group in (fig9, fig11) if len(group) > 1
                 for _, members, _ in group for e in members}
    for e in exps:
        xlim = REVERSAL_XLIM_MS if e.name.startswith("reversal") else None
        if e.name not in in_groups:
            plan.append((e.name, [(None, [e], None)], e.title, xlim))
        elif e is fig9[0][1][0]:
            plan.append(("off_resonance", fig9,
                         f"Fig. 9: both modes at {e.drive_frequency_hz / 1e3:.2f} kHz, "
                         f"the paper's PI and psychoclick's controller", None))
        elif e is fig11[0][1][0]:
            plan.append(("reversal", fig11,
                         "Fig. 11: ellipse reversal ($U_{Bq}$ -> $-U_{Bq}$), without and with a "
                         "finger, the paper's PI and psychoclick's controller", xlim))
    return plan


def plot_plan(entry, path: Path) -> Path:
    """Draw one :func:`figure_plan` entry to ``path``."""
    _, panels, title, xlim = entry
    return _save(draw_side_by_side(panels, title=title, xlim_ms=xlim), path)
