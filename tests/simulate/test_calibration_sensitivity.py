"""The sensitivity of the predicted Table 1 to the model's estimates (docs/model.md), on a
few replications: common random numbers make the changes exact where the physics says so."""

import json

import numpy as np
import pytest

from psychoclick.cli.main import main
from psychoclick.simulate.calibration import paper_study
from psychoclick.simulate.sensitivity import (
    ESTIMATES,
    largest_effects,
    plot_sensitivity,
    replications_needed,
    sensitivity,
)

BY_NAME = {e.field: e for e in ESTIMATES}


@pytest.fixture(scope="module")
def report():
    ests = [BY_NAME[f] for f in ("lateral_gain", "shear_coefficient", "friction_reduction",
                                 "width_log_sd")]
    calls = []
    rep = sensitivity(paper_study(), 3, 7, factors=(0.5, 1.0, 1.5), estimates=ests,
                      progress=calls.append)
    rep["progress"] = sum(calls)
    rep["needed"] = replications_needed(3, (0.5, 1.0, 1.5), ests)
    return rep


def _delta(report, field, factor):
    return next(r["delta"] for r in report["variants"]
                if r["field"] == field and r["factor"] == factor)


def test_unscaled_estimates_change_nothing(report):
    """Factor 1 simulates the same replications again: the prediction is the baseline's."""
    for field in ("lateral_gain", "shear_coefficient", "friction_reduction", "width_log_sd"):
        assert all(v == 0 for d in _delta(report, field, 1.0).values() for v in d.values())


def test_the_lateral_push_moves_c1_only(report):
    """Bending alone is a standing wave (no push) and C0 has no drive: k changes C1 only,
    and a smaller push can only lower C1 (same presses, same answer uniforms)."""
    for factor in (0.5, 1.5):
        d = _delta(report, "lateral_gain", factor)
        assert d["C2"] == {"median": 0.0, "mean": 0.0} and d["C0"] == {"median": 0.0, "mean": 0.0}
    assert _delta(report, "lateral_gain", 0.5)["C1"]["mean"] <= 0


def test_more_stored_shear_is_more_c2(report):
    """C2's stimulus is the released shear c_s F_N (1 - mu/mu0): larger c_s, larger events
    in every trial, so (common random numbers) never fewer yes."""
    lo, hi = _delta(report, "shear_coefficient", 0.5), _delta(report, "shear_coefficient", 1.5)
    assert lo["C2"]["mean"] < 0 < hi["C2"]["mean"]
    assert lo["C0"] == hi["C0"] == {"median": 0.0, "mean": 0.0}


def test_values_are_clipped_and_reported(report):
    row = next(r for r in report["variants"]
               if r["field"] == "friction_reduction" and r["factor"] == 1.5)
    assert row["baseline_value"] == pytest.approx(0.8) and row["value"] == 1.0


def test_progress_counts_every_simulated_replication(report):
    # 1 baseline + 3 physics estimates x 3 factors; width_log_sd reuses the baseline bank
    assert report["needed"] == 3 * (1 + 3 * 3) == report["progress"]


def test_figure_and_largest_effects(report, tmp_path):
    import matplotlib.image as mpimg

    top = largest_effects(report, 3)
    assert len(top) == 3 and abs(top[0][3]) >= abs(top[1][3]) >= abs(top[2][3])
    path = plot_sensitivity(report, tmp_path / "s.png")
    img = mpimg.imread(path)
    assert img.shape[0] > 200 and img.shape[1] > 600


def test_sensitivity_cli(tmp_path, capsys):
    assert main(["calibrate", "--sensitivity", "--replicates", "1", "--seed", "2",
                 "--workers", "1", "--out", str(tmp_path)]) == 0
    rep = json.loads((tmp_path / "sensitivity.json").read_text())
    assert (tmp_path / "sensitivity.png").stat().st_size > 10_000
    assert {r["field"] for r in rep["variants"]} == {e.field for e in ESTIMATES}
    assert len(rep["variants"]) == 2 * len(ESTIMATES) and rep["replicates"] == 1
    assert set(rep["baseline"]) == {"C0", "C1", "C2"}
    assert np.isfinite([d for r in rep["variants"] for c in r["delta"].values()
                        for d in c.values()]).all()
    assert "largest effects" in capsys.readouterr().out
    assert main(["calibrate", "--sensitivity", "--check", "--out", str(tmp_path / "x")]) == 1
    assert "--sensitivity takes neither --check" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
