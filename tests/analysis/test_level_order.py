"""Parametric levels sort by value (issue 17): conditions, tables and fits; labels in figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from scipy import special

from analysis.figures import psychometric_figure
from analysis.io import load_sessions, natural_key
from analysis.parametric import fit_parametric
from analysis.table import participant_rates, table1

LEVELS = (0.1, 0.2, 0.3, 0.4, 0.05, 0.15)  # the order a text sort gave


def test_natural_key_compares_numbers_by_value() -> None:
    names = ["C1@0.1", "C1@0.2", "C1@0.05", "C1@0.15", "C0", "C1@-90", "C1@-45", "P10", "P2"]
    assert sorted(names, key=natural_key) == [
        "C0",
        "C1@-90",
        "C1@-45",
        "C1@0.05",
        "C1@0.1",
        "C1@0.15",
        "C1@0.2",
        "P2",
        "P10",
    ]


def _session(directory: Path) -> Path:
    rng = np.random.default_rng(3)
    rows = []
    for participant in ("P1", "P2", "P10"):
        index = 0
        for _ in range(12):
            for level in LEVELS:
                p_yes = 0.03 + 0.95 * special.ndtr((np.log(level) - np.log(0.15)) / 0.5)
                rows.append((participant, index, f"C1@{level:g}", False, "u_b_m_s", level, p_yes))
                index += 1
            rows.append((participant, index, "C0", True, "", np.nan, 0.03))
            index += 1
    frame = pd.DataFrame(
        rows,
        columns=[
            "participant",
            "trial_index",
            "condition",
            "is_catch",
            "stimulus_parameter",
            "stimulus_level",
            "p",
        ],
    )
    frame["response"] = np.where(rng.random(len(frame)) < frame.pop("p"), "yes", "no")
    directory.mkdir()
    frame.to_csv(directory / "trials.csv", index=False)
    # As psychoclick writes it: the protocol names C1, the trials its levels C1@<level>.
    (directory / "protocol.yaml").write_text(
        "name: levels\nseed: 1\nconditions:\n  C1: {}\n  C0: {catch: true}\n", encoding="utf-8"
    )
    return directory


def test_levels_take_their_condition_s_place_in_numeric_order(tmp_path: Path) -> None:
    dataset = load_sessions([_session(tmp_path / "s")])
    expected = tuple(f"C1@{level:g}" for level in sorted(LEVELS)) + ("C0",)
    assert dataset.conditions == expected
    rates = participant_rates(dataset.trials, dataset.conditions)
    assert tuple(rates.loc[rates["participant"] == "P1", "condition"]) == expected
    assert tuple(table1(rates, dataset.conditions)["condition"]) == expected

    result = fit_parametric(
        dataset.trials,
        dataset.conditions,
        sigmoid="normal",
        bootstrap=50,
        seed=np.random.SeedSequence(0),
    )
    assert [row["participant"] for row in result.rows] == ["pooled", "P1", "P2", "P10"]
    for row in result.rows:
        assert row["scale"] == "log" and row["parameter_label"] == "U_B (m/s)"
        assert isinstance(row["not_identified"], list)
        assert row["threshold_ci_low"] >= 0 and row["width_ci_low"] >= 0
    (panel,) = result.panels
    assert list(panel.levels) == sorted(LEVELS)
    files = psychometric_figure(result.panels, tmp_path)
    assert files.png.stat().st_size > 0 and files.svg.stat().st_size > 0
