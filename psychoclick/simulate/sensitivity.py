"""How the predicted Table 1 moves with each estimate of the model (docs/model.md).

Each value the paper does not give and the calibration does not fit (the tactile model's
constants, the finger, the press, the sensor noise, the voltage limit, the participant's
integration time, the width spread, the Beta concentrations, the release threshold) is
scaled by each factor (default x0.5 and x1.5), everything else held, the calibrated
population included (not refitted: the question is how much the prediction leans on each
estimate). The predicted Table 1 is the mean over R replications of each condition's
median and mean success rate across participants, as in :mod:`psychoclick.simulate.calibration`.

Common random numbers: every variant simulates the same replications (seeds
``replicate_seed(seed, r)``), so the same participants make the same presses with the same
sensor noise and the same answer uniforms; a difference between variants is the estimate's
effect, not sampling noise. A variant that changes only the answers (width spread, Beta
concentrations) reuses the baseline bank; one that changes the physics simulates its own.

A scaled value outside its valid range is clipped to it (e.g. the friction reduction R,
0.8 x 1.5 = 1.2, becomes 1.0), and the report gives the value used.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from psychoclick.experiment.study import Study
from psychoclick.simulate.calibration import Bank, build_bank, replicate_stats, success_rates

#: the statistics of the predicted Table 1 the report follows
PREDICTED = ("median", "mean")
DEFAULT_FACTORS = (0.5, 1.5)


@dataclass(frozen=True, kw_only=True)
class Estimate:
    """One estimated value: where it lives (``part`` and ``field``), how docs/model.md
    names it, and the closed range it must stay in."""

    name: str
    part: str  # "tactile", "finger", "press", "population", "controller", "stimulus"
    field: str
    lo: float = 0.0
    hi: float = math.inf
    #: True: only the answers change, the baseline bank's physics is reused
    answers_only: bool = False


ESTIMATES: tuple[Estimate, ...] = (
    Estimate(name="lateral gain k", part="tactile", field="lateral_gain"),
    Estimate(name="stored shear c_s", part="tactile", field="shear_coefficient"),
    Estimate(name="friction reduction R", part="tactile", field="friction_reduction", hi=1.0),
    Estimate(name="friction amplitude A_c", part="tactile", field="friction_amplitude_m"),
    Estimate(name="push amplitude A_s", part="tactile", field="lateral_amplitude_m"),
    Estimate(name="dry friction mu0", part="tactile", field="mu0"),
    Estimate(name="finger damping b1 (B)", part="finger", field="bending_damping_n_s_m_at_1n"),
    Estimate(name="finger damping exponent a", part="finger", field="force_exponent"),
    Estimate(name="press rate", part="press", field="press_rate_median_n_s"),
    Estimate(name="peak force", part="press", field="peak_force_median_n"),
    Estimate(name="sensor noise", part="press", field="sensor_noise_n"),
    Estimate(name="voltage limit", part="controller", field="voltage_limit_v"),
    Estimate(name="release threshold", part="stimulus", field="release_n"),
    Estimate(name="integration time tau_c", part="population", field="integration_time_s"),
    Estimate(name="width spread (log-sd)", part="population", field="width_log_sd",
             answers_only=True),
    Estimate(name="false-alarm concentration", part="population",
             field="false_alarm_concentration", answers_only=True),
    Estimate(name="lapse concentration", part="population", field="lapse_concentration",
             answers_only=True),
)


def _value(study: Study, device, est: Estimate) -> float:
    if est.part == "tactile":
        return getattr(device.tactile, est.field)
    if est.part == "finger":
        return getattr(device.finger, est.field)
    if est.part == "press":
        return getattr(study.population.press, est.field)
    if est.part == "population":
        return getattr(study.population, est.field)
    spec = next(iter(study.conditions.values()))
    return getattr(spec.controller if est.part == "controller" else spec, est.field)


def variant(study: Study, device, est: Estimate, value: float):
    """(study, device) with the estimate at ``value``; the rest unchanged."""
    if est.part == "tactile":
        return study, replace(device, tactile=replace(device.tactile, **{est.field: value}))
    if est.part == "finger":
        finger = replace(device.finger, **{est.field: value})
        return replace(study, finger=finger), replace(device, finger=finger)
    if est.part == "press":
        press = replace(study.population.press, **{est.field: value})
        # the device's press model holds the sensor noise it adds
        return (replace(study, population=replace(study.population, press=press)),
                replace(device, press_model=press))
    if est.part == "population":
        return replace(study, population=replace(study.population, **{est.field: value})), device
    if est.part == "controller":
        conds = {k: replace(s, controller=replace(s.controller, **{est.field: value}))
                 for k, s in study.conditions.items()}
    else:
        conds = {k: replace(s, **{est.field: value}) for k, s in study.conditions.items()}
    return replace(study, conditions=conds), device


def predicted_table(bank: Bank, pop) -> dict[str, dict[str, float]]:
    """Per condition, the mean over replications of the median and mean success (%)."""
    st = replicate_stats(success_rates(bank, pop), bank.conditions)
    return {c: {s: float(np.mean(st[c][s])) for s in PREDICTED} for c in bank.conditions}


def sensitivity(study: Study, replicates: int, seed: int, *,
                factors: Sequence[float] = DEFAULT_FACTORS,
                estimates: Sequence[Estimate] = ESTIMATES, executor=None,
                progress: Callable[[int], None] | None = None) -> dict:
    """The predicted Table 1 at baseline and with each estimate scaled by each factor
    (module docstring). ``progress(n)`` is called as replications complete: the total is
    :func:`replications_needed`."""
    device = study.simulated_device()
    base_bank = build_bank(study, replicates, seed, device, executor=executor,
                           progress=progress)
    base = predicted_table(base_bank, study.population)
    rows = []
    for est in estimates:
        v0 = _value(study, device, est)
        for factor in factors:
            value = min(max(v0 * factor, est.lo), est.hi)
            st, dev = variant(study, device, est, value)
            bank = base_bank if est.answers_only else build_bank(
                st, replicates, seed, dev, executor=executor, progress=progress)
            table = predicted_table(bank, st.population)
            rows.append({"estimate": est.name, "part": est.part, "field": est.field,
                         "baseline_value": v0, "factor": factor, "value": value,
                         "table": table,
                         "delta": {c: {s: table[c][s] - base[c][s] for s in PREDICTED}
                                   for c in table}})
    return {"replicates": replicates, "seed": seed, "factors": list(factors),
            "baseline": base, "variants": rows}


def replications_needed(replicates: int, factors: Sequence[float] = DEFAULT_FACTORS,
                        estimates: Sequence[Estimate] = ESTIMATES) -> int:
    """The replications :func:`sensitivity` simulates (for a progress bar's total)."""
    return replicates * (1 + len(factors) * sum(not e.answers_only for e in estimates))


def largest_effects(report: dict, n: int = 5, statistic: str = "mean") -> list[tuple]:
    """The n (estimate, factor, condition, change in points) of largest |change|."""
    out = [(row["estimate"], row["factor"], c, d[statistic])
           for row in report["variants"] for c, d in row["delta"].items()]
    return sorted(out, key=lambda x: -abs(x[3]))[:n]


def plot_sensitivity(report: dict, path, *, statistic: str = "mean"):
    """A tornado chart per condition: the change of the predicted ``statistic`` (success %,
    points) at each factor, estimates sorted by their largest effect."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = report["variants"]
    conditions = list(report["baseline"])
    names = list(dict.fromkeys(r["estimate"] for r in rows))
    size = {n: max(abs(r["delta"][c][statistic]) for r in rows if r["estimate"] == n
                   for c in conditions) for n in names}
    names.sort(key=lambda n: size[n])
    factors = report["factors"]
    colors = {f: c for f, c in zip(factors, ("tab:blue", "tab:red", "tab:green", "tab:purple"),
                                   strict=False)}
    fig, axes = plt.subplots(1, len(conditions), figsize=(4 * len(conditions) + 2, 0.35 * len(names) + 2),
                             sharey=True, layout="constrained")
    axes = np.atleast_1d(axes)
    y = np.arange(len(names))
    h = 0.8 / len(factors)
    for ax, c in zip(axes, conditions, strict=True):
        for i, f in enumerate(factors):
            d = [next(r["delta"][c][statistic] for r in rows
                      if r["estimate"] == n and r["factor"] == f) for n in names]
            ax.barh(y + (i - (len(factors) - 1) / 2) * h, d, height=h, color=colors[f],
                    label=f"x{f:g}")
        ax.axvline(0, color="k", lw=0.8)
        # at least +-2 points, so that a panel of small effects does not look like large ones
        lo, hi = ax.get_xlim()
        ax.set_xlim(min(lo, -2.0), max(hi, 2.0))
        ax.set_title(f"{c}: {statistic} success {report['baseline'][c][statistic]:.1f} %",
                     fontsize=10)
        ax.set_xlabel(f"change of the predicted {statistic} (points)")
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(y, names)
    axes[-1].legend(title="estimate scaled", loc="upper left", bbox_to_anchor=(1.02, 1.0),
                    fontsize=8)
    fig.suptitle(f"Predicted Table 1 vs the model's estimates ({report['replicates']} "
                 f"replications, seed {report['seed']}, common random numbers; population "
                 f"held at its calibration)", fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
