"""Figure 13's structure: condition order, reference markers, legend, every point drawn."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.figures import draw_figure13, figure13_order
from analysis.report import report
from analysis.synthetic import session_rows, write_session

PARTICIPANTS = [f"P{i:02d}" for i in range(1, 9)]


def test_order_follows_the_reference_table_then_the_protocol() -> None:
    assert figure13_order(("C0", "C1", "C2"), ["C2", "C1", "C0"]) == ("C2", "C1", "C0")
    assert figure13_order(("C0", "C1", "C2", "C3"), ["C2", "C9"]) == ("C2", "C0", "C1", "C3")
    assert figure13_order(("C0", "C1", "C2"), None) == ("C0", "C1", "C2")


@pytest.fixture
def paper_like(tmp_path: Path):
    # write_session's protocol.yaml carries a reference block (paper Table 1, C2 C1 C0 order)
    session = write_session(tmp_path / "s", session_rows(participants=PARTICIPANTS, seed=2))
    return report([session], bootstrap=50)


def test_figure13_of_a_paper_protocol(paper_like) -> None:
    stats = paper_like.stats
    order = stats["figure13"]["order"]
    assert order == ["C2", "C1", "C0"]  # the paper's Table 1, not the protocol's C0 C1 C2
    assert stats["data"]["participants"] and stats["table1"][0]["condition"] == "C0"
    medians = stats["figure13"]["reference_medians_pct"]
    assert medians == {"C2": 30.0, "C1": 100.0, "C0": 100.0}
    per = pd.read_csv(paper_like.out_dir / "per_participant.csv", keep_default_na=False)
    figure = draw_figure13(
        per,
        order,
        rng=np.random.default_rng(0),
        reference_medians_pct=medians,
        reference_label="median, paper",
    )
    (axes,) = figure.axes
    assert [t.get_text() for t in axes.get_xticklabels()] == order
    legend = [t.get_text() for t in figure.legends[0].get_texts()]
    assert legend == ["participant", "median", "median, paper"]
    points, diamonds = axes.collections[:-1], axes.collections[-1]
    for position, (condition, collection) in enumerate(zip(order, points, strict=True), 1):
        offsets = collection.get_offsets()
        expected = 100 * per.loc[per["condition"] == condition, "success_rate"].to_numpy(float)
        assert len(offsets) == len(PARTICIPANTS)
        assert sorted(offsets[:, 1]) == pytest.approx(sorted(expected))  # heights exact
        assert np.all(np.abs(offsets[:, 0] - position) < 0.25)  # jittered sideways only
        # above the box and its edges, and not clipped at 100 %
        assert collection.get_zorder() > max(p.get_zorder() for p in axes.patches)
        assert not collection.get_clip_on()
    assert [tuple(o) for o in diamonds.get_offsets()] == [
        (order.index(c) + 1, medians[c]) for c in order if c in medians
    ]


def test_figure13_without_reference_keeps_protocol_order() -> None:
    per = pd.DataFrame(
        {"condition": ["C0", "C1", "C2"] * 2, "success_rate": [1.0, 0.9, 0.3, 1.0, 1.0, 0.4]}
    )
    figure = draw_figure13(per, ("C0", "C1", "C2"), rng=np.random.default_rng(0))
    (axes,) = figure.axes
    assert [t.get_text() for t in axes.get_xticklabels()] == ["C0", "C1", "C2"]
    assert [t.get_text() for t in figure.legends[0].get_texts()] == ["participant", "median"]
    assert sum(len(c.get_offsets()) for c in axes.collections) == 6
