"""``psychoclick press``: simulate one press and write its trace, events and figure."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from psychoclick.device.press import PressModel
from psychoclick.device.simulated import SimulatedDevice, TrialResult
from psychoclick.device.trial_spec import PAPER_CONDITIONS, TrialSpec

TRACE_COLUMNS = ["t_s", "force_n", "state", "u_bd_m_s", "u_bq_m_s", "u_ld_m_s", "u_lq_m_s",
                 "v_bd_v", "v_bq_v", "v_ld_v", "v_lq_v", "friction_coefficient", "lateral_force_n"]


def _json_safe(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def events_dict(r: TrialResult) -> dict:
    return {"t_f1_s": r.events.t_f1_s, "t_f2_s": r.events.t_f2_s,
            "t_release_s": r.events.t_release_s, "flags": list(r.events.flags),
            "peak_force_n": r.peak_force_n, "seed": r.seed,
            "features": {k: _json_safe(v) for k, v in r.features.to_dict().items()}}


def plot_press(r: TrialResult, path: Path) -> Path:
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
    for j, c in enumerate(("bd", "bq", "ld", "lq")):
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


def _cmd_press(args: argparse.Namespace) -> int:
    import numpy as np

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    kw = {"condition": PAPER_CONDITIONS[args.condition], "f1_n": args.f1_n,
          "u_b_m_s": args.u_m_s, "u_l_m_s": args.u_m_s}
    if args.f2_n is not None:
        kw["f2_n"] = args.f2_n
    spec = TrialSpec(**kw)
    rng = np.random.default_rng(np.random.SeedSequence(args.seed))
    model = PressModel()
    typical = model.participant_typical(rng)
    press = model.press(typical, rng)
    if args.peak_force_n is not None:
        from dataclasses import replace

        press = replace(press, peak_force_n=args.peak_force_n)
    with SimulatedDevice() as dev:
        dev.reset(seed=args.seed)
        r = dev.run_trial(spec, press, seed=args.seed)
    df = r.to_pandas()[TRACE_COLUMNS]
    df.to_csv(out / "trace.csv", index=False)
    (out / "events.json").write_text(json.dumps(events_dict(r), indent=2) + "\n")
    plot_press(r, out / "press.png")
    ev = r.events
    fmt = lambda x: "-" if x is None else f"{x * 1e3:.1f} ms"  # noqa: E731
    print(f"{args.condition}: f1 at {fmt(ev.t_f1_s)}, f2 at {fmt(ev.t_f2_s)}, release at "
          f"{fmt(ev.t_release_s)}; tangential step at f2 {r.features.lateral_step_n * 1e3:.1f} mN"
          f"{'; flags: ' + ', '.join(ev.flags) if ev.flags else ''}")
    print(f"wrote {out / 'trace.csv'}, {out / 'events.json'}, {out / 'press.png'}")
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("press", help="simulate one press on the device")
    p.add_argument("--condition", choices=sorted(PAPER_CONDITIONS), default="C1")
    p.add_argument("--f1-n", type=float, default=0.4)
    p.add_argument("--f2-n", type=float, default=None, help="default f1 + 0.3 N")
    p.add_argument("--u-m-s", type=float, default=0.3, help="U_B = U_L set-point, m/s")
    p.add_argument("--peak-force-n", type=float, default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True)
    p.set_defaults(func=_cmd_press)
