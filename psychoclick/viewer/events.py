"""The event log of a trial: what happened when, as text lines for the viewer's TextLog
(start with the trial's parameters, f1, f2, release, the answer and the flags)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import pandas as pd

from psychoclick.viewer.inputs import as_float, truthy
from psychoclick.viewer.slots import TrialSlot

#: the event-time columns of trials.csv, the line logged for each, and its threshold column
_CROSSINGS: tuple[tuple[str, str, str | None], ...] = (
    ("t_f1_s", "f1 reached", "f1_n"),
    ("t_f2_s", "f2 reached", "f2_n"),
    ("t_release_s", "release", None),
)


def event_log(row: Mapping[str, Any], slot: TrialSlot) -> tuple[list[float], list[str], list[str]]:
    """(times in s from the trial start, texts, levels) of one trial's events.

    The answer and the flags are logged at the trial's end (``slot.duration_s``, or its
    last event if later); a missing event time (an empty cell) logs no line.
    """

    def num(name: str) -> float:
        return as_float(row.get(name))

    def text(name: str) -> str:
        value = row.get(name)
        return (
            "" if value is None or (isinstance(value, float) and math.isnan(value)) else str(value)
        )

    tags = [
        t
        for t, on in (("practice", row.get("is_practice")), ("catch", row.get("is_catch")))
        if truthy(on)
    ]
    head = f"{slot.participant} trial {slot.trial_index} (#{slot.number})"
    condition = text("condition")
    block = text("block")
    stimulus = ""
    if text("stimulus_parameter"):
        stimulus = f", {text('stimulus_parameter')}={num('stimulus_level'):g}"
    times = [0.0]
    texts = [
        f"{head} start: condition {condition or '?'}, block {block or '?'}"
        f"{' [' + ', '.join(tags) + ']' if tags else ''}; f1={num('f1_n'):.3g} N, "
        f"f2={num('f2_n'):.3g} N, U_B={num('u_b_m_s'):.3g} m/s, U_L={num('u_l_m_s'):.3g} m/s, "
        f"phase={num('ellipse_phase_deg'):.3g} deg, {num('drive_frequency_hz'):.6g} Hz{stimulus}"
    ]
    levels = ["INFO"]
    for column, label, threshold in _CROSSINGS:
        t = num(column)
        if math.isfinite(t):
            suffix = f" ({num(threshold):.3g} N)" if threshold else ""
            times.append(t)
            texts.append(f"{head} {label}{suffix}")
            levels.append("INFO")
    end = max(slot.duration_s, max(times))
    response = text("response")
    if response:
        correct = row.get("correct")
        verdict = (
            ""
            if correct is None or pd.isna(correct)
            else (" (correct)" if truthy(correct) else " (incorrect)")
        )
        p_yes = num("p_yes")
        model = f", model P(yes)={p_yes:.3f}" if math.isfinite(p_yes) else ""
        times.append(end)
        texts.append(f"{head} answer: {response}{verdict}{model}")
        levels.append("INFO")
    flags = text("flags")
    if flags:
        times.append(end)
        texts.append(f"{head} flags: {flags.replace(';', ', ')}")
        levels.append("WARN")
    return times, texts, levels
