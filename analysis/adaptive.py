"""Adaptive sessions: each staircase's and QUEST's track, threshold estimate and interval.

A session whose protocol has ``design.adaptive`` chooses every stimulus level with a
procedure (``procedure`` column of trials.csv, ``docs/data-format.md``). A success rate per
condition then says how well the procedure hit its target, not how detectable the condition
is, so such a session is reported per procedure instead:

- staircase (Levitt 1971, PsychoPy ``StairHandler``): the reversals are recomputed by
  replaying the recorded responses through the protocol's up/down rule, and the threshold is
  the mean of the reversal levels after the first two (the first ones mostly reflect the start
  level), in step units (geometric for 'log'/'db' steps), with a t 95 % interval
  mean +- t(0.975, n - 1) sd / sqrt(n). Successive reversals are not independent, so that
  interval is a rough guide, narrower than a between-session one;
- QUEST (Watson & Pelli 1983): the posterior on the protocol's grid is recomputed from the
  Gaussian prior and the recorded (level, response) pairs; the threshold is the posterior mean
  and its 95 % interval the 2.5 and 97.5 % posterior quantiles.

A procedure with ``scale: log10`` (psychoclick/adaptive/scaled.py; PsychoPy's
convention for QUEST) works on x = log10 of the level presented: its settings, posterior and
reversals are in log10 units, and every threshold and interval is reported back as a level
(``10**x``, in the parameter's unit), as is the across-participant summary (a geometric mean).

trials.csv does not hold reversals or posteriors, and :mod:`analysis` imports nothing of
psychoclick, so both procedures are re-implemented here from their definitions in
``psychoclick/adaptive/``; ``tests/analysis/test_adaptive.py`` checks them against
psychoclick's own classes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml
from scipy import special
from scipy import stats as scipy_stats

from analysis.errors import ReportError
from analysis.io import PROTOCOL_FILE
from analysis.labels import parameter_label
from analysis.stats import wilson_interval
from analysis.text import cut, shown

CONFIDENCE = 0.95
# Reversals left out of a staircase's estimate (psychoclick's Staircase.estimate default).
SKIPPED_REVERSALS = 2


# ------------------------------------------------------------------------------ settings


@dataclass(frozen=True, kw_only=True)
class StaircaseSpec:
    """An n-up/m-down staircase as the protocol defines it (StaircaseSettings' fields)."""

    start: float
    step_sizes: tuple[float, ...]
    step_type: str  # "lin", "log" (steps in log10 units) or "db"
    n_up: int = 1
    n_down: int = 3
    min_value: float | None = None
    max_value: float | None = None
    n_trials: int | None = None
    n_reversals: int | None = None
    apply_initial_rule: bool = True
    max_trials: int | None = None
    scale: str = "linear"  # "log10": the procedure's intensity is log10 of the level

    @property
    def min_reversals(self) -> int:
        return len(self.step_sizes) if self.n_reversals is None else self.n_reversals


@dataclass(frozen=True, kw_only=True)
class QuestSpec:
    """QUEST as the protocol defines it (QuestSettings' fields that shape the posterior)."""

    start_guess: float
    start_sd: float
    gamma: float
    p_threshold: float = 0.82
    beta: float = 3.5
    delta: float = 0.01
    grain: float = 0.01
    range: float | None = None
    n_trials: int | None = None
    stop_interval: float | None = None
    psychometric: str = "weibull"
    scale: str = "linear"  # "log10": the procedure's intensity is log10 of the level


def to_intensity(spec: StaircaseSpec | QuestSpec, levels: Any) -> np.ndarray:
    """The procedure's intensity of presented ``levels``: log10 of them on a log10 scale
    (psychoclick/adaptive/scaled.py), the levels themselves otherwise."""
    levels = np.asarray(levels, dtype=float)
    if spec.scale != "log10":
        return levels
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.log10(levels)


def to_level(spec: StaircaseSpec | QuestSpec, intensity: float) -> float:
    """The level of a procedure's ``intensity``: ``10**x`` on a log10 scale."""
    return 10.0**intensity if spec.scale == "log10" else intensity


@dataclass(frozen=True, kw_only=True)
class AdaptiveDesign:
    condition: str
    parameter: str
    catch_condition: str | None
    procedures: Mapping[str, StaircaseSpec | QuestSpec]  # in the protocol's order


def read_design(path: Path) -> AdaptiveDesign | None:
    """``design.adaptive`` of a session's protocol.yaml, or None when it has none."""
    from analysis.io import read_input
    from psychoclick.record.files import SMALL_FILE_BYTES

    if not (path.exists() or path.is_symlink()):
        return None
    try:
        text = read_input(path, max_bytes=SMALL_FILE_BYTES).decode("utf-8")
        document = yaml.safe_load(text) or {}
    except (yaml.YAMLError, UnicodeDecodeError, RecursionError) as exc:
        raise ReportError(f"{path}: not a readable YAML file ({cut(exc, 200)})") from None
    design = document.get("design") if isinstance(document, Mapping) else None
    block = design.get("adaptive") if isinstance(design, Mapping) else None
    if block is None:
        return None
    if not isinstance(block, Mapping) or not isinstance(block.get("procedures"), Mapping):
        raise ReportError(f"{path}: 'design.adaptive' must be a mapping with 'procedures'")
    procedures: dict[str, StaircaseSpec | QuestSpec] = {}
    for name, config in block["procedures"].items():
        procedures[str(name)] = _procedure_spec(config, f"design.adaptive.procedures.{name}", path)
    for key in ("condition", "parameter"):
        if not isinstance(block.get(key), str):
            raise ReportError(
                f"{path}: 'design.adaptive.{key}' must be a string (got {shown(block.get(key))})"
            )
    catch = block.get("catch_condition")
    return AdaptiveDesign(
        condition=block["condition"],
        parameter=block["parameter"],
        catch_condition=None if catch is None else str(catch),
        procedures=procedures,
    )


def _procedure_spec(config: Any, where: str, path: Path) -> StaircaseSpec | QuestSpec:
    if not isinstance(config, Mapping) or config.get("method") not in ("staircase", "quest"):
        method = config.get("method") if isinstance(config, Mapping) else config
        raise ReportError(
            f"{path}: '{where}.method' must be staircase or quest (got {shown(method)})"
        )
    cls: type = StaircaseSpec if config["method"] == "staircase" else QuestSpec
    known = set(cls.__dataclass_fields__)
    kwargs = {k: v for k, v in config.items() if k in known}
    if cls is StaircaseSpec:
        steps = kwargs.get("step_sizes")
        kwargs["step_sizes"] = tuple(steps) if isinstance(steps, list | tuple) else (steps,)
    try:
        spec = cls(**kwargs)
    except TypeError as exc:  # a required field is missing
        raise ReportError(f"{path}: '{where}': {cut(exc, 200)}") from None
    if spec.scale not in ("linear", "log10"):
        raise ReportError(
            f"{path}: '{where}.scale' must be linear or log10 (got {shown(spec.scale)})"
        )
    for name, value in kwargs.items():
        if name in ("step_type", "psychometric", "apply_initial_rule", "scale"):
            continue
        values = value if isinstance(value, tuple) else (value,)
        if any(
            v is not None and (isinstance(v, bool) or not isinstance(v, int | float))
            for v in values
        ):
            raise ReportError(f"{path}: '{where}.{name}' must be a number (got {shown(value)})")
    return spec


# ----------------------------------------------------------------------------- staircase


@dataclass(frozen=True, kw_only=True)
class StaircaseReplay:
    reversal_indices: tuple[int, ...]  # 0-based trial numbers within the procedure
    reversal_levels: tuple[float, ...]  # as presented
    finished: bool


def replay_staircase(
    spec: StaircaseSpec, levels: Sequence[float], responses: Sequence[bool]
) -> StaircaseReplay:
    """The reversals of a recorded staircase run (PsychoPy's calculateNextIntensity).

    A reversal is a step against the direction of the previous one; the up/down decision
    follows the run of equal responses (``n_down`` yes: down, ``n_up`` no: up), with the
    1-up/1-down initial rule until the first reversal. Only the decisions matter here, not the
    levels stepped to, so clipping at min/max cannot hide a reversal.
    """
    run, direction = 0, "start"
    indices: list[int] = []
    revs: list[float] = []
    finished = False
    for index, (level, yes) in enumerate(zip(levels, responses, strict=True)):
        run = (run + 1 if run > 0 else 1) if yes else (run - 1 if run < 0 else -1)
        if spec.apply_initial_rule and not revs:
            move: str | None = "down" if yes else "up"
        elif run >= spec.n_down:
            move = "down"
        elif run <= -spec.n_up:
            move = "up"
        else:
            move = None
        if move is not None:
            if direction not in ("start", move):
                indices.append(index)
                revs.append(float(level))
            direction = move
            run = 0
        n_done = index + 1
        finished = (len(revs) >= spec.min_reversals and n_done >= (spec.n_trials or 0)) or (
            spec.max_trials is not None and n_done >= spec.max_trials
        )
    return StaircaseReplay(
        reversal_indices=tuple(indices), reversal_levels=tuple(revs), finished=finished
    )


@dataclass(frozen=True, kw_only=True)
class ThresholdEstimate:
    threshold: float
    ci_low: float
    ci_high: float
    sd: float  # staircase: of the reversals used, in step units; QUEST: posterior sd
    n_used: int  # staircase: reversals averaged; QUEST: trials


def staircase_estimate(spec: StaircaseSpec, reversal_levels: Sequence[float]) -> ThresholdEstimate:
    """Mean of the reversal levels after the first :data:`SKIPPED_REVERSALS` (all of them when
    there are no more), with its t interval; NaN without a reversal."""
    revs = to_intensity(spec, reversal_levels)
    used = revs[SKIPPED_REVERSALS:] if revs.size > SKIPPED_REVERSALS else revs
    if used.size == 0:
        return ThresholdEstimate(
            threshold=math.nan, ci_low=math.nan, ci_high=math.nan, sd=math.nan, n_used=0
        )
    # In the staircase's step units: it moves symmetrically in log units for 'log' and 'db'
    # (of its intensity: log10 of the level on a log10 scale).
    scale = {"lin": None, "log": 1.0, "db": 20.0}[spec.step_type]
    values = used if scale is None else scale * np.log10(used)
    centre = float(np.mean(values))
    sd = float(np.std(values, ddof=1)) if values.size > 1 else math.nan
    if values.size > 1:
        half = float(scipy_stats.t.ppf(0.5 + CONFIDENCE / 2, values.size - 1)) * sd
        half /= math.sqrt(values.size)
    else:
        half = math.nan

    def back(v: float) -> float:
        return to_level(spec, v if scale is None else 10.0 ** (v / scale))

    return ThresholdEstimate(
        threshold=back(centre),
        ci_low=back(centre - half),
        ci_high=back(centre + half),
        sd=sd,
        n_used=int(values.size),
    )


# --------------------------------------------------------------------------------- QUEST


def quest_grid(spec: QuestSpec) -> tuple[np.ndarray, np.ndarray]:
    """Threshold grid and log prior (PsychoPy QuestObject.recompute: centred on the guess)."""
    dim = 500 if spec.range is None else 2 * math.ceil(round(spec.range / spec.grain, 9) / 2.0)
    x = spec.start_guess + spec.grain * np.arange(-dim // 2, dim // 2 + 1, dtype=float)
    return x, -0.5 * ((x - spec.start_guess) / spec.start_sd) ** 2


def quest_log_likelihood(
    spec: QuestSpec, level: float, threshold: np.ndarray, yes: bool
) -> np.ndarray:
    """log P(response | level, T) of QUEST's psychometric function.

    P(yes) = delta*gamma + (1 - delta)(gamma + (1 - gamma) F(beta (x - T) + u0)), F Weibull
    (1 - exp(-10**u)) or normal (Phi), u0 solving P(yes | T, T) = p_threshold; P(no) is
    computed from the survival function so that it does not cancel.
    """
    f_target = (spec.p_threshold - spec.gamma) / ((1.0 - spec.gamma) * (1.0 - spec.delta))
    if spec.psychometric == "weibull":
        u0 = math.log10(-math.log1p(-f_target))
    else:
        u0 = float(special.ndtri(f_target))
    u = spec.beta * (level - threshold) + u0
    with np.errstate(divide="ignore", over="ignore"):
        if spec.psychometric == "weibull":
            ten_u = np.power(10.0, u)
            core_f, core_s = -np.expm1(-ten_u), np.exp(-ten_u)
        else:
            core_f, core_s = special.ndtr(u), special.ndtr(-u)
        if yes:
            return np.log(spec.gamma + (1.0 - spec.gamma) * (1.0 - spec.delta) * core_f)
        return np.log1p(-spec.gamma) + np.log(spec.delta + (1.0 - spec.delta) * core_s)


def quest_posterior(
    spec: QuestSpec, levels: Sequence[float], responses: Sequence[bool]
) -> tuple[np.ndarray, np.ndarray]:
    """(threshold grid, posterior pdf summing to 1) after the recorded trials (Bayes' rule)."""
    x, log_pdf = quest_grid(spec)
    for level, yes in zip(levels, responses, strict=True):
        log_pdf = log_pdf + quest_log_likelihood(spec, float(level), x, bool(yes))
        log_pdf = log_pdf - np.max(log_pdf)  # keeps the peak at 0: no underflow
    pdf = np.exp(log_pdf)
    return x, pdf / np.sum(pdf)


def posterior_quantile(x: np.ndarray, pdf: np.ndarray, q: float) -> float:
    """Psychtoolbox QuestQuantile: interpolate the cumulative sum at its increasing points."""
    cum = np.cumsum(pdf)
    index = np.nonzero(np.diff(np.concatenate(([-1.0], cum))))[0]
    return float(np.interp(q * cum[-1], cum[index], x[index]))


def quest_estimate(
    spec: QuestSpec, levels: Sequence[float], responses: Sequence[bool]
) -> ThresholdEstimate:
    """Posterior mean and 2.5-97.5 % quantiles of the threshold, as levels (``10**`` of the
    log10 ones on a log10 scale: the quantiles map exactly, the mean becomes the level of the
    mean log); ``sd`` in the procedure's intensity units (log10 units on a log10 scale)."""
    x, pdf = quest_posterior(spec, to_intensity(spec, levels), responses)
    mean = float(np.sum(pdf * x))
    sd = math.sqrt(max(float(np.sum(pdf * (x - mean) ** 2)), 0.0))
    tail = (1.0 - CONFIDENCE) / 2
    return ThresholdEstimate(
        threshold=to_level(spec, mean),
        ci_low=to_level(spec, posterior_quantile(x, pdf, tail)),
        ci_high=to_level(spec, posterior_quantile(x, pdf, 1.0 - tail)),
        sd=sd,
        n_used=len(levels),
    )


def quest_finished(spec: QuestSpec, levels: Sequence[float], responses: Sequence[bool]) -> bool:
    if spec.n_trials is not None and len(levels) >= spec.n_trials:
        return True
    if spec.stop_interval is None or not levels:
        return False
    x, pdf = quest_posterior(spec, to_intensity(spec, levels), responses)
    width = posterior_quantile(x, pdf, 0.95) - posterior_quantile(x, pdf, 0.05)
    return width < spec.stop_interval


# ---------------------------------------------------------------------------- sessions


def _procedure_trials(trials_csv: Path, rows: pd.DataFrame) -> pd.DataFrame:
    """One source's analysed rows as the loader gave them (:class:`analysis.io.Dataset`:
    practice and unreadable responses already left out, recording order kept): session,
    participant, is_catch, yes, stimulus_level, procedure. A procedure's trial must have a
    numeric level."""
    bad = (rows["procedure"] != "") & ~np.isfinite(rows["stimulus_level"].to_numpy(float))
    if bad.any():
        row = rows[bad].iloc[0]
        raise ReportError(
            f"{trials_csv}: 'stimulus_level' must be a number on a procedure's trial (a "
            f"{shown(row['procedure'])} trial of participant {shown(row['participant'])} has none)"
        )
    return pd.DataFrame(
        {
            "session": rows["session"].to_numpy(object),
            "participant": rows["participant"].to_numpy(object),
            "is_catch": rows["is_catch"].to_numpy(bool),
            "yes": rows["response_yes"].to_numpy(bool),
            "stimulus_level": rows["stimulus_level"].to_numpy(float),
            "procedure": rows["procedure"].to_numpy(object),
        }
    )


def analyse_adaptive(
    sources: Sequence[tuple[Path, AdaptiveDesign, pd.DataFrame]],
) -> dict[str, Any]:
    """Tracks, estimates and catch-trial false alarms of the adaptive sources.

    ``sources``: (trials.csv, design, the source's rows of :attr:`analysis.io.Dataset.trials`)
    of each adaptive session. Procedures are merged by name
    across sessions (a pooled study runs the same protocol); each (session, participant) is its
    own track.
    """
    procedures: dict[str, dict[str, Any]] = {}
    catch_rows: list[dict[str, Any]] = []
    for trials_csv, design, rows in sources:
        trials = _procedure_trials(trials_csv, rows)
        unknown = sorted(set(trials["procedure"]) - set(design.procedures) - {""})
        if unknown:
            raise ReportError(
                f"{trials_csv}: procedure(s) {', '.join(map(shown, unknown))} are not in "
                f"{trials_csv.parent / PROTOCOL_FILE} (design.adaptive.procedures: "
                f"{', '.join(design.procedures)})"
            )
        for name, spec in design.procedures.items():
            entry = procedures.setdefault(
                name, _procedure_entry(name, spec, design.parameter, design.condition)
            )
            chosen = trials[trials["procedure"] == name]
            for (session, participant), track in chosen.groupby(
                ["session", "participant"], sort=False
            ):
                entry["tracks"].append(_track(spec, session, participant, track))
        catch = trials[trials["is_catch"]]
        for (session, participant), rows in catch.groupby(["session", "participant"], sort=False):
            n, k = len(rows), int(rows["yes"].sum())
            low, high = wilson_interval(k, n)
            catch_rows.append(
                {
                    "participant": participant,
                    "session": session,
                    "n_catch": n,
                    "n_false_alarms": k,
                    "rate": k / n,
                    "wilson_low": float(low),
                    "wilson_high": float(high),
                }
            )
    for entry in procedures.values():
        entry["summary"] = _across(entry["tracks"], geometric=entry["scale"] == "log10")
    return {
        "description": (
            "Each procedure's track is recomputed from trials.csv and the protocol's settings: "
            "staircase reversals by replaying the responses through its up/down rule, the "
            "QUEST posterior from its prior and the (level, response) pairs. Catch trials "
            "(interleaved by the design) give each participant's false-alarm rate."
        ),
        "procedures": list(procedures.values()),
        "catch": catch_rows,
    }


def _procedure_entry(
    name: str, spec: StaircaseSpec | QuestSpec, parameter: str, condition: str
) -> dict[str, Any]:
    label = parameter_label(parameter)
    unit = f" {label.unit}" if label.unit else ""
    log10 = spec.scale == "log10"

    def level(value: float) -> str:
        """A setting in the procedure's intensity units, with its level when they differ."""
        if not log10:
            return f"{value:.4g}{unit}"
        return f"{value:.4g} (10**{value:.4g} = {10.0**value:.4g}{unit})"

    on = f"log10 {label.symbol}" if log10 else label.axis_label
    if isinstance(spec, StaircaseSpec):
        description = (
            f"{spec.n_up}-up/{spec.n_down}-down staircase on {on} (condition {condition}), "
            f"{spec.step_type} steps {', '.join(map(str, spec.step_sizes))}, from "
            f"{level(spec.start)}; it stops after {spec.min_reversals} reversals"
            + (f" or {spec.max_trials} trials" if spec.max_trials else "")
            + f". Threshold: mean of the reversal levels after the first {SKIPPED_REVERSALS} "
            f"(all when there are no more; geometric for log or dB steps"
            + (" and on a log10 scale" if log10 else "")
            + f"), in{unit or ' level units'}; 95 % interval mean ± t·sd/√n over those "
            f"reversals (a rough guide: successive reversals are not independent); sd in step "
            f"units."
        )
        method = "staircase"
    else:
        x, _ = quest_grid(spec)
        if log10:
            summary = (
                f"Threshold: 10** the posterior mean of log10 {label.symbol}; interval: 10** "
                f"its 2.5 and 97.5 % posterior quantiles, both in{unit or ' level units'} (on "
                f"a log10 scale no interval includes 0 or a negative level); posterior sd in "
                f"log10 units (a factor of 10**sd)."
            )
        else:
            summary = (
                f"Threshold: posterior mean; interval: the 2.5 and 97.5 % posterior quantiles, "
                f"in{unit or ' level units'} (an interval reaching far beyond the levels tried, "
                f"or below 0, means the trials do not pin the threshold down under QUEST's "
                f"assumed slope: a positive parameter belongs on a log10 scale)."
            )
        description = (
            f"QUEST on {on} (condition {condition}), {spec.psychometric} psychometric "
            f"function (beta {spec.beta} per {'log10 unit' if log10 else 'level unit'}, gamma "
            f"{spec.gamma}, delta {spec.delta}, threshold at P(yes) = {spec.p_threshold}), "
            f"Gaussian prior on {on}: mean {level(spec.start_guess)}, sd {spec.start_sd:.4g}"
            + ("" if log10 else unit)
            + f", on a grid from {level(float(x[0]))} to {level(float(x[-1]))} in steps of "
            f"{spec.grain:.4g}{'' if log10 else unit}. {summary}"
        )
        method = "quest"
    return {
        "name": name,
        "method": method,
        "parameter": parameter,
        "parameter_label": label.axis_label,
        "unit": label.unit,
        "scale": spec.scale,
        "condition": condition,
        "figure": f"adaptive-{name}",
        "description": description,
        "tracks": [],
    }


def _track(
    spec: StaircaseSpec | QuestSpec, session: str, participant: str, rows: pd.DataFrame
) -> dict[str, Any]:
    levels = rows["stimulus_level"].to_numpy(float)
    responses = rows["yes"].to_numpy(bool)
    track: dict[str, Any] = {
        "participant": participant,
        "session": session,
        "n_trials": int(levels.size),
        "levels": levels.tolist(),
        "responses": responses.tolist(),
    }
    if isinstance(spec, StaircaseSpec):
        replay = replay_staircase(spec, levels, responses)
        estimate = staircase_estimate(spec, replay.reversal_levels)
        if not replay.finished:
            stopped = "not finished"
        elif len(replay.reversal_indices) >= spec.min_reversals and levels.size >= (
            spec.n_trials or 0
        ):
            stopped = f"{spec.min_reversals} reversals"
        else:
            stopped = f"trial cap ({spec.max_trials})"
        track |= {
            "finished": replay.finished,
            "stopped_by": stopped,
            "n_reversals": len(replay.reversal_indices),
            "reversal_indices": list(replay.reversal_indices),
            "n_used": estimate.n_used,
        }
    else:
        estimate = quest_estimate(spec, levels, responses)
        track["finished"] = quest_finished(spec, levels, responses)
        if not track["finished"]:
            track["stopped_by"] = "not finished"
        elif spec.n_trials is not None and levels.size >= spec.n_trials:
            track["stopped_by"] = f"{spec.n_trials} trials"
        else:
            track["stopped_by"] = f"interval < {spec.stop_interval}"
    track |= {
        "threshold": estimate.threshold,
        "ci_low": estimate.ci_low,
        "ci_high": estimate.ci_high,
        "sd": estimate.sd,
    }
    return track


def _across(tracks: Sequence[Mapping[str, Any]], *, geometric: bool = False) -> dict[str, Any]:
    """Mean of the participants' thresholds with its t 95 % interval; ``geometric``: of their
    log10 (a procedure on a log10 scale), back as a level: the geometric mean and its
    interval, which stays above 0."""
    values = np.array([t["threshold"] for t in tracks], dtype=float)
    values = values[np.isfinite(values)]
    if geometric:
        values = np.log10(values[values > 0])
    statistic = "geometric mean" if geometric else "mean"
    if values.size == 0:
        return {"n": 0, "statistic": statistic, "mean": None, "ci_low": None, "ci_high": None}
    mean = float(np.mean(values))
    if values.size > 1:
        half = float(scipy_stats.t.ppf(0.5 + CONFIDENCE / 2, values.size - 1))
        half *= float(np.std(values, ddof=1)) / math.sqrt(values.size)
    else:
        half = math.nan
    low, high = mean - half, mean + half
    if geometric:
        mean, low, high = 10.0**mean, 10.0**low, 10.0**high
    return {
        "n": int(values.size),
        "statistic": statistic,
        "mean": mean,
        "ci_low": low,
        "ci_high": high,
    }
