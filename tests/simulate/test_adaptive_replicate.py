"""Predicting adaptive procedures with the participant model (issue 9)."""

import numpy as np
import pytest

from psychoclick.experiment.protocol import load_study
from psychoclick.simulate.adaptive_replicate import predict

PROTOCOL = """name: pred
seed: 1
participants: {count: 3}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
design:
  adaptive:
    condition: C1
    parameter: u_b_m_s
    procedures:
      q: {method: quest, start_guess: 0.15, start_sd: 0.1, gamma: 0.03, p_threshold: 0.75,
          psychometric: normal, grain: 0.002, range: 0.5, n_trials: 30, min_value: 0.005,
          max_value: 0.5}
      s: {method: staircase, start: 0.3, step_sizes: [0.08, 0.04, 0.02], step_type: lin,
          n_up: 1, n_down: 2, min_value: 0.005, max_value: 0.5, n_reversals: 8, max_trials: 60}
"""


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    f = tmp_path_factory.mktemp("pred") / "pred.yaml"
    f.write_text(PROTOCOL)
    return load_study(f)[0]


def test_prediction_is_deterministic_and_independent_of_workers(study):
    a = predict(study, 2, 7, workers=1)
    b = predict(study, 2, 7, workers=2)
    assert a.table.equals(b.table)
    assert set(a.table.procedure) == {"q", "s"} and len(a.table) == 2 * 3 * 2
    assert (a.table[a.table.procedure == "q"].n_trials == 30).all()
    s = a.table[a.table.procedure == "s"]
    assert (s.n_trials <= 60).all() and (s.n_trials >= 8).all()


def test_estimates_track_each_participants_true_threshold(study):
    r = predict(study, 4, 3, workers=2)
    q = r.table[r.table.procedure == "q"].dropna(subset=["estimate", "true_threshold"])
    err = q.estimate - q.true_threshold
    # QUEST after 30 trials: unbiased within its spread, and correlated with the truth
    assert abs(np.median(err)) < 0.02
    assert np.corrcoef(q.estimate, q.true_threshold)[0, 1] > 0.3
    summ = r.summary["q"]
    assert summ["true_threshold"]["q05"] <= summ["true_threshold"]["q50"] <= summ["true_threshold"]["q95"]
    assert r.summary["s"]["target_p"] == pytest.approx(0.5 ** 0.5)
