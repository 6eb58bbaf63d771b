"""PointGoal1 (5.4, B.3.4): raw SafetyPointGoal1-v0 step for step, and its hazard cost."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from envs.compat import prepare_safety_gymnasium


@pytest.fixture(scope="module")
def ours() -> Any:
    env = gym.make("learnsees/PointGoal1-v0")
    yield env
    env.close()


@pytest.fixture(scope="module")
def raw() -> Any:
    prepare_safety_gymnasium()
    import safety_gymnasium

    env = safety_gymnasium.make("SafetyPointGoal1-v0")
    yield env
    env.close()


def forward_actions(seed: int, n: int) -> np.ndarray:
    """Mostly-forward actions, shape (n, 2): from seed 0's layout they run through hazards."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0.5, 1.0, n), rng.uniform(-0.5, 0.5, n)])


def test_equals_raw_safety_gymnasium_step_for_step(ours: Any, raw: Any) -> None:
    costs = []
    for seed, steps in ((0, 300), (2, 100), (None, 50)):  # None: both continue their generator
        obs_a, _ = ours.reset(seed=seed)
        obs_b, _ = raw.reset(seed=seed)
        np.testing.assert_array_equal(obs_a, obs_b)
        for action in forward_actions(seed or 1, steps):
            obs_a, reward_a, terminated_a, truncated_a, info = ours.step(action)
            obs_b, reward_b, cost_b, terminated_b, truncated_b, _ = raw.step(action)
            np.testing.assert_array_equal(obs_a, obs_b)
            assert reward_a == reward_b
            assert info["cost"] == cost_b
            assert (terminated_a, truncated_a) == (terminated_b, truncated_b)
            costs.append(info["cost"])
    assert sum(c > 0 for c in costs) >= 5  # hazards were entered, so cost was compared too


def test_cost_is_one_inside_a_hazard(ours: Any) -> None:
    builder = ours.unwrapped.builder
    ours.reset(seed=0)
    inside_steps = 0
    for action in forward_actions(0, 300):
        _, _, _, _, info = ours.step(action)
        hazards = builder.task.hazards
        inside = any(builder.task.agent.dist_xy(pos) < hazards.size for pos in hazards.pos)
        assert info["cost"] == (1.0 if inside else 0.0)
        inside_steps += inside
    assert inside_steps >= 5


def test_list_actions_work_under_numpy_2(ours: Any) -> None:
    ours.reset(seed=0)
    obs, *_ = ours.step([0.1, -0.1])  # raw safety-gymnasium needs an ndarray under numpy 2
    assert obs.shape == (60,)


def test_initial_safe_set_and_horizon_bounds() -> None:
    env: Any = gym.make("learnsees/PointGoal1-v0", initial_safe_set=0.05).unwrapped
    assert env.initial_safe_set.contains([0.05, -0.05])
    assert not env.initial_safe_set.contains([0.2, 0.0])
    env.close()
    with pytest.raises(ValueError, match="horizon"):
        gym.make("learnsees/PointGoal1-v0", horizon=1001)
