"""Power analysis (issues 16 and 24): the report's tests on every replication (checked
against analysis.mixed_model and analysis.inference.pairwise_tests on the same trials),
nested participant counts, chunking that changes nothing, the grid, Clopper-Pearson,
adaptive precision and the command."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from psychoclick.errors import ParameterError, ProtocolError
from psychoclick.simulate.calibration import answers, build_bank, paper_study
from psychoclick.simulate.executors import local
from psychoclick.simulate.pair_tests import (
    clopper_pearson,
    concat,
    is_balanced,
    pair_tests,
    report_pairs,
)
from psychoclick.simulate.power import PowerSettings, power
from psychoclick.simulate.power_grid import grid_label, grid_points, load_grid, parse_grid
from psychoclick.simulate.replicate import with_participants

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "protocols" / "paper.yaml"


@pytest.fixture(scope="module")
def study():
    return with_participants(paper_study(), 5)


@pytest.fixture(scope="module")
def tests(study):
    return pair_tests(study, 3, 0, 3, (3, 5), True)


def _report_tables(study, seed, r, n):
    """The trials and rates the report would read from a session of replication r (its
    first n participants): analysis.io's columns, analysis.table's rates."""
    from analysis.table import participant_rates

    bank = build_bank(study, 1, seed, start=r)
    _, yes = answers(bank, study.population)
    names = list(study.conditions)
    rows = []
    for p in range(n):
        for k in np.flatnonzero(bank.analysed[0, p]):
            c = int(bank.cond[0, p, k])
            catch = bool(bank.catch[c])
            y = bool(yes[0, p, k])
            rows.append({"participant": study.participant_ids[p], "condition": names[c],
                         "is_catch": catch, "response_yes": y, "success": y != catch})
    trials = pd.DataFrame(rows)
    trials["repetition"] = trials.groupby(["participant", "condition"], sort=False).cumcount()
    return trials, participant_rates(trials, names)


def test_every_p_value_is_the_reports(study, tests):
    """The report's GLMM (analysis.mixed_model) and pairwise_tests on the same trials give
    the same likelihood-ratio, McNemar and Wilcoxon p-values (Holm), rank-biserial r and
    mean difference, for every replication and N: the power is that of the report's own
    tests. The report compares the stimulus conditions only (issue 24, item 9)."""
    from analysis.inference import is_balanced as report_balanced
    from analysis.inference import pairwise_tests
    from analysis.mixed_model import Counts, analyse_conditions, condition_tests

    names = list(study.conditions)
    family, compared = report_pairs(study)
    assert family == [("C1", "C2")] and compared == [("C1", "C2")]
    stimulus = ["C1", "C2"]
    for r in range(3):
        for j, n in enumerate((3, 5)):
            trials, rates = _report_tables(study, 3, r, n)
            ids = study.participant_ids[:n]
            glmm = condition_tests(Counts.from_trials(trials, stimulus, ids))
            assert tests.glmm_p[r, j, 0] == glmm.pair_p[0, 0]
            assert tests.glmm_p_holm[r, j, 0] == glmm.pair_p_holm[0, 0]
            assert tests.glmm_slopes[r, j] == (glmm.structure[0] == "slopes")
            if r == 0 and j == 1:  # and the numbers the report prints
                printed = analyse_conditions(trials, names, ["C0"], ids)
                assert printed["contrasts"][0]["p_holm"] == glmm.pair_p_holm[0, 0]
            stimulus_rates = rates[rates["condition"].isin(stimulus)]
            balanced = report_balanced(stimulus_rates, ids, stimulus)
            assert balanced and is_balanced(study)
            got = pairwise_tests(trials, rates, stimulus, balanced=True,
                                 rng=np.random.default_rng(0), n_bootstrap=10)
            row = got[(got.condition_a == "C1") & (got.condition_b == "C2")].iloc[0]
            assert tests.mcnemar_p[r, j, 0] == row.mcnemar_p
            assert tests.mcnemar_p_holm[r, j, 0] == row.mcnemar_p_holm
            # the exact signed-rank sums its ranks in another order: equal to rounding
            assert tests.wilcoxon_p[r, j, 0] == pytest.approx(row.wilcoxon_p, rel=1e-12)
            assert tests.wilcoxon_p_holm[r, j, 0] == pytest.approx(row.wilcoxon_p_holm,
                                                                   rel=1e-12)
            assert tests.rank_biserial[r, j, 0] == pytest.approx(row.rank_biserial, rel=1e-12)
            assert tests.mean_difference_pct[r, j, 0] == pytest.approx(
                100 * row.mean_difference, rel=1e-12)


def test_the_study_with_n_participants_is_the_first_n_of_the_largest(study, tests):
    alone = pair_tests(with_participants(paper_study(), 3), 3, 0, 3, (3,), True)
    for field in ("glmm_p_holm", "wilcoxon_p_holm", "mcnemar_p_holm", "rank_biserial"):
        assert np.array_equal(getattr(alone, field)[:, 0], getattr(tests, field)[:, 0]), field


def test_chunks_join_to_the_whole(study, tests):
    parts = concat([pair_tests(study, 3, 0, 1, (3, 5), True),
                     pair_tests(study, 3, 1, 2, (3, 5), True)])
    for field in tests.__dataclass_fields__:
        assert np.array_equal(getattr(parts, field), getattr(tests, field), equal_nan=True)


def test_clopper_pearson_is_the_exact_interval():
    from scipy.stats import binomtest

    for k, n in ((0, 10), (3, 10), (10, 10), (412, 1000)):
        ci = binomtest(k, n).proportion_ci(0.95, method="exact")
        assert clopper_pearson(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)
    assert clopper_pearson(0, 10)[0] == 0.0 and clopper_pearson(10, 10)[1] == 1.0
    # k = 0 of n: the upper bound solves (1 - p)^n = 0.025
    assert clopper_pearson(0, 20)[1] == pytest.approx(1 - 0.025 ** (1 / 20))


def test_the_grid_is_every_combination_first_axis_slowest():
    axes = parse_grid(["stimulus.f2_n=0.5,0.7", "design.repetitions=5,10"])
    assert [a.values for a in axes] == [(0.5, 0.7), (5, 10)]
    points = grid_points(axes)
    assert points == [{"stimulus.f2_n": 0.5, "design.repetitions": 5},
                      {"stimulus.f2_n": 0.5, "design.repetitions": 10},
                      {"stimulus.f2_n": 0.7, "design.repetitions": 5},
                      {"stimulus.f2_n": 0.7, "design.repetitions": 10}]
    assert grid_label(points[1]) == "stimulus.f2_n=0.5 design.repetitions=10"
    assert grid_points(()) == [{}] and grid_label({}) == "protocol"


@pytest.mark.parametrize("item", ["stimulus.f2_n", "=0.5", "stimulus.f2_n=",
                                  "stimulus.f2_n=0.5,0.5", "stimulus.f2_n=[0.5"])
def test_bad_grid_items_name_themselves(item):
    with pytest.raises(ProtocolError, match="--grid"):
        parse_grid([item])


def test_a_grid_point_the_protocol_refuses_is_one_line_naming_it():
    with pytest.raises(ProtocolError, match=r"grid point stimulus\.f2_n=0\.3") as info:
        load_grid(PAPER, parse_grid(["stimulus.f2_n=0.7,0.3"]))  # f2 below f1 = 0.4 N
    assert "\n" not in str(info.value)


def test_settings_are_checked():
    with pytest.raises(ParameterError, match="participants"):
        PowerSettings(participants=(6, 4), replicates=2, seed=0)
    with pytest.raises(ParameterError, match="participants"):
        PowerSettings(participants=(1, 4), replicates=2, seed=0)
    with pytest.raises(ParameterError, match="alpha"):
        PowerSettings(participants=(4,), replicates=2, seed=0, alpha=1.0)


def test_power_table_and_summary(study):
    grid = load_grid(PAPER, parse_grid(["stimulus.f2_n=0.5,0.7"]))
    settings = PowerSettings(participants=(4, 6), replicates=4, seed=1)
    res = power(grid, settings, executor=local(1))
    t = res.table
    assert len(t) == 2 * 2 * 1  # grid points x N x comparisons
    assert list(t["grid"].unique()) == ["stimulus.f2_n=0.5", "stimulus.f2_n=0.7"]
    assert (t["test"] == "GLMM likelihood ratio").all()
    assert ((t.power_ci_low <= t.power) & (t.power <= t.power_ci_high)).all()
    assert (t.power == t.significant / 4).all()
    # the exact signed-rank test of 4 participants cannot go below p = 1/8
    assert (t[t.participants == 4].power_wilcoxon == 0).all()
    res_again = power(grid, settings, executor=local(1))
    assert res_again.table.equals(t)
    first = res.summary["results"][0]
    assert first["stimulus.f2_n"] == 0.5 and first["condition_a"] == "C1"
    reached = t[(t.grid == first["grid"]) & (t.power >= 0.8)]
    assert first["smallest_n"] == (int(reached.participants.min()) if len(reached) else None)
    # reached at the smallest N tried says N <= 4, not N = 4
    assert first["smallest_n_at_most"] == (first["smallest_n"] == 4)
    assert first["smallest_n_wilcoxon"] in (None, 6)  # its smallest p at N = 4 is 1/8


ADAPTIVE = """name: adaptive_power
seed: 1
participants: {count: 3}
conditions:
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
design:
  adaptive:
    condition: C1
    parameter: u_b_m_s
    procedures:
      q: {method: quest, start_guess: 0.15, start_sd: 0.1, gamma: 0.03, p_threshold: 0.75,
          psychometric: normal, grain: 0.002, range: 0.5, n_trials: 12, min_value: 0.005,
          max_value: 0.5}
"""


def test_adaptive_protocols_give_the_thresholds_precision(tmp_path):
    f = tmp_path / "adaptive.yaml"
    f.write_text(ADAPTIVE)
    grid = load_grid(f, ())
    res = power(grid, PowerSettings(participants=(2, 3), replicates=2, seed=0),
                executor=local(1))
    assert res.kind == "precision"
    t = res.table
    assert list(t.participants) == [2, 3] and (t.procedure == "q").all()
    assert (t.half_width_q50 > 0).all() and (t.relative_half_width_q50 > 0).all()
    assert {"smallest_n", "smallest_n_assured"} <= set(res.summary["results"][0])
    paths = res.write(tmp_path / "out")
    assert [p.name for p in paths] == ["precision.csv", "precision.png", "precision.svg",
                                       "summary.json"]


def test_the_command_writes_its_files(tmp_path, capsys):
    from psychoclick.cli.main import main

    out = tmp_path / "power"
    code = main(["power", str(PAPER), "--participants", "3,4", "--replicates", "2",
                 "--grid", "stimulus.f2_n=0.5,0.7", "--executor", "local:1", "--seed", "4",
                 "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    table = pd.read_csv(out / "power.csv")
    assert len(table) == 4 and set(table.participants) == {3, 4}
    # the smallest N tried reaching the target is an upper bound: "N <= 3", never "N = 3"
    for line in captured.out.splitlines():
        if "GLMM likelihood ratio: N" in line:
            assert "N <= 3" in line or "N = 4" in line, line
    summary = json.loads((out / "summary.json").read_text())
    assert summary["executor"] == "local:1" and summary["seed"] == 4
    assert summary["grid"] == {"stimulus.f2_n": [0.5, 0.7]}
    assert (out / "power.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "power.svg").read_text().lstrip().startswith("<?xml")


@pytest.mark.parametrize(("args", "message"), [
    (["--participants", "1,4"], "argument --participants"),
    (["--participants", "4,4"], "argument --participants"),
    (["--alpha", "1"], "argument --alpha"),
    (["--target-power", "0"], "argument --target-power"),
    (["--executor", "ray://x:1"], "argument --executor"),
])
def test_usage_errors(args, message, tmp_path, capsys):
    from psychoclick.cli.main import main

    base = {"--participants": "4", "--replicates": "2"}
    for k, v in zip(args[::2], args[1::2], strict=True):
        base[k] = v
    argv = ["power", str(PAPER), *[w for kv in base.items() for w in kv],
            "--out", str(tmp_path)]
    assert main(argv) == 2
    assert message in capsys.readouterr().err
