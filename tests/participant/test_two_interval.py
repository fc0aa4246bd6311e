"""The participant model's 2IFC rule (issue 25): the interval with the larger evidence, the
evidence the one whose criterion is the yes/no rule (docs/model.md)."""

from __future__ import annotations

import numpy as np
import pytest

from psychoclick.participant.model import (
    evidence_floor,
    p_correct_2ifc,
    p_greater_evidence,
    p_yes_events,
)

#: the paper population's median participant (population_paper.yaml's medians and means)
THETA, WIDTH, G, L = 0.0329, 0.491, 0.0367, 0.0261


def _simulated(z_first, z_second, n=1_000_000, seed=0):
    rng = np.random.default_rng(seed)
    e1 = (np.asarray(z_first) + rng.standard_normal((n, len(z_first)))).max(axis=1)
    e2 = (np.asarray(z_second) + rng.standard_normal((n, len(z_second)))).max(axis=1)
    return float((e1 > e2).mean())


@pytest.mark.parametrize(("z1", "z2"), [([0.0], [0.0]), ([1.0], [-1.78]), ([-0.6, -1.78], [-1.78]),
                                        ([0.3, 1.2, -1.78], [0.1, -1.78]), ([-3.0], [2.0])])
def test_the_quadrature_is_the_rule_it_states(z1, z2):
    """P(E_1 > E_2) by quadrature equals the rule simulated draw by draw."""
    assert p_greater_evidence(z1, z2) == pytest.approx(_simulated(z1, z2), abs=2e-3)


def test_the_yes_no_answer_is_the_same_evidence_against_a_criterion():
    """P(yes) of the yes/no model = (1 - l) P(max(z_0 + e, z_i + e_i) > 0): the 2IFC rule
    compares the very evidence the yes/no rule thresholds."""
    rng = np.random.default_rng(1)
    z0 = evidence_floor(G, L)
    for events in ([0.0, 0.0], [0.02, 0.0], [0.037, 0.093], [0.01, 0.05]):
        s = np.asarray(events)
        z = [(np.log(x) - np.log(THETA)) / WIDTH for x in s if x > 0] + [z0]
        e = (np.asarray(z) + rng.standard_normal((1_000_000, len(z)))).max(axis=1)
        assert (1 - L) * float((e > 0).mean()) == pytest.approx(
            float(p_yes_events(s, THETA, WIDTH, G, L)), abs=2e-3)


def test_blank_against_blank_is_a_guess_and_a_strong_stimulus_nearly_always_wins():
    assert p_correct_2ifc([0, 0], [0, 0], THETA, WIDTH, G, L) == pytest.approx(0.5)
    assert p_correct_2ifc([0.5, 1.0], [0, 0], THETA, WIDTH, G, L) == pytest.approx(1 - L / 2,
                                                                                   abs=1e-6)
    # the same pair the other way round: the complement
    a = p_correct_2ifc([0.02, 0], [0, 0], THETA, WIDTH, G, L)
    b = p_correct_2ifc([0, 0], [0.02, 0], THETA, WIDTH, G, L)
    assert a + b == pytest.approx(1.0)


def test_p_correct_is_monotone_in_the_stimulus_and_within_its_bounds():
    sizes = np.geomspace(1e-4, 1.0, 60)
    p = [p_correct_2ifc([s, 0], [0, 0], THETA, WIDTH, G, L) for s in sizes]
    assert all(b >= a - 1e-9 for a, b in zip(p, p[1:], strict=False))
    assert 0.5 <= min(p) and max(p) <= 1 - L / 2 + 1e-9


def test_a_known_pair_gives_a_known_answer():
    """The median participant: C2's released shear (~28 mN in 1.5 ms: s = 24.3 mN) against
    a blank interval, and C1's two events (onset ~52 mN in 4 ms, reversal ~112 mN in 2 ms)
    against a blank: their P(correct), against the rule simulated draw by draw."""
    z0 = evidence_floor(G, L)
    c2 = 0.028 / (1 + 1.5 / 10)
    p_c2 = p_correct_2ifc([0.0, c2], [0, 0], THETA, WIDTH, G, L)
    z = (np.log(c2) - np.log(THETA)) / WIDTH
    assert p_c2 == pytest.approx(L / 2 + (1 - L) * _simulated([z, z0], [z0]), abs=2e-3)
    assert 0.80 < p_c2 < 0.86  # 0.83: far above its yes/no hit rate (0.29)
    assert float(p_yes_events([0.0, c2], THETA, WIDTH, G, L)) < 0.4
    c1 = [0.052 / (1 + 4 / 10), 0.112 / (1 + 2 / 10)]
    assert p_correct_2ifc(c1, [0, 0], THETA, WIDTH, G, L) > 0.98


def test_the_model_answers_a_2ifc_session_from_the_presses(tmp_path):
    """Through the study: the interval named is the stimulus's with the model's P(correct),
    which is computed from the two simulated presses (swapping the intervals' order changes
    nothing but the interval named)."""
    from psychoclick.api import simulate_study

    f = tmp_path / "p.yaml"
    f.write_text("""name: two
seed: 12
participants: {count: 3}
response: 2ifc
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
  C2: {bending_on: f2}
design: {repetitions: 6}
""")
    rows = simulate_study(f)
    assert set(rows["condition"]) == {"C1", "C2"}  # the reference C0 is every other interval
    assert set(rows["reference_condition"]) == {"C0"}
    assert set(rows["response"]) <= {"1", "2"} and set(rows["stimulus_interval"]) <= {1, 2}
    assert (rows["correct"] == (rows["response"].astype(int) == rows["stimulus_interval"])).all()
    assert not rows["is_catch"].any()
    assert (rows["reference_stimulus_n"] == 0).all()  # nothing happens in C0
    c1 = rows[rows["condition"] == "C1"]
    assert c1["p_yes"].min() > 0.95  # the click against nothing
    assert rows["stimulus_interval"].nunique() == 2
