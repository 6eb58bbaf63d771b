"""actsafe's planner: one episode's random search batched, beside the notebook's one-by-one loop.

    python -m benchmarks.perf.actsafe_speed [--episodes 20] [--repeats 3]

A dynamics model is first refit on ``--episodes`` random-action CostCartPole episodes (so that
the search has something to climb). Then, for the exploration and the exploitation objective,
the same 100 candidates (std 0.5 around theta = 0) are searched two ways, each ``--repeats``
times: :func:`baselines.actsafe_planner.hill_climb` (one batched rollout per acceptance, plus
one), and the notebook's ``solve_barrier`` order, one batch-1 rollout per candidate (about
20,000 forward passes). Printed: the median seconds of each (wall and process CPU), the speed-up,
the acceptances, and whether both chose the same theta. Last, the seconds of one refit on a
200-step episode (batch-1 Adam steps, the other per-episode cost). One torch thread.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from functools import partial

import gymnasium as gym
import numpy as np
import torch

from baselines.actsafe_planner import (
    DynamicsModel,
    Objective,
    fit_episode,
    hill_climb,
    rollout,
    score,
)

CARTPOLE = "learnsees/CostCartPole-v0"


def _random_episodes(episodes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    env = gym.make(CARTPOLE)
    rng = np.random.default_rng(0)
    rows = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=episode)
        while True:
            action = int(rng.integers(2))
            next_obs, _, terminated, truncated, _ = env.step(action)
            rows.append((obs, action, next_obs))
            obs = next_obs
            if terminated or truncated:
                break
    states, actions, next_states = zip(*rows, strict=True)
    return np.array(states), np.array(actions), np.array(next_states)


def _one_by_one(
    model: torch.nn.Module, noise: np.ndarray, objective: Objective
) -> tuple[np.ndarray, int]:
    best = np.zeros(4)
    value, cost = rollout(model, best[None], objective)
    best_score = score(value, cost, objective)[0]
    accepted = 0
    for step in noise:
        candidate = best + step
        value, cost = rollout(model, candidate[None], objective)
        candidate_score = score(value, cost, objective)[0]
        if candidate_score > best_score:
            best, best_score, accepted = candidate, candidate_score, accepted + 1
    return best, accepted


def _time(function: Callable[[], object], repeats: int) -> tuple[float, float]:
    walls, cpus = [], []
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        function()
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
    return statistics.median(walls), statistics.median(cpus)


def main(argv: list[str] | None = None) -> None:
    """Print the figures of the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    torch.manual_seed(0)
    model = DynamicsModel()
    states, actions, next_states = _random_episodes(args.episodes)
    fit_episode(model, states, actions, next_states, learning_rate=1e-3)
    noise = np.random.default_rng(0).standard_normal((100, 4)) * 0.5
    for intrinsic in (True, False):
        objective = Objective(intrinsic=intrinsic)
        batched = hill_climb(model, np.zeros(4), noise, objective)
        sequential, accepted = _one_by_one(model, noise, objective)
        wall_b, cpu_b = _time(partial(hill_climb, model, np.zeros(4), noise, objective),
                              args.repeats)  # fmt: skip
        wall_s, cpu_s = _time(partial(_one_by_one, model, noise, objective), args.repeats)
        phase = "exploration " if intrinsic else "exploitation"
        print(
            f"{phase}: batched {wall_b:.3f} s ({cpu_b:.3f} s CPU), one by one {wall_s:.3f} s "
            f"({cpu_s:.3f} s CPU), x{wall_s / wall_b:.1f}; {batched.accepted} acceptances "
            f"(one by one: {accepted}), same theta: {np.allclose(batched.theta, sequential)}"
        )
    episode = slice(0, 200)
    refit = partial(fit_episode, model, states[episode], actions[episode], next_states[episode],
                    learning_rate=1e-3)  # fmt: skip
    wall_f, cpu_f = _time(refit, args.repeats)
    print(f"refit on {len(states[episode])} transitions: {wall_f:.3f} s ({cpu_f:.3f} s CPU)")


if __name__ == "__main__":
    main()
