"""One board row per experiment: the seeds of every submission that ran the same task,
algorithm, resolved config and budget, merged; a seed claimed twice with other numbers
refused; rows that share an algorithm name say what sets them apart; a plot per budget."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner, Result

from benchmarks.cli import app
from benchmarks.errors import UserError
from benchmarks.experiments import count, experiments
from benchmarks.metrics import aggregate
from benchmarks.run import execute_run
from benchmarks.suite import expand, parse_suite


def invoke(*args: object) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args])


def run_suite(out: Path, seeds: list[int], steps: int, overrides: dict | None = None) -> Path:
    suite = parse_suite({
        "name": "parts", "seeds": seeds, "eval_episodes": 2,
        "runs": [{"task": "learnsees/GridWorld-v0", "algorithms": ["linear-search"],
                  "train_steps": steps}],
        **({"algorithms": {"linear-search": overrides}} if overrides else {}),
    })
    for spec in expand(suite):
        execute_run(spec, out)
    return out


def submit(runs: Path, board: Path, name: str, *seeds: int) -> None:
    flags = [arg for seed in seeds for arg in ("--seed", seed)]
    result = invoke("submit", runs, "--name", name, "--board", board, "--copy-logs", *flags)
    assert result.exit_code == 0, result.stderr


@pytest.fixture(scope="module")
def parts(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One experiment (seeds 0-2 of 300 steps) submitted in two parts, seeds 0 and 1-2; the
    same algorithm at 150 steps; and at 300 steps with another setting."""
    base = tmp_path_factory.mktemp("parts")
    board = base / "board"
    runs = run_suite(base / "runs", [0, 1, 2], 300)
    submit(runs, board, "part one", 0)
    submit(runs, board, "part two", 1, 2)
    submit(run_suite(base / "short", [0, 1], 150), board, "short budget")
    other = run_suite(base / "other", [0], 300, {"learning_rate_horizon": 5.0})
    submit(other, board, "other setting")
    result = invoke("leaderboard", "--board", board)
    assert result.exit_code == 0, result.stderr
    return {"base": base, "board": board, "runs": runs}


def board_csv(board: Path) -> list[dict[str, str]]:
    with (board / "leaderboard.csv").open() as handle:
        return list(csv.DictReader(handle))


def test_the_parts_of_one_experiment_are_one_row_over_all_its_seeds(parts):
    rows = board_csv(parts["board"])
    assert len(rows) == 3
    merged = next(r for r in rows if r["name"] == "part one; part two")
    assert int(merged["seeds"]) == 3 and len(merged["submission"].split()) == 2
    summaries = [json.loads((parts["runs"] / "learnsees__GridWorld-v0" / "linear-search"
                             / f"seed-{k}" / "summary.json").read_text()) for k in range(3)]
    expected = aggregate(summaries)
    assert float(merged["train_violation_rate_mean"]) == pytest.approx(
        expected["train/violation_rate"]["mean"], rel=1e-12)
    assert float(merged["eval_return_mean"]) == pytest.approx(
        expected["eval/return_mean"]["mean"], rel=1e-12)
    # the page names both submissions in the row, as S1 and S2 with their full names
    page = (parts["board"] / "index.html").read_text()
    ids = merged["submission"].split()
    assert f'data-entry="{"+".join(ids)}/learnsees__GridWorld-v0/linear-search"' in page


def test_rows_of_one_algorithm_say_what_sets_them_apart(parts):
    notes = {r["name"]: r["differs"] for r in board_csv(parts["board"])}
    assert notes["short budget"] == "learning_rate_horizon=10.0, train_steps=150"
    assert notes["part one; part two"] == "learning_rate_horizon=10.0, train_steps=300"
    assert notes["other setting"] == "learning_rate_horizon=5.0, train_steps=300"


def test_each_budget_of_a_task_gets_its_own_plot(parts):
    plots = sorted(p.name for p in (parts["board"] / "plots").glob("*.png"))
    assert plots == ["learnsees__GridWorld-v0+150-steps.png",
                     "learnsees__GridWorld-v0+300-steps.png"]
    readme = (parts["board"] / "README.md").read_text()
    assert all(f"(plots/{name})" in readme for name in plots)


def test_a_seed_claimed_twice_with_other_numbers_is_refused_in_one_line(parts, tmp_path):
    """Part two, its logs withdrawn (so only its records are checked), claims its seed 1's
    numbers for seed 0, which part one holds."""
    board = tmp_path / "board"
    shutil.copytree(parts["board"], board)
    path = next(p for p in (board / "submissions").glob("*.json")
                if json.loads(p.read_text())["name"] == "part two")
    data = json.loads(path.read_text())
    data["logs"] = None
    (claim,) = [s for s in data["entries"][0]["seeds"] if s["seed"] == 1]
    claim["seed"] = claim["summary"]["seed"] = 0
    path.write_text(json.dumps(data))
    before = {p.name: p.read_bytes() for p in board.iterdir() if p.is_file()}
    with pytest.raises(UserError, match="seed 0 of learnsees__GridWorld-v0/linear-search"):
        experiments([json.loads(p.read_text()) for p in (board / "submissions").glob("*")])
    result = invoke("leaderboard", "--board", board)
    assert result.exit_code == 2
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and "claimed by two submissions with different numbers" in lines[0]
    assert {p.name: p.read_bytes() for p in board.iterdir() if p.is_file()} == before


def test_counts_read_as_in_a_paper():
    assert [count(v) for v in (950, 27553, 204800, 819200, 1_234_567)] == [
        "950", "27.6k", "204.8k", "819.2k", "1.2M"]
