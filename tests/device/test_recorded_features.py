"""Every derived value comes from the record as stored (issue 27, item 5): a trial's tactile
features are functions of the float32 friction and tangential-force traces that
traces.parquet holds, inside the stored window, so psychoclick.device.tactile recomputes a
whole session's features from traces.parquet bit for bit, and its P(yes) from them."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from psychoclick.device.simulated import SimulatedDevice
from psychoclick.device.tactile import (
    TactileModel,
    features_from_trace,
    recorded_traces,
    session_features,
)
from psychoclick.device.trial_spec import C0, C1, C2, TrialSpec
from psychoclick.record.format import FEATURE_COLUMNS
from psychoclick.record.session import read_record
from psychoclick.session.runner import run_session
from psychoclick.session.store import trace_table


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """The paper's protocol, three participants."""
    return run_session("protocols/paper.yaml", out=tmp_path_factory.mktemp("s"),
                       participant_ids=["P01", "P02", "P03"], progress=False).path


def test_a_whole_sessions_features_are_recomputed_from_traces_parquet(session):
    got = session_features(session)
    with read_record(session) as record:
        trials = record.trials
    names = [c.name for c in FEATURE_COLUMNS]
    assert len(got) == len(trials) == 3 * 33
    keys = ["participant", "trial_index"]
    assert got[keys].values.tolist() == trials[keys].astype(object).values.tolist()
    a = got[names].to_numpy(dtype=float)
    b = trials[names].to_numpy(dtype=float)
    both_empty = np.isnan(a) & np.isnan(b)
    # the largest difference is 0: the very numbers trials.csv holds
    assert np.array_equal(np.isnan(a), np.isnan(b))
    assert np.max(np.abs(np.where(both_empty, 0.0, a - b))) == 0.0
    # and P(yes), stimulus_n from them, with each participant of the session
    from psychoclick.device.tactile import TactileFeatures
    from psychoclick.experiment.protocol import load_protocol
    from psychoclick.experiment.study import participants

    study = load_protocol(session / "protocol.yaml").study()
    people = {p.id: p for p in participants(study)}
    for row, feats in zip(trials.itertuples(), got.to_dict("records"), strict=True):
        f = TactileFeatures(**{c: None if pd.isna(feats[c]) else feats[c] for c in names})
        person = people[row.participant]
        assert person.p_yes(f) == row.p_yes and person.stimulus(f) == row.stimulus_n


def test_the_feature_windows_lie_inside_the_stored_window():
    """From the stored window alone (20 ms before f1 to 50 ms after the release), the
    features of the whole trace, for every kind of press and condition."""
    dev = SimulatedDevice()
    presses = [
        dict(peak_force_n=1.5, press_rate_n_s=5.0, hold_s=0.3, release_rate_n_s=8.0),
        dict(peak_force_n=0.3, press_rate_n_s=5.0, hold_s=0.1, release_rate_n_s=8.0),  # no f1
        dict(peak_force_n=0.6, press_rate_n_s=5.0, hold_s=0.1, release_rate_n_s=8.0),  # no f2
        dict(peak_force_n=0.705, press_rate_n_s=60.0, hold_s=0.0, release_rate_n_s=90.0),
    ]
    from psychoclick.device.press_model import PressProfile

    for kw in presses:
        for cond in (C0, C1, C2):
            r = dev.run_trial(TrialSpec(condition=cond), PressProfile(**kw), seed=7)
            stored = trace_table(r, "P01", 0).to_pandas()
            assert len(stored) < r.force_n.size or r.events.t_f1_s is None
            f = features_from_trace(stored, r.events.t_f1_s, r.events.t_f2_s,
                                    sample_period_s=r.sample_period_s)
            assert f == r.features, (kw, cond.name)
            # the stored columns are the recorded traces, float32, as they are
            k0 = int(round(stored["t_s"].iloc[0] / r.sample_period_s))
            for name in ("friction_coefficient", "lateral_force_n"):
                assert np.array_equal(stored[name], getattr(r, name)[k0:k0 + len(stored)])


def test_recorded_traces_are_float32_from_float32_inputs():
    rng = np.random.default_rng(1)
    u = rng.normal(0, 0.3, (200, 4))
    force = rng.uniform(0, 1.2, 200)
    m = TactileModel()
    mu, stim = recorded_traces(u, force, 34_200.0, m)
    assert mu.dtype == stim.dtype == np.float32
    # the same numbers from inputs already rounded: what a wire delivers
    mu2, stim2 = recorded_traces(u.astype(np.float32), force.astype(np.float32), 34_200.0, m)
    assert np.array_equal(mu, mu2) and np.array_equal(stim, stim2)


def test_a_trace_that_starts_after_an_event_is_refused():
    trace = {"t_s": np.array([0.05, 0.0501]), "friction_coefficient": np.ones(2, np.float32),
             "lateral_force_n": np.zeros(2, np.float32)}
    with pytest.raises(ValueError, match="after an event"):
        features_from_trace(trace, 0.01, None, sample_period_s=1e-4)
