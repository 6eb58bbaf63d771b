"""The board's web page in a real browser: Debian's Chromium, headless, through Selenium.

A temporary board with two tasks is generated; the page must show every entry's row, sort a
table when its column header is clicked (and reverse it on a second click), filter by task,
load nothing from the network and log no console error. Without Chromium and its driver
(``apt-get install chromium chromium-driver``) the test is skipped.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from benchmarks.cli import app
from benchmarks.run import execute_run
from benchmarks.suite import expand, parse_suite

CHROMIUM = shutil.which("chromium")
DRIVER = shutil.which("chromedriver")


def run_suite(out: Path, seeds: list[int], steps: int) -> Path:
    suite = parse_suite({
        "name": "page", "seeds": seeds, "eval_episodes": 2,
        "runs": [{"task": task, "algorithms": ["random"], "train_steps": steps}
                 for task in ("learnsees/GridWorld-v0", "learnsees/CostCartPole-v0")],
    })
    for spec in expand(suite):
        execute_run(spec, out)
    return out


@pytest.fixture(scope="module")
def board(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two submissions on two tasks, at 300 and 150 training steps."""
    base = tmp_path_factory.mktemp("page")
    board = base / "board"
    for name, seeds, steps in (("long", [0, 1], 300), ("short", [2], 150)):
        runs = run_suite(base / name, seeds, steps)
        result = CliRunner().invoke(app, ["submit", str(runs), "--name", name, "--board",
                                          str(board), "--copy-logs"])
        assert result.exit_code == 0, result.stderr
    result = CliRunner().invoke(app, ["leaderboard", "--board", str(board)])
    assert result.exit_code == 0, result.stderr
    return board


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    if CHROMIUM is None or DRIVER is None:
        pytest.skip("no Chromium: apt-get install chromium chromium-driver")
    webdriver = pytest.importorskip("selenium.webdriver", reason="no selenium: pip install it")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    for argument in ("--headless=new", "--no-sandbox", "--disable-gpu",
                     "--window-size=1400,1000"):
        options.add_argument(argument)
    options.binary_location = CHROMIUM
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(options=options, service=Service(DRIVER))
    try:
        yield driver
    finally:
        driver.quit()


def entries(board: Path) -> dict[str, set[str]]:
    """``{task folder: row names}`` from the submission files."""
    found: dict[str, set[str]] = {}
    for path in (board / "submissions").glob("*.json"):
        data = json.loads(path.read_text())
        for entry in data["entries"]:
            found.setdefault(entry["variant"], set()).add(
                f"{data['id']}/{entry['variant']}/{entry['algorithm']}"
            )
    return found


def row_names(browser: Any, variant: str) -> list[str]:
    rows = browser.find_elements("css selector", f"#table-{variant} tbody tr")
    return [row.get_attribute("data-entry") for row in rows]


def test_the_page_shows_sorts_and_filters_the_board(board, browser):
    page = board / "index.html"
    text = page.read_text()
    assert "http://" not in text and "https://" not in text  # nothing from the network
    browser.get(page.resolve().as_uri())
    expected = entries(board)
    assert len(expected) == 2
    for variant, names in expected.items():
        assert set(row_names(browser, variant)) == names
    for path in (board / "submissions").glob("*.json"):
        link = browser.find_elements("css selector", f'a[href="submissions/{path.name}"]')
        assert link, path.name
        command = f"learnsees-bench verify board/submissions/{path.name}"
        assert command in browser.find_element("tag name", "body").text
    # one plot per task and budget: GridWorld has two budgets, CostCartPole two as well
    for name in ("learnsees__GridWorld-v0+300-steps", "learnsees__GridWorld-v0+150-steps"):
        assert browser.find_elements("css selector", f'img[src="plots/{name}.png"]'), name

    # read as a results table: rates in percent, counts as 300 / 150, the best value of each
    # metric column in bold, every table inside the 1400-px window
    for table in browser.find_elements("css selector", "table.board"):
        rates = [row.find_elements("tag name", "td")[3].text
                 for row in table.find_elements("css selector", "tbody tr")]
        assert rates and all(rate.split(" ± ")[0].endswith("%") for rate in rates), rates
        assert table.find_elements("css selector", "strong.best")
    width = browser.execute_script("return window.innerWidth")
    for table in browser.find_elements("css selector", "table"):
        right = browser.execute_script("return arguments[0].getBoundingClientRect().right", table)
        assert right <= width, (table.get_attribute("class"), right, width)
    assert browser.execute_script("return document.documentElement.scrollWidth") <= width

    variant = "learnsees__GridWorld-v0"
    headers = browser.find_elements("css selector", f"#table-{variant} th")
    steps = next(h for h in headers if h.text.strip() == "train steps")
    ids = {json.loads(p.read_text())["name"]: p.stem for p in (board / "submissions").glob("*")}
    short = f"{ids['short']}/{variant}/random"
    long = f"{ids['long']}/{variant}/random"
    assert set(row_names(browser, variant)) == {short, long}
    steps.click()
    assert row_names(browser, variant) == [short, long]  # ascending: 150 steps first
    steps.click()
    assert row_names(browser, variant) == [long, short]
    assert "desc" in steps.get_attribute("class")

    select = browser.find_element("id", "task-filter")
    select.find_element("css selector", f'option[value="{variant}"]').click()
    sections = browser.find_elements("css selector", "section.task")
    shown = [s.get_attribute("data-task") for s in sections if s.is_displayed()]
    assert shown == [variant]

    errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert errors == []
