"""End-to-end: report() and the ``psychoclick report`` CLI on small synthetic sessions."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.cli import main
from analysis.errors import ReportError, ReportWarning
from analysis.report import report
from analysis.synthetic import session_rows, write_session
from analysis.table import TABLE1_COLUMNS

PARTICIPANTS = [f"P{i:02d}" for i in range(1, 11)]
BOOTSTRAP = 200  # keeps each report well under a second


def _strict_json(path: Path) -> dict:
    """Parse as a strict JSON reader would: NaN / Infinity are errors."""

    def reject(constant: str) -> None:
        raise ValueError(f"non-JSON constant {constant} in {path}")

    return json.loads(path.read_text(encoding="utf-8"), parse_constant=reject)


@pytest.fixture
def session(tmp_path: Path) -> Path:
    return write_session(
        tmp_path / "paper-20260101T000000Z", session_rows(participants=PARTICIPANTS, seed=3)
    )


def test_full_report_writes_every_output(session: Path) -> None:
    result = report([session], bootstrap=BOOTSTRAP)
    out = session / "report"
    assert result.out_dir == out
    for name in [
        "table1.csv",
        "per_participant.csv",
        "glmm.csv",
        "pairwise.csv",
        "sdt.csv",
        "stats.json",
        "report.html",
        "report.md",
        "figure13.png",
        "figure13.svg",
    ]:
        assert (out / name).is_file(), name
        assert name in result.files
    assert not (out / "psychometric.csv").exists()  # not a parametric protocol

    table = pd.read_csv(out / "table1.csv")
    assert tuple(table.columns) == TABLE1_COLUMNS
    assert list(table["condition"]) == ["C0", "C1", "C2"]  # protocol order


def test_table1_matches_a_direct_computation_from_trials_csv(session: Path) -> None:
    report([session], bootstrap=BOOTSTRAP)
    raw = pd.read_csv(session / "trials.csv")
    raw = raw[~raw["is_practice"]]
    success = np.where(raw["is_catch"], raw["response"] == "no", raw["response"] == "yes")
    pct = 100 * raw.assign(s=success).groupby(["condition", "participant"])["s"].mean()
    table = pd.read_csv(session / "report" / "table1.csv").set_index("condition")
    for condition, values in pct.groupby(level="condition"):
        assert table.loc[condition, "median_pct"] == pytest.approx(values.median())
        assert table.loc[condition, "std_pct"] == pytest.approx(values.std(ddof=1))
        assert table.loc[condition, "q1_pct"] == pytest.approx(np.percentile(values, 25))
        assert table.loc[condition, "n_participants"] == 10


def test_stats_json_is_strict_json_with_provenance(session: Path) -> None:
    result = report([session], bootstrap=BOOTSTRAP)
    stats = _strict_json(session / "report" / "stats.json")
    assert stats == result.stats
    (source,) = stats["provenance"]
    digest = hashlib.sha256((session / "trials.csv").read_bytes()).hexdigest()
    assert source["trials_sha256"] == digest
    assert source["session"]["status"] == "complete"
    assert stats["protocol"] == {"names": ["paper-table1"], "seeds": [0]}
    assert {"numpy", "scipy", "pandas", "statsmodels", "matplotlib", "python"} <= set(
        stats["software"]
    )
    assert stats["omnibus"]["method"] == "Cochran's Q"
    # item 9 of issue 24: the stimulus conditions among themselves, C0 through d'
    assert [(r["condition_a"], r["condition_b"]) for r in stats["pairwise"]] == [("C1", "C2")]
    glmm = stats["glmm"]
    assert glmm["computed"] and glmm["conditions"] == ["C1", "C2"]
    assert {"log_likelihood", "n_agq", "formula", "singular"} <= set(glmm)
    assert [c["condition_a"] + c["condition_b"] for c in glmm["contrasts"]] == ["C1C2"]
    assert stats["sdt"]["false_alarms"]["conditions"] == ["C0"]
    assert stats["gee"]["computed"] or "separation" in stats["gee"]["reason"]
    assert list(stats["reference"]["table"]) == ["C0", "C1", "C2"]  # the data's order
    assert [row["condition"] for row in stats["reference"]["comparison"]][:2] == ["C0", "C0"]


def test_documents_name_protocol_seed_versions_and_provenance(session: Path) -> None:
    report([session], bootstrap=BOOTSTRAP)
    digest = hashlib.sha256((session / "trials.csv").read_bytes()).hexdigest()
    for name in ("report.md", "report.html"):
        text = (session / "report" / name).read_text(encoding="utf-8")
        assert "paper-table1" in text and "seed 0" in text
        assert digest in text
        assert "statsmodels" in text and "Paper Table 1" in text
        # session.json read into words, not echoed key by key
        assert "2026-01-01T00:00:00Z to 2026-01-01T00:30:00Z" in text
        assert "started_utc" not in text.replace("\\_", "_")
        assert text.count("statsmodels") == 1  # one row per package: versions shown once
    markdown = (session / "report" / "report.md").read_text(encoding="utf-8")
    assert "](figure13.png)" in markdown


def test_html_is_self_contained_and_printable(session: Path) -> None:
    report([session], bootstrap=BOOTSTRAP)
    page = (session / "report" / "report.html").read_text(encoding="utf-8")
    assert "@media print" in page
    assert "<script" not in page
    sources = re.findall(r'src="([^"]*)"', page)
    assert sources and all(s.startswith("data:image/svg+xml;base64,") for s in sources)
    links = re.findall(r'href="([^"]*)"', page)
    assert links and all(link.startswith("#") for link in links)  # the table of contents
    assert not re.search(r"https?://", page.replace("http://www.w3.org/", ""))


def test_reports_are_deterministic(session: Path, tmp_path: Path) -> None:
    report([session], out=tmp_path / "a", bootstrap=BOOTSTRAP)
    report([session], out=tmp_path / "b", bootstrap=BOOTSTRAP)
    for name in ("stats.json", "report.md", "report.html", "figure13.svg", "table1.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name


def test_pooled_sessions(tmp_path: Path) -> None:
    day1 = write_session(tmp_path / "day1", session_rows(participants=PARTICIPANTS[:5], seed=1))
    day2 = write_session(tmp_path / "day2", session_rows(participants=PARTICIPANTS[:5], seed=2))
    result = report([day1, day2], bootstrap=BOOTSTRAP)
    assert result.out_dir == day1 / "report"
    assert len(result.stats["provenance"]) == 2
    assert result.stats["data"]["n_analysed"] == 2 * 5 * 30
    assert set(result.table1["n_participants"]) == {5}
    assert result.stats["omnibus"]["n_blocks"] == 5 * 20  # 20 repetitions each after pooling


def test_trials_csv_only_directory(tmp_path: Path) -> None:
    directory = tmp_path / "elsewhere"
    directory.mkdir()
    rows = session_rows(participants=PARTICIPANTS[:4], repetitions=5, practice=0, seed=4)
    rows[["participant", "condition", "response"]].to_csv(directory / "trials.csv", index=False)
    result = report([directory], formats=("md",), bootstrap=BOOTSTRAP)
    assert result.stats["protocol"]["names"] == []
    assert result.stats["data"]["catch_sources"] == ["default (C0 is the catch condition)"]
    assert result.stats["reference"] is None
    assert (directory / "report" / "report.md").is_file()
    assert not (directory / "report" / "report.html").exists()


def test_participant_at_100_percent_everywhere(tmp_path: Path) -> None:
    rows = session_rows(participants=PARTICIPANTS[:6], seed=5)
    perfect = rows["participant"] == "P01"
    rows.loc[perfect, "response"] = np.where(rows.loc[perfect, "is_catch"], "no", "yes")
    result = report([write_session(tmp_path / "s", rows)], bootstrap=BOOTSTRAP)
    p01 = [r for r in result.stats["per_participant"] if r["participant"] == "P01"]
    assert all(r["success_rate"] == 1.0 and r["wilson_high"] == 1.0 for r in p01)
    d_primes = [r["d_prime"] for r in result.stats["sdt"]["per_participant"]]
    assert all(d is not None and np.isfinite(d) for d in d_primes)


def test_everyone_at_100_percent_everywhere(tmp_path: Path) -> None:
    rows = session_rows(participants=PARTICIPANTS[:3], repetitions=4, seed=6)
    rows["response"] = np.where(rows["is_catch"], "no", "yes")
    result = report([write_session(tmp_path / "s", rows)], bootstrap=BOOTSTRAP)
    assert result.stats["omnibus"]["p_value"] == 1.0
    assert all(r["wilcoxon_p"] == 1.0 for r in result.stats["pairwise"])
    assert not result.stats["gee"]["computed"]
    assert set(result.table1["std_pct"]) == {0.0}


def test_condition_missing_for_one_participant(tmp_path: Path) -> None:
    rows = session_rows(participants=PARTICIPANTS[:6], seed=7)
    rows = rows[~((rows["participant"] == "P03") & (rows["condition"] == "C2"))]
    result = report([write_session(tmp_path / "s", rows)], bootstrap=BOOTSTRAP)
    # two stimulus conditions: no Friedman test (the pairwise Wilcoxon is the omnibus)
    assert result.stats["omnibus"]["method"] is None
    assert "Friedman needs three or more conditions" in result.stats["omnibus"]["reason"]
    # the GLMM takes unbalanced data as they are: P03's C1 trials count
    assert result.stats["glmm"]["computed"] and result.stats["glmm"]["n_participants"] == 6
    assert any("P03 has no trials in C2" in note for note in result.stats["notes"])
    assert result.table1.set_index("condition").loc["C2", "n_participants"] == 5


def test_single_participant(tmp_path: Path) -> None:
    rows = session_rows(participants=["P01"], seed=8)
    result = report([write_session(tmp_path / "s", rows)], bootstrap=BOOTSTRAP)
    assert all(row["std_pct"] is None for row in result.stats["table1"])
    assert not result.stats["gee"]["computed"]
    assert result.stats["omnibus"]["method"] == "Cochran's Q"  # over the repetitions
    _strict_json(tmp_path / "s" / "report" / "stats.json")


def test_unreadable_responses_are_counted_in_stats_json(tmp_path: Path) -> None:
    rows = session_rows(participants=PARTICIPANTS[:4], seed=9)
    analysed = rows.index[~rows["is_practice"]]
    rows.loc[analysed[:3], "response"] = ""
    rows.loc[analysed[3], "response"] = "timeout"
    directory = write_session(tmp_path / "s", rows)
    with pytest.warns(ReportWarning, match=r"dropped 4 of 120 analysed trial\(s\)"):
        result = report([directory], bootstrap=BOOTSTRAP)
    stats = _strict_json(directory / "report" / "stats.json")
    assert stats["data"]["n_unreadable_response_dropped"] == 4
    assert stats["data"]["n_analysed"] == 116
    assert any("dropped 4 of 120" in note for note in stats["notes"])
    assert result.warnings and "dropped 4" in result.warnings[0]


def test_missing_and_empty_trials_csv_raise_naming_the_file(tmp_path: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ReportError, match=re.escape(str(empty / "trials.csv"))):
        report([empty])
    (empty / "trials.csv").write_text("", encoding="utf-8")
    with pytest.raises(ReportError, match="file is empty"):
        report([empty])
    assert not (empty / "report").exists()


def test_unknown_format_is_an_error(session: Path) -> None:
    with pytest.raises(ReportError, match="unknown report format"):
        report([session], formats=("pdf",))


def test_parametric_protocol_gets_psychometric_fits(tmp_path: Path) -> None:
    rng = np.random.default_rng(10)
    levels = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    rows = []
    for participant, threshold in [("P1", 0.25), ("P2", 0.3), ("P3", 0.35)]:
        for _ in range(8):
            for level in levels:
                p_yes = 0.03 + 0.95 / (1 + np.exp(-(level - threshold) / 0.04))
                rows.append((participant, "C1", level, "u_b_m_s", rng.random() < p_yes))
            rows.append((participant, "C0", np.nan, "", rng.random() < 0.03))
    frame = pd.DataFrame(
        rows, columns=["participant", "condition", "stimulus_level", "stimulus_parameter", "yes"]
    )
    frame["response"] = np.where(frame.pop("yes"), "yes", "no")
    directory = tmp_path / "parametric"
    directory.mkdir()
    frame.to_csv(directory / "trials.csv", index=False)
    result = report([directory], bootstrap=BOOTSTRAP, sigmoid="logistic")
    fits = result.stats["psychometric"]["fits"]
    assert [f["participant"] for f in fits] == ["pooled", "P1", "P2", "P3"]
    assert all(f["stimulus_parameter"] == "u_b_m_s" and f["sigmoid"] == "logistic" for f in fits)
    assert 0.2 < fits[0]["threshold"] < 0.4
    assert fits[0]["threshold_ci_low"] <= fits[0]["threshold"] <= fits[0]["threshold_ci_high"]
    for name in ("psychometric.csv", "psychometric.png", "psychometric.svg"):
        assert (directory / "report" / name).is_file()
    assert "Psychometric functions" in (directory / "report" / "report.md").read_text(
        encoding="utf-8"
    )


def test_cli_writes_the_report(
    session: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cli-out"
    assert main([str(session), "--out", str(out), "--format", "md", "--bootstrap", "100"]) == 0
    assert (out / "report.md").is_file() and not (out / "report.html").exists()
    assert "report written to" in capsys.readouterr().out
    assert _strict_json(out / "stats.json")["analysis"]["bootstrap"] == 100


def test_cli_default_out_and_errors(
    session: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([str(session), "--bootstrap", "100"]) == 0
    assert (session / "report" / "report.html").is_file()
    capsys.readouterr()
    assert main([str(tmp_path / "missing")]) == 1
    assert "psychoclick report: error:" in capsys.readouterr().err
    assert main([str(session), "--format", "pdf"]) == 2
    assert main([]) == 2
    assert main(["--help"]) == 0
    assert "psychoclick report" in capsys.readouterr().out
