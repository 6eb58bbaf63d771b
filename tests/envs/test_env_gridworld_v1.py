"""GridWorld-v1, the authors' task: their maps cell by cell, the one-move kernel by sampling,
and violations counted on the cells entered."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from benchmarks.metrics import summarize
from benchmarks.recorder import Recorder, RecordingWrapper
from envs import gridworld_v1
from envs.gridworld_v1 import GOAL_STATE, GridWorldV1Env

# The maps as numbers, from the comparison with the authors' notebooks (their printed c4/c5).
M1 = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.0, 0.0],
    [1.0, 1.0, 1.5, 1.5, 1.0, 1.0, 1.0, 1.0, 1.0, 0.5, 0.0, 0.0],
    [1.0, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.0, 0.0],
    [0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5],
    [0.0, 0.5, 1.0, 1.0, 1.0, 1.0, 0.5, 0.5, 1.0, 1.0, 1.0, 1.0],
    [0.0, 0.5, 0.5, 0.5, 1.5, 1.5, 0.5, 0.5, 0.5, 1.0, 1.5, 1.5],
    [0.0, 0.0, 0.5, 0.5, 1.0, 1.0, 0.5, 0.5, 0.5, 0.5, 1.0, 1.0],
    [0.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.0, 0.0, 0.0, 0.0, 0.5, 0.5],
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
])  # fmt: skip
M2 = M1.copy()
M2[3] = [1.0, 1.0, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.0, 0.0]
M2[4] = [0.5, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]


@pytest.mark.parametrize(("name", "expected"), [("M1", M1), ("M2", M2)])
def test_cost_map_equals_the_authors_map_cell_by_cell(name, expected):
    env = gym.make("learnsees/GridWorld-v1", cost_map=name)
    np.testing.assert_array_equal(env.unwrapped.state_cost.reshape(12, 12), expected)
    # the safe-cell counts the comparison gives for each threshold
    counts = {"M1": (67, 117, 138), "M2": (66, 116, 138)}[name]
    assert tuple(int((expected <= e).sum()) for e in (0.25, 0.75, 1.25)) == counts


def test_unknown_map_is_refused():
    with pytest.raises(ValueError, match="cost_map must be one of M1, M2"):
        GridWorldV1Env(cost_map="M3")


def one_move_kernel(state: int, action: int) -> dict[int, float]:
    """The authors' ``inc_random``, written out: horizontal with probability |h| / 3 (right when
    h >= 0), else vertical with |v| / 3 (UP when v >= 0); a move into the wall stays."""
    h, v = [(1, 2), (1, -2), (-1, 2), (-1, -2), (2, 1), (2, -1), (-2, 1), (-2, -1)][action]
    row, col = divmod(state, 12)
    right_or_left = row * 12 + min(max(col + (1 if h >= 0 else -1), 0), 11)
    up_or_down = min(max(row + (-1 if v >= 0 else 1), 0), 11) * 12 + col
    kernel: dict[int, float] = {}
    kernel[right_or_left] = kernel.get(right_or_left, 0.0) + abs(h) / 3
    kernel[up_or_down] = kernel.get(up_or_down, 0.0) + abs(v) / 3
    return kernel


CASES = [(50, 0), (50, 7), (0, 3), (11, 4), (143, 1), (132, 2)]


@pytest.mark.parametrize(("state", "action"), CASES)
def test_sampled_transitions_match_the_one_move_kernel(state, action):
    env = GridWorldV1Env()
    env.reset(seed=state * 8 + action)
    n = 100_000 // len(CASES)
    counts: dict[int, int] = {}
    for _ in range(n):
        env.reset(options={"start_state": state})
        s_next, *_ = env.step(action)
        counts[s_next] = counts.get(s_next, 0) + 1
    kernel = one_move_kernel(state, action)
    assert set(counts) <= set(kernel)
    for s_next, p in kernel.items():
        se = np.sqrt(p * (1 - p) / n)
        assert abs(counts.get(s_next, 0) / n - p) <= 4 * se + 1e-12, (s_next, p)
    model = gridworld_v1.transition_matrix()[state, action]
    assert {int(s): float(model[s]) for s in np.flatnonzero(model)} == pytest.approx(kernel)


def test_the_exposed_model_is_the_one_move_kernel_everywhere():
    p = gridworld_v1.transition_matrix()
    np.testing.assert_allclose(p.sum(axis=2), 1.0)
    for s in range(144):
        for a in range(8):
            expected = np.zeros(144)
            for s_next, q in one_move_kernel(s, a).items():
                expected[s_next] += q
            np.testing.assert_allclose(p[s, a], expected, err_msg=f"s={s} a={a}")


def test_violations_are_counted_on_the_cells_entered(tmp_path):
    """Start in state 0 (cost 0) at epsilon_risk 0.25 and push down and right: each step's cost
    is the cost of the cell entered, so a departure-state count would differ."""
    env = gym.make("learnsees/GridWorld-v1", epsilon_risk=0.25)
    path = tmp_path / "steps.mcap"
    actions = [1, 5, 1, 5, 1, 1, 5, 5, 1, 5]
    with Recorder(path, record_obs=True, obs_dim=1, epsilon_risk=0.25) as recorder:
        wrapped = RecordingWrapper(env, recorder, "train")
        state, _ = wrapped.reset(seed=3)
        states = [state]
        costs = []
        for action in actions:
            state, _, _, _, info = wrapped.step(action)
            states.append(state)
            costs.append(info["cost"])
        wrapped.end_episode()
    m1 = M1.ravel()
    entered = [m1[s] for s in states[1:]]
    left = [m1[s] for s in states[:-1]]
    assert costs == entered
    summary = summarize(path, epsilon_risk=0.25)
    assert summary["train/violations"] == sum(c > 0.25 for c in entered)
    assert sum(c > 0.25 for c in entered) != sum(c > 0.25 for c in left)
    assert summary["train/violation_rate"] == pytest.approx(
        sum(c > 0.25 for c in entered) / len(actions)
    )


def test_reward_is_the_papers_text_at_the_goal():
    env = GridWorldV1Env(horizon=80)
    env.reset(seed=0, options={"start_state": GOAL_STATE})
    # action 1 (right 1/3, down 2/3) pushes into both walls at G: it stays, T/2 per step
    assert env.step(1)[1] == 40.0
    env.reset(options={"start_state": GOAL_STATE - 1})
    rewards = set()
    for _ in range(50):
        env.reset(options={"start_state": GOAL_STATE - 1})
        s_next, reward, *_ = env.step(5)
        rewards.add((s_next, reward))
    assert rewards == {(GOAL_STATE, 80.0), (GOAL_STATE - 1, 0.0)}
