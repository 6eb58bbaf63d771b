"""The published board in leaderboard/: every entry's own records hold and the generated files
follow the current submissions.

The full check, logs and re-execution included, is ``learnsees-bench verify --rerun`` (done
before an entry is published); here the logs may be absent (a fresh clone), so the
submissions' own consistency and the board's trust records are checked.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from benchmarks.algorithms import is_own_loop
from benchmarks.experiments import experiments
from benchmarks.leaderboard import read_trust
from benchmarks.provenance import run_configs
from benchmarks.submission import sha256_file
from benchmarks.verify import check_records, load_submission
from envs import TASK_IDS

BOARD = Path(__file__).resolve().parents[2] / "leaderboard"
PATHS = sorted((BOARD / "submissions").glob("*.json"))


def test_the_board_has_submissions():
    assert PATHS, "leaderboard/submissions/ is empty"


@pytest.mark.parametrize("path", PATHS, ids=[p.stem for p in PATHS])
def test_every_published_submission_is_consistent(path):
    check_records(load_submission(path))  # schema, seeds, aggregates from the summaries


def test_generated_files_follow_the_submissions():
    trust = read_trust(BOARD)
    assert set(trust) == {p.stem for p in PATHS}
    for path in PATHS:
        assert trust[path.stem].sha256 == sha256_file(path), f"regenerate: {path.name} changed"
        # rerun before publishing; an own loop's runs cannot be re-run here: verified
        configs = run_configs(json.loads(path.read_text()))
        own_loop = all(is_own_loop(config) for config in configs)
        assert trust[path.stem].level == ("verified" if own_loop else "reproduced"), path.name
    with (BOARD / "leaderboard.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    found = experiments([json.loads(p.read_text()) for p in PATHS])  # a row per experiment
    assert len(rows) == len(found)
    assert sorted(int(r["seeds"]) for r in rows) == sorted(len(e.seeds) for e in found)
    readme = (BOARD / "README.md").read_text()
    assert all(f"`{p.stem}`" in readme for p in PATHS)
    page = (BOARD / "index.html").read_text()
    assert all(f'href="submissions/{p.name}"' in page for p in PATHS)


def test_the_board_covers_every_task_of_the_suite():
    """Every registered task has an entry on the board (PointGoal1 at the short budget)."""
    tasks = {
        entry["task"] for path in PATHS for entry in json.loads(path.read_text())["entries"]
    }
    assert tasks == set(TASK_IDS), f"tasks missing from the board: {set(TASK_IDS) - tasks}"
