"""Adaptive sessions: each staircase's and QUEST's track, threshold estimate and interval.

A session whose protocol has ``design.adaptive`` chooses every stimulus level with a
procedure (``procedure`` column of trials.csv, ``docs/data-format.md``). A success rate per
condition then says how well the procedure hit its target, not how detectable the condition
is, so such a session is reported per procedure instead:

- staircase (Levitt 1971, PsychoPy ``StairHandler``): the reversals are those of the
  recorded responses under the protocol's up/down rule, and the threshold is the mean of the
  reversal levels after the first two (the first ones mostly reflect the start level), in
  step units (geometric for 'log'/'db' steps), with a t 95 % interval
  mean +- t(0.975, n - 1) sd / sqrt(n). Successive reversals are not independent, so that
  interval is a rough guide, narrower than a between-session one;
- QUEST (Watson & Pelli 1983): the posterior on the protocol's grid, from the Gaussian prior
  and the recorded (level, response) pairs; the threshold is the posterior mean and its 95 %
  interval the 2.5 and 97.5 % posterior quantiles.

A procedure with ``scale: log10`` (psychoclick/adaptive/scaled.py; PsychoPy's convention for
QUEST) works on x = log10 of the level presented: its settings, posterior and reversals are
in log10 units, and every threshold and interval is reported back as a level (``10**x``, in
the parameter's unit), as is the across-participant summary (a geometric mean).

trials.csv does not hold reversals or posteriors. They are recomputed with the procedures the
session ran (:mod:`psychoclick.adaptive`, psychoclick's base layer), built from the session's
protocol.yaml by psychoclick's one reader of it (:mod:`psychoclick.record.protocol`) and
replayed through each participant's recorded trials: one implementation, so the report's
reversals and posteriors are the session's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats as scipy_stats

from analysis.errors import ReportError
from analysis.io import PROTOCOL_FILE, read_input
from analysis.labels import parameter_label
from analysis.stats import wilson_interval
from analysis.text import cut, shown
from psychoclick.adaptive import Log10Levels, Quest, Staircase
from psychoclick.adaptive.design import AdaptiveDesign
from psychoclick.errors import PsychoclickError
from psychoclick.record.files import SMALL_FILE_BYTES
from psychoclick.record.protocol import parse_protocol

CONFIDENCE = 0.95
# Reversals left out of a staircase's estimate (psychoclick's Staircase.estimate default).
SKIPPED_REVERSALS = 2


def read_design(path: Path) -> AdaptiveDesign | None:
    """``design.adaptive`` of a session's protocol.yaml (each procedure built, fresh), or
    None when it has none or there is no such file."""
    if not (path.exists() or path.is_symlink()):
        return None
    try:
        return parse_protocol(read_input(path, max_bytes=SMALL_FILE_BYTES), where=str(path)).adaptive
    except PsychoclickError as exc:
        raise ReportError(str(exc)) from None


Procedure = Staircase | Quest | Log10Levels


def _parts(procedure: Procedure) -> tuple[Staircase | Quest, str]:
    """The Staircase or Quest itself (a ``scale: log10`` procedure wraps one) and the scale."""
    if isinstance(procedure, Log10Levels):
        return procedure.procedure, "log10"
    return procedure, "linear"


def _replay(
    procedure: Procedure, levels: np.ndarray, responses: np.ndarray, where: str
) -> Procedure:
    """``procedure`` after the recorded trials, as the session's was; a ReportError naming
    ``where`` for trials it would not have run (more of them than its stop rule allows, a
    level it cannot take)."""
    try:
        for level, yes in zip(levels, responses, strict=True):
            procedure = procedure.update(float(level), bool(yes))
    except PsychoclickError as exc:
        raise ReportError(f"{where} do not replay through the protocol's procedure: "
                          f"{cut(exc, 200)}") from None
    return procedure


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
        for name, procedure in design.procedures.items():
            condition = design.procedure_conditions.get(name, design.condition)
            entry = procedures.setdefault(
                name, _procedure_entry(name, procedure, design.parameter, condition)
            )
            chosen = trials[trials["procedure"] == name]
            for (session, participant), track in chosen.groupby(
                ["session", "participant"], sort=False
            ):
                where = (f"{trials_csv}: the {shown(name)} trials of participant "
                         f"{shown(participant)}")
                entry["tracks"].append(_track(procedure, session, participant, track, where))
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
    name: str, procedure: Procedure, parameter: str, condition: str
) -> dict[str, Any]:
    label = parameter_label(parameter)
    unit = f" {label.unit}" if label.unit else ""
    inner, scale = _parts(procedure)
    spec = inner.settings
    log10 = scale == "log10"

    def level(value: float) -> str:
        """A setting in the procedure's intensity units, with its level when they differ."""
        if not log10:
            return f"{value:.4g}{unit}"
        return f"{value:.4g} (10**{value:.4g} = {10.0**value:.4g}{unit})"

    on = f"log10 {label.symbol}" if log10 else label.axis_label
    if isinstance(inner, Staircase):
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
        x, _ = inner.posterior()  # the fresh procedure's: its grid, before any trial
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
        "scale": scale,
        "condition": condition,
        "figure": f"adaptive-{name}",
        "description": description,
        "tracks": [],
    }


def _track(
    procedure: Procedure, session: str, participant: str, rows: pd.DataFrame, where: str
) -> dict[str, Any]:
    """One participant's run of ``procedure`` (fresh, from the protocol), replayed through
    the recorded trials (``rows``, in recording order)."""
    levels = rows["stimulus_level"].to_numpy(float)
    responses = rows["yes"].to_numpy(bool)
    track: dict[str, Any] = {
        "participant": participant,
        "session": session,
        "n_trials": int(levels.size),
        "levels": levels.tolist(),
        "responses": responses.tolist(),
    }
    procedure = _replay(procedure, levels, responses, where)
    inner, _ = _parts(procedure)
    spec = inner.settings
    finished = bool(procedure.finished)
    if isinstance(inner, Staircase):
        if procedure.reversals:
            estimate = procedure.estimate()
            threshold, sd, n_used = estimate.threshold, estimate.sd, estimate.n
            low, high = procedure.interval(CONFIDENCE)
        else:  # no reversal: no estimate
            threshold = sd = low = high = math.nan
            n_used = 0
        if not finished:
            stopped = "not finished"
        elif len(inner.reversal_indices) >= spec.min_reversals and levels.size >= (
            spec.n_trials or 0
        ):
            stopped = f"{spec.min_reversals} reversals"
        else:
            stopped = f"trial cap ({spec.max_trials})"
        track |= {
            "finished": finished,
            "stopped_by": stopped,
            "n_reversals": len(inner.reversal_indices),
            "reversal_indices": list(inner.reversal_indices),
            "n_used": n_used,
        }
    else:  # QUEST: the posterior mean (its estimate() default is the median)
        estimate = procedure.estimate(method="mean")
        threshold, sd = estimate.threshold, estimate.sd
        low, high = procedure.interval(CONFIDENCE)
        track["finished"] = finished
        if not finished:
            track["stopped_by"] = "not finished"
        elif spec.n_trials is not None and levels.size >= spec.n_trials:
            track["stopped_by"] = f"{spec.n_trials} trials"
        else:
            track["stopped_by"] = f"interval < {spec.stop_interval}"
    track |= {"threshold": threshold, "ci_low": low, "ci_high": high, "sd": sd}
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
