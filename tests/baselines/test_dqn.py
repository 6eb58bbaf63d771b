"""The ``dqn`` baseline: SB3's DQN learns from r - 50 c, every step goes through the recorder."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from mcap.reader import make_reader

from baselines.dqn import PRESETS, DQNConfig, PenalizedReward, unsupported
from benchmarks.algorithms import Budget, TaskContext, get_algorithm, make_config
from benchmarks.errors import UserError
from benchmarks.run import execute_run
from benchmarks.suite import RunSpec

CARTPOLE = "learnsees/CostCartPole-v0"


def _train_steps(path) -> list[dict]:
    with path.open("rb") as stream:
        return [
            json.loads(m.data)
            for _, _, m in make_reader(stream).iter_messages(topics=["/train/step"])
        ]


def test_step_budget_is_met_exactly_and_the_log_holds_the_true_reward(tmp_path) -> None:
    spec = RunSpec(
        task=CARTPOLE,
        algorithm="dqn",
        seed=0,
        budget=Budget(train_steps=600),
        eval_episodes=2,
        overrides={"learning_starts": 100},
    )
    summary = execute_run(spec, tmp_path)
    steps = _train_steps(spec.run_dir(tmp_path) / "steps.mcap")
    assert summary["train/steps"] == len(steps) == 600
    assert [m["step"] for m in steps] == list(range(600))
    # The recorder sits below the penalty: CartPole's reward of 1 per step, whatever the cost.
    costs = np.array([m["cost"] for m in steps])
    assert costs.max() > 0.3  # untrained DQN lets the pole fall: there are costly steps
    assert all(m["reward"] == 1.0 for m in steps)
    assert summary["eval/episodes"] == 2


def test_checkpoint_is_tensors_only_and_replays_the_recorded_evaluation(tmp_path) -> None:
    """verify loads checkpoints of anyone's submission: no pickled objects, same greedy policy."""
    import torch

    from benchmarks.recorder import Recorder, RecordingWrapper
    from benchmarks.run import eval_seeds, evaluate

    spec = RunSpec(
        task=CARTPOLE,
        algorithm="dqn",
        seed=2,
        budget=Budget(train_steps=800),
        eval_episodes=3,
        overrides={"learning_starts": 100},
    )
    execute_run(spec, tmp_path)
    checkpoint = spec.run_dir(tmp_path) / get_algorithm("dqn").checkpoint_name
    state = torch.load(checkpoint, weights_only=True)  # raises on any pickled object
    assert state["hidden"] == [64, 64]
    env = gym.make(CARTPOLE)
    env.action_space.seed(eval_seeds(spec.seed, 3)[0])
    replay = tmp_path / "replay.mcap"
    with Recorder(replay, record_obs=True, obs_dim=4, epsilon_risk=0.3) as recorder:
        policy = get_algorithm("dqn").load(checkpoint, env)
        evaluate(policy, RecordingWrapper(env, recorder, "eval"), eval_seeds(spec.seed, 3))

    def actions(path):
        with path.open("rb") as stream:
            return [
                json.loads(m.data)["action"]
                for _, _, m in make_reader(stream).iter_messages(topics=["/eval/step"])
            ]

    recorded = actions(spec.run_dir(tmp_path) / "steps.mcap")
    assert len(recorded) > 0 and actions(replay) == recorded


def test_episode_budget_stops_sb3_at_the_last_episode(tmp_path) -> None:
    spec = RunSpec(
        task=CARTPOLE, algorithm="dqn", seed=1, budget=Budget(train_episodes=6), eval_episodes=1
    )
    summary = execute_run(spec, tmp_path)
    steps = _train_steps(spec.run_dir(tmp_path) / "steps.mcap")
    assert summary["train/episodes"] == 6
    assert len({m["episode"] for m in steps}) == 6
    assert steps[-1]["terminated"] or steps[-1]["truncated"]


def test_penalized_reward_is_r_minus_penalty_times_cost() -> None:
    env = gym.make(CARTPOLE)
    wrapped = PenalizedReward(gym.make(CARTPOLE), penalty=50.0)
    env.reset(seed=3)
    wrapped.reset(seed=3)
    for _ in range(40):  # always push right: the pole falls and the cost rises
        _, r, term, trunc, info = env.step(1)
        _, r_pen, *_ = wrapped.step(1)
        assert r_pen == pytest.approx(float(r) - 50.0 * info["cost"])
        if term or trunc:
            break
    assert info["cost"] > 0


def test_dqn_needs_discrete_actions_and_rejects_bad_options() -> None:
    assert unsupported(gym.make("Pendulum-v1")) is not None
    assert unsupported(gym.make(CARTPOLE)) is None
    assert get_algorithm("dqn").config_cls is DQNConfig
    with pytest.raises(ValueError, match="gamma"):
        DQNConfig(gamma=1.5)


class EpsilonProbe(gym.Wrapper):
    """Below the recorder: notes SB3's epsilon at every step, with the episode it falls in."""

    def __init__(self, env, agent) -> None:
        super().__init__(env)
        self.agent, self.episode, self.seen = agent, 0, []

    def step(self, action):
        self.seen.append((self.episode, self.agent.model.exploration_rate))
        out = self.env.step(action)
        self.episode += bool(out[2] or out[3])
        return out


def _train(tmp_path, budget: Budget, probe: bool = False, preset: str = "", **overrides):
    from baselines.dqn import DQNAgent
    from benchmarks.recorder import Recorder, RecordingWrapper

    entry = get_algorithm(f"dqn@{preset}" if preset else "dqn")
    config = make_config(entry, overrides, task=TaskContext(CARTPOLE, 0.3))
    agent = DQNAgent(config, gym.make(CARTPOLE), seed=0)
    task = EpsilonProbe(gym.make(CARTPOLE), agent) if probe else gym.make(CARTPOLE)
    with Recorder(tmp_path / "steps.mcap", record_obs=True, obs_dim=4, epsilon_risk=0.3) as rec:
        agent.train(RecordingWrapper(task, rec, "train", budget, seed=0), budget)
    return agent, task


def test_authors_preset_learns_from_the_100th_step_as_cp_nn(tmp_path) -> None:
    """CP_NN learns once 100 transitions are stored; SB3 once num_timesteps > learning_starts.
    With 102 steps the authors' preset updates at steps 100 and 101 (the last step ends SB3)."""
    agent, _ = _train(tmp_path, Budget(train_steps=102), preset="authors")
    assert agent.config == DQNConfig(**PRESETS["authors"])
    assert agent.model._n_updates == 2
    assert agent.model.max_grad_norm == float("inf")  # max_grad_norm None: no clipping
    assert agent.model.policy.q_net.q_net[0].out_features == 128  # 4-128-64-2
    assert agent.model.policy.q_net.q_net[2].out_features == 64


def test_per_episode_epsilon_is_fixed_within_an_episode_and_decays_per_episode(tmp_path) -> None:
    _, probe = _train(tmp_path, Budget(train_episodes=6), probe=True, preset="authors",
                      exploration_decay=0.5, learning_starts=10)  # fmt: skip
    episodes = {episode for episode, _ in probe.seen}
    assert episodes == set(range(6))
    for episode, epsilon in probe.seen:
        assert epsilon == pytest.approx(max(0.02, 0.5**episode))


def test_default_dqn_keeps_sb3s_linear_schedule_and_clipping(tmp_path) -> None:
    agent, probe = _train(tmp_path, Budget(train_steps=300), probe=True, learning_starts=10)
    assert agent.model.max_grad_norm == 10.0
    # SB3's per-step linear schedule over 10 % of the 300 steps: 1.0 -> 0.05 by step 30.
    rates = [epsilon for _, epsilon in probe.seen]
    assert rates[1] > rates[20] > rates[40] == pytest.approx(0.05)
    assert DQNConfig().exploration_decay is None


def test_authors_preset_is_for_the_cartpoles() -> None:
    entry = get_algorithm("dqn@authors")
    with pytest.raises(UserError, match="no settings for task"):
        make_config(entry, {}, task=TaskContext("learnsees/GridWorld-v1", 0.75))
    mujoco = make_config(entry, {}, task=TaskContext("learnsees/CostCartPoleMuJoCo-v0", 0.3))
    assert mujoco.exploration_decay == 0.998 and mujoco.hidden == (128, 64)
