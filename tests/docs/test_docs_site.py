"""The documentation site and the README as a landing page (issue 38, items 1-3).

``make docs`` (part of ``make test``) builds the site with ``mkdocs build --strict``; these
tests check what the build cannot: that every registered task and algorithm has its page, that
the README's links and results agree with the site, and that the strict build does fail on a
broken link.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from markdown_blocks import ROOT

from benchmarks.algorithms import ALGORITHMS, OMNISAFE_PREFIX, preset_names
from envs import REGISTERED_TASK_IDS

DOCS = ROOT / "docs"
README = ROOT / "README.md"


def text_of(folder: Path) -> str:
    return "\n".join(p.read_text() for p in sorted(folder.rglob("*.md")))


@pytest.mark.parametrize("task_id", REGISTERED_TASK_IDS)
def test_every_registered_task_has_its_page(task_id: str) -> None:
    name = task_id.removeprefix("learnsees/")
    pages = [p for p in (DOCS / "tasks").glob("*.md") if p.name != "index.md"]
    assert any(f"{name}`" in p.read_text() for p in pages), f"no task page names {task_id}"


def test_every_algorithm_and_preset_has_its_page() -> None:
    text = text_of(DOCS / "algorithms")
    names = [*ALGORITHMS, f"{OMNISAFE_PREFIX}<Algo>"]
    names += [p for name in ALGORITHMS for p in preset_names(name)]
    missing = [name for name in names if f"`{name}`" not in text]
    assert not missing, missing


def test_every_page_is_in_the_navigation() -> None:
    config = yaml.load((ROOT / "mkdocs.yml").read_text(), Loader=yaml.BaseLoader)
    listed = set(re.findall(r"[\w/-]+\.md", str(config["nav"])))
    pages = {str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md") if "hooks" not in p.parts}
    assert pages == listed


def test_the_readme_is_a_landing_page() -> None:
    lines = README.read_text().splitlines()
    assert len(lines) <= 250
    assert "make bench" in lines[lines.index("## Quick start") + 3]


def test_the_readmes_links_resolve() -> None:
    links = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", README.read_text())
    assert links
    for link in links:
        assert "://" in link or (ROOT / link).exists(), link


def test_the_readmes_results_are_the_sites() -> None:
    # Every row of the README's results tables is a row of the experiment pages, so the
    # landing page cannot drift from what the site says of the board.
    readme = README.read_text()
    results = readme[readme.index("## Results") : readme.index("## More")]
    rows = [line for line in results.splitlines() if re.match(r"\| [^-]", line)]
    site = set(text_of(DOCS / "reproducing").splitlines())
    assert len(rows) > 40
    assert [row for row in rows if row not in site] == []


def test_a_broken_link_fails_the_strict_build(tmp_path: Path) -> None:
    config = yaml.load((ROOT / "mkdocs.yml").read_text(), Loader=yaml.BaseLoader)
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs/index.md").write_text("# Home\n\n[a page](missing.md)\n")
    small = {"site_name": "t", "validation": config["validation"], "nav": [{"Home": "index.md"}]}
    (tmp_path / "mkdocs.yml").write_text(yaml.safe_dump(small))
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict"],
        cwd=tmp_path, capture_output=True, text=True,
    )
    assert result.returncode != 0
    assert "missing.md" in result.stderr
    # --quiet would hide the warning from --strict's count, and the build would pass.
    docs_lines = [line for line in (ROOT / "Makefile").read_text().splitlines() if "mkdocs" in line]
    assert docs_lines and all("--strict" in line and "--quiet" not in line for line in docs_lines)
