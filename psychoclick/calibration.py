"""Calibrating the participant population on a target table (the paper's Table 1).

The simulated study is the real one: presses through the device's feature path, answers
from the participant model (:func:`psychoclick.study.simulate_study` gives the same rows).
What the fit may change are the population's psychometric parameters; the physics (the
tactile features of each press) does not depend on them. So a *bank* of R replications is
simulated once (features, the standard normals that make each participant, the uniforms
that make each answer) and every candidate population is evaluated on the same bank
(common random numbers): the simulated moments are then smooth in the parameters and the
fit is a deterministic Nelder-Mead on them (method of simulated moments).

Loss: for each target statistic (median, std and mean of the participants' success rates
per condition, as in Table 1), (mean over replications - target) / max(sd over
replications, 2 points), squared and summed. It puts the target at the centre of the
simulated distribution, which is what the acceptance (target within [q05, q95]) asks.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import yaml
from scipy.optimize import minimize
from scipy.special import betaincinv, ndtr

from .conditions import PAPER_CONDITIONS, TrialSpec
from .design import DesignSettings
from .device import SimulatedDevice
from .errors import ParameterError
from .participant import Population, paper_population
from .study import Study, participants, trial_draws

#: The paper's Table 1 (success %, 10 participants x 10 presentations) and the text's 95 %.
PAPER_TABLE = {
    "C2": {"median": 30.0, "std": 19.11},
    "C1": {"median": 100.0, "std": 8.49, "mean": 95.0},
    "C0": {"median": 100.0, "std": 6.32},
}
STATS = ("median", "std", "mean")


def paper_study(seed: int = 0, population: Population | None = None, *,
                practice: bool = False) -> Study:
    """The paper's study: 10 participants x 10 x (C0, C1, C2), randomised in blocks.
    Replications leave out the practice trials: they are not analysed."""
    return Study(
        name="paper",
        conditions={k: TrialSpec(condition=v) for k, v in PAPER_CONDITIONS.items()},
        design=DesignSettings(conditions=("C0", "C1", "C2"), repetitions=10, order="random",
                              practice=("C1", "C2", "C0") if practice else ()),
        participant_ids=tuple(f"P{i:02d}" for i in range(1, 11)),
        population=population or paper_population(),
        seed=seed,
    )


def replicate_seed(seed: int, r: int) -> int:
    """The seed of replication r: independent streams for every (seed, r)."""
    return int(np.random.SeedSequence([seed, r]).generate_state(2, np.uint64)[0] >> np.uint64(1))


@dataclass(frozen=True, kw_only=True)
class Bank:
    """R replications x P participants x K trials of physics and randomness."""

    conditions: tuple[str, ...]
    z: np.ndarray  # (R, P, 4) the normals that make each participant
    stim_n: np.ndarray  # (R, P, K) effective stimulus size
    u: np.ndarray  # (R, P, K) answer uniforms
    cond: np.ndarray  # (R, P, K) condition index
    catch: np.ndarray  # (n_conditions,) bool
    analysed: np.ndarray  # (R, P, K) bool (not practice)


def build_bank(study: Study, replicates: int, seed: int, device: SimulatedDevice | None = None,
               *, progress=None, start: int = 0) -> Bank:
    """Simulate the physics of ``replicates`` replications (r = start, start + 1, ...)."""
    device = device or SimulatedDevice()
    device.reset(seed=seed)
    names = tuple(study.conditions)
    zs, stims, us, conds, analysed = [], [], [], [], []
    for r in range(start, start + replicates):
        st = replace(study, seed=replicate_seed(seed, r))
        people = participants(st)
        z = np.array([np.random.default_rng(np.random.SeedSequence(st.seed, spawn_key=(0, i)))
                      .standard_normal(4) for i in range(len(people))])
        draws = [trial_draws(st, p) for p in people]
        flat = [d for ds in draws for d in ds]
        res = device.run_features([d.spec for d in flat], [d.press for d in flat],
                                  [d.device_seed for d in flat])
        k = len(draws[0])
        tau = study.population.integration_time_s
        s = np.array([r_.features.lateral_step_n / (1 + r_.features.lateral_step_duration_s / tau)
                      for r_ in res]).reshape(len(people), k)
        zs.append(z)
        stims.append(s)
        us.append(np.array([d.answer_u for d in flat]).reshape(len(people), k))
        conds.append(np.array([names.index(d.planned.condition) for d in flat]).reshape(len(people), k))
        analysed.append(np.array([not d.planned.is_practice for d in flat]).reshape(len(people), k))
        if progress:
            progress()
    return Bank(conditions=names, z=np.array(zs), stim_n=np.array(stims), u=np.array(us),
                cond=np.array(conds),
                catch=np.array([study.conditions[c].condition.catch for c in names]),
                analysed=np.array(analysed))


def success_rates(bank: Bank, pop: Population) -> np.ndarray:
    """(R, P, n_conditions) success rates in %, for population ``pop`` on the bank.

    The same arithmetic as :meth:`Participant.p_yes` and the answer ``u < p``."""
    z = bank.z
    thr = pop.threshold_median_n * np.exp(pop.threshold_log_sd * z[..., 0])
    wid = pop.width_median * np.exp(pop.width_log_sd * z[..., 1])
    fa = betaincinv(pop.false_alarm_mean * pop.false_alarm_concentration,
                    (1 - pop.false_alarm_mean) * pop.false_alarm_concentration, ndtr(z[..., 2]))
    la = betaincinv(pop.lapse_mean * pop.lapse_concentration,
                    (1 - pop.lapse_mean) * pop.lapse_concentration, ndtr(z[..., 3]))
    s = bank.stim_n
    with np.errstate(divide="ignore"):
        zz = (np.log(np.where(s > 0, s, 1.0)) - np.log(thr)[..., None]) / wid[..., None]
    p = fa[..., None] + (1 - fa - la)[..., None] * np.where(s > 0, ndtr(zz), 0.0)
    yes = bank.u < p
    correct = np.where(bank.catch[bank.cond], ~yes, yes)
    out = np.empty(z.shape[:2] + (len(bank.conditions),))
    for c in range(len(bank.conditions)):
        m = (bank.cond == c) & bank.analysed
        out[..., c] = 100.0 * (correct & m).sum(-1) / np.maximum(m.sum(-1), 1)
    return out


def replicate_stats(rates: np.ndarray, conditions: tuple[str, ...]) -> dict[str, dict[str, np.ndarray]]:
    """Per condition, the (R,) arrays of median, std (ddof=1) and mean across participants."""
    return {c: {"median": np.median(rates[..., j], axis=1),
                "std": np.std(rates[..., j], axis=1, ddof=1),
                "mean": np.mean(rates[..., j], axis=1)} for j, c in enumerate(conditions)}


def percentile_of(values: np.ndarray, target: float) -> float:
    """Mid-rank percentile of ``target`` among ``values`` (ties count half)."""
    below = np.mean(values < target)
    equal = np.mean(values == target)
    return float(100 * (below + 0.5 * equal))


def quantile_summary(stats: dict, table: Mapping) -> dict:
    out = {}
    for c, targets in table.items():
        out[c] = {}
        for s in STATS:
            v = stats[c][s]
            entry = {"q05": float(np.quantile(v, 0.05)), "q50": float(np.quantile(v, 0.5)),
                     "q95": float(np.quantile(v, 0.95))}
            if s in targets:
                entry = {"target": float(targets[s]), **entry,
                         "percentile": percentile_of(v, targets[s])}
            else:
                entry = {"target": None, **entry, "percentile": None}
            out[c][s] = entry
    return out


_FIT = ("threshold_median_n", "threshold_log_sd", "width_median", "false_alarm_mean", "lapse_mean")


def _to_x(pop: Population) -> np.ndarray:
    logit = lambda p: np.log(p / (1 - p))  # noqa: E731
    return np.array([np.log(pop.threshold_median_n), np.log(pop.threshold_log_sd),
                     np.log(pop.width_median), logit(pop.false_alarm_mean), logit(pop.lapse_mean)])


def _from_x(x: np.ndarray, base: Population) -> Population:
    sig = lambda v: 1 / (1 + np.exp(-v))  # noqa: E731
    return replace(base, threshold_median_n=float(np.exp(x[0])), threshold_log_sd=float(np.exp(x[1])),
                   width_median=float(np.exp(x[2])), false_alarm_mean=float(min(sig(x[3]), 0.49)),
                   lapse_mean=float(min(sig(x[4]), 0.49)))


def loss(bank: Bank, pop: Population, table: Mapping) -> float:
    st = replicate_stats(success_rates(bank, pop), bank.conditions)
    total = 0.0
    for c, targets in table.items():
        for s, target in targets.items():
            v = st[c][s]
            total += ((v.mean() - target) / max(v.std(), 2.0)) ** 2
    return float(total)


def fit(bank: Bank, start: Population, table: Mapping, *, maxiter: int = 400) -> tuple[Population, float]:
    res = minimize(lambda x: loss(bank, _from_x(x, start), table), _to_x(start),
                   method="Nelder-Mead", options={"maxiter": maxiter, "xatol": 1e-3, "fatol": 1e-3})
    return _from_x(res.x, start), float(res.fun)


def load_target(path: str | Path) -> dict:
    """A target table: ``{C2: {median: 30, std: 19.11}, C1: {...}, ...}`` (YAML)."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ParameterError(f"{path}: cannot read the target table ({exc})") from exc
    if not isinstance(data, dict) or not data:
        raise ParameterError(f"{path}: a target table maps conditions to {{median, std, mean}}")
    for c, v in data.items():
        if not isinstance(v, dict) or not set(v) <= set(STATS) or not v:
            raise ParameterError(f"{path}: condition {c!r} must map some of {STATS} to numbers (got {v!r})")
    return {str(c): {k: float(x) for k, x in v.items()} for c, v in data.items()}


def write_json(path: Path, obj) -> None:
    path.write_text(json.dumps(obj, indent=2) + "\n")
