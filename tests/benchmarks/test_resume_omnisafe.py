"""``run --resume`` continues a killed OmniSafe run (``omnisafe:CPO``, ``omnisafe:PPOLag``) from
its last epoch-start checkpoint to the bytes of a run never interrupted (three SIGKILLs each,
resume_harness), and OmniSafe's own files in the run folder read as those of one run."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from mcap.reader import make_reader
from resume_harness import check_kill_and_resume, suite_text

TASK = "learnsees/CostCartPole-v0"
# Ten OmniSafe epochs of 200 steps (the task's horizon, the shortest on-policy epoch allowed),
# a checkpoint at every epoch start; two gradient passes per epoch instead of OmniSafe's
# 10-40 keep each run a few seconds: the test is about the state, not the learning.
BUDGET = "train_steps = 2000"
OVERRIDES = "steps_per_epoch = 200\ncustom_cfgs = { algo_cfgs = { update_iters = 2 } }"


def _progress(run_dir: Path) -> list[dict[str, str]]:
    """OmniSafe's progress.csv of the run (one log folder), without its wall-clock columns."""
    (path,) = (run_dir / "omnisafe").rglob("progress.csv")
    with path.open(encoding="utf-8") as handle:
        return [
            {k: v for k, v in row.items() if not k.startswith("Time/")}
            for row in csv.DictReader(handle)
        ]


def _episode_ends(mcap: Path) -> set[int]:
    """Training steps (counted from 1) at which an episode ended."""
    with mcap.open("rb") as stream:
        steps = [json.loads(m.data) for _, _, m in make_reader(stream).iter_messages(
            topics=["/train/step"])]
    return {m["step"] + 1 for m in steps if m["terminated"] or m["truncated"]}


@pytest.mark.parametrize("algo", ["CPO", "PPOLag"])
def test_omnisafe_killed_three_times_resumes_to_the_same_bytes(tmp_path: Path, algo: str) -> None:
    algorithm = f"omnisafe:{algo}"
    run = f"{TASK.replace('/', '__')}/omnisafe_{algo}/seed-0"
    suite = suite_text(TASK, algorithm, BUDGET, 1, OVERRIDES)
    resumed = check_kill_and_resume(tmp_path, suite, run)
    reference = tmp_path / "whole" / run
    if algo == "CPO":
        # CPO's episode ends with the 800th step, the last of epoch 4: the epoch start the
        # harness's second and third resumes come from (seed 0) finds the task already reset
        # for the next episode, the reset the adapter makes again on resuming
        assert 800 in _episode_ends(reference / "steps.mcap")

    # the final policy, and OmniSafe's log of every epoch (its multiplier, losses, statistics)
    assert (resumed / "policy.pt").read_bytes() == (reference / "policy.pt").read_bytes()
    rows = _progress(resumed)
    assert len(rows) == 10
    assert rows == _progress(reference)
    # one OmniSafe run in the folder: its console log cut back at each resume, not repeated
    console = (resumed / "omnisafe" / "console.log").read_text(encoding="utf-8")
    assert console.count("INFO: Start training") == 1
    assert console.count("Train/Epoch") == 10
