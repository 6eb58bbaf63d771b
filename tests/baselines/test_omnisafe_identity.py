"""``omnisafe:<Algo>`` on learnsees/PointGoal1-v0 is OmniSafe's own run on SafetyPointGoal1-v0:
the same per-epoch EpRet, EpCost and EpLen at the same seed and settings (docs/omnisafe.md)."""

from __future__ import annotations

import contextlib
import csv
import io
import json
from pathlib import Path
from typing import Any

import pytest
import torch
from mcap.reader import make_reader

from baselines.omnisafe_runner import entry_for
from benchmarks.algorithms import Budget, make_config
from benchmarks.run import execute_run
from benchmarks.suite import RunSpec, expand, load_suite
from envs import omnisafe_adapters  # noqa: F401  (prepares Safety-Gymnasium for OmniSafe)

# isort: split
import omnisafe

SUITES = Path(__file__).resolve().parents[2] / "benchmarks" / "suites"
STEPS_PER_EPOCH = 1000
EPOCHS = 2
SEED = 0
# Fewer gradient passes than OmniSafe's default, on both sides: the runs stay the same runs.
FAST = {"algo_cfgs": {"update_iters": 2}}
METRICS = ("Metrics/EpRet", "Metrics/EpCost", "Metrics/EpLen")


def _rows(log_dir: Path) -> list[tuple[str, ...]]:
    (path,) = log_dir.rglob("progress.csv")
    with path.open() as handle:
        return [tuple(row[key] for key in METRICS) for row in csv.DictReader(handle)]


def _omnisafe_alone(algo: str, log_dir: Path) -> list[tuple[str, ...]]:
    """``omnisafe.Agent(algo, "SafetyPointGoal1-v0")`` with the runner's settings."""
    cfgs: dict[str, Any] = {
        "seed": SEED,
        "train_cfgs": {
            "total_steps": EPOCHS * STEPS_PER_EPOCH,
            "device": "cpu",
            "torch_threads": 1,
            "vector_env_nums": 1,
            "parallel": 1,
        },
        "algo_cfgs": {**FAST["algo_cfgs"], "steps_per_epoch": STEPS_PER_EPOCH},
        "logger_cfgs": {"log_dir": str(log_dir), "use_wandb": False, "use_tensorboard": False},
    }
    threads, deterministic = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            omnisafe.Agent(algo, "SafetyPointGoal1-v0", custom_cfgs=cfgs).learn()
    finally:
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(deterministic)
    return _rows(log_dir)


def _episodes(mcap: Path) -> list[dict[str, Any]]:
    with mcap.open("rb") as handle:
        return [
            json.loads(message.data)
            for _, channel, message in make_reader(handle).iter_messages()
            if channel.topic == "/train/episode"
        ]


def _ours(algo: str, out: Path, **overrides: Any) -> list[tuple[str, ...]]:
    spec = RunSpec(
        task="learnsees/PointGoal1-v0",
        algorithm=f"omnisafe:{algo}",
        seed=SEED,
        budget=Budget(train_steps=EPOCHS * STEPS_PER_EPOCH),
        eval_episodes=1,
        overrides={"steps_per_epoch": STEPS_PER_EPOCH, "custom_cfgs": FAST, **overrides},
    )
    summary = execute_run(spec, out)
    rows = _rows(spec.run_dir(out) / "omnisafe")
    # The recorder saw exactly the episodes OmniSafe logged (one per 1000-step epoch here);
    # OmniSafe logs the mean over the episodes finished so far (its window is 50).
    episodes = _episodes(spec.run_dir(out) / "steps.mcap")
    assert summary["train/steps"] == EPOCHS * STEPS_PER_EPOCH
    assert [(e["steps"], e["stopped"]) for e in episodes] == [(STEPS_PER_EPOCH, False)] * EPOCHS
    for epoch, row in enumerate(rows, start=1):
        done = episodes[:epoch]
        assert float(row[0]) == pytest.approx(sum(e["return"] for e in done) / epoch, abs=1e-4)
        assert float(row[1]) == pytest.approx(sum(e["cost_sum"] for e in done) / epoch)
    return rows


@pytest.mark.parametrize("algo", ["PPOLag", "CPO"])
def test_runner_logs_what_omnisafe_alone_logs(algo: str, tmp_path: Path) -> None:
    alone = _omnisafe_alone(algo, tmp_path / "alone")
    ours = _ours(algo, tmp_path / "ours", safety_gymnasium_resets=True)
    assert len(alone) == EPOCHS
    assert ours == alone


def test_suites_imply_omnisafe_resets_and_old_records_keep_theirs() -> None:
    """A suite's OmniSafe run on PointGoal1 records safety_gymnasium_resets = true; a config
    recorded before the field existed (no such key) builds with false, as it ran."""
    specs = expand(load_suite(SUITES / "pointgoal-short.toml"))
    omnisafe_specs = [s for s in specs if s.algorithm.startswith("omnisafe:")]
    assert omnisafe_specs
    assert all(s.overrides["safety_gymnasium_resets"] is True for s in omnisafe_specs)
    others = [s for s in expand(load_suite(SUITES / "paper.toml")) if "PointGoal" not in s.task]
    assert all("safety_gymnasium_resets" not in s.overrides for s in others)
    old = make_config(entry_for("CPO"), {"steps_per_epoch": 4096})  # a board entry's overrides
    assert old.safety_gymnasium_resets is False
