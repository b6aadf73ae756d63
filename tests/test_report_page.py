"""report.html as a person sees it: a real suite, opened in Debian's Chromium, headless.

Playwright drives the system browser (``executable_path``; no browser download). The page
must load without a console error, show the decision matrix and the cost-accuracy chart on
the first screen of a 1600 x 1000 desktop window, and sort its tables on a click.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from PIL import Image
from playwright.sync_api import Locator, sync_playwright

from compare.suite.run import run_suite
from compare.suite.suite_file import parse_suite

#: A desktop window: what "the first screen" means here.
SCREEN = {"width": 1600, "height": 1000}

SUITE = {
    "name": "page",
    "description": "Two short scenarios on two fast engines.",
    "defaults": {
        "periods": 2,
        "dt": [3e-5, 1e-4],
        "engines": ["pymunk", "mujoco-joint"],
        "frictions": ["switch", "kinetic"],
    },
    "scenario": [
        {"name": "stick-slip", "alpha": 3.0, "Omega": 0.4, "eta": 2 / 3},
        {"name": "slide", "alpha": 2.0, "Omega": 2.0, "eta": 2 / 3},
    ],
}


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("page")
    done = run_suite(parse_suite(SUITE, source="test"), out)
    return done.outputs.report


@pytest.fixture(scope="module")
def page(report: Path):  # type: ignore[no-untyped-def]
    chromium = shutil.which("chromium")
    assert chromium, "Debian's chromium is needed (.ci/run installs it)"
    errors: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
        tab = browser.new_page(viewport=SCREEN)
        tab.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        tab.on("pageerror", lambda e: errors.append(str(e)))
        tab.goto(report.as_uri())
        tab.wait_for_load_state("load")
        yield tab, errors
        browser.close()


def test_the_page_loads_without_errors_and_stays_small(page, report: Path) -> None:  # type: ignore[no-untyped-def]
    tab, errors = page
    assert errors == []
    assert report.stat().st_size < 3e6  # the bar for the whole page
    assert "which engine and settings meet the tolerance" in tab.title() + tab.inner_text("h1")


def test_decision_matrix_and_chart_are_on_the_first_screen(page, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    tab, _ = page
    tab.evaluate("window.scrollTo(0, 0)")
    for selector in ("table.matrix", ".chart img"):
        box = tab.locator(selector).first.bounding_box()
        assert box is not None, selector
        assert box["y"] >= 0 and box["y"] + box["height"] <= SCREEN["height"], (selector, box)
        assert box["x"] + box["width"] <= SCREEN["width"], (selector, box)
    # one row per scenario, one column per engine variant, each cell a verdict
    assert tab.locator("table.matrix tbody tr").count() == 2
    headers = tab.locator("table.matrix thead th").all_inner_texts()
    assert [h.split("\n")[0] for h in headers] == ["scenario", "mujoco-joint", "pymunk"]
    verdicts = tab.locator("table.matrix td.cell").all_inner_texts()
    assert len(verdicts) == 4 and all(v.startswith(("✓", "✗")) for v in verdicts)
    assert "passes" in tab.inner_text("#decision .lead")
    shot = tmp_path / "report-first-screen.png"
    tab.screenshot(path=str(shot))
    colours = Image.open(shot).convert("RGB").getcolors(maxcolors=1 << 16)
    assert colours is None or len(colours) > 50  # drawn, not a blank page


def _values(table: Locator, index: int) -> list[float]:
    cells = table.locator(f"tbody tr td:nth-child({index + 1})")
    return [float(v) for v in cells.evaluate_all("cs => cs.map(c => c.dataset.v)")]


def test_tables_sort_on_click(page) -> None:  # type: ignore[no-untyped-def]
    tab, _ = page
    table = tab.locator("table.ranking").first
    names = table.locator("thead th").all_inner_texts()
    index = next(i for i, n in enumerate(names) if n.startswith("median compute"))
    header = table.locator("thead th").nth(index)
    header.click()
    ascending = _values(table, index)
    assert ascending == sorted(ascending) and len(ascending) > 2
    header.click()
    descending = _values(table, index)
    assert descending == sorted(ascending, reverse=True)
    assert "▼" in header.evaluate("h => getComputedStyle(h, '::after').content")


def test_numbers_align_right_and_text_left(page) -> None:  # type: ignore[no-untyped-def]
    """Readable detail: in the tables of runs, numbers right (digits line up), text left."""
    tab, _ = page
    row = tab.locator("table.runs tbody tr").first
    names = tab.locator("table.runs").first.locator("thead th").all_text_contents()
    align = [c.evaluate("c => getComputedStyle(c).textAlign") for c in row.locator("td").all()]
    by_name = dict(zip(names, align, strict=True))
    assert by_name["engine variant"] == "left" and by_name["friction"] == "left"
    assert by_name["dt [s]"] == "right" and by_name["max |x − x_ref| [x_s]"] == "right"
