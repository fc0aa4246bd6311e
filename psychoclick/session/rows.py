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


def trial_row(study: Study, participant: Participant, draw: TrialDraw, result, response: bool,
              p: float | None, session: str, *, responder: str, level: float | None = None,
              procedure: str = "", wall_time_utc: str = "", response_key: str = "",
              rt_s: float | None = None) -> dict:
    """One row of trials.csv (docs/data-format.md), all but its ``row_sha256`` (the writer
    seals it). ``session`` and ``responder`` are session.json's. ``response_key`` and
    ``rt_s`` (seconds) are what a person answered with
    (:class:`psychoclick.session.responders.Response`); the participant model has neither,
    and its rows leave them empty."""
    spec, ev, f = draw.spec, result.events, result.features
    catch = spec.condition.catch
    row = {
        "session": session,
        "participant": participant.id,
        "trial_index": draw.planned.trial_index,
        "block": draw.planned.block,
        "condition": draw.planned.condition,
        "is_practice": draw.planned.is_practice,
        "is_catch": catch,
        "response": "yes" if response else "no",
        "response_key": response_key,
        "rt_s": _num(rt_s),
        "responder": responder,
        "correct": (not response) if catch else response,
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
        "t_f1_s": _num(ev.t_f1_s),
        "t_f2_s": _num(ev.t_f2_s),
        "t_release_s": _num(ev.t_release_s),
        "flags": ";".join(ev.flags),
        "peak_force_n": result.peak_force_n,
    }
    for k, v in f.to_dict().items():
        row[k] = _num(v)
    row["stimulus_n"] = participant.stimulus(f)
    row["p_yes"] = "" if p is None else p
    row["seed"] = draw.device_seed
    row["wall_time_utc"] = wall_time_utc
    if list(row) != list(TRIAL_COLUMN_NAMES[:-1]):  # the format is the contract
        raise AssertionError(f"trial row columns {list(row)} differ from the data format")
    return row


def success_table(trials: pd.DataFrame) -> pd.DataFrame:
    """Per participant x condition success rate (%) of the analysed (non-practice) trials."""
    t = trials[~trials["is_practice"].astype(bool)]
    return (t.groupby(["participant", "condition"])["correct"].mean() * 100).unstack("condition")


def summary_stats(rates: pd.DataFrame) -> dict[str, dict[str, float]]:
    """Median, sample std (ddof=1, the paper's convention) and mean per condition."""
    return {c: {"median": float(rates[c].median()), "std": float(rates[c].std(ddof=1)),
                "mean": float(rates[c].mean())} for c in rates.columns}

