"""A whole study through the feature path (no traces), answered by the participant model:
the rows a session with the same seed writes (tested), in one call, for every design.

A fixed yes/no design (repetitions, constant stimuli) runs as one batch of presses; the
others trial by trial (adaptive procedures choosing each level from the answers before it,
invalid presses presented again, two presses per 2IFC trial), each trial the one the
session runner presents (:func:`psychoclick.experiment.sequence.next_presentation`). Used by
:func:`psychoclick.simulate_study`, and to check the calibration's banks and the
participant model against sessions.
"""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd

from psychoclick.device.simulated import SimulatedDevice
from psychoclick.experiment.sequence import next_presentation, sequential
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
    rows = _sequential(study, device, people, session) if sequential(study) else \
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


def _sequential(study, device, people, session) -> list[dict]:
    from psychoclick.device.force import n_samples
    from psychoclick.experiment.intervals import pair

    rows = []
    for person in people:
        done: list[dict] = []
        while (nxt := next_presentation(study, person, done)) is not None:
            draw = nxt.draw
            intervals = draw.intervals
            results = device.run_features([iv.spec for iv in intervals],
                                          [iv.press for iv in intervals],
                                          [iv.device_seed for iv in intervals])
            if draw.reference is None:
                (result,) = results
            else:  # no traces: the second press starts after the first's samples
                result = pair(*results, draw.stimulus_interval,
                              first_samples=n_samples(intervals[0].press, device.sample_period_s),
                              sample_period_s=device.sample_period_s)
            reply, p = answer(person, draw, result)
            row = trial_row(study, person, draw, result, reply, p, session, responder="model",
                            level=nxt.level, procedure=nxt.procedure)
            rows.append(row)
            done.append({k: str(csv_value(v)) for k, v in row.items()})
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
