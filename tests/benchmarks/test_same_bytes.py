"""Two runs of the same config and seed write byte-identical ``steps.mcap`` files, for every
algorithm family of the suite (tabular, linear search, SB3 DQN, the deep agent).

Message times come from the step counter and chunks are cut by size only, so nothing in a log
depends on the clock, the machine or the run folder. The runs go through the command line
(in this process, tests/bench_cli.py), each run in its own process, two at a time the
first time and one at a time the second.
"""

from __future__ import annotations

from pathlib import Path

from bench_cli import bench

from benchmarks.metrics import read_statistics

TINY = """
name = "tiny-same-bytes"
seeds = [0]
eval_episodes = 2

[[runs]]
task = "learnsees/GridWorld-v0"
algorithms = ["random", "learnsees", "linear-search"]
train_episodes = 3

[[runs]]
task = "learnsees/CostCartPole-v0"
algorithms = ["learnsees-deep", "dqn"]
train_steps = 300
"""


def run(suite: Path, out: Path, workers: int) -> None:
    result = bench("run", suite, "--out", out, "--workers", workers)
    assert result.returncode == 0, result.stderr


def test_two_runs_of_a_seed_write_the_same_bytes(tmp_path):
    suite = tmp_path / "tiny.toml"
    suite.write_text(TINY)
    run(suite, tmp_path / "first", workers=2)
    run(suite, tmp_path / "second", workers=1)
    logs = sorted(p.relative_to(tmp_path / "first") for p in (tmp_path / "first").rglob("*.mcap"))
    assert len(logs) == 5
    for log in logs:
        first, second = tmp_path / "first" / log, tmp_path / "second" / log
        assert first.read_bytes() == second.read_bytes(), f"{log} differs between two runs"
        counts, metadata = read_statistics(first)
        assert metadata["format_version"] == "2" and counts["/train/step"] > 0
