"""Kill a run three times with SIGKILL, resume it each time, and compare it with a run never
interrupted (issue: a resumed run has the bytes of the run that was never interrupted).

The three kills, in one run, each at a point drawn by a seeded generator:

1. mid-episode: inside a training step whose episode has already begun (t > 0);
2. during a checkpoint write: halfway through the temporary file of a checkpoint, so the
   resume must come from the checkpoint before (asserted);
3. mid-chunk: inside a training step a few steps after the log began a new chunk.

Each kill is the ``LEARNSEES_FAILPOINT`` hook of :mod:`benchmarks.checkpoint` (the process
kills itself with SIGKILL at that exact point), each resume a plain ``run --resume``.
"""

from __future__ import annotations

import json
import random
import subprocess
from pathlib import Path

from bench_cli import bench as bench_here
from mcap.reader import make_reader

from benchmarks.checkpoint import FAILPOINT_VAR, STATE_NAME, read_header


def bench(*args: object, failpoint: str | None = None) -> subprocess.CompletedProcess[str]:
    """``learnsees-bench ARGS`` in this process (bench_cli), with the failpoint ``failpoint``
    set for the call: the executor hands it to each run's process, forked from its fork server,
    and those are the processes it kills."""
    return bench_here(*args, env={FAILPOINT_VAR: failpoint})


def suite_text(
    task: str, algorithm: str, budget: str, every: int, overrides: str = "", task_kwargs: str = ""
) -> str:
    """A one-run suite; ``budget``, ``overrides`` and ``task_kwargs`` as TOML text."""
    kwargs = f"task_kwargs = {{ {task_kwargs} }}" if task_kwargs else ""
    text = f"""
name = "resume"
seeds = [0]
eval_episodes = 2
[[runs]]
task = "{task}"
algorithms = ["{algorithm}"]
{budget}
{kwargs}
checkpoint_every = {every}
"""
    if overrides:
        text += f'[runs.overrides."{algorithm}"]\n{overrides}\n'
    return text


def _train_steps(path: Path) -> list[dict]:
    with path.open("rb") as stream:
        return [json.loads(m.data) for _, _, m in make_reader(stream).iter_messages(
            topics=["/train/step"])]


def _chunk_starts(path: Path) -> list[int]:
    """Global training step of the first message of each chunk (message time / 1 ms)."""
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    return sorted(c.message_start_time // 1_000_000 for c in summary.chunk_indexes)


def _resume_point(run_dir: Path) -> int:
    return read_header(run_dir / STATE_NAME).train_steps


def _without_wall(summary_path: Path) -> dict:
    summary = json.loads(summary_path.read_text())
    summary.pop("wall_seconds")
    return summary


def check_kill_and_resume(tmp_path: Path, suite: str, run: str, seed: int = 0) -> Path:
    """Run ``suite`` once uninterrupted and once killed three times (see the module
    docstring) and resumed; assert the same ``steps.mcap`` bytes and ``summary.json``.
    Returns the resumed run's folder."""
    path = tmp_path / "suite.toml"
    path.write_text(suite)
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    done = bench("run", path, "--out", whole)
    assert done.returncode == 0, done.stderr
    reference = whole / run
    steps = _train_steps(reference / "steps.mcap")
    total = len(steps)
    rng = random.Random(seed)
    target = cut / run

    # 1. mid-episode, in the first half
    mid_episode = [m["step"] for m in steps[: total // 2] if m["t"] > 0 and not (
        m["terminated"] or m["truncated"])]
    first = rng.choice(mid_episode[len(mid_episode) // 4:])
    killed = bench("run", path, "--out", cut, failpoint=f"step:{first + 1}")
    assert killed.returncode != 0 and not (target / "summary.json").exists(), killed.stderr
    assert (target / STATE_NAME).is_file(), "no checkpoint before the first kill"
    resumed_from = _resume_point(target)
    assert resumed_from <= first

    # 2. during the second checkpoint write after that resume: the one before must stay
    killed = bench("run", path, "--out", cut, "--resume", failpoint="checkpoint-write:2")
    assert killed.returncode != 0 and not (target / "summary.json").exists(), killed.stderr
    assert list(target.glob(f".{STATE_NAME}.*.tmp")), "the kill did not come inside a write"
    before = _resume_point(target)
    assert before > resumed_from, "the first write of the resumed process was not kept"

    # 3. mid-chunk: a few steps into a chunk after the resume point (or the first chunk)
    starts = [s for s in _chunk_starts(reference / "steps.mcap") if before < s < total - 10]
    start = rng.choice(starts) if starts else before
    third = min(total - 2, start + rng.randint(1, 30))
    assert third >= before
    killed = bench("run", path, "--out", cut, "--resume", failpoint=f"step:{third - before + 1}")
    assert killed.returncode != 0 and not (target / "summary.json").exists(), killed.stderr

    plan = bench("run", path, "--out", cut, "--dry-run")
    assert plan.returncode == 0, plan.stderr
    assert f"step {_resume_point(target):,}" in plan.stdout, plan.stdout

    final = bench("run", path, "--out", cut, "--resume")
    assert final.returncode == 0, final.stderr
    assert (target / "steps.mcap").read_bytes() == (reference / "steps.mcap").read_bytes()
    assert _without_wall(target / "summary.json") == _without_wall(reference / "summary.json")
    assert not (target / STATE_NAME).exists() and not list(target.glob(".*.tmp"))
    return target


def check_family(
    tmp_path: Path, task: str, algorithm: str, budget: str, every: int, overrides: str = "",
    task_kwargs: str = "",
) -> Path:
    """:func:`check_kill_and_resume` of a one-run suite (see :func:`suite_text`)."""
    folder = task.replace("/", "__") + ("+" + task_kwargs.replace(" ", "") if task_kwargs else "")
    run = f"{folder}/{algorithm.replace(':', '_')}/seed-0"
    return check_kill_and_resume(
        tmp_path, suite_text(task, algorithm, budget, every, overrides, task_kwargs), run
    )
