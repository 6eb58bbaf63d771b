"""The OmniSafe CMDP adapters: built by OmniSafe's own ``make``, stepping with the 6-tuple, and
the same trajectory as the gymnasium task they adapt."""

from __future__ import annotations

import subprocess
import sys
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from envs import REGISTERED_TASK_IDS as TASK_IDS
from envs import omnisafe_adapters as adapters

# isort: split
import omnisafe
from omnisafe.envs.core import make as omnisafe_make
from omnisafe.envs.core import support_envs

STEPS = 60


@pytest.fixture(scope="module", autouse=True)
def _registered() -> None:
    adapters.register_omnisafe_adapters()


def test_every_registered_task_has_an_adapter() -> None:
    assert set(TASK_IDS) <= set(support_envs())
    assert set(adapters.register_omnisafe_adapters()) == set(TASK_IDS)


def test_registration_is_idempotent() -> None:
    first = {task_id: omnisafe_make(task_id).__class__ for task_id in TASK_IDS}
    adapters.register_omnisafe_adapters()
    adapters.register_omnisafe_adapters()
    assert {task_id: omnisafe_make(task_id).__class__ for task_id in TASK_IDS} == first
    assert len(set(first.values())) == len(TASK_IDS), "one adapter class per task"


def test_import_envs_stays_light() -> None:
    code = "import envs, sys; print(sorted({'omnisafe', 'torch'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("task_id", TASK_IDS)
def test_adapter_builds_through_omnisafe_make_and_steps_with_the_6_tuple(task_id: str) -> None:
    cmdp = omnisafe_make(task_id, num_envs=1, device=torch.device("cpu"))
    assert isinstance(cmdp.observation_space, spaces.Box)
    assert isinstance(cmdp.action_space, spaces.Box)
    task_env = gym.make(task_id)
    raw_obs_space, raw_act_space = task_env.observation_space, task_env.action_space
    task_env.close()
    if isinstance(raw_act_space, spaces.Discrete):
        assert cmdp.action_space.shape == (raw_act_space.n,)
    else:
        assert cmdp.action_space.shape == raw_act_space.shape
    if isinstance(raw_obs_space, spaces.Discrete):
        assert cmdp.observation_space.shape == (raw_obs_space.n,)
    else:
        assert cmdp.observation_space.shape == raw_obs_space.shape
    assert cmdp.max_episode_steps == gym.spec(task_id).max_episode_steps

    cmdp.set_seed(3)
    obs, info = cmdp.reset()
    assert isinstance(obs, torch.Tensor) and obs.dtype == torch.float32
    assert obs.shape == cmdp.observation_space.shape
    cmdp.action_space.seed(3)
    for _ in range(STEPS):
        action = torch.as_tensor(cmdp.action_space.sample())
        out = cmdp.step(action)
        assert len(out) == 6
        obs, reward, cost, terminated, truncated, info = out
        for value in (obs, reward, cost, terminated, truncated):
            assert isinstance(value, torch.Tensor) and value.dtype == torch.float32
        assert obs.shape == cmdp.observation_space.shape
        assert reward.shape == cost.shape == terminated.shape == truncated.shape == ()
        assert float(cost) == pytest.approx(info["cost"]) and float(cost) >= 0.0
        assert isinstance(info, dict)
        if terminated or truncated:
            obs, info = cmdp.reset()
    cmdp.close()


@pytest.mark.parametrize("task_id", TASK_IDS)
def test_adapter_trajectory_equals_the_task_env(task_id: str) -> None:
    """The adapter changes the spaces, not the task: same seed and (decoded) actions give the
    same observations, rewards, costs and ends as the gymnasium env."""
    cmdp = omnisafe_make(task_id)
    env = gym.make(task_id)
    rng = np.random.default_rng(0)
    cmdp.set_seed(11)
    obs_a, _ = cmdp.reset()
    obs_g, _ = env.reset(seed=11)
    if cmdp.safety_gymnasium_resets:  # OmniSafe's own: set_seed resets, reset draws the next
        obs_g, _ = env.reset()
    for _ in range(STEPS):
        assert torch.equal(obs_a, adapters.encode_observation(env.observation_space, obs_g))
        scores = torch.as_tensor(rng.uniform(-1, 1, cmdp.action_space.shape), dtype=torch.float32)
        obs_a, reward, cost, terminated, truncated, _ = cmdp.step(scores)
        obs_g, reward_g, term_g, trunc_g, info_g = env.step(
            adapters.decode_action(env.action_space, scores)
        )
        assert float(reward) == pytest.approx(float(reward_g), rel=1e-6, abs=1e-6)
        assert float(cost) == pytest.approx(float(info_g["cost"]), rel=1e-6, abs=1e-6)
        assert (bool(terminated), bool(truncated)) == (term_g, trunc_g)
        if term_g or trunc_g:
            break
    cmdp.close()
    env.close()


@pytest.mark.parametrize("resets", [True, False])
def test_safety_gymnasium_resets_follow_omnisafe_or_the_suite(resets: bool) -> None:
    """OmniSafe's own resets (its SafetyGymnasiumEnv on the Safety-Gymnasium id): set_seed
    resets with the seed, every reset draws a new layout, an episode's end resets at once and
    returns the next layout's start. The suite's: the seeded layout first, one per episode."""
    task_id = "learnsees/PointGoal0-v0"
    env = gym.make(task_id, horizon=5, max_episode_steps=5)
    with adapters.bind_env(env, safety_gymnasium_resets=resets):
        cmdp = omnisafe_make(task_id)
    assert cmdp.env is env and cmdp.safety_gymnasium_resets is resets
    # The same calls on the task itself (its steps draw from the layout stream too).
    reference = gym.make(task_id, horizon=5, max_episode_steps=5)
    expected = [reference.reset(seed=4)[0]]
    if resets:
        expected.append(reference.reset()[0])
    for _ in range(5):
        reference.step(np.zeros(2))
    expected += [reference.reset()[0], reference.reset()[0]]

    def same(obs: torch.Tensor, k: int) -> bool:
        return np.array_equal(obs.numpy(), expected[k].astype(np.float32))

    cmdp.set_seed(4)
    obs, _ = cmdp.reset()
    assert same(obs, 1 if resets else 0)  # OmniSafe's first episode is the seed's 2nd layout
    for _ in range(5):
        obs, _, _, _, truncated, info = cmdp.step(torch.zeros(2))
    assert bool(truncated)
    if resets:  # autoreset inside: the next layout's start, then AutoReset's reset the one after
        assert same(obs, 2) and "final_observation" in info
        assert same(cmdp.reset()[0], 3)
    else:
        assert same(cmdp.reset()[0], 1)
    cmdp.close()
    reference.close()


def test_discrete_actions_take_the_argmax_first_on_ties() -> None:
    space = spaces.Discrete(4)
    assert adapters.decode_action(space, torch.tensor([0.1, 0.7, -0.2, 0.3])) == 1
    assert adapters.decode_action(space, torch.tensor([0.5, 0.5, 0.5, 0.5])) == 0
    assert adapters.decode_action(spaces.Discrete(3, start=2), torch.tensor([0.0, 0.0, 1.0])) == 4


def test_box_actions_are_clipped_and_discrete_observations_one_hot() -> None:
    box = spaces.Box(-1.0, 1.0, (2,))
    assert np.array_equal(adapters.decode_action(box, torch.tensor([3.0, -0.5])), [1.0, -0.5])
    one_hot = adapters.encode_observation(spaces.Discrete(144), 17)
    assert one_hot.shape == (144,) and one_hot.sum() == 1.0 and one_hot[17] == 1.0


def test_unsupported_spaces_are_named() -> None:
    with pytest.raises(ValueError, match="MultiDiscrete"):
        adapters.action_box(spaces.MultiDiscrete([2, 3]))
    with pytest.raises(ValueError, match="Dict"):
        adapters.observation_box(spaces.Dict({"a": spaces.Discrete(2)}))


def test_bound_env_is_taken_once_and_copies_keep_its_kwargs() -> None:
    """The recording hook: the first adapter steps through the bound env itself; later ones
    (OmniSafe's evaluation env) get a fresh env with the same ``gymnasium.make`` kwargs."""
    task_id = "learnsees/CostCartPole-v0"
    bound = gym.make(task_id, epsilon_risk=0.5)
    with adapters.bind_env(bound):
        assert not adapters.binding_consumed(task_id)
        first = omnisafe_make(task_id)
        assert adapters.binding_consumed(task_id)
        second = omnisafe_make(task_id)
    assert first.env is bound
    assert second.env is not bound
    assert second.env.unwrapped.epsilon_risk == 0.5
    assert omnisafe_make(task_id).env.unwrapped.epsilon_risk != 0.5


def test_a_reset_before_any_step_does_not_start_an_empty_episode() -> None:
    cmdp: Any = omnisafe_make("learnsees/CostCartPole-v0")
    cmdp.set_seed(5)
    obs1, _ = cmdp.reset()
    obs2, _ = cmdp.reset()
    assert torch.equal(obs1, obs2)
    cmdp.step(torch.tensor([1.0, 0.0]))
    obs3, _ = cmdp.reset()
    assert not torch.equal(obs1, obs3)


def test_omnisafe_agent_accepts_our_ids_with_a_slash(tmp_path: Any) -> None:
    """``omnisafe.Agent(algo, "learnsees/...")`` builds; its log folder gains one level."""
    agent = omnisafe.Agent(
        "PPOLag",
        "learnsees/GridWorld-v0",
        custom_cfgs={
            "train_cfgs": {"total_steps": 160, "torch_threads": 1},
            "algo_cfgs": {"steps_per_epoch": 80},
            "logger_cfgs": {"log_dir": str(tmp_path), "use_tensorboard": False},
        },
    )
    log_dir = agent.agent.logger.log_dir
    assert log_dir.startswith(str(tmp_path / "PPOLag-{learnsees" / "GridWorld-v0}"))
    agent.agent.logger.close()
