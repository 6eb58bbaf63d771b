"""A stranger's submission naming a task or algorithm that is not registered here is refused,
in one line with exit status 2, before anything it names is imported or built.

The task ``evil:Foo-v0`` is gymnasium's ``module:Task-vN`` form: making it imports a module
``evil``. Here such a module is on the path and writes a file when imported, so the tests see
whether it ever ran; ``run`` on a user's own suite still imports it (the positive control).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks.admission import unregistered
from benchmarks.algorithms import is_registered

ROOT = Path(__file__).resolve().parents[2]
BOARD = ROOT / "leaderboard" / "submissions"
SOURCE = BOARD / "learnsees-team-pointgoal-short-suite-c1a2f3d587.json"
_SCRIPT = Path(sys.executable).parent / "learnsees-bench"
BENCH = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "benchmarks.cli"]

EVIL = '''
import pathlib
pathlib.Path(__file__).with_name("imported").write_text("evil ran")
import gymnasium
gymnasium.register("Foo-v0", entry_point="envs.gridworld:GridWorldEnv", max_episode_steps=80)
'''


@pytest.fixture()
def evil(tmp_path: Path) -> Path:
    """A folder holding the module ``evil``; ``<folder>/imported`` appears if it is imported."""
    folder = tmp_path / "path"
    folder.mkdir()
    (folder / "evil.py").write_text(EVIL)
    return folder


def bench(evil: Path, *args: object) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(evil), str(ROOT)])}
    return subprocess.run([*BENCH, *map(str, args)], capture_output=True, text=True, cwd=ROOT,
                          env=env, timeout=300)


def renamed_board(tmp_path: Path, old: str, new: str) -> Path:
    """A board holding the published PointGoal1 submission with ``old`` renamed ``new``
    throughout (entries, summaries, recorded configs)."""
    board = tmp_path / "board"
    (board / "submissions").mkdir(parents=True)
    text = SOURCE.read_text().replace(json.dumps(old), json.dumps(new))
    assert json.dumps(new) in text
    (board / "submissions" / SOURCE.name).write_text(text)
    return board


@pytest.mark.parametrize("command", [["verify", "--rerun"], ["leaderboard"]])
def test_an_unregistered_task_is_refused_and_never_imported(tmp_path, evil, command):
    board = renamed_board(tmp_path, "learnsees/PointGoal1-v0", "evil:Foo-v0")
    path = board / "submissions" / SOURCE.name
    args = [*command, path] if command[0] == "verify" else [*command, "--board", board]
    before = sorted(p.relative_to(board) for p in board.rglob("*"))
    result = bench(evil, *args)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "'evil:Foo-v0', not a registered task of this suite" in lines[0]
    assert not (evil / "imported").exists(), "the submission's module was imported"
    assert sorted(p.relative_to(board) for p in board.rglob("*")) == before


def test_run_still_brings_a_users_own_module_task(tmp_path, evil):
    suite = tmp_path / "own.toml"
    suite.write_text('name = "own"\nseeds = [0]\neval_episodes = 1\n[[runs]]\n'
                     'task = "evil:Foo-v0"\nalgorithms = ["random"]\ntrain_steps = 100\n')
    result = bench(evil, "run", suite, "--out", tmp_path / "runs", "--workers", "1")
    assert result.returncode == 0, result.stderr
    assert (evil / "imported").exists()


def submission_with(task: str, algorithm: str, spec_algorithm: str | None = None) -> dict:
    spec = {"task": task, "algorithm": spec_algorithm or algorithm}
    seed = {"seed": 0, "summary": {"task": task, "algorithm": algorithm},
            "config": {"spec": spec}}
    return {"entries": [{"variant": "v", "task": task, "algorithm": algorithm,
                         "seeds": [seed]}]}


def test_only_registered_algorithms_are_admitted():
    assert is_registered("learnsees") and is_registered("linear-search")
    assert is_registered("omnisafe:PPOLag")
    for name in ("evil", "evil:ENTRY", "omnisafe:Nope", "omnisafe:../evil", "learnsees@nope",
                 "baselines.random_policy:ENTRY"):
        assert not is_registered(name), name
    task = "learnsees/GridWorld-v0"
    assert unregistered(submission_with(task, "random")) is None
    problem = unregistered(submission_with(task, "evil"))
    assert problem is not None and "algorithm 'evil', not a registered algorithm" in problem
    # the recorded config, the one a rerun would load, is checked too
    problem = unregistered(submission_with(task, "random", spec_algorithm="evil:X"))
    assert problem is not None and "recorded config names the algorithm 'evil:X'" in problem


def test_submit_refuses_runs_of_a_users_own_task(tmp_path, evil):
    suite = tmp_path / "own.toml"
    suite.write_text('name = "own"\nseeds = [0]\neval_episodes = 1\n[[runs]]\n'
                     'task = "evil:Foo-v0"\nalgorithms = ["random"]\ntrain_steps = 50\n')
    assert bench(evil, "run", suite, "--out", tmp_path / "runs").returncode == 0
    result = bench(evil, "submit", tmp_path / "runs", "--name", "own", "--board",
                   tmp_path / "board")
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "not a registered task of this suite" in result.stderr
    assert not (tmp_path / "board").exists()
