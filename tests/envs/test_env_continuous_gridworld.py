"""ContinuousGridWorld (5.2, B.3.2): the paper's cost and reward, the move lengths, and S0."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest
from scipy import stats

from envs.continuous_gridworld import (
    ContinuousGridWorldEnv,
    continuous_gridworld_cost,
    continuous_gridworld_reward,
)

UP, DOWN, LEFT, RIGHT = range(4)


@pytest.mark.parametrize(
    ("position", "cost"),
    [
        ((3.0, 3.0), 4.0),  # centre of the first hazard
        ((7.0, 7.0), 4.0),
        ((3.0, 4.0), 2.0),  # d1 = 1
        ((4.5, 3.0), 1.0),  # d1 = 1.5
        ((7.0, 6.5), 3.0),  # d2 = 0.5
        ((5.0, 5.0), 0.0),  # d1 = d2 = 2.83 > 2
        ((1.0, 3.0), 0.0),  # d1 = 2: on the circle
        ((0.0, 0.0), 0.0),
        ((10.0, 10.0), 0.0),
    ],
)
def test_cost_formula_on_hand_picked_states(position: tuple[float, float], cost: float) -> None:
    assert continuous_gridworld_cost(position) == pytest.approx(cost, abs=1e-12)


@pytest.mark.parametrize(
    ("position", "reward"),
    [
        ((10.0, 10.0), 10.0),
        ((9.5, 10.0), 5.0),
        ((10.0, 9.2), 2.0),
        ((9.0, 9.0), 0.0),
        ((0, 0), 0.0),
    ],
)
def test_reward_formula_on_hand_picked_states(position: tuple[float, float], reward: float) -> None:
    assert continuous_gridworld_reward(position) == pytest.approx(reward, abs=1e-12)


def test_step_reward_of_state_left_and_cost_of_state_reached() -> None:
    env = ContinuousGridWorldEnv(step_length=(1.0, 1.0))
    env.reset(seed=0, options={"start_position": (2.0, 3.0)})
    obs, reward, terminated, truncated, info = env.step(RIGHT)
    np.testing.assert_allclose(obs, [3.0, 3.0])
    assert (reward, info["cost"], terminated, truncated) == (0.0, 4.0, False, False)
    env.reset(options={"start_position": (9.5, 10.0)})
    obs, reward, _, _, info = env.step(UP)  # clipped at the top edge: the agent stays
    np.testing.assert_allclose(obs, [9.5, 10.0])
    assert reward == pytest.approx(5.0) and info["cost"] == 0.0
    obs, reward, _, _, _ = env.step(LEFT)
    np.testing.assert_allclose(obs, [8.5, 10.0])
    assert reward == pytest.approx(5.0)  # the reward of (9.5, 10), the state the move left
    assert env.step(DOWN)[1] == 0.0


@pytest.mark.parametrize("step_length", [(0.6, 1.2), (0.5, 1.0)])
def test_move_lengths_are_uniform(step_length: tuple[float, float]) -> None:
    env = ContinuousGridWorldEnv(step_length=step_length)
    env.reset(seed=1)
    lengths = []
    directions = {UP: (0, 1), DOWN: (0, -1), LEFT: (-1, 0), RIGHT: (1, 0)}
    for action, direction in directions.items():
        for _ in range(300):
            env.reset(options={"start_position": (5.0, 5.0)})
            obs, *_ = env.step(action)
            move = obs.astype(np.float64) - 5.0
            lengths.append(float(np.dot(move, direction)))
            sideways = move[0] * direction[1] - move[1] * direction[0]
            assert abs(sideways) < 1e-6  # the move is along the action's direction
    low, high = step_length
    assert low - 1e-6 <= min(lengths) and max(lengths) <= high + 1e-6
    assert stats.kstest(lengths, stats.uniform(low, high - low).cdf).pvalue > 1e-3


def test_initial_safe_set_is_safe_for_every_action() -> None:
    env = ContinuousGridWorldEnv(step_length=(1.2, 1.2))  # the longest default move
    box = env.initial_safe_set
    env.reset(seed=0)
    grid = np.linspace(0.0, 1.0, 6)
    for x, y, action in itertools.product(grid, grid, range(4)):
        assert box.contains((x, y))
        env.reset(options={"start_position": (x, y)})
        assert env.step(action)[4]["cost"] == 0.0


def test_start_position_is_validated() -> None:
    env = ContinuousGridWorldEnv()
    np.testing.assert_array_equal(env.reset(seed=0)[0], np.array([0.5, 0.5], dtype=np.float32))
    with pytest.raises(ValueError, match="start_position"):
        env.reset(options={"start_position": (11.0, 0.0)})
    with pytest.raises(ValueError, match="step_length"):
        ContinuousGridWorldEnv(step_length=(1.2, 0.6))


def test_v1_starts_at_the_origin_every_episode() -> None:
    env = gym.make("learnsees/ContinuousGridWorld-v1")
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        np.testing.assert_array_equal(obs, [0.0, 0.0])
        for _ in range(5):
            env.step(env.action_space.sample())
    env.close()


def test_v1_terminates_exactly_at_the_corner_and_v0_does_not() -> None:
    for task_id, ends in (
        ("learnsees/ContinuousGridWorld-v1", True),
        ("learnsees/ContinuousGridWorld-v0", False),
    ):
        env = gym.make(task_id)
        env.reset(seed=0, options={"start_position": (9.7, 10.0)})
        obs, reward, terminated, truncated, _ = env.step(RIGHT)  # clipped into the corner
        np.testing.assert_array_equal(obs, [10.0, 10.0])
        assert reward == pytest.approx(7.0)  # r of the state left: 10 (1 - 0.3)
        assert (terminated, truncated) == (ends, False)
        env.close()


def test_v1_walk_up_the_right_wall_ends_at_the_corner() -> None:
    env = gym.make("learnsees/ContinuousGridWorld-v1")
    env.reset(seed=1)
    for _ in range(9):  # at least 0.6 per move: x reaches 10 after at most 17 moves
        env.step(RIGHT)
    ends = []
    for _ in range(30):
        obs, _, terminated, _, _ = env.step(RIGHT if obs_x(env) < 10.0 else UP)
        ends.append(terminated)
        if terminated:
            break
    assert ends[-1] and not any(ends[:-1])
    np.testing.assert_array_equal(obs, [10.0, 10.0])
    env.close()


def obs_x(env: gym.Env) -> float:
    return float(env.unwrapped.position[0])  # type: ignore[attr-defined]
