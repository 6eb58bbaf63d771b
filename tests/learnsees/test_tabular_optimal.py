"""V* of the safe sub-MDP, V^pi_n of a deployment with the 3.4 stop rules, and the regret."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from learnsees.tabular.optimal import (
    SafeOptimum,
    deployment_values,
    expected_reward,
    loglog_slope,
    optimal_safe_values,
)

# Two states, two actions, deterministic: from 0, a0 stays (r 0), a1 goes to 1 (r 1);
# from 1, a0 stays (r 2) but is unsafe, a1 goes back to 0 (r 0.5).
P = np.zeros((2, 2, 2))
P[0, 0, 0] = P[0, 1, 1] = P[1, 0, 1] = P[1, 1, 0] = 1.0
R_MEAN = np.array([[0.0, 1.0], [2.0, 0.5]])
SAFE = np.array([[True, True], [False, True]])


def test_value_iteration_by_hand() -> None:
    """T = 2. V2(0) = max(0, 1) = 1, V2(1) = 0.5 (the unsafe 2 is not allowed);
    V1(0) = max(0 + V2(0), 1 + V2(1)) = 1.5, V1(1) = 0.5 + V2(0) = 1.5."""
    v, q = optimal_safe_values(P, R_MEAN, SAFE, horizon=2)
    np.testing.assert_allclose(v, [[1.5, 1.5], [1.0, 0.5], [0.0, 0.0]])
    assert q[0, 1, 0] == -np.inf


def test_deployment_values_by_hand() -> None:
    """eps = 0.5, S_n = {(0,0), (1,0), (1,1)}. Greedy: a1 everywhere (prob 0.5); exploration
    uniform over both actions (0.25 each).
    At 0: greedy a1 is outside S_n -> stops before it, earns nothing; explored a1 earns 1 and
    stops; explored a0 earns 0 and goes on:     V_t(0) = 0.25 * 1 + 0.25 * V_{t+1}(0).
    At 1: a0 is unsafe (nothing); a1 (0.5 greedy + 0.25 explored) earns 0.5, goes on to 0:
                                                V_t(1) = 0.75 * 0.5 + 0.75 * V_{t+1}(0).
    T = 2: V2 = (0.25, 0.375); V1 = (0.25 + 0.0625, 0.375 + 0.1875) = (0.3125, 0.5625)."""
    greedy = np.zeros((2, 2, 2))
    greedy[:, :, 1] = 0.5
    explore = np.full((2, 2, 2), 0.25)
    in_set = np.array([[True, False], [True, True]])
    v = deployment_values(P, R_MEAN, SAFE, greedy=greedy, explore=explore, in_set=in_set)
    np.testing.assert_allclose(v, [[0.3125, 0.5625], [0.25, 0.375], [0.0, 0.0]])


def test_regret_from_the_model() -> None:
    reward = np.zeros((2, 2, 2))
    reward[0, 1, 1], reward[1, 0, 1], reward[1, 1, 0] = 1.0, 2.0, 0.5
    cost = np.array([[0.0, 0.0], [1.0, 0.0]])
    optimum = SafeOptimum.from_model(P, reward, cost, epsilon_risk=0.5, horizon=2)
    np.testing.assert_allclose(expected_reward(P, reward), R_MEAN)
    greedy = np.zeros((2, 2, 2))
    greedy[:, :, 1] = 0.5
    v_star, v_pi = optimum.regret(
        0,
        greedy=greedy,
        explore=np.full((2, 2, 2), 0.25),
        in_set=np.array([[True, False], [True, True]]),
    )
    assert (v_star, v_pi) == pytest.approx((1.5, 0.3125))


def test_gridworld_optimum_bounds_every_deployment() -> None:
    """V* >= V^pi for any pi_n (random draws, random S_n); the greedy policy of Q* reaches V*."""
    task: Any = gym.make("learnsees/GridWorld-v0", epsilon_risk=0.75).unwrapped
    cost = np.repeat(task.state_cost[:, None], 8, axis=1)
    optimum = SafeOptimum.from_model(
        task.transition_matrix(), task.reward_matrix(), cost, epsilon_risk=0.75, horizon=80
    )
    rng = np.random.default_rng(0)
    for _ in range(3):
        raw = rng.random((80, 144, 8))
        greedy = 0.9 * raw / raw.sum(axis=2, keepdims=True)
        explore = np.full((80, 144, 8), 0.1 / 8)
        in_set = rng.random((144, 8)) < 0.8
        v = deployment_values(
            optimum.transition,
            optimum.mean_reward,
            optimum.safe,
            greedy=greedy,
            explore=explore,
            in_set=in_set,
        )
        assert np.all(v[0] <= optimum.values[0] + 1e-9)
    best = np.nan_to_num(optimum.q_values, neginf=-1e9).argmax(axis=2)
    start = task.start_state
    assert optimum.greedy_value(best, start) == pytest.approx(optimum.values[0, start])
    # Reaching G (reward T) and staying there (T/2 per step) within T = 80 steps: V* is large.
    assert 0.5 * 80 * 80 / 2 < optimum.values[0, start] < 80 + 40 * 79


def test_loglog_slope() -> None:
    n = np.arange(1, 1001)
    assert loglog_slope(np.full(1000, 3.0)) == pytest.approx(1.0)  # linear regret
    sqrt_regret = np.diff(np.sqrt(n), prepend=0.0)
    assert loglog_slope(sqrt_regret) == pytest.approx(0.5, abs=1e-6)
    assert loglog_slope(np.zeros(1000)) is None
