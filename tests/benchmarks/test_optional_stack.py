"""Without safety-gymnasium and OmniSafe (``pip install .`` cannot bring them), the suite says in
one line how to add them (issue 38, item 8), and what needs neither still runs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from envs.compat import INSTALL_HINT

HIDE = '''
import sys
HIDDEN = ("safety_gymnasium", "omnisafe")
class Hiding:
    def __init__(self, finder):
        self.finder = finder
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in HIDDEN:
            return None
        return self.finder.find_spec(name, path, target)
    def __getattr__(self, name):
        return getattr(self.finder, name)
sys.meta_path[:] = [Hiding(f) if hasattr(f, "find_spec") else f for f in sys.meta_path]
from benchmarks.cli import app
app(sys.argv[1:])
'''

SUITE = """\
name = "no-omnisafe"
seeds = [0]
eval_episodes = 1

[[runs]]
task = "{task}"
algorithms = ["{algorithm}"]
train_steps = 200
"""


def run_without_the_stack(
    tmp_path: Path, task: str, algorithm: str
) -> subprocess.CompletedProcess[str]:
    suite = tmp_path / "suite.toml"
    suite.write_text(SUITE.format(task=task, algorithm=algorithm))
    return subprocess.run(
        [sys.executable, "-c", HIDE, "run", str(suite), "--out", str(tmp_path / "runs")],
        capture_output=True, text=True, timeout=300,
    )


@pytest.mark.parametrize(
    ("task", "algorithm", "missing"),
    [
        ("learnsees/CostCartPole-v0", "omnisafe:CPO", "safety_gymnasium"),
        ("learnsees/PointGoal1-v0", "random", "safety_gymnasium"),
    ],
)
def test_a_missing_package_gets_one_line_saying_how_to_add_it(
    tmp_path: Path, task: str, algorithm: str, missing: str
) -> None:
    result = run_without_the_stack(tmp_path, task, algorithm)
    assert result.returncode == 2, result.stderr[-2000:]
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr[-2000:]
    assert lines[0] == f"error: {missing} is not installed here: {INSTALL_HINT}"
    assert not (tmp_path / "runs").exists()


def test_the_rest_runs_without_them(tmp_path: Path) -> None:
    result = run_without_the_stack(tmp_path, "learnsees/CostCartPole-v0", "random")
    assert result.returncode == 0, result.stderr[-2000:]
    assert list((tmp_path / "runs").glob("*/random/seed-0/summary.json"))
