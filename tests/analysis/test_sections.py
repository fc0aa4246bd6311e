"""The report's content (analysis/sections.py, analysis/formats.py) and its templates."""

from __future__ import annotations

from analysis import sections
from analysis.formats import NBSP, interval, p_value, rank_biserial_interval
from analysis.render import FigureAsset, to_html, to_markdown


def test_degenerate_intervals_say_so() -> None:
    assert rank_biserial_interval(1.0, 1.0) == "1.00 (all pairs agree; no interval)"
    assert rank_biserial_interval(-1.0, -1.0) == "-1.00 (all pairs agree; no interval)"
    assert rank_biserial_interval(0.2, 0.2).endswith("no interval)")
    assert rank_biserial_interval(-0.5, 1.0) == "[-0.50, 1.00]"
    assert interval(0.5, 0.5) == "0.5 (no spread; no interval)"
    assert interval(None, 1.0) == "–"


def test_small_p_never_breaks_between_sign_and_number() -> None:
    assert p_value(1e-7) == f"<{NBSP}0.0001"
    assert p_value(0.01234) == "0.0123"


def _fit(**extra) -> dict:
    row = dict(
        participant="P1",
        condition="C1",
        stimulus_parameter="u_b_m_s",
        n_trials=40,
        threshold=0.2,
        threshold_ci_low=0.1,
        threshold_ci_high=0.3,
        width=0.1,
        width_ci_low=0.05,
        width_ci_high=0.2,
        guess=0.02,
        lapse=0.0,
        log_likelihood=-20.0,
    )
    return row | extra


def test_fit_notes_are_shown_when_a_parameter_is_not_identified() -> None:
    stats = {
        "analysis": {"bootstrap": 10, "confidence": 0.95},
        "psychometric": {
            "sigmoid": "normal",
            "fits": [_fit(), _fit(participant="P2", not_identified=["lapse"], scale="log")],
            "notes": [],
        },
    }
    blocks = sections._psychometric(stats)
    (table,) = [b for b in blocks if isinstance(b, sections.Table)]
    assert [row[3] for row in table.rows] == ["–", "log"]  # the scale column
    (notes,) = [b for b in blocks if isinstance(b, sections.Bullets)]
    # Once who and which condition, as identification_note says them (not "P2, C1: P2, C1 / ...")
    assert len(notes.items) == 1 and notes.items[0].startswith("P2, C1 / U_B: ")
    assert notes.items[0].count("P2") == 1


def test_templates_escape_what_the_data_says() -> None:
    hostile = "<script>alert('x')</script> | *P_1*"
    outline = sections.Outline(
        hostile,
        (
            sections.Section(
                "s1",
                hostile,
                (
                    sections.Paragraph(hostile),
                    sections.Table(hostile, ("a", "b"), ((hostile, "1"),)),
                    sections.Definitions(((hostile, hostile),)),
                    sections.Figure("f", hostile),
                ),
            ),
        ),
    )
    figures = {"f": FigureAsset(png_name="f.png", svg=b"<svg xmlns='http://www.w3.org/2000/svg'/>")}
    page = to_html(outline, figures)
    assert "<script" not in page and "&lt;script&gt;" in page
    assert 'href="#s1"' in page and 'id="s1"' in page
    assert 'src="data:image/svg+xml;base64,' in page
    markdown = to_markdown(outline, figures)
    assert r"\<script\>" in markdown and r"\| \*P\_1\*" in markdown
    assert "(f.png)" in markdown and "[" + r"\<script" in markdown
