"""Predicting an adaptive procedure with the participant model (issue 9).

``psychoclick replicate`` on an adaptive protocol simulates N replications of the study:
new participants from the population, each running the protocol's interleaved staircases
and QUESTs to their stop rule on the simulated device. It reports, per procedure, the
distribution of the threshold estimates and of the number of trials the procedure needed,
and, for comparison, each simulated participant's true threshold on the same parameter:
the level where the model's P(yes) crosses the procedure's target probability, found by
bisection on the physics (a press at the participant's typical force, its tactile step
through the participant's psychometric function).

All participants of all replications advance in lockstep, one trial each per step, so each
step is one batched call of the device's feature path; the numbers do not depend on it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import pandas as pd

from psychoclick.adaptive import Log10Levels, Quest, Staircase
from psychoclick.device.simulated import SimulatedDevice
from psychoclick.device.trial_spec import apply_level
from psychoclick.experiment.adaptive_trials import trials
from psychoclick.experiment.study import Study, answer, participants
from psychoclick.simulate.calibration import replicate_seed
from psychoclick.simulate.pool import map_chunks
from psychoclick.simulate.summary import quantiles


@dataclass(frozen=True, kw_only=True)
class AdaptivePrediction:
    table: pd.DataFrame  # one row per replication x participant x procedure
    summary: dict


def _inner(proc):
    """The Staircase or Quest itself (a ``scale: log10`` procedure wraps one)."""
    return proc.procedure if isinstance(proc, Log10Levels) else proc


def _target_p(proc) -> float:
    proc = _inner(proc)
    if isinstance(proc, Staircase):
        s = proc.settings
        # an n-down/1-up staircase converges on p^n_down = 0.5 (Levitt 1971)
        return 0.5 ** (s.n_up / s.n_down) if s.n_up == 1 else 0.5
    return proc.settings.p_threshold


def true_threshold(study: Study, person, p_target: float, device: SimulatedDevice,
                   lo: float, hi: float, iterations: int = 18, condition: str | None = None
                   ) -> float | None:
    """The adapted parameter's level where the participant's P(yes) = p_target, on a press at
    the participant's typical force (deterministic: seed 0). None if outside [lo, hi]."""
    design = study.adaptive
    base = study.conditions[condition or design.condition]

    def p_at(level: float) -> float:
        spec = apply_level(base, design.parameter, level)
        res = device.run_features([spec], [person.press], [0])[0]
        return person.p_yes(res.features)

    p_lo, p_hi = p_at(lo), p_at(hi)
    if not (p_lo <= p_target <= p_hi):
        return None
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if p_at(mid) < p_target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _bounds(proc) -> tuple[float, float]:
    """The levels the procedure presents, in the parameter's units."""
    if isinstance(proc, Log10Levels):
        lo, hi = proc.min_level(), proc.max_level()
    else:
        lo, hi = proc.settings.min_value, proc.settings.max_value
    lo = lo if lo is not None else 1e-4
    hi = hi if hi is not None else 1.0
    return max(lo, 1e-6), hi


def _run_chunk(study: Study, seed: int, reps: list[int], n_participants: int | None) -> list[dict]:
    device = study.simulated_device()  # the protocol's plate and finger
    device.reset(seed=seed)
    design = study.adaptive
    rows: list[dict] = []
    runs = []
    for r in reps:
        st = replace(study, seed=replicate_seed(seed, r))
        if n_participants is not None:
            st = replace(st, participant_ids=tuple(f"P{i:02d}" for i in range(1, n_participants + 1)))
        for person in participants(st):
            gen = trials(design, st, person, [])
            runs.append({"r": r, "study": st, "person": person, "gen": gen, "trial": next(gen)[0],
                         "final": None})
    active = list(runs)
    while active:
        res = device.run_features([a["trial"].draw.spec for a in active],
                                  [a["trial"].draw.press for a in active],
                                  [a["trial"].draw.device_seed for a in active])
        still = []
        for a, result in zip(active, res, strict=True):
            yes, _ = answer(a["person"], a["trial"].draw, result)
            try:
                a["trial"] = a["gen"].send(yes)[0]
                still.append(a)
            except StopIteration as stop:
                a["final"] = stop.value
        active = still
    for a in runs:
        inter = a["final"]
        for name in inter.procedures:
            proc = inter[name]
            quest = isinstance(_inner(proc), Quest)
            est = proc.estimate() if (proc.reversals or quest) else None
            p_t = _target_p(proc)
            lo, hi = _bounds(proc)
            true = true_threshold(a["study"], a["person"], p_t, device, lo, hi,
                                  condition=design.procedure_conditions[name])
            rows.append({"replicate": a["r"], "participant": a["person"].id, "procedure": name,
                         "condition": design.procedure_conditions[name],
                         "method": "quest" if quest else "staircase",
                         "target_p": p_t, "n_trials": len(proc.history),
                         "estimate": None if est is None else est.threshold,
                         "estimate_sd": None if est is None else est.sd,
                         "true_threshold": true})
    return rows


def predict(study: Study, replicates: int, seed: int, *, participants_per_replicate: int | None = None,
            workers: int = 2, progress=None, executor=None) -> AdaptivePrediction:
    """Simulate ``replicates`` replications of an adaptive study (module docstring), on
    ``executor`` (default ``local:workers``)."""
    chunks = [list(range(k, min(k + 2, replicates))) for k in range(0, replicates, 2)]
    parts = map_chunks(_run_chunk, [(study, seed, c, participants_per_replicate) for c in chunks],
                       workers=workers, executor=executor, sizes=[len(c) for c in chunks],
                       progress=progress)
    rows = [row for part in parts for row in part]
    table = pd.DataFrame(rows).sort_values(["replicate", "participant", "procedure"]).reset_index(drop=True)
    return AdaptivePrediction(table=table, summary=summarise(table))


def _q(v: pd.Series) -> dict:
    v = pd.to_numeric(v, errors="coerce").dropna()
    if v.empty:
        return {"n": 0}
    return {"n": int(v.size), "mean": float(v.mean()), "sd": float(v.std(ddof=1)) if v.size > 1 else None,
            **quantiles(v.to_numpy())}


def summarise(table: pd.DataFrame) -> dict:
    out = {}
    for name, g in table.groupby("procedure"):
        err = pd.to_numeric(g["estimate"], errors="coerce") - pd.to_numeric(g["true_threshold"], errors="coerce")
        out[name] = {"method": g["method"].iloc[0], "target_p": float(g["target_p"].iloc[0]),
                     "threshold": _q(g["estimate"]), "true_threshold": _q(g["true_threshold"]),
                     "error": _q(err), "n_trials": _q(g["n_trials"]),
                     "no_estimate": int(g["estimate"].isna().sum())}
    return out

