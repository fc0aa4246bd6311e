"""The adaptive report (analysis/adaptive.py) replays a session with psychoclick's own procedures.

analysis has no staircase or QUEST of its own: it builds the session's procedures from its
protocol.yaml (psychoclick.record.protocol, psychoclick.adaptive) and replays each
participant's recorded trials through them. Here a real adaptive session's report is checked
against those classes, exactly: the replayed procedure suggests each level the session
presented, and every reported reversal, threshold and interval is the procedure's own.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest
import yaml

from analysis.adaptive import read_design
from analysis.adaptive_figures import draw_tracks
from analysis.errors import ReportError
from analysis.report import report
from analysis.synthetic import write_session
from psychoclick.adaptive import Log10Levels, Quest, Staircase, procedure_from_config
from psychoclick.record.protocol import parse_protocol


def test_bad_procedure_in_protocol_names_file_line_and_field(tmp_path: Path) -> None:
    path = tmp_path / "protocol.yaml"
    path.write_text(
        "design:\n  adaptive:\n    condition: C1\n    parameter: u_b_m_s\n"
        "    procedures:\n      s1: {method: stairs, start: 0.3}\n"
    )
    with pytest.raises(ReportError) as error:
        read_design(path)
    message = str(error.value)
    assert message.startswith(f"{path}:6: 'design.adaptive.procedures.s1': 'method' must be ")
    assert "(got method='stairs'); did you mean 'staircase'?" in message
    assert "\n" not in message
    path.write_text("design:\n  adaptive: null\n")
    assert read_design(path) is None
    assert read_design(tmp_path / "missing.yaml") is None


def test_the_design_is_psychoclicks_own(adaptive_session: Path) -> None:
    path = adaptive_session / "protocol.yaml"
    design = read_design(path)
    assert design == parse_protocol(path.read_bytes(), where=str(path)).adaptive
    stairs, quest = design.procedures["stairs"], design.procedures["quest"]
    assert isinstance(stairs, Staircase) and not stairs.history
    assert isinstance(quest, Log10Levels) and isinstance(quest.procedure, Quest)


_ADAPTIVE_PROTOCOL = """name: tampered
seed: 0
conditions:
  C1: {catch: false}
design:
  adaptive:
    condition: C1
    parameter: u_b_m_s
    procedures:
      s1: {method: staircase, start: 0.3, step_sizes: [0.1], step_type: log, max_trials: 2}
"""


@pytest.mark.parametrize(
    ("levels", "message"),
    [
        ([0.3, 0.2, 0.1], r"the staircase has finished after 2 trials"),
        ([0.3, -0.2], r"'level' must be greater than 0 .*got trial 1 level=-0.2"),
    ],
)
def test_trials_the_procedure_would_not_have_run_are_a_one_line_error(
    tmp_path: Path, levels: list[float], message: str
) -> None:
    rows = pd.DataFrame(
        {
            "participant": "P01",
            "trial_index": range(len(levels)),
            "condition": "C1",
            "response": "yes",
            "is_practice": False,
            "is_catch": False,
            "stimulus_parameter": "u_b_m_s",
            "stimulus_level": levels,
            "procedure": "s1",
        }
    )
    directory = write_session(tmp_path / "s", rows, reference=None)
    (directory / "protocol.yaml").write_text(_ADAPTIVE_PROTOCOL)
    with pytest.raises(ReportError, match=message) as error:
        report([directory], out=tmp_path / "out", bootstrap=10)
    line = str(error.value)
    assert line.startswith(f"{directory.resolve() / 'trials.csv'}: the 's1' trials of participant 'P01' ")
    assert "\n" not in line


@pytest.fixture(scope="module")
def adaptive_report(adaptive_session: Path):
    return report([adaptive_session], bootstrap=50)


def _as_reported(value: float) -> float | None:
    """stats.json has no NaN: the report writes None (a single reversal has no sd)."""
    return None if math.isnan(value) else value


# adaptive_session (tests/analysis/conftest.py): a real 2-participant staircase + QUEST session
def test_adaptive_report_is_psychoclicks_procedures_replayed(
    adaptive_session: Path, adaptive_report
) -> None:
    stats = adaptive_report.stats
    assert stats["design"] == "adaptive"
    # No between-condition tests where the procedures chose the levels.
    assert stats["pairwise"] is None and stats["omnibus"] is None
    assert stats["sdt"] is None and stats["gee"] is None
    out = adaptive_report.out_dir
    assert not (out / "pairwise.csv").exists() and not (out / "figure13.png").exists()

    trials = pd.read_csv(adaptive_session / "trials.csv", dtype=str, keep_default_na=False)
    trials = trials[trials["is_practice"] != "True"]
    configs = yaml.safe_load((adaptive_session / "protocol.yaml").read_text(encoding="utf-8"))
    configs = configs["design"]["adaptive"]["procedures"]
    procedures = {p["name"]: p for p in stats["adaptive"]["procedures"]}
    assert list(procedures) == ["stairs", "quest"]  # the protocol's order
    for name, entry in procedures.items():
        assert len(entry["tracks"]) == 2
        for track in entry["tracks"]:
            rows = trials[
                (trials["procedure"] == name) & (trials["participant"] == track["participant"])
            ]
            history = [
                (float(level), response == "yes")
                for level, response in zip(rows["stimulus_level"], rows["response"], strict=True)
            ]
            assert track["n_trials"] == len(history) > 0
            # The session's procedure, from its protocol: at every trial it asks for the level
            # the session presented, so replaying the record rebuilds the session's states.
            procedure = procedure_from_config(configs[name])
            for level, yes in history:
                assert procedure.next_level() == level
                procedure = procedure.update(level, yes)
            assert track["finished"] == procedure.finished
            if name == "stairs":
                assert track["reversal_indices"] == list(procedure.reversal_indices)
                cap = len(procedure.reversals) < 4
                assert track["stopped_by"] == ("trial cap (16)" if cap else "4 reversals")
                if procedure.reversals:
                    estimate = procedure.estimate()
                    assert track["threshold"] == estimate.threshold
                    assert track["sd"] == _as_reported(estimate.sd)
                    low, high = procedure.interval(0.95)
                    assert (track["ci_low"], track["ci_high"]) == (_as_reported(low), _as_reported(high))
                    assert track["n_used"] == estimate.n
            else:
                quest = procedure.procedure
                # Reported as levels (m/s): 10** the posterior mean and quantiles of log10 U_B.
                assert track["threshold"] == 10 ** quest.mean()
                low, high = quest.interval(0.95)
                assert (track["ci_low"], track["ci_high"]) == (10**low, 10**high)
                assert 0 < track["ci_low"] < track["threshold"] < track["ci_high"]
                assert track["sd"] == quest.sd()  # log10 units
    catch = trials[trials["is_catch"].astype(str) == "True"]
    for row in stats["adaptive"]["catch"]:
        mine = catch[catch["participant"] == row["participant"]]
        assert row["n_catch"] == len(mine) > 0
        assert row["n_false_alarms"] == int((mine["response"] == "yes").sum())

    page = (out / "report.html").read_text(encoding="utf-8")
    assert 'id="adaptive"' in page and "Pairwise comparisons" not in page
    assert "posterior mean" in page.lower() and "reversals" in page
    json.loads((out / "stats.json").read_text(encoding="utf-8"))


def test_track_figure_structure(adaptive_report) -> None:
    for procedure in adaptive_report.stats["adaptive"]["procedures"]:
        figure = draw_tracks(procedure)
        panels = [a for a in figure.axes if a.get_visible()]
        assert [a.get_title() for a in panels] == [t["participant"] for t in procedure["tracks"]]
        for axes, track in zip(panels, procedure["tracks"], strict=True):
            collections = axes.collections
            drawn = sum(len(c.get_offsets()) for c in collections[:2])  # yes + no markers
            assert drawn == track["n_trials"]
            if procedure["method"] == "staircase":
                assert len(collections[2].get_offsets()) == track["n_reversals"]
        name, method = procedure["name"], procedure["method"]
        title = name if name == method else f"{name} ({method})"
        assert figure.get_suptitle() == f"{title}: level per trial"
        (legend,) = figure.legends
        labels = [t.get_text() for t in legend.get_texts()]
        expected = ["yes", "no"] + (["reversal"] if procedure["method"] == "staircase" else [])
        assert labels == expected + ["estimate, 95 % CI"]
        assert (adaptive_report.out_dir / f"{procedure['figure']}.svg").is_file()


def test_adaptive_reports_are_deterministic(adaptive_session: Path, tmp_path: Path) -> None:
    first = report([adaptive_session], out=tmp_path / "a", bootstrap=20)
    report([adaptive_session], out=tmp_path / "b", bootstrap=20)
    names = ["stats.json", "report.html", "report.md"]
    names += [f"{p['figure']}.svg" for p in first.stats["adaptive"]["procedures"]]
    for name in names:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
