"""The model's predictions for the shipped protocols (issue 24 item 7): reproducible from one
command, made for the protocols as they are, and placed in the report of a session of them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from analysis.prediction import read_prediction
from analysis.report import report
from psychoclick.experiment.protocol import load_protocol
from psychoclick.session.runner import run_session
from psychoclick.simulate import predictions

ROOT = Path(__file__).resolve().parents[2]
STALE = (f"the shipped predictions are stale: regenerate them with `{predictions.COMMAND}` "
         f"(README, 'Where a result stands')")


def test_every_shipped_protocol_with_a_fixed_design_has_its_prediction():
    names = sorted(path.stem for path in predictions.shipped_files())
    assert names == sorted(load_protocol(ROOT / p).name for p in predictions.SHIPPED)


@pytest.mark.parametrize("protocol", predictions.SHIPPED)
def test_a_shipped_prediction_is_the_one_its_command_writes(protocol):
    """Made for the protocol as it is (fingerprint), by the documented settings, and its first
    replications recomputed equal (replication r depends only on its seed)."""
    resolved = load_protocol(ROOT / protocol)
    path = predictions.PREDICTIONS_DIR / f"{resolved.name}.json"
    stored = json.loads(path.read_text(encoding="utf-8"))
    assert stored["fingerprint"] == predictions.fingerprint(resolved), STALE
    assert (stored["replicates"], stored["seed"]) == (predictions.REPLICATES, predictions.SEED)
    assert stored["command"] == predictions.COMMAND
    again = predictions.predict(ROOT / protocol, replicates=6, seed=stored["seed"], workers=1)
    for condition, by_statistic in again["statistics"].items():
        for statistic, values in by_statistic.items():
            first = stored["statistics"][condition][statistic][:6]
            assert values == first, (STALE, condition, statistic)
    read_prediction(path)  # and the report can read it


def test_the_command_is_deterministic(tmp_path):
    for out in ("a", "b"):
        predictions.main(["--protocol", str(ROOT / "protocols" / "paper.yaml"),
                          "--replicates", "4", "--workers", "1", "--out", str(tmp_path / out)])
    assert (tmp_path / "a" / "paper.json").read_bytes() == (tmp_path / "b" / "paper.json").read_bytes()


SMALL = """name: small_prediction
seed: 11
participants: {count: 4}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
  C2: {bending_on: f2}
design: {repetitions: 3, order: random}
"""


def test_a_session_of_the_protocol_is_placed_in_its_prediction(tmp_path):
    protocol = tmp_path / "small.yaml"
    protocol.write_text(SMALL)
    document = predictions.predict(protocol, replicates=30, seed=0, workers=1)
    prediction = predictions.write(document, tmp_path / "predictions")
    # Another seed is the same study: the prediction applies.
    session = run_session(protocol, out=tmp_path / "s", progress=False, seed=5).path
    result = report([session], bootstrap=20, predictions=[prediction])
    placed = result.stats["prediction"]
    assert placed["protocol"] == "small_prediction" and placed["replicates"] == 30
    assert [(r["condition"], r["statistic"]) for r in placed["rows"]] == [
        (c, s) for c in ("C0", "C1", "C2") for s in ("median_pct", "std_pct", "mean_pct")
    ]
    table = {row["condition"]: row for row in result.stats["table1"]}
    for row in placed["rows"]:
        values = np.asarray(document["statistics"][row["condition"]][row["statistic"]])
        assert row["observed"] == table[row["condition"]][row["statistic"]]
        assert row["q95"] == pytest.approx(np.quantile(values, 0.95))
    assert "Where the results stand" in result.files["report.md"].read_text(encoding="utf-8")

    # A session of a changed protocol is not placed in it, and the report says why.
    changed = tmp_path / "changed.yaml"
    changed.write_text(SMALL.replace("conditions:", "stimulus: {f1_n: 0.5}\nconditions:"))
    other = run_session(changed, out=tmp_path / "o", progress=False).path
    result = report([other], bootstrap=20, predictions=[prediction])
    assert result.stats["prediction"] is None
    assert any("differs from the protocol it was made for" in n for n in result.stats["notes"])
