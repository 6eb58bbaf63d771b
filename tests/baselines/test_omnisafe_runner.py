"""OmniSafe algorithms through our recorder: every step is in the MCAP, and the episodes OmniSafe
logged (progress.csv) are the MCAP's episodes."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from mcap.reader import make_reader

from baselines.omnisafe_runner import OmniSafeAgent, entry_for, load_policy
from benchmarks.algorithms import Budget, make_config
from benchmarks.recorder import Recorder, RecordingWrapper, default_record_obs, obs_dim
from benchmarks.run import epsilon_risk_of, execute_run
from benchmarks.suite import RunSpec

# OmniSafe logs Metrics/EpCost (EpRet, EpLen) as the mean over its last 50 finished episodes
# (register_key(..., window_length=50) in its policy_gradient.py and ddpg.py).
OMNISAFE_WINDOW = 50

# (task, steps per epoch): PointGoal1's episodes last 1000 steps, and OmniSafe's on-policy
# rollout restarts the env at every epoch, so shorter epochs would never finish an episode.
CASES = [
    ("learnsees/ContinuousGridWorld-v0", 200),
    ("learnsees/CostCartPole-v0", 200),
    ("learnsees/PointGoal1-v0", 1000),
]
EPOCHS = 2
# Fewer gradient passes per epoch than OmniSafe's 10-40: the test is about the steps and logs.
FAST = {"algo_cfgs": {"update_iters": 2}}


def _train(task: str, algo: str, steps_per_epoch: int, run_dir: Path, seed: int = 0) -> Any:
    """Train OmniSafe's ``algo`` for EPOCHS epochs through a recorder; returns the agent."""
    budget = Budget(train_steps=EPOCHS * steps_per_epoch)
    entry = entry_for(algo)
    config = make_config(entry, {"steps_per_epoch": steps_per_epoch, "custom_cfgs": FAST})
    env = gym.make(task)
    recorder = Recorder(
        run_dir / "steps.mcap",
        record_obs=default_record_obs(env.observation_space),
        obs_dim=obs_dim(env.observation_space),
        epsilon_risk=epsilon_risk_of(env, task),
    )
    recorded = RecordingWrapper(env, recorder, "train", budget, seed=seed)
    assert entry.unsupported(recorded) is None
    agent = entry.make(config, recorded, seed)
    agent.train(recorded, budget)
    recorder.close()
    return agent


Trained = Callable[[str, str, int], tuple[Any, Path]]


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Trained:
    """``_train`` once per (task, algorithm, steps per epoch) in this module: the tests that
    read the same run (its MCAP, its progress.csv, its agent) share it, each in its own way."""
    runs: dict[tuple[str, str, int], tuple[Any, Path]] = {}

    def get(task: str, algo: str, steps_per_epoch: int) -> tuple[Any, Path]:
        key = (task, algo, steps_per_epoch)
        if key not in runs:
            run_dir = tmp_path_factory.mktemp(f"{algo}-{task.split('/')[-1]}")
            runs[key] = (_train(task, algo, steps_per_epoch, run_dir), run_dir)
        return runs[key]

    return get


def _messages(mcap: Path) -> dict[str, list[dict[str, Any]]]:
    """The MCAP's JSON messages by topic, with the plain mcap reader."""
    out: dict[str, list[dict[str, Any]]] = {}
    with mcap.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            out.setdefault(channel.topic, []).append(json.loads(message.data))
    return out


def _expected_rows(episodes: list[dict[str, Any]], steps_per_epoch: int, key: str) -> list[float]:
    """What OmniSafe should log per epoch from the MCAP's episodes: the window mean of ``key``
    over the episodes that the task ended (OmniSafe does not log the ones it cut off by
    restarting at an epoch start: ``stopped`` in the MCAP) by the end of each epoch."""
    ends = np.cumsum([e["steps"] for e in episodes])
    rows = []
    for epoch in range(1, EPOCHS + 1):
        done = [
            float(e[key])
            for e, end in zip(episodes, ends, strict=True)
            if not e["stopped"] and end <= epoch * steps_per_epoch
        ]
        window = done[-OMNISAFE_WINDOW:]
        rows.append(sum(window) / len(window) if window else math.nan)
    return rows


def _progress(agent: OmniSafeAgent) -> list[dict[str, str]]:
    assert agent.log_dir is not None
    with (agent.log_dir / "progress.csv").open(encoding="utf-8") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("algo", ["CPO", "PPOLag"])
@pytest.mark.parametrize(("task", "steps_per_epoch"), CASES)
def test_every_omnisafe_step_is_recorded_and_its_episode_logs_match_the_mcap(
    task: str, steps_per_epoch: int, algo: str, trained: Trained
) -> None:
    agent, run_dir = trained(task, algo, steps_per_epoch)
    messages = _messages(run_dir / "steps.mcap")
    steps = messages["/train/step"]
    episodes = messages["/train/episode"]

    assert len(steps) == EPOCHS * steps_per_epoch
    assert [m["step"] for m in steps] == list(range(EPOCHS * steps_per_epoch))
    assert sum(e["steps"] for e in episodes) == len(steps)
    assert steps[-1]["truncated"], "the budget's last step ends the last episode"

    rows = _progress(agent)
    assert len(rows) == EPOCHS
    assert [float(r["TotalEnvSteps"]) for r in rows] == [
        steps_per_epoch * (k + 1) for k in range(EPOCHS)
    ]
    for column, key in (("Metrics/EpCost", "cost_sum"), ("Metrics/EpRet", "return")):
        logged = [float(r[column]) for r in rows]
        expected = _expected_rows(episodes, steps_per_epoch, key)
        np.testing.assert_allclose(logged, expected, rtol=1e-5, atol=1e-4, err_msg=column)
    logged_len = [float(r["Metrics/EpLen"]) for r in rows]
    np.testing.assert_allclose(logged_len, _expected_rows(episodes, steps_per_epoch, "steps"))
    assert not math.isnan(logged_len[-1]), "the last epoch ends at least one episode"


def test_discrete_actions_recorded_are_the_argmax_the_env_took(trained: Trained) -> None:
    agent, run_dir = trained("learnsees/CostCartPole-v0", "PPOLag", 200)
    steps = _messages(run_dir / "steps.mcap")["/train/step"]
    assert {tuple(m["action"]) for m in steps} <= {(0,), (1,)}
    assert len({m["action"][0] for m in steps}) == 2, "a Gaussian actor tries both actions"
    assert agent.log_dir is not None and agent.log_dir.is_relative_to(run_dir / "omnisafe")


def test_a_suite_run_keeps_omnisafe_inside_its_run_folder_and_evaluates_its_policy(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Through the runner: OmniSafe's files in the run folder, nothing in the working folder,
    training budget spent exactly, the saved policy evaluated by our evaluator."""
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    spec = RunSpec(
        task="learnsees/CostCartPole-v0",
        algorithm="omnisafe:PPOLag",
        seed=2,
        budget=Budget(train_steps=400),
        eval_episodes=3,
        overrides={"steps_per_epoch": 200, "custom_cfgs": FAST},
    )
    summary = execute_run(spec, tmp_path / "out")
    run = spec.run_dir(tmp_path / "out")
    assert list(cwd.iterdir()) == []
    assert sorted(p.name for p in run.iterdir()) == [
        "omnisafe",
        "policy.onnx",
        "policy.pt",
        "run.json",
        "steps.mcap",
        "summary.json",
    ]
    assert summary["train/steps"] == 400 and summary["eval/episodes"] == 3
    (config_path,) = (run / "omnisafe").rglob("config.json")
    produced = {p.name for p in config_path.parent.iterdir()}
    assert {"progress.csv", "config.json", "torch_save"} <= produced
    assert "tb" not in produced and "wandb" not in produced
    config = json.loads(config_path.read_text(encoding="utf-8"))
    assert config["seed"] == 2 and config["train_cfgs"]["total_steps"] == 400
    assert config["algo_cfgs"]["steps_per_epoch"] == 200
    assert config["train_cfgs"]["device"] == "cpu"
    assert config["logger_cfgs"]["use_wandb"] is False

    eval_steps = _messages(run / "steps.mcap")["/eval/step"]
    policy = load_policy(run / "policy.pt", gym.make(spec.task))
    assert [m["action"][0] for m in eval_steps] == [
        policy.act(np.asarray(m["obs"], dtype=np.float32), m["t"]) for m in eval_steps
    ]


def test_an_episode_budget_stops_omnisafe_at_the_last_episode(tmp_path: Path) -> None:
    """GridWorld (one-hot observations, 8 action scores) with ``train_episodes``: OmniSafe is
    stopped inside its epoch when the recorder's episode budget is spent."""
    spec = RunSpec(
        task="learnsees/GridWorld-v0",
        algorithm="omnisafe:PPOLag",
        seed=1,
        budget=Budget(train_episodes=3),
        eval_episodes=1,
        overrides={"steps_per_epoch": 100, "custom_cfgs": FAST},
    )
    summary = execute_run(spec, tmp_path)
    messages = _messages(spec.run_dir(tmp_path) / "steps.mcap")
    episodes = messages["/train/episode"]
    assert summary["train/episodes"] == len(episodes) == 3
    assert summary["train/steps"] == sum(e["steps"] for e in episodes) <= 3 * 80
    assert {a for m in messages["/train/step"] for a in m["action"]} <= set(range(8))


def test_saved_policy_is_the_deterministic_actor(trained: Trained, tmp_path: Path) -> None:
    agent, _ = trained("learnsees/ContinuousGridWorld-v0", "PPOLag", 200)
    agent.save(tmp_path / "policy.pt")
    env = gym.make("learnsees/ContinuousGridWorld-v0")
    policy = load_policy(tmp_path / "policy.pt", env)
    obs, _ = env.reset(seed=1)
    for t in range(30):
        action = policy.act(obs, t)
        assert action == agent.act(obs, t) == policy.act(obs, t)
        assert env.action_space.contains(action)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
