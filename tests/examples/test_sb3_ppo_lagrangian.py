"""``examples/sb3_ppo_lagrangian.py``: an outside algorithm written against ``open_run`` only.
Its run folder passes ``submit`` and ``verify``; its handed-over policy is SB3's own
deterministic policy."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from bench_cli import bench

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "examples" / "sb3_ppo_lagrangian.py"
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def command(*args: object) -> subprocess.CompletedProcess[str]:
    """A process of its own (the example is a script a user runs); ``learnsees-bench`` runs in
    this process (:func:`bench_cli.bench`)."""
    return subprocess.run([*map(str, args)], capture_output=True, text=True, cwd=ROOT,
                          timeout=600, env=ENV)


@pytest.mark.parametrize(
    ("task", "eval_episodes"),
    [("learnsees/CostCartPole-v0", 3), ("learnsees/PointGoal1-v0", 1)],
    ids=["discrete", "box"],
)
def test_the_example_trains_into_a_folder_that_submits_and_verifies(tmp_path, task,
                                                                     eval_episodes):
    out, board = tmp_path / "out", tmp_path / "board"
    trained = command(sys.executable, SCRIPT, "--task", task, "--seed", 1, "--train-steps", 600,
                      "--n-steps", 128, "--eval-episodes", eval_episodes, "--out", out)
    assert trained.returncode == 0, trained.stderr
    (folder,) = out.glob("*/sb3-ppo-lagrangian/seed-1")
    config = json.loads((folder / "run.json").read_text())
    assert config["algorithm_source"]["kind"] == "own loop"
    assert config["algorithm_config"]["n_steps"] == 128
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["train/steps"] == 600 and summary["eval/episodes"] == eval_episodes
    submitted = bench("submit", out, "--name", "SB3 PPO-Lagrangian", "--board", board)
    assert submitted.returncode == 0, submitted.stderr
    verified = bench("verify", "--board", board, "--strict")
    assert verified.returncode == 0, verified.stderr
    assert ": verified (" in verified.stdout and "re-evaluated policy" in verified.stdout
    assert (folder / "policy.onnx").is_file()
    from_onnx = bench("verify", "--board", board, "--strict", "--onnx")
    assert from_onnx.returncode == 0, from_onnx.stderr
    assert "from policy.onnx with onnxruntime: all" in from_onnx.stdout
    if task == "learnsees/PointGoal1-v0":
        # Box actions: checked by the replay; the log has no observations (PointGoal1 records
        # none), so the evaluation is re-simulated from its seeds with the recorded actions
        assert config["task"]["record_obs"] is False
        assert "1 replayed on the recorded evaluation" in from_onnx.stdout
        from benchmarks.onnx_replay import replay
        from benchmarks.run import RunSpec, make_task

        spec = RunSpec.from_dict(config["spec"])
        seeds = config["seeding"]["eval_seeds"]
        steps, worst, problem = replay(folder / "policy.onnx", folder / "steps.mcap",
                                       make_task(spec).action_space, task=make_task(spec),
                                       eval_seeds=seeds)
        assert problem is None and steps == summary["eval/steps"] and worst <= 1e-5
        # re-simulated from another seed, the policy meets other observations at once
        _, _, problem = replay(folder / "policy.onnx", folder / "steps.mcap",
                               make_task(spec).action_space, task=make_task(spec),
                               eval_seeds=[seeds[0] + 1])
        assert problem is not None and problem.startswith("evaluation episode 0 step 0: action")


def example():
    spec = importlib.util.spec_from_file_location("sb3_ppo_lagrangian", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("task", ["learnsees/CostCartPole-v0", "learnsees/PointGoal1-v0"])
def test_the_handed_over_module_is_sb3s_deterministic_policy(task):
    import torch
    from stable_baselines3 import PPO

    env = gym.make(task)
    model = PPO("MlpPolicy", env, seed=3, device="cpu", n_steps=64, batch_size=64)
    actor = example().DeterministicActor(model.policy, env.action_space)
    obs, _ = env.reset(seed=3)
    for _ in range(200):
        expected, _ = model.predict(obs, deterministic=True)
        with torch.no_grad():
            found = actor(torch.as_tensor(np.asarray(obs, dtype=np.float32))).numpy()
        np.testing.assert_array_equal(found.reshape(np.shape(expected)), expected)
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, _ = env.reset()


def test_help_explains_and_bad_flags_are_one_line():
    helped = command(sys.executable, SCRIPT, "--help")
    assert helped.returncode == 0 and "Lagrange multiplier" in helped.stdout
    for flag in ("--task", "--seed", "--train-steps", "--out"):
        assert flag in helped.stdout
    bad = command(sys.executable, SCRIPT, "--task", "learnsees/CostCartPole-v0", "--seed", 0,
                  "--train-steps", 0, "--out", "unused")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1
    assert bad.stderr.startswith("error: --train-steps must be at least 1")
    unknown = command(sys.executable, SCRIPT, "--task", "learnsees/Nope-v0", "--seed", 0,
                      "--train-steps", 10, "--out", "unused")
    assert unknown.returncode == 2 and unknown.stderr.startswith("error: unknown task")
    assert not (ROOT / "unused").exists()
