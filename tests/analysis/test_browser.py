"""The report page as a reader sees it: report.html opened in headless Chromium.

The page must load without console errors, show every figure, fit a 700 px and a 1280 px
window without horizontal scrolling (wide tables scroll inside their own box) and have a
table of contents whose links all lead somewhere. Full-page screenshots are saved next to the
report (report-700.png, report-1280.png) and their paths printed, for people to look at.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from support import HANG_S

from analysis.report import report
from analysis.synthetic import session_rows, write_session

WIDTHS_PX = (700, 1280)
# Long ids and conditions are what overflow a page: a participant id as a lab might write it.
PARTICIPANTS = [f"P{i:02d}" for i in range(1, 10)] + ["participant-with-a-long-id-2026-001"]


@pytest.fixture(scope="module")
def paper_report(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("browser")
    session = write_session(
        root / "paper-20260101T000000Z", session_rows(participants=PARTICIPANTS, seed=3)
    )
    return report([session], bootstrap=100).files["report.html"]


@pytest.fixture(scope="module")
def adaptive_report(adaptive_session: Path, tmp_path_factory) -> Path:
    # adaptive_session: tests/analysis/conftest.py (a real staircase + QUEST session)
    out = tmp_path_factory.mktemp("browser-adaptive") / "report"
    return report([adaptive_session], out=out, bootstrap=50).files["report.html"]


def _inspect(browser, page_path: Path, width_px: int) -> dict:
    page = browser.new_page(viewport={"width": width_px, "height": 900})
    page.set_default_timeout(HANG_S * 1000)  # playwright: 30 s per action unless told
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(page_path.resolve().as_uri(), wait_until="load")
    facts = page.evaluate(
        """() => ({
            scrollWidth: document.documentElement.scrollWidth,
            innerWidth: window.innerWidth,
            images: [...document.images].map(i => ({alt: i.alt.slice(0, 40),
                complete: i.complete, naturalWidth: i.naturalWidth})),
            links: [...document.querySelectorAll('a[href^="#"]')].map(a => a.getAttribute("href")),
            ids: [...document.querySelectorAll("[id]")].map(e => e.id),
            wideTables: [...document.querySelectorAll("table")].filter(
                t => t.getBoundingClientRect().right > window.innerWidth + 0.5
                     && getComputedStyle(t.parentElement).overflowX !== "auto").length,
            // issue 24: the primary inference is read whole, not from a scroll box
            glmmTables: [...document.querySelectorAll("#glmm table")].map(t => ({
                caption: (t.caption ? t.caption.textContent : "").slice(0, 60),
                overflow: t.getBoundingClientRect().right
                          - t.parentElement.getBoundingClientRect().right})),
            firstInference: [...document.querySelectorAll("section")].map(e => e.id)
                .find(id => ["glmm", "inference", "sdt", "gee"].includes(id)),
        })"""
    )
    shot = page_path.parent / f"report-{width_px}.png"
    page.screenshot(path=str(shot), full_page=True)
    print(f"\nscreenshot of the report at {width_px} px: {shot}")
    page.close()
    facts["errors"] = errors
    return facts


@pytest.mark.parametrize("width_px", WIDTHS_PX)
@pytest.mark.parametrize("which", ["paper_report", "adaptive_report"])
def test_report_page_in_chromium(browser, request, which: str, width_px: int) -> None:
    page_path = request.getfixturevalue(which)
    facts = _inspect(browser, page_path, width_px)
    assert facts["errors"] == []
    assert facts["images"], "the report shows no figure"
    assert all(i["complete"] and i["naturalWidth"] > 0 for i in facts["images"]), facts["images"]
    assert facts["scrollWidth"] <= facts["innerWidth"], (
        f"the page scrolls sideways at {width_px} px: {facts['scrollWidth']} px wide"
    )
    assert facts["wideTables"] == 0  # every table wider than the window scrolls in its box
    assert len(facts["links"]) >= 5  # the table of contents
    missing = [h for h in facts["links"] if h[1:] not in set(facts["ids"])]
    assert missing == [], f"table-of-contents links without a target: {missing}"
    assert (page_path.parent / f"report-{width_px}.png").stat().st_size > 10_000


@pytest.mark.parametrize("width_px", WIDTHS_PX)
def test_the_mixed_model_is_the_first_inference_and_fits_the_page(browser, paper_report,
                                                                   width_px: int) -> None:
    """Issue 24, item 3: the report's first inference table is the GLMM's, and its columns
    are on the page at 700 px (the pairwise table's primary columns once sat off-screen in
    its scroll box)."""
    facts = _inspect(browser, paper_report, width_px)
    assert facts["firstInference"] == "glmm"
    assert facts["glmmTables"], "the mixed-model section has no table"
    wide = [t for t in facts["glmmTables"] if t["overflow"] > 0.5]
    assert wide == [], f"at {width_px} px these GLMM tables scroll in their box: {wide}"
