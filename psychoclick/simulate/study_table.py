"""A whole study through the feature path (no traces), answered by the participant model:
the rows a session with the same seed writes (tested), in one call. Used to check the
calibration's banks and the participant model against sessions."""

from __future__ import annotations

import pandas as pd

from psychoclick.device.simulated import SimulatedDevice
from psychoclick.experiment.study import Study, answer, participants, trial_draws
from psychoclick.session.rows import trial_row


def simulate_study(study: Study, device: SimulatedDevice, *, session: str = "") -> pd.DataFrame:
    """All participants' trials through the feature path (no traces), answered by the
    participant model. Identical rows to a session run with the same seed (tested)."""
    people = participants(study)
    draws = [(p, d) for p in people for d in trial_draws(study, p)]
    results = device.run_features([d.spec for _, d in draws], [d.press for _, d in draws],
                                  [d.device_seed for _, d in draws])
    rows = []
    for (person, d), r in zip(draws, results, strict=True):
        yes, p = answer(person, d, r)
        rows.append(trial_row(study, person, d, r, yes, p, session, responder="model"))
    return pd.DataFrame(rows)


