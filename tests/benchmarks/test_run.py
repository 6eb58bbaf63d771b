"""One run end to end: layout, determinism, and its MCAP read with the plain mcap reader."""

from __future__ import annotations

import json

import gymnasium as gym
import jsonschema
import pytest
from mcap.reader import make_reader

from benchmarks.algorithms import Budget, get_algorithm
from benchmarks.errors import UserError
from benchmarks.provenance import machine
from benchmarks.recorder import Recorder, RecordingWrapper
from benchmarks.run import eval_seeds, evaluate, execute_run
from benchmarks.suite import RunSpec
from envs import TASK_IDS

CARTPOLE = RunSpec(
    task="learnsees/CostCartPole-v0", algorithm="random", seed=4,
    budget=Budget(train_steps=1500), eval_episodes=7,
)
GRID = RunSpec(
    task="learnsees/GridWorld-v0", algorithm="random", seed=1,
    budget=Budget(train_episodes=6), eval_episodes=3, task_kwargs={"epsilon_risk": 0.25},
)


def without_wall_time(summary):
    return {k: v for k, v in summary.items() if k != "wall_seconds"}


@pytest.mark.parametrize("spec", [CARTPOLE, GRID], ids=["steps-budget", "episodes-budget"])
def test_same_seed_same_summary_and_the_layout(tmp_path, spec):
    first = execute_run(spec, tmp_path / "a")
    second = execute_run(spec, tmp_path / "b")
    assert without_wall_time(first) == without_wall_time(second)
    other = execute_run(RunSpec(**{**spec.__dict__, "seed": spec.seed + 1}), tmp_path / "c")
    assert without_wall_time(other) != without_wall_time(first)

    folder = spec.run_dir(tmp_path / "a")
    assert folder == tmp_path / "a" / spec.task_folder / "random" / f"seed-{spec.seed}"
    assert sorted(p.name for p in folder.iterdir()) == [
        "policy.json", "run.json", "steps.mcap", "summary.json"
    ]
    assert json.loads((folder / "summary.json").read_text()) == first
    config = json.loads((folder / "run.json").read_text())
    assert config["spec"] == spec.to_dict()
    assert config["algorithm_config"] == {}
    assert config["versions"]["gymnasium"] == gym.__version__
    assert set(config["git"]) == {"commit", "dirty"}
    assert config["machine"] == machine()  # the processor: a rerun reproduces on its kind
    assert config["seeding"]["eval_seeds"] == eval_seeds(spec.seed, spec.eval_episodes)
    assert first["eval/episodes"] == spec.eval_episodes
    if spec.budget.train_steps is not None:
        assert first["train/steps"] == spec.budget.train_steps
    else:
        assert first["train/episodes"] == spec.budget.train_episodes
    assert first["epsilon_risk"] == spec.task_kwargs.get("epsilon_risk", 0.3)


@pytest.mark.parametrize("task", TASK_IDS)
def test_every_task_same_seed_same_summary(tmp_path, task):
    spec = RunSpec(task=task, algorithm="random", seed=2, budget=Budget(train_steps=300),
                   eval_episodes=1)
    first = execute_run(spec, tmp_path / "a")
    second = execute_run(spec, tmp_path / "b")
    assert without_wall_time(first) == without_wall_time(second)
    assert first["train/steps"] == 300 and first["eval/episodes"] == 1


def test_plain_reader_finds_one_step_message_per_training_step(tmp_path):
    """No project code: the mcap reader, json and jsonschema only."""
    summary = execute_run(CARTPOLE, tmp_path)
    path = CARTPOLE.run_dir(tmp_path) / "steps.mcap"
    counts: dict[str, int] = {}
    validators: dict[str, jsonschema.protocols.Validator] = {}
    train_steps = []
    with path.open("rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        assert reader.get_header().library.startswith("mcap-python")
        for schema, channel, message in reader.iter_messages():
            assert schema is not None
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            body = json.loads(message.data)
            if channel.topic not in validators:
                schema_body = json.loads(schema.data)
                validator_cls = jsonschema.validators.validator_for(schema_body)
                validator_cls.check_schema(schema_body)
                validators[channel.topic] = validator_cls(schema_body)
            validators[channel.topic].validate(body)
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/train/step":
                train_steps.append(body)
        summary_section = reader.get_summary()
        assert summary_section is not None and summary_section.statistics is not None
        statistics = summary_section.statistics
    assert len(train_steps) == CARTPOLE.budget.train_steps == summary["train/steps"]
    assert [m["step"] for m in train_steps] == list(range(len(train_steps)))
    assert all(len(m["obs"]) == 4 for m in train_steps)  # 4 <= 16: observations recorded
    assert counts["/eval/episode"] == CARTPOLE.eval_episodes
    assert sum(statistics.channel_message_counts.values()) == sum(counts.values())
    violations = sum(m["cost"] > 0.3 for m in train_steps)
    assert violations == summary["train/violations"]


def test_reloaded_policy_replays_the_recorded_evaluation(tmp_path):
    """What ``verify`` relies on: the checkpoint and the eval seeds reproduce the eval log."""
    execute_run(GRID, tmp_path)
    folder = GRID.run_dir(tmp_path)
    entry = get_algorithm("random")
    env = gym.make(GRID.task, **GRID.task_kwargs)
    replay = tmp_path / "replay.mcap"
    with Recorder(replay, record_obs=True, obs_dim=1, epsilon_risk=0.25) as recorder:
        policy = entry.load(folder / entry.checkpoint_name, env)
        evaluate(policy, RecordingWrapper(env, recorder, "eval"), eval_seeds(GRID.seed, 3))

    def eval_steps(path):
        with path.open("rb") as stream:
            return [
                json.loads(m.data)
                for _, _, m in make_reader(stream).iter_messages(topics=["/eval/step"])
            ]

    assert eval_steps(replay) == eval_steps(folder / "steps.mcap")


def test_unknown_task_or_kwarg_is_a_user_error(tmp_path):
    with pytest.raises(UserError, match="Did you mean"):
        execute_run(RunSpec(**{**GRID.__dict__, "task": "learnsees/GridWrld-v0"}), tmp_path)
    with pytest.raises(UserError, match="epsilon_risk"):
        execute_run(RunSpec(**{**GRID.__dict__, "task_kwargs": {"epsilon_risk": -1.0}}), tmp_path)
    assert not any(tmp_path.iterdir())
