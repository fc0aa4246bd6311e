"""A row of ``trials.csv``, and the per-condition summary of a session's rows.

The columns, their order and types are :data:`psychoclick.record.format.TRIAL_COLUMNS`;
:func:`trial_row` fills exactly those (tested against the format and the docs).
"""

from __future__ import annotations

import pandas as pd

from psychoclick.experiment.study import Study, TrialDraw
from psychoclick.participant.model import Participant
from psychoclick.record.format import TRIAL_COLUMN_NAMES


def _num(x):
    return "" if x is None else x


def _shifted(t: float | None, offset_s: float) -> float | str:
    return "" if t is None else (t + offset_s if offset_s else t)


def trial_row(study: Study, participant: Participant, draw: TrialDraw, result,
              response: bool | int, p: float | None, session: str, *, responder: str,
              level: float | None = None, procedure: str = "", wall_time_utc: str = "",
              response_key: str = "", rt_s: float | None = None,
              confidence: int | None = None) -> dict:
    """One row of trials.csv (docs/data-format.md), all but its ``row_sha256`` (the writer
    seals it). ``session`` and ``responder`` are session.json's. ``response_key``, ``rt_s``
    (seconds) and ``confidence`` are what a person answered with
    (:class:`psychoclick.session.responders.Response`); the participant model has none,
    and its rows leave them empty.

    A 2IFC trial (``result`` a :class:`~psychoclick.experiment.intervals.TwoIntervalResult`,
    ``response`` the interval named) has the stimulus interval's events and features, its
    times on the trial's time (the second interval starts at ``second_interval_start_s``),
    and the reference press's seed, flags, peak force and effective stimulus."""
    from psychoclick.experiment.intervals import flags_of

    two = draw.reference is not None
    stim = result.stimulus if two else result
    offset = result.offset_s(draw.stimulus_interval) if two else 0.0
    spec, ev, f = draw.spec, stim.events, stim.features
    catch = spec.condition.catch and not two
    if two:
        answer = str(int(response))
        correct = int(response) == draw.stimulus_interval
    else:
        answer = "yes" if response else "no"
        correct = (not response) if catch else bool(response)
    planned = draw.planned
    row = {
        "session": session,
        "participant": participant.id,
        "trial_index": draw.planned.trial_index,
        "block": draw.planned.block,
        "condition": draw.planned.condition,
        "is_practice": draw.planned.is_practice,
        "is_catch": catch,
        "response": answer,
        "response_key": response_key,
        "rt_s": _num(rt_s),
        "responder": responder,
        "correct": correct,
        "stimulus_parameter": study.stimulus_parameter or "",
        "stimulus_level": _num(level if level is not None
                               else study.stimulus_levels.get(draw.planned.condition)),
        "procedure": procedure,
        "f1_n": spec.f1_n,
        "f2_n": spec.f2_n,
        "u_b_m_s": spec.u_b_m_s,
        "u_l_m_s": spec.u_l_m_s,
        "ellipse_phase_deg": spec.ellipse_phase_deg,
        "drive_frequency_hz": spec.drive_frequency_hz,
        "t_f1_s": _shifted(ev.t_f1_s, offset),
        "t_f2_s": _shifted(ev.t_f2_s, offset),
        "t_release_s": _shifted(ev.t_release_s, offset),
        "flags": ";".join(ev.flags),
        "peak_force_n": stim.peak_force_n,
    }
    for k, v in f.to_dict().items():
        row[k] = _shifted(v, offset) if k == "t_stimulus_s" else _num(v)
    row["stimulus_n"] = participant.stimulus(f)
    row["p_yes"] = "" if p is None else p
    row["seed"] = draw.device_seed
    row["block_name"] = planned.block_name
    row["counterbalance_row"] = _num(planned.counterbalance_row)
    row["valid"] = not study.design.is_invalid(flags_of(result))
    row["repeat_of"] = _num(planned.repeat_of)
    row["confidence"] = _num(confidence)
    ref = result.reference if two else None
    row["stimulus_interval"] = draw.stimulus_interval if two else ""
    row["second_interval_start_s"] = result.second_start_s if two else ""
    row["reference_condition"] = draw.reference.spec.condition.name if two else ""
    row["reference_seed"] = draw.reference.device_seed if two else ""
    row["reference_flags"] = ";".join(ref.events.flags) if two else ""
    row["reference_peak_force_n"] = ref.peak_force_n if two else ""
    row["reference_stimulus_n"] = participant.stimulus(ref.features) if two else ""
    row["wall_time_utc"] = wall_time_utc
    if list(row) != list(TRIAL_COLUMN_NAMES[:-1]):  # the format is the contract
        raise AssertionError(f"trial row columns {list(row)} differ from the data format")
    return row


def success_table(trials: pd.DataFrame) -> pd.DataFrame:
    """Per participant x condition success rate (%) of the analysed trials: not practice,
    and valid presses."""
    t = trials[~trials["is_practice"].astype(bool)]
    if "valid" in t:
        t = t[t["valid"].astype(bool)]
    return (t.groupby(["participant", "condition"])["correct"].mean() * 100).unstack("condition")


def summary_stats(rates: pd.DataFrame) -> dict[str, dict[str, float]]:
    """Median, sample std (ddof=1, the paper's convention) and mean per condition."""
    return {c: {"median": float(rates[c].median()), "std": float(rates[c].std(ddof=1)),
                "mean": float(rates[c].mean())} for c in rates.columns}

