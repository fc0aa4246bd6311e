"""The adaptive report (analysis/adaptive.py) against psychoclick's own procedures.

analysis re-implements the staircase's reversal rule and QUEST's posterior (it imports nothing
of psychoclick); here, where importing psychoclick is fine, both are checked against
psychoclick.adaptive on simulated runs, and a real adaptive session's report is
checked against a replay of its trials.csv.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.adaptive import (
    QuestSpec,
    StaircaseSpec,
    quest_estimate,
    read_design,
    replay_staircase,
    staircase_estimate,
)
from analysis.adaptive_figures import draw_tracks
from analysis.errors import ReportError
from analysis.report import report
from psychoclick.adaptive.quest import Quest, QuestSettings, p_yes
from psychoclick.adaptive.scaled import Log10Levels
from psychoclick.adaptive.staircase import Staircase, StaircaseSettings

STAIRCASES = [
    dict(
        start=0.3,
        step_sizes=(0.08, 0.04, 0.02, 0.01),
        step_type="lin",
        n_up=1,
        n_down=2,
        min_value=0.005,
        max_value=0.5,
        n_reversals=10,
        max_trials=80,
    ),
    dict(start=0.2, step_sizes=(0.3, 0.1), step_type="log", n_up=1, n_down=3, n_reversals=8),
    dict(
        start=0.2,
        step_sizes=(4.0, 2.0),
        step_type="db",
        n_up=2,
        n_down=1,
        n_reversals=6,
        apply_initial_rule=False,
        min_value=0.01,
        max_value=0.25,
        n_trials=30,
    ),
]
QUESTS = [
    dict(
        start_guess=0.15,
        start_sd=0.1,
        gamma=0.03,
        p_threshold=0.75,
        beta=3.5,
        delta=0.01,
        grain=0.002,
        range=0.5,
        psychometric="normal",
        n_trials=40,
    ),
    dict(
        start_guess=-1.0,
        start_sd=0.5,
        gamma=0.05,
        p_threshold=0.82,
        beta=3.5,
        delta=0.01,
        grain=0.01,
        psychometric="weibull",
        n_trials=30,
    ),
]


def _observer(rng: np.random.Generator, threshold: float, slope: float):
    def respond(level: float) -> bool:
        return bool(rng.random() < 0.02 + 0.96 / (1 + math.exp(-(level - threshold) / slope)))

    return respond


@pytest.mark.parametrize("config", STAIRCASES)
@pytest.mark.parametrize("seed", range(4))
def test_staircase_replay_matches_psychoclick(config: dict, seed: int) -> None:
    rng = np.random.default_rng(seed)
    respond = _observer(rng, threshold=0.08, slope=0.02)
    staircase = Staircase(settings=StaircaseSettings(**config))
    while not staircase.finished:
        level = staircase.next_level()
        staircase = staircase.update(level, respond(level))
    levels = [level for level, _ in staircase.history]
    responses = [yes for _, yes in staircase.history]

    spec = StaircaseSpec(**config)
    replay = replay_staircase(spec, levels, responses)
    assert replay.reversal_indices == staircase.reversal_indices
    assert replay.reversal_levels == staircase.reversals
    assert replay.finished
    # Not finished one trial earlier, unless psychoclick would have stopped there too.
    assert not replay_staircase(spec, levels[:-1], responses[:-1]).finished

    ours, theirs = staircase_estimate(spec, replay.reversal_levels), staircase.estimate()
    assert ours.threshold == pytest.approx(theirs.threshold, rel=1e-12)
    assert ours.sd == pytest.approx(theirs.sd, rel=1e-12)
    assert ours.n_used == theirs.n
    assert ours.ci_low < ours.threshold < ours.ci_high


def test_staircase_interval_is_the_t_interval_of_the_reversals() -> None:
    spec = StaircaseSpec(start=1.0, step_sizes=(0.1,), step_type="lin")
    estimate = staircase_estimate(spec, [9.0, 0.0, 1.0, 2.0, 3.0])  # the first 2 are skipped
    assert estimate.n_used == 3 and estimate.threshold == pytest.approx(2.0)
    half = 4.302652729911275 * 1.0 / math.sqrt(3)  # t(0.975, 2) * sd / sqrt(n), sd = 1
    assert (estimate.ci_low, estimate.ci_high) == pytest.approx((2.0 - half, 2.0 + half))
    assert math.isnan(staircase_estimate(spec, []).threshold)


@pytest.mark.parametrize("config", QUESTS)
@pytest.mark.parametrize("seed", range(3))
def test_quest_posterior_matches_psychoclick(config: dict, seed: int) -> None:
    rng = np.random.default_rng(seed)
    settings = QuestSettings(**config)
    truth = config["start_guess"] + 0.5 * config["start_sd"]
    quest = Quest(settings=settings)
    while not quest.finished:
        level = quest.next_level()
        quest = quest.update(level, bool(rng.random() < p_yes(settings, level, truth)))
    levels = [level for level, _ in quest.history]
    responses = [yes for _, yes in quest.history]

    estimate = quest_estimate(QuestSpec(**config), levels, responses)
    assert estimate.threshold == pytest.approx(quest.mean(), rel=1e-10, abs=1e-12)
    assert estimate.sd == pytest.approx(quest.sd(), rel=1e-10)
    assert estimate.ci_low == pytest.approx(quest.quantile(0.025), rel=1e-10, abs=1e-12)
    assert estimate.ci_high == pytest.approx(quest.quantile(0.975), rel=1e-10, abs=1e-12)
    assert estimate.n_used == len(levels)


@pytest.mark.parametrize("seed", range(3))
def test_log10_quest_matches_psychoclick_and_reports_levels(seed: int) -> None:
    # The shipped protocol's QUEST: log10 U_B, a 0.08 m/s observer.
    config = dict(QUESTS[0], start_guess=-0.82, start_sd=0.3, grain=0.005, range=3.0)
    settings = QuestSettings(**config, min_value=-2.301, max_value=-0.301)
    rng = np.random.default_rng(seed)
    procedure = Log10Levels(procedure=Quest(settings=settings))
    while not procedure.finished:
        level = procedure.next_level()
        assert 0.005 * (1 - 1e-9) <= level <= 0.5 * (1 + 1e-9)
        yes = bool(rng.random() < p_yes(settings, math.log10(level), math.log10(0.08)))
        procedure = procedure.update(level, yes)
    levels = [level for level, _ in procedure.history]
    responses = [yes for _, yes in procedure.history]
    estimate = quest_estimate(QuestSpec(**config, scale="log10"), levels, responses)
    # The report's threshold is the posterior mean (psychoclick's estimate(): the median).
    assert estimate.threshold == pytest.approx(10 ** procedure.procedure.mean(), rel=1e-10)
    median = procedure.estimate().threshold
    assert median == pytest.approx(10 ** procedure.procedure.quantile(0.5), rel=1e-12)
    assert estimate.ci_low == pytest.approx(10 ** procedure.procedure.quantile(0.025), rel=1e-10)
    assert 0 < estimate.ci_low < 0.08 < estimate.ci_high
    # The same trials on a linear axis (the protocol before issue 24) reach below 0 m/s.
    linear = quest_estimate(QuestSpec(**QUESTS[0]), levels, responses)
    assert linear.ci_low < 0


def test_bad_procedure_in_protocol_names_file_and_field(tmp_path: Path) -> None:
    path = tmp_path / "protocol.yaml"
    path.write_text(
        "design:\n  adaptive:\n    condition: C1\n    parameter: u_b_m_s\n"
        "    procedures:\n      s1: {method: stairs, start: 0.3}\n"
    )
    with pytest.raises(
        ReportError,
        match=r"protocol\.yaml: 'design\.adaptive\.procedures\.s1"
        r"\.method' must be staircase or quest \(got 'stairs'\)",
    ):
        read_design(path)
    path.write_text("design:\n  adaptive: null\n")
    assert read_design(path) is None


@pytest.fixture(scope="module")
def adaptive_report(adaptive_session: Path):
    return report([adaptive_session], bootstrap=50)


# adaptive_session (tests/analysis/conftest.py): a real 2-participant staircase + QUEST session
def test_adaptive_report_replays_trials_csv_with_psychoclick(
    adaptive_session: Path, adaptive_report
) -> None:
    stats = adaptive_report.stats
    assert stats["design"] == "adaptive"
    # No between-condition tests where the procedures chose the levels.
    assert stats["pairwise"] is None and stats["omnibus"] is None
    assert stats["sdt"] is None and stats["gee"] is None
    out = adaptive_report.out_dir
    assert not (out / "pairwise.csv").exists() and not (out / "figure13.png").exists()

    trials = pd.read_csv(adaptive_session / "trials.csv", keep_default_na=False)
    trials = trials[trials["is_practice"].astype(str) != "True"]
    settings = {
        "stairs": StaircaseSettings(
            start=0.3,
            step_sizes=(0.08, 0.04),
            step_type="lin",
            n_up=1,
            n_down=2,
            min_value=0.005,
            max_value=0.5,
            n_reversals=4,
            max_trials=16,
        ),
        "quest": QuestSettings(  # scale: log10, so in log10 units
            start_guess=-0.82,
            start_sd=0.3,
            gamma=0.03,
            p_threshold=0.75,
            beta=3.5,
            delta=0.01,
            grain=0.005,
            range=3.0,
            psychometric="normal",
            n_trials=8,
            min_value=-2.301,
            max_value=-0.301,
        ),
    }
    procedures = {p["name"]: p for p in stats["adaptive"]["procedures"]}
    assert list(procedures) == ["stairs", "quest"]  # the protocol's order
    for name, entry in procedures.items():
        assert len(entry["tracks"]) == 2
        for track in entry["tracks"]:
            rows = trials[
                (trials["procedure"] == name) & (trials["participant"] == track["participant"])
            ]
            history = list(
                zip(rows["stimulus_level"].astype(float), rows["response"] == "yes", strict=True)
            )
            assert track["n_trials"] == len(history) > 0
            if name == "stairs":
                replay = Staircase.from_history(settings[name], history)
                assert track["reversal_indices"] == list(replay.reversal_indices)
                assert track["finished"] == replay.finished
                cap = len(replay.reversals) < 4
                assert track["stopped_by"] == ("trial cap (16)" if cap else "4 reversals")
                if replay.reversals:
                    assert track["threshold"] == pytest.approx(replay.estimate().threshold)
            else:
                replay = Log10Levels(procedure=Quest(settings=settings[name]))
                for level, yes in history:
                    replay = replay.update(level, yes)
                quest = replay.procedure
                # Reported as levels (m/s): 10** the posterior mean and quantiles of log10 U_B.
                assert track["threshold"] == pytest.approx(10 ** quest.mean(), rel=1e-12)
                assert track["ci_low"] == pytest.approx(10 ** quest.quantile(0.025), rel=1e-12)
                assert track["ci_high"] == pytest.approx(10 ** quest.quantile(0.975), rel=1e-12)
                assert 0 < track["ci_low"] < track["threshold"] < track["ci_high"]
                assert track["sd"] == pytest.approx(quest.sd())  # log10 units
                assert track["finished"] == replay.finished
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
