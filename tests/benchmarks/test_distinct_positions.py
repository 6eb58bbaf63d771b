"""The authors' ContinuousGridWorld rate (violations / distinct positions) from a run's log."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from benchmarks.algorithms import Budget
from benchmarks.distinct_positions import distinct_positions, last_arrival, main
from benchmarks.recorder import Recorder, RecordingWrapper

UP, DOWN, LEFT, RIGHT = range(4)


def _record(path: Path, episodes: int) -> tuple[int, int]:
    """Record a walk that often pushes into the walls; returns the notebook's count of new
    positions (``not_same_data``: within 1e-6 of any earlier arrival) and the violations."""
    rng = np.random.default_rng(5)
    arrivals: list[np.ndarray] = []
    new = violations = 0
    with Recorder(path, record_obs=True, obs_dim=2, epsilon_risk=0.3) as rec:
        env = RecordingWrapper(
            gym.make("learnsees/ContinuousGridWorld-v1", horizon=25), rec, "train",
            Budget(train_episodes=episodes), seed=5,
        )  # fmt: skip
        for episode in range(episodes):
            corner_run = episode == 3
            env.reset(options={"start_position": (9.5, 10.0)} if corner_run else None)
            while True:
                action = RIGHT if corner_run else int(rng.choice(4, p=[0.3, 0.3, 0.3, 0.1]))
                _, _, terminated, truncated, info = env.step(action)
                position = env.unwrapped.position  # type: ignore[attr-defined]
                if all(np.linalg.norm(p - position) >= 1e-6 for p in arrivals):
                    new += 1
                arrivals.append(position)
                violations += info["cost"] > 0.3
                if terminated or truncated:
                    break
    return new, violations


def test_distinct_positions_equal_the_notebooks_count(tmp_path: Path) -> None:
    path = tmp_path / "steps.mcap"
    expected_new, expected_violations = _record(path, episodes=12)
    result = distinct_positions(path)
    assert result["episodes"] == 12 and result["steps"] > result["distinct_positions"]
    low = result["distinct_positions"] - result["possible_repeats"]
    assert low <= expected_new <= result["distinct_positions"]
    assert result["possible_repeats"] <= result["undetermined"] <= 12
    assert result["violations"] == expected_violations
    assert result["rate"] == pytest.approx(expected_violations / result["distinct_positions"])
    assert main([str(tmp_path)]) == 0


def test_last_arrival_is_known_only_when_every_move_length_gives_it() -> None:
    length = (0.6, 1.2)
    assert last_arrival([9.7, 10.0], RIGHT, terminated=True, step_length=length) == (10.0, 10.0)
    assert last_arrival([0.0, 4.0], LEFT, terminated=False, step_length=length) == (0.0, 4.0)
    assert last_arrival([0.5, 0.0], LEFT, terminated=False, step_length=length) == (0.0, 0.0)
    assert last_arrival([5.0, 5.0], UP, terminated=False, step_length=length) is None


def test_a_log_without_positions_is_a_user_error(tmp_path: Path) -> None:
    path = tmp_path / "steps.mcap"
    with Recorder(path, record_obs=False, obs_dim=None, epsilon_risk=0.3) as rec:
        rec.step("train", action=0, reward=0.0, cost=0.0, terminated=True, truncated=False)
    assert main([str(path)]) == 2
