"""The event log of a trial (psychoclick.viewer.events)."""

from __future__ import annotations

import numpy as np

from psychoclick.viewer.events import event_log
from psychoclick.viewer.slots import TrialSlot

SLOT = TrialSlot("P01", 4, 9, offset_s=2.0, duration_s=0.5)


def test_a_full_trial() -> None:
    row = {"condition": "C1@0.1", "block": 2, "is_practice": "False", "is_catch": False,
           "f1_n": 0.7, "f2_n": 1.2, "u_b_m_s": 0.3, "u_l_m_s": 0.3, "ellipse_phase_deg": 90.0,
           "drive_frequency_hz": 34200.0, "stimulus_parameter": "u_b_m_s",
           "stimulus_level": 0.1, "t_f1_s": 0.1, "t_f2_s": 0.2, "t_release_s": 0.3,
           "response": "yes", "correct": "True", "p_yes": 0.8125, "flags": ""}  # fmt: skip
    times, texts, levels = event_log(row, SLOT)
    assert times == [0.0, 0.1, 0.2, 0.3, 0.5]
    assert texts == [
        "P01 trial 4 (#9) start: condition C1@0.1, block 2; f1=0.7 N, f2=1.2 N, "
        "U_B=0.3 m/s, U_L=0.3 m/s, phase=90 deg, 34200 Hz, u_b_m_s=0.1",
        "P01 trial 4 (#9) f1 reached (0.7 N)",
        "P01 trial 4 (#9) f2 reached (1.2 N)",
        "P01 trial 4 (#9) release",
        "P01 trial 4 (#9) answer: yes (correct), model P(yes)=0.812",
    ]
    assert levels == ["INFO"] * 5


def test_missing_events_and_flags() -> None:
    """No f2, a release after the trace (the end moves to it), flags as a warning."""
    row = {"is_practice": True, "is_catch": "True", "t_f1_s": 0.1, "t_f2_s": np.nan,
           "t_release_s": 0.7, "response": "no", "correct": np.nan, "flags": "no_f2;late"}  # fmt: skip
    times, texts, levels = event_log(row, SLOT)
    assert times == [0.0, 0.1, 0.7, 0.7, 0.7]
    assert texts[0].startswith("P01 trial 4 (#9) start: condition ?, block ? [practice, catch]")
    assert not any("f2 reached" in t for t in texts)
    assert texts[3:] == ["P01 trial 4 (#9) answer: no", "P01 trial 4 (#9) flags: no_f2, late"]
    assert levels == ["INFO", "INFO", "INFO", "INFO", "WARN"]
