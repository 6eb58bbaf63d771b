"""``withdraw``: entries taken out of a published submission, the rest keeping its trust."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner, Result

from benchmarks.cli import app
from benchmarks.run import execute_run
from benchmarks.suite import expand, parse_suite


def invoke(*args: object) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def board(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One submission of two entries (random on GridWorld and on CostCartPole), reproduced."""
    base = tmp_path_factory.mktemp("withdraw")
    suite = parse_suite({
        "name": "withdraw", "seeds": [0], "eval_episodes": 2,
        "runs": [{"task": task, "algorithms": ["random"], "train_steps": 150}
                 for task in ("learnsees/GridWorld-v0", "learnsees/CostCartPole-v0")],
    })
    for spec in expand(suite):
        execute_run(spec, base / "runs")
    board = base / "board"
    result = invoke("submit", base / "runs", "--name", "two entries", "--board", board,
                    "--copy-logs")
    assert result.exit_code == 0, result.stderr
    assert invoke("leaderboard", "--board", board, "--rerun").exit_code == 0
    return board


def only(board: Path) -> Path:
    (path,) = (board / "submissions").glob("*.json")
    return path


def test_a_withdrawn_entry_leaves_the_rest_with_its_trust(board, tmp_path):
    copy = tmp_path / "board"
    shutil.copytree(board, copy)
    shutil.rmtree(copy / "logs")  # as on a fresh clone: nothing left to re-check with
    path = only(copy)
    result = invoke("withdraw", path, "--task", "learnsees/CostCartPole-v0", "--algorithm",
                    "random", "--reason", "re-made elsewhere", "--board", copy)
    assert result.exit_code == 0, result.stderr
    data = json.loads(path.read_text())
    assert [e["variant"] for e in data["entries"]] == ["learnsees__GridWorld-v0"]
    assert invoke("leaderboard", "--board", copy).exit_code == 0
    trust = json.loads((copy / "trust.json").read_text())[path.stem]
    assert trust["level"] == "reproduced"
    assert "learnsees__CostCartPole-v0/random (re-made elsewhere)" in trust["notes"][-1]
    assert "CostCartPole" not in (copy / "leaderboard.csv").read_text()


@pytest.mark.parametrize(("args", "message"), [
    (["--task", "learnsees/PointGoal1-v0", "--algorithm", "random"],
     "has no entry of random on learnsees/PointGoal1-v0"),
    (["--task", "learnsees/GridWorld-v0", "--algorithm", "dqn"], "has no entry of dqn"),
])
def test_an_entry_the_submission_lacks_is_refused_and_nothing_written(board, tmp_path, args,
                                                                      message):
    copy = tmp_path / "board"
    shutil.copytree(board, copy)
    before = {p: p.read_bytes() for p in copy.rglob("*") if p.is_file()}
    result = invoke("withdraw", only(copy), *args, "--reason", "x", "--board", copy)
    assert result.exit_code == 2 and len(result.stderr.splitlines()) == 1
    assert message in result.stderr
    assert {p: p.read_bytes() for p in copy.rglob("*") if p.is_file()} == before


def test_withdrawing_every_entry_is_refused(board, tmp_path):
    copy = tmp_path / "board"
    shutil.copytree(board, copy)
    path = only(copy)
    first = invoke("withdraw", path, "--task", "learnsees/GridWorld-v0", "--algorithm", "random",
                   "--reason", "x", "--board", copy)
    assert first.exit_code == 0
    last = invoke("withdraw", path, "--task", "learnsees__CostCartPole-v0", "--algorithm",
                  "random", "--reason", "x", "--board", copy)
    assert last.exit_code == 2 and "remove the file instead" in last.stderr
