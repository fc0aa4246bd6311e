"""A whole study through the feature path (no traces), answered by the participant model:
the rows a session with the same seed writes (tested), in one call, for every design.

A fixed design (repetitions, constant stimuli) runs as one batch of presses; an adaptive
one trial by trial, each procedure choosing its next level from the answers before it, as
the session runner does (:func:`psychoclick.experiment.adaptive_trials.trials`). Used by
:func:`psychoclick.simulate_study`, and to check the calibration's banks and the
participant model against sessions.
"""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd

from psychoclick.device.simulated import SimulatedDevice
from psychoclick.experiment.study import Study, answer, participants, trial_draws
from psychoclick.record.format import TRIAL_COLUMN_NAMES
from psychoclick.record.trials import typed
from psychoclick.session.rows import trial_row
from psychoclick.session.store import csv_value


def simulate_study(study: Study, device: SimulatedDevice, *, session: str = "",
                   participant_ids: Sequence[str] | None = None) -> pd.DataFrame:
    """All (or ``participant_ids``') trials through the feature path, answered by the
    participant model: a row per trial with trials.csv's values (Python values, as the
    session runner hands them to the writer), but ``row_sha256``, which only a session's
    file seals."""
    people = participants(study, list(participant_ids) if participant_ids else None)
    rows = _adaptive(study, device, people, session) if study.adaptive else \
        _fixed(study, device, people, session)
    return pd.DataFrame(rows, columns=list(TRIAL_COLUMN_NAMES[:-1]))


def _fixed(study, device, people, session) -> list[dict]:
    draws = [(p, d) for p in people for d in trial_draws(study, p)]
    results = device.run_features([d.spec for _, d in draws], [d.press for _, d in draws],
                                  [d.device_seed for _, d in draws])
    rows = []
    for (person, d), r in zip(draws, results, strict=True):
        yes, p = answer(person, d, r)
        rows.append(trial_row(study, person, d, r, yes, p, session, responder="model"))
    return rows


def _adaptive(study, device, people, session) -> list[dict]:
    from psychoclick.experiment.adaptive_trials import trials as adaptive_trials

    rows = []
    for person in people:
        generator = adaptive_trials(study.adaptive, study, person, [])
        trial = next(generator, None)
        while trial is not None:
            trial = trial[0]
            draw = trial.draw
            (result,) = device.run_features([draw.spec], [draw.press], [draw.device_seed])
            yes, p = answer(person, draw, result)
            rows.append(trial_row(study, person, draw, result, yes, p, session,
                                  responder="model", level=trial.level,
                                  procedure=trial.procedure))
            try:
                trial = generator.send(yes)
            except StopIteration:
                trial = None
    return rows


def study_rows(protocol, *, seed: int | None = None,
               participant_ids: Sequence[str] | None = None) -> pd.DataFrame:
    """:func:`simulate_study` of a resolved protocol (its seed unless ``seed``), typed as
    :func:`psychoclick.read_session` types a session's trials."""
    from psychoclick.errors import SessionError
    from psychoclick.seeds import SEED_LIMIT, SEED_RULE
    from psychoclick.session.runner import check_participants

    seed = protocol.model.seed if seed is None else seed
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < SEED_LIMIT:
        raise SessionError(f"'seed' must be {SEED_RULE} (got {seed!r})")
    ids = check_participants(participant_ids, protocol.participant_ids)
    study = protocol.study(seed=seed)
    device = protocol.device(None)
    if not isinstance(device, SimulatedDevice):
        raise SessionError(f"{protocol.name}: simulate_study runs the simulated device only "
                           f"(the protocol names {protocol.device_url})")
    rows = simulate_study(study, device, participant_ids=ids)
    text = rows.map(lambda v: str(csv_value(v)))  # as trials.csv writes each value
    text["row_sha256"] = ""
    return typed(text)
