"""Every Python and TOML snippet of the README and the documentation site runs (issue 38, item 7).

A Python snippet runs as written in a fresh interpreter of this environment, in a temporary
folder that holds what it reads; where it trains, only its budget is cut (``BUDGET_CUTS``: the
text it replaces must be in the snippet). A snippet the page marks ``<!-- snippet: not run
(reason) -->`` says why on the page. A TOML suite is validated as ``learnsees-bench run`` does;
a fragment of one parses.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from markdown_blocks import Block, blocks

from benchmarks.suite import parse_suite

TINY_OMNISAFE = (
    '{"train_cfgs": {"total_steps": 400, "torch_threads": 1}, '
    '"algo_cfgs": {"steps_per_epoch": 200, "update_iters": 1}, '
    '"logger_cfgs": {"use_tensorboard": False, "save_model_freq": 1}}'
)
BUDGET_CUTS = {
    r'omnisafe\.Agent\(("[^"]+"), ("[^"]+")\)':
        rf"omnisafe.Agent(\1, \2, custom_cfgs={TINY_OMNISAFE})",
}
"""Pattern in a snippet -> its tiny-budget replacement (OmniSafe's default is 10M steps)."""

QUICK_RUN = """\
name = "quick"
seeds = [0]
eval_episodes = 1

[[runs]]
task = "learnsees/CostCartPole-v0"
algorithms = ["random"]
train_steps = 300
"""
"""What a snippet reading ``runs/quick`` finds there: a tiny run of the quick suite's folder."""


def _normalised(text: str) -> str:
    return "\n".join(re.sub(r"\s*#.*$", "", line) for line in text.splitlines()).strip()


def python_snippets() -> list[Block]:
    """Each distinct Python snippet once (the same code on two pages runs once)."""
    seen: dict[str, Block] = {}
    for block in blocks():
        if block.language == "python":
            seen.setdefault(_normalised(block.text), block)
    return list(seen.values())


PYTHON = python_snippets()
OMNISAFE = [b for b in PYTHON if "omnisafe.Agent" in b.text]
MCAP_READER = [b for b in PYTHON if "make_reader" in b.text]
OTHER = [b for b in PYTHON if b not in OMNISAFE + MCAP_READER]
TOML = [block for block in blocks() if block.language == "toml"]


@pytest.fixture(scope="module")
def quick_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("snippets")
    (folder / "quick.toml").write_text(QUICK_RUN)
    subprocess.run(
        [sys.executable, "-m", "benchmarks.cli", "run", "quick.toml", "--out", "runs/quick"],
        cwd=folder, check=True, capture_output=True,
    )
    return folder


def with_cut_budget(text: str) -> str:
    for pattern, replacement in BUDGET_CUTS.items():
        text = re.sub(pattern, replacement, text)
    return text


def run_snippet(block: Block, folder: Path) -> None:
    """``block`` in a fresh interpreter in ``folder``, its budget cut."""
    code = with_cut_budget(block.text)
    result = subprocess.run(
        [sys.executable, "-c", code + "\nprint('snippet ran')"],
        cwd=folder, capture_output=True, text=True,
    )
    assert result.returncode == 0, f"{block.where}:\n{result.stderr[-3000:]}"
    assert result.stdout.rstrip().endswith("snippet ran")


@pytest.mark.parametrize("block", OTHER, ids=[b.where for b in OTHER])
def test_python_snippet_runs(block: Block, tmp_path: Path) -> None:
    if block.not_run is not None:
        assert block.not_run.strip(), f"{block.where}: say on the page why it is not run"
        return
    run_snippet(block, tmp_path)


@pytest.mark.parametrize("block", OMNISAFE, ids=[b.where for b in OMNISAFE])
def test_the_omnisafe_snippet_runs_in_a_fresh_interpreter(block: Block, tmp_path: Path) -> None:
    # "OmniSafe on our tasks": import omnisafe is its first line, with no call of ours before
    # it (issue 38, item 6); with the budget cut it trains and writes OmniSafe's progress.csv.
    assert block.text.startswith("import omnisafe\n")
    assert with_cut_budget(block.text) != block.text
    run_snippet(block, tmp_path)
    progress = list((tmp_path / "runs").glob("PPOLag-*/**/progress.csv"))
    assert progress, "the snippet's run left no progress.csv"
    assert len(progress[0].read_text().splitlines()) >= 1 + 2  # a header, then two epochs


@pytest.mark.parametrize("block", MCAP_READER, ids=[b.where for b in MCAP_READER])
def test_the_mcap_snippet_reads_every_training_step(
    block: Block, quick_folder: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(quick_folder)
    scope: dict[str, object] = {}
    exec(compile(block.text, block.where, "exec"), scope)
    costs = scope["costs"]
    assert isinstance(costs, list) and len(costs) == 300
    assert all(isinstance(c, float) and c >= 0 for c in costs)


@pytest.mark.parametrize("block", TOML, ids=[b.where for b in TOML])
def test_toml_snippet(block: Block) -> None:
    data = tomllib.loads(block.text)
    if "name" in data and "runs" in data:  # a whole suite: validated as run validates it
        suite = parse_suite(data, source=block.where)
        assert suite.name == data["name"]


def test_every_snippet_language_is_handled() -> None:
    languages = {b.language for b in blocks()}
    assert languages <= {"", "python", "toml"}, languages
    assert OMNISAFE and MCAP_READER and TOML
