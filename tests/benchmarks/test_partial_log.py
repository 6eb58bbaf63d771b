"""A killed run's log: ``inspect`` shows what is readable and exits 0; everything else refuses.

The log is cut in the middle of a chunk, as a run killed while writing one leaves it: the
messages of the whole chunks before the cut are read, and the metrics cover the episodes whose
episode message was among them.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from mcap.reader import make_reader
from typer.testing import CliRunner

from benchmarks.cli import app
from benchmarks.errors import UserError
from benchmarks.metrics import read_statistics, summarize
from benchmarks.partial_log import read_partial
from benchmarks.recorder import Recorder

EPISODES, STEPS = 60, 10


def record(path: Path) -> None:
    """60 training episodes of 10 steps: reward = episode index, cost 1 on every third step."""
    with Recorder(path, record_obs=False, obs_dim=1, epsilon_risk=0.5, chunk_size=3_000,
                  metadata={"task": "t", "seed": 0}) as rec:
        for episode in range(EPISODES):
            for t in range(STEPS):
                rec.step("train", action=0, reward=float(episode), cost=float(t % 3 == 0),
                         terminated=t == STEPS - 1, truncated=False)


@pytest.fixture()
def cut(tmp_path: Path) -> Path:
    path = tmp_path / "steps.mcap"
    record(path)
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and len(summary.chunk_indexes) > 4
    middle = summary.chunk_indexes[len(summary.chunk_indexes) // 2]
    data = path.read_bytes()
    path.write_bytes(data[: middle.chunk_start_offset + middle.chunk_length // 2])
    return path


def test_the_readable_part_and_its_complete_episodes(cut):
    partial = read_partial(cut)
    steps = partial.counts["/train/step"]
    episodes = partial.counts["/train/episode"]
    assert 0 < episodes < EPISODES and episodes * STEPS <= steps < EPISODES * STEPS
    assert partial.complete_episodes == {"train": episodes, "eval": 0}
    assert partial.metadata["task"] == "t"
    metrics = partial.metrics(0.5)
    assert metrics["train/episodes"] == episodes
    assert metrics["train/steps"] == episodes * STEPS  # the episode in progress is left out
    assert metrics["train/violations"] == episodes * 4
    assert metrics["train/return_mean"] == pytest.approx(STEPS * (episodes - 1) / 2)
    assert metrics["eval/steps"] == 0 and metrics["eval/return_mean"] is None


def test_inspect_shows_it_truncated_and_exits_0_while_the_rest_refuse(cut):
    result = CliRunner().invoke(app, ["inspect", str(cut)])
    assert result.exit_code == 0, result.stderr
    partial = read_partial(cut)
    assert "truncated: no summary section" in result.stdout
    assert re.search(rf"/train/episode\s*[│|]\s*{partial.counts['/train/episode']}\b",
                     result.stdout)
    assert re.search(rf"train/episodes\s*[│|]\s*{partial.complete_episodes['train']}\b",
                     result.stdout)
    for read in (read_statistics, summarize):
        with pytest.raises(UserError, match="truncated"):
            read(cut)


def test_inspect_still_refuses_what_is_no_run_log(tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap at all")
    for path in (junk, tmp_path / "missing.mcap"):
        result = CliRunner().invoke(app, ["inspect", str(path)])
        assert result.exit_code == 2 and result.stderr.count("\n") == 1, result.stderr
