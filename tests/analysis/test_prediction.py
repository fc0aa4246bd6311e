"""analysis/prediction.py: design fingerprints, prediction files and where a value stands."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from analysis.errors import ReportError
from analysis.prediction import (
    SCHEMA,
    matching_prediction,
    protocol_fingerprint,
    read_prediction,
    where_it_stands,
)
from psychoclick.record.protocol import design_fingerprint

PROTOCOL = """# resolved from protocols/x.yaml (sha256 0)
name: x
description: one
seed: 7
participants: {count: 10}
conditions: {C1: {f1_n: 0.4}}
reference: {source: Paper, table: {C1: {median_pct: 100}}}
"""


def test_the_fingerprint_leaves_out_seed_description_reference_and_formatting(tmp_path: Path):
    a, b, c = tmp_path / "a.yaml", tmp_path / "b.yaml", tmp_path / "c.yaml"
    a.write_text(PROTOCOL)
    b.write_text(
        PROTOCOL.replace("seed: 7", "seed: 8")
        .replace("one", "two")
        .replace("Paper", "P")
        .replace("{count: 10}", "\n  count: 10")
        .replace("# resolved", "# copied")
    )
    c.write_text(PROTOCOL.replace("f1_n: 0.4", "f1_n: 0.5"))
    assert protocol_fingerprint(a) == protocol_fingerprint(b) != protocol_fingerprint(c)
    assert protocol_fingerprint(tmp_path / "missing.yaml") is None
    assert design_fingerprint({"name": "x", "seed": 1}) == design_fingerprint({"name": "x"})


def _prediction(tmp_path: Path, values: dict, **extra) -> Path:
    document = {
        "schema": SCHEMA,
        "protocol": "x",
        "fingerprint": "f" * 64,
        "replicates": 20,
        "participants": 10,
        "seed": 0,
        "command": "python -m psychoclick.simulate.predictions",
        "statistics": values,
    } | extra
    path = tmp_path / "x.json"
    path.write_text(json.dumps(document))
    return path


def test_where_a_value_stands_among_the_replications(tmp_path: Path):
    std = list(np.linspace(2.0, 16.0, 20))  # q95 15.3
    median = [100.0] * 14 + [95.0] * 6
    path = _prediction(tmp_path, {"C1": {"median_pct": median, "std_pct": std, "mean_pct": std}})
    prediction = read_prediction(path)
    placed = where_it_stands(
        prediction, [{"condition": "C1", "median_pct": 100.0, "std_pct": 19.3, "mean_pct": 2.0}]
    )
    rows = {r["statistic"]: r for r in placed["rows"]}
    # A median tied with 14 of 20: mid-rank percentile 30 + 35; as high as 70 % of them.
    assert rows["median_pct"]["percentile"] == pytest.approx(65.0)
    assert rows["median_pct"]["position"] == "within"
    # Above every replication: beyond the 95th percentile.
    assert rows["std_pct"]["fraction_at_or_above"] == 0.0
    assert rows["std_pct"]["position"] == "above"
    assert rows["std_pct"]["q95"] == pytest.approx(np.quantile(std, 0.95))
    # The lowest value, tied with one replication of 20: 5 % as low is not below 5 %.
    assert rows["mean_pct"]["fraction_at_or_below"] == pytest.approx(0.05)
    assert rows["mean_pct"]["position"] == "within"
    assert placed["n_outside"] == 1 and placed["expected_outside"] == pytest.approx(0.3)


def test_a_prediction_applies_to_one_session_of_its_protocol_only(tmp_path: Path):
    one = {"median_pct": [1.0] * 20, "std_pct": [1.0] * 20, "mean_pct": [1.0] * 20}
    prediction = read_prediction(_prediction(tmp_path, {"C1": one}))
    assert matching_prediction([prediction], ["f" * 64], ["x"]) == (prediction, None)
    # pooled sessions are a larger study than the one simulated
    assert matching_prediction([prediction], ["f" * 64, "f" * 64], ["x"]) == (None, None)
    found, note = matching_prediction([prediction], ["e" * 64], ["x"])
    assert found is None and "differs from the protocol it was made for" in note
    assert matching_prediction([prediction], ["e" * 64], ["y"]) == (None, None)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"schema": "other"}, "'schema' must be 'psychoclick-prediction/1'"),
        ({"replicates": "20"}, "'replicates' must be an integer"),
        ({"statistics": {"C1": {"median_pct": [1.0]}}}, "must hold 20 finite numbers"),
    ],
)
def test_a_bad_prediction_file_names_file_and_field(tmp_path: Path, change, message):
    one = {"median_pct": [1.0] * 20, "std_pct": [1.0] * 20, "mean_pct": [1.0] * 20}
    path = _prediction(tmp_path, {"C1": one}, **change)
    with pytest.raises(ReportError, match=message):
        read_prediction(path)
