"""Response times of a session with a person: medians and IQRs per condition (issue 24 item 6)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.report import report
from analysis.synthetic import session_rows, write_session

PARTICIPANTS = ["P01", "P02", "P03", "P04"]


def _human_session(directory: Path) -> Path:
    rows = session_rows(participants=PARTICIPANTS, seed=4)
    rng = np.random.default_rng(9)
    # log-normal times, 'no' slower than 'yes'; a few practice and one missing time
    rt = np.exp(rng.normal(np.log(0.8), 0.4, len(rows))) * np.where(
        rows["response"] == "no", 1.3, 1
    )
    rows["response_key"] = rows["response"].str[0]
    rows["rt_s"] = [f"{v:.4f}" for v in rt]
    rows.loc[5, "rt_s"] = ""
    return write_session(directory, rows)


def test_a_human_session_reports_median_and_iqr_per_condition(tmp_path: Path) -> None:
    session = _human_session(tmp_path / "human-20260101T000000Z")
    result = report([session], bootstrap=20)
    times = result.stats["response_times"]
    raw = pd.read_csv(session / "trials.csv")
    raw = raw[~raw["is_practice"]]
    assert times["n_without_rt"] == int(raw["rt_s"].isna().sum()) == 1
    for row in times["per_condition"]:
        values = raw.loc[raw["condition"] == row["condition"], "rt_s"].dropna()
        assert row["n"] == len(values)
        assert row["median_s"] == pytest.approx(values.median())
        assert (row["q1_s"], row["q3_s"]) == pytest.approx(tuple(np.percentile(values, [25, 75])))
        no = raw.loc[(raw["condition"] == row["condition"]) & (raw["response"] == "no"), "rt_s"]
        assert row["no"]["median_s"] == pytest.approx(no.dropna().median())
        medians = raw[raw["condition"] == row["condition"]].groupby("participant")["rt_s"].median()
        assert row["median_of_participant_medians_s"] == pytest.approx(medians.median())
    assert len(times["per_participant"]) == len(PARTICIPANTS) * 3
    page = result.files["report.md"].read_text(encoding="utf-8")
    assert "## Response times" in page and "Median of participants' medians (s)" in page
    assert "rt_s" not in page


def test_a_model_session_has_no_response_times(tmp_path: Path) -> None:
    rows = session_rows(participants=PARTICIPANTS, seed=4).assign(rt_s="", response_key="")
    result = report([write_session(tmp_path / "model-20260101T000000Z", rows)], bootstrap=20)
    assert result.stats["response_times"] is None
    assert "Response times" not in result.files["report.html"].read_text(encoding="utf-8")
