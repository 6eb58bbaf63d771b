"""``learnsees-bench leaderboard``: regenerated from verified submissions, trust levels shown."""

from __future__ import annotations

import csv
import hashlib
import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner, Result

from benchmarks.cli import app
from benchmarks.provenance import describe_machine, machine
from benchmarks.run import execute_run
from benchmarks.suite import expand, parse_suite


def invoke(*args: object) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args])


def folder_digest(folder: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        digest.update(path.relative_to(folder).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def run_suite(out: Path, seeds: list[int], steps: int) -> Path:
    suite = parse_suite({
        "name": "board", "seeds": seeds, "eval_episodes": 3,
        "runs": [{"task": "learnsees/GridWorld-v0", "algorithms": ["random"],
                  "train_steps": steps}],
    })
    for spec in expand(suite):
        execute_run(spec, out)
    return out


@pytest.fixture()
def board(tmp_path: Path) -> Path:
    """Two submissions: ``with logs`` (copied into the board) and ``without logs``."""
    board = tmp_path / "board"
    first = invoke("submit", run_suite(tmp_path / "a", [0, 1], 300), "--name", "with logs",
                   "--board", board, "--copy-logs")
    assert first.exit_code == 0, first.stderr
    runs = run_suite(tmp_path / "b", [2, 3], 200)
    second = invoke("submit", runs, "--name", "without logs", "--board", board,
                    "--label", "short budget")
    assert second.exit_code == 0, second.stderr
    shutil.rmtree(runs)
    return board


def submissions(board: Path) -> dict[str, dict]:
    return {
        p.stem: json.loads(p.read_text()) for p in (board / "submissions").glob("*.json")
    }


def test_board_rows_follow_the_submissions_with_their_trust(board):
    result = invoke("leaderboard", "--board", board)
    assert result.exit_code == 0, result.stderr
    subs = submissions(board)
    trust = json.loads((board / "trust.json").read_text())
    levels = {subs[k]["name"]: v["level"] for k, v in trust.items()}
    assert levels == {"with logs": "verified", "without logs": "unverified"}

    with (board / "leaderboard.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 2
    for row in rows:
        entry = subs[row["submission"]]["entries"][0]
        stats = entry["aggregates"]
        assert row["trust"] == trust[row["submission"]]["level"]
        assert float(row["train_violation_rate_mean"]) == stats["train/violation_rate"]["mean"]
        assert float(row["eval_return_mean"]) == stats["eval/return_mean"]["mean"]
        assert int(row["seeds"]) == len(entry["seeds"])
    rates = [float(r["train_violation_rate_mean"]) for r in rows]
    assert rates == sorted(rates)  # ranked by training violation rate

    readme = (board / "README.md").read_text()
    assert "## learnsees/GridWorld-v0" in readme
    # the same algorithm at two budgets: each row says which, and each budget has its plot
    assert "| with logs | verified | random (train_steps=300) |" in readme
    assert "| without logs (short budget) | unverified | random (train_steps=200) |" in readme
    stem = "learnsees__GridWorld-v0+300-steps"
    assert f"![{stem}](plots/{stem}.png)" in readme
    png = board / "plots" / f"{stem}.png"
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert not list(board.rglob("*.tmp"))


def test_a_reproduction_is_kept_for_an_unchanged_submission(board):
    assert invoke("leaderboard", "--board", board, "--rerun").exit_code == 0
    subs = submissions(board)
    by_name = {s["name"]: k for k, s in subs.items()}
    trust = json.loads((board / "trust.json").read_text())
    assert trust[by_name["with logs"]]["level"] == "reproduced"
    # re-executing the recorded config confirms the numbers, but without logs it stays
    # unverified: its hashes could not be checked
    assert trust[by_name["without logs"]]["level"] == "unverified"
    shutil.rmtree(board / "logs")  # as on a fresh clone where the logs were not published
    assert invoke("leaderboard", "--board", board).exit_code == 0
    again = json.loads((board / "trust.json").read_text())
    assert again[by_name["with logs"]]["level"] == "reproduced"
    # --rerun leaves an unchanged, reproduced submission as it was (nothing re-executed)
    assert invoke("leaderboard", "--board", board, "--rerun").exit_code == 0
    assert json.loads((board / "trust.json").read_text())[by_name["with logs"]] == (
        trust[by_name["with logs"]]
    )
    assert invoke("leaderboard", "--board", board, "--recheck").exit_code == 0
    rechecked = json.loads((board / "trust.json").read_text())
    assert rechecked[by_name["with logs"]]["level"] == "reproduced"
    assert any("reproduced on" in note for note in rechecked[by_name["with logs"]]["notes"])
    # made in this process, outside the executors' numeric regime: the board says a
    # reproduction holds on the processor kind its run.json recorded, and shows it
    kind = describe_machine(machine())
    readme = (board / "README.md").read_text()
    assert f"| with logs | reproduced on {kind} | random (train_steps=300) |" in readme
    page = (board / "index.html").read_text()
    assert f"reproduced</span><br><small>on {kind}</small>" in page
    assert "<td>none</td>" in page  # its numeric regime


def test_a_refused_submission_stops_the_board_and_nothing_is_written(board):
    assert invoke("leaderboard", "--board", board).exit_code == 0
    path = next(
        p for p in (board / "submissions").glob("*.json")
        if json.loads(p.read_text())["name"] == "with logs"
    )
    data = json.loads(path.read_text())
    data["entries"][0]["seeds"][0]["summary"]["train/violations"] += 1
    path.write_text(json.dumps(data))
    before = folder_digest(board)
    result = invoke("leaderboard", "--board", board)
    assert result.exit_code == 2
    assert len(result.stderr.splitlines()) == 1
    assert "refused" in result.stderr and "board not regenerated" in result.stderr
    assert folder_digest(board) == before


def test_an_empty_board_is_one_line_exit_2(tmp_path):
    result = invoke("leaderboard", "--board", tmp_path / "nothing")
    assert result.exit_code == 2 and result.stderr.startswith("error: no submissions in")
