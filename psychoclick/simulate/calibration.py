"""Calibrating the participant population on a target table (the paper's Table 1).

The simulated study is the real one: presses through the device's feature path, answers
from the participant model (:func:`psychoclick.simulate.study_table.simulate_study` gives the same rows),
computed on arrays for whole replications (:func:`psychoclick.experiment.study.draw_arrays`,
:meth:`psychoclick.device.simulated.SimulatedDevice.feature_arrays`) and on several processes.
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
import math
import reprlib
from collections.abc import Collection, Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import yaml
from scipy.optimize import minimize

from psychoclick.device.simulated import SimulatedDevice
from psychoclick.device.trial_spec import PAPER_CONDITIONS, TrialSpec
from psychoclick.errors import ParameterError, require
from psychoclick.experiment.design import DesignSettings
from psychoclick.experiment.study import Study, draw_arrays, participant_normals, participants
from psychoclick.participant.model import EVENTS, event_stimuli_n, p_yes_events
from psychoclick.participant.population import Population, paper_population
from psychoclick.simulate.pool import map_chunks, resolve
from psychoclick.simulate.summary import percentile_of, quantiles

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
    stim_n: np.ndarray  # (R, P, K, E) effective size of each event (participant.model.EVENTS)
    u: np.ndarray  # (R, P, K) answer uniforms
    cond: np.ndarray  # (R, P, K) condition index
    catch: np.ndarray  # (n_conditions,) bool
    analysed: np.ndarray  # (R, P, K) bool (not practice)


def build_bank(study: Study, replicates: int, seed: int, device: SimulatedDevice | None = None,
               *, progress=None, start: int = 0, workers: int = 1,
               chunk_size: int | None = None, executor=None) -> Bank:
    """Simulate the physics of ``replicates`` replications (r = start, start + 1, ...).

    Replication r is the study with seed :func:`replicate_seed` (seed, r), whatever else runs,
    so the bank does not depend on ``workers``, ``executor`` or ``chunk_size``: chunks of
    replications are built on ``executor`` (a spec or an open executor of
    :mod:`psychoclick.simulate.executors`; default ``local:workers``, in-process for one
    worker) and joined in order. ``progress(n)`` is called as replications complete."""
    require(replicates >= 0, f"'replicates' must be >= 0 (got replicates={replicates})")
    require(workers >= 1, f"'workers' must be >= 1 (got workers={workers})")
    executor = resolve(executor, workers)
    if executor.inline or replicates <= 1:
        return _build_chunk(study, start, replicates, seed, device, progress)
    if chunk_size is None:
        chunk_size = min(max(math.ceil(replicates / (4 * executor.parallelism)), 1), 25)
    chunks = [(r, min(chunk_size, start + replicates - r))
              for r in range(start, start + replicates, chunk_size)]
    banks = map_chunks(_build_chunk, [(study, r, n, seed, device) for r, n in chunks],
                       executor=executor, sizes=[n for _, n in chunks], progress=progress)
    return concat_banks(banks)


def _build_chunk(study: Study, start: int, count: int, seed: int,
                 device: SimulatedDevice | None = None, progress=None) -> Bank:
    device = device or study.simulated_device()  # the protocol's plate and finger
    device.reset(seed=seed)
    names = tuple(study.conditions)
    specs = [study.conditions[c] for c in names]
    tau = study.population.integration_time_s
    zs, stims, us, conds, analysed = [], [], [], [], []
    for r in range(start, start + count):
        st = replace(study, seed=replicate_seed(seed, r))
        people = participants(st)
        d = draw_arrays(st, people)
        fa = device.feature_arrays(specs, d.condition, d.presses, d.device_seed)
        shape = (len(people), len(d) // max(len(people), 1))
        # Participant.events, element-wise
        s = event_stimuli_n(fa.column, tau)
        zs.append(participant_normals(st))
        stims.append(s.reshape(shape + (s.shape[-1],)))
        us.append(d.answer_u.reshape(shape))
        conds.append(d.condition.reshape(shape))
        analysed.append(~d.is_practice.reshape(shape))
        if progress:
            progress(1)
    n_p = len(study.participant_ids)

    def stack(parts, dtype, events=()):
        return (np.array(parts, dtype=dtype) if parts
                else np.zeros((0, n_p, 0, *events), dtype=dtype))

    return Bank(conditions=names, z=np.array(zs).reshape(count, n_p, 4),
                stim_n=stack(stims, np.float64, (len(EVENTS),)), u=stack(us, np.float64),
                cond=stack(conds, np.int64), analysed=stack(analysed, bool),
                catch=np.array([study.conditions[c].condition.catch for c in names]))


def concat_banks(banks: list[Bank]) -> Bank:
    """Replications of several banks of the same study, in order."""
    first = banks[0]
    return Bank(conditions=first.conditions, catch=first.catch,
                **{k: np.concatenate([getattr(b, k) for b in banks])
                   for k in ("z", "stim_n", "u", "cond", "analysed")})


def answers(bank: Bank, pop: Population) -> tuple[np.ndarray, np.ndarray]:
    """(P(yes), yes) per trial, (R, P, K), for population ``pop`` on the bank: the
    psychometric function of every session (:func:`p_yes_events`) and the answer ``u < p``."""
    thr, wid, fa, la = pop.parameters_from_normals(bank.z)
    p = p_yes_events(bank.stim_n, thr[..., None], wid[..., None], fa[..., None], la[..., None])
    return p, bank.u < p


def success_rates(bank: Bank, pop: Population) -> np.ndarray:
    """(R, P, n_conditions) success rates in %, for population ``pop`` on the bank: "yes"
    on the stimulus conditions, "no" on the catch ones, over the analysed trials."""
    _, yes = answers(bank, pop)
    correct = np.where(bank.catch[bank.cond], ~yes, yes)
    out = np.empty(bank.z.shape[:2] + (len(bank.conditions),))
    for c in range(len(bank.conditions)):
        m = (bank.cond == c) & bank.analysed
        out[..., c] = 100.0 * (correct & m).sum(-1) / np.maximum(m.sum(-1), 1)
    return out


def replicate_stats(rates: np.ndarray, conditions: tuple[str, ...]) -> dict[str, dict[str, np.ndarray]]:
    """Per condition, the (R,) arrays of median, std (ddof=1) and mean across participants."""
    return {c: {"median": np.median(rates[..., j], axis=1),
                "std": np.std(rates[..., j], axis=1, ddof=1),
                "mean": np.mean(rates[..., j], axis=1)} for j, c in enumerate(conditions)}


def quantile_summary(stats: dict, table: Mapping) -> dict:
    out = {}
    for c, targets in table.items():
        out[c] = {}
        for s in STATS:
            v = stats[c][s]
            entry = quantiles(v)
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


#: a target table is a few lines: anything larger is not one (and is not read into memory)
MAX_TARGET_BYTES = 1 << 20


def load_target(path: str | Path, conditions: Collection[str] = tuple(PAPER_TABLE)) -> dict:
    """A target table: ``{C2: {median: 30, std: 19.11}, C1: {...}, ...}`` (YAML), success
    rates in % of some of ``conditions`` (default: the paper's, which calibrate simulates).

    Raises ParameterError, one line naming the file, for a file that cannot be read, is
    not UTF-8 YAML, or does not have that shape (a condition that is not a name of
    ``conditions``, a statistic other than median/std/mean, a value that is not a number
    in [0, 100])."""
    path = Path(path)
    try:
        if not path.is_file():
            why = "not a file" if path.exists() else "no such file"
            raise ParameterError(f"{path}: cannot read the target table ({why})")
        if path.stat().st_size > MAX_TARGET_BYTES:
            raise ParameterError(f"{path}: not a target table (larger than "
                                 f"{MAX_TARGET_BYTES} bytes)")
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError(f"{path}: cannot read the target table ({exc.strerror})") from exc
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{path}: not a target table (not UTF-8 text: byte "
                             f"{exc.start})") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise ParameterError(f"{path}{where}: not valid YAML ({problem})") from exc
    shape = f"a target table maps some of {tuple(sorted(conditions))} to some of {STATS}"
    if not isinstance(data, dict) or not data:
        raise ParameterError(f"{path}: {shape} (got {type(data).__name__})")
    short = reprlib.repr  # a value quoted in a message stays short, whatever the file holds
    table = {}
    for c, v in data.items():
        # YAML keys may be numbers, null or lists: every name is checked as written
        if not isinstance(c, str) or c not in conditions:
            raise ParameterError(f"{path}: {shape} (got condition {short(c)})")
        if not isinstance(v, dict) or not v:
            raise ParameterError(f"{path}: condition {c!r} must map some of {STATS} to numbers "
                                 f"(got {short(v)})")
        table[c] = {}
        for k, x in v.items():
            if not isinstance(k, str) or k not in STATS:
                raise ParameterError(f"{path}: condition {c!r}: {short(k)} is not one of {STATS}")
            # bool is an int to Python, not a success rate; NaN fails 0 <= x, as .inf x <= 100
            if isinstance(x, bool) or not isinstance(x, int | float) or not 0 <= x <= 100:
                raise ParameterError(f"{path}: '{c}.{k}' must be a success rate in "
                                     f"[0, 100] % (got {short(x)})")
            table[c][k] = float(x)
    return table


def write_json(path: Path, obj) -> None:
    path.write_text(json.dumps(obj, indent=2) + "\n")
