"""Calibration on Table 1 (issue 4): the default population reproduces the paper, a fit lowers
the loss and writes its files, and the bank's answers are the study's answers."""

import json
from dataclasses import replace

import numpy as np
import pytest

from psychoclick.cli.main import main
from psychoclick.device.simulated import SimulatedDevice
from psychoclick.participant.population import PAPER_POPULATION_FILE, Population, load_population
from psychoclick.session.rows import success_table
from psychoclick.simulate.calibration import (
    PAPER_TABLE,
    answers,
    build_bank,
    loss,
    paper_study,
    replicate_seed,
    success_rates,
)
from psychoclick.simulate.study_table import simulate_study
from psychoclick.simulate.summary import percentile_of

SIX = [("C2", "median"), ("C2", "std"), ("C1", "median"), ("C1", "std"), ("C0", "median"),
       ("C0", "std")]
Q_KEYS = {"target", "q05", "q50", "q95", "percentile"}


def test_check_default_population_reproduces_table_1(tmp_path):
    """calibrate --check, 500 replications: every Table 1 number within [q05, q95] of the
    simulated replications, and the C1 mean (95 % in the text) within 95 +- 3 %."""
    assert PAPER_POPULATION_FILE.exists()
    assert main(["calibrate", "--check", "--replicates", "500", "--seed", "0",
                 "--out", str(tmp_path)]) == 0
    report = json.loads((tmp_path / "calibration.json").read_text())
    assert report["replicates"] == 500
    targets = report["targets"]
    assert set(targets) == {"C0", "C1", "C2"}
    for c, s in SIX:
        q = targets[c][s]
        assert set(q) == Q_KEYS
        assert q["target"] == PAPER_TABLE[c][s]
        assert q["q05"] <= q["target"] <= q["q95"], (c, s, q)
    assert abs(targets["C1"]["mean"]["q50"] - 95.0) <= 3.0
    assert report["population"] == load_population(PAPER_POPULATION_FILE).to_dict()


def test_fit_lowers_the_loss_and_writes_its_files(tmp_path):
    assert main(["calibrate", "--replicates", "20", "--seed", "3", "--out", str(tmp_path)]) == 0
    report = json.loads((tmp_path / "calibration.json").read_text())
    assert report["replicates"] == 20
    assert report["loss_fitted"] < report["loss_start"]
    assert set(report["targets"]) == set(PAPER_TABLE)
    for c in PAPER_TABLE:
        assert set(report["targets"][c]) == {"median", "std", "mean"}
        for s, q in report["targets"][c].items():
            assert set(q) == Q_KEYS
            assert (q["target"] is None) == (s not in PAPER_TABLE[c])
            assert q["q05"] <= q["q50"] <= q["q95"]
    fitted = load_population(tmp_path / "population.yaml")
    assert fitted.to_dict() == report["population"]
    assert fitted != Population()
    # the loss the report gives is the loss of the written population on the fitting bank
    bank = build_bank(paper_study(population=Population()), 20, 3)
    assert loss(bank, fitted, PAPER_TABLE) == pytest.approx(report["loss_fitted"], rel=1e-9)


@pytest.mark.parametrize("practice", [False, True])
def test_bank_answers_are_the_study_answers(practice):
    """success_rates on a bank = the answers of simulate_study with the same seeds, row by
    row (same stimulus, same P(yes), same answer), and per participant x condition."""
    study = paper_study(practice=practice)
    bank = build_bank(study, 2, 9)
    p, yes = answers(bank, study.population)
    rates = success_rates(bank, study.population)
    dev = SimulatedDevice()
    dev.reset(seed=0)
    for r in range(2):
        trials = simulate_study(replace(study, seed=replicate_seed(9, r)), dev)
        assert len(trials) == bank.stim_n[r, ..., 0].size
        # a session's stimulus_n is the largest event (Participant.stimulus)
        np.testing.assert_array_equal(trials["stimulus_n"].to_numpy(),
                                      bank.stim_n[r].max(-1).ravel())
        np.testing.assert_allclose(trials["p_yes"].to_numpy(float), p[r].ravel(), rtol=1e-12)
        np.testing.assert_array_equal(trials["response"].eq("yes").to_numpy(), yes[r].ravel())
        np.testing.assert_array_equal(trials["is_practice"].to_numpy(), ~bank.analysed[r].ravel())
        table = success_table(trials)
        assert list(table.columns) == list(bank.conditions)
        np.testing.assert_array_equal(table.to_numpy(), rates[r])


def test_percentile_of_is_mid_rank():
    v = np.array([10.0, 20, 20, 30])
    assert percentile_of(v, 20) == 50.0
    assert percentile_of(v, 5) == 0.0 and percentile_of(v, 40) == 100.0


def test_parallel_bank_equals_serial():
    study = paper_study()
    serial = build_bank(study, 6, 2)
    for workers, chunk in ((2, None), (2, 1), (3, 4)):
        par = build_bank(study, 6, 2, workers=workers, chunk_size=chunk)
        for k in ("z", "stim_n", "u", "cond", "analysed"):
            np.testing.assert_array_equal(getattr(par, k), getattr(serial, k))


def test_the_calibrated_study_is_the_shipped_protocol():
    """calibrate simulates protocols/paper.yaml (the paper's PI, as published) without its
    practice trials (not analysed); protocols/paper_psychoclick_controller.yaml differs from
    it only in the controller's two feed-forwards."""
    from pathlib import Path

    from psychoclick.device.trial_spec import CONTROLLERS
    from psychoclick.experiment.protocol import load_study

    root = Path(__file__).resolve().parents[2] / "protocols"
    published, _ = load_study(root / "paper.yaml")
    ours, _ = load_study(root / "paper_psychoclick_controller.yaml")
    study = paper_study()
    assert dict(published.conditions) == dict(study.conditions)
    assert replace(published.design, practice=()) == study.design
    assert published.population == study.population and published.finger == study.finger
    assert {s.controller for s in published.conditions.values()} == {CONTROLLERS["paper"]}
    assert {s.controller for s in ours.conditions.values()} == {CONTROLLERS["psychoclick"]}
    assert {k: replace(s, controller=CONTROLLERS["paper"]) for k, s in ours.conditions.items()
            } == dict(published.conditions)
