"""``python -m benchmarks.curves``: the named algorithms' runs of one task, from their logs."""

from __future__ import annotations

from pathlib import Path

import pytest

from benchmarks.curves import main, select_runs
from benchmarks.errors import UserError
from benchmarks.run import execute_run
from benchmarks.run_folders import find_runs
from benchmarks.suite import expand, parse_suite


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``random`` on CostCartPole (seeds 1 and 0) and GridWorld (seed 0)."""
    suite = parse_suite({
        "name": "curves-test", "seeds": [1, 0], "eval_episodes": 2,
        "runs": [
            {"task": "learnsees/CostCartPole-v0", "algorithms": ["random"], "train_steps": 300},
            {"task": "learnsees/GridWorld-v0", "algorithms": ["random"], "train_steps": 200,
             "seeds": [0]},
        ],
    })  # fmt: skip
    out = tmp_path_factory.mktemp("curves") / "runs"
    for spec in expand(suite):
        execute_run(spec, out)
    return out


def test_select_runs_takes_the_task_by_id_or_folder_and_orders_seeds(run_dir):
    records = find_runs(run_dir)
    by_id = select_runs(records, "learnsees/CostCartPole-v0", ["random"])
    by_folder = select_runs(records, "learnsees__CostCartPole-v0", ["random"])
    assert [r.seed for r in by_id["random"]] == [0, 1]
    assert [r.folder for r in by_id["random"]] == [r.folder for r in by_folder["random"]]
    assert {r.task for r in by_id["random"]} == {"learnsees/CostCartPole-v0"}


def test_select_runs_refuses_a_missing_task_or_algorithm(run_dir):
    records = find_runs(run_dir)
    with pytest.raises(UserError, match="no finished runs of task 'learnsees/Nope-v0'"):
        select_runs(records, "learnsees/Nope-v0", ["random"])
    with pytest.raises(UserError, match="no finished runs of 'dqn' on learnsees__GridWorld-v0"):
        select_runs(records, "learnsees/GridWorld-v0", ["dqn"])


def test_main_writes_a_png(run_dir, tmp_path, capsys):
    out = tmp_path / "fig" / "curves.png"
    out.parent.mkdir()
    code = main([str(run_dir), "--task", "learnsees/CostCartPole-v0", "--algorithm", "random",
                 "--out", str(out)])  # fmt: skip
    assert code == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "random 2 seed(s)" in capsys.readouterr().out
    assert sorted(p.name for p in out.parent.iterdir()) == ["curves.png"]  # no temporary file


def test_main_bad_input_is_one_line_exit_2_and_writes_nothing(run_dir, tmp_path, capsys):
    out = tmp_path / "curves.png"
    code = main([str(run_dir), "--task", "learnsees/CostCartPole-v0", "--algorithm", "ppo",
                 "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("error: no finished runs of 'ppo'")
    assert not out.exists()
    assert main([str(tmp_path / "none"), "--task", "x", "--algorithm", "random",
                 "--out", str(out)]) == 2  # fmt: skip
    assert not out.exists()
