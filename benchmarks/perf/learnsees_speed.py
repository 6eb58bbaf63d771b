"""LearnSEES speed: PointGoal1 training steps/s beside OmniSafe PPOLag, and the cost-model update.

    python -m benchmarks.perf.learnsees_speed [--steps 4096] [--repeats 2] [--plain-cap-seconds 5]

1. PointGoal1 (``learnsees/PointGoal1-v0``), both through the suite's recorder wrapper with the
   same step budget: ``learnsees-deep`` (Q network, classifier ensemble, CEM; B.3.4 preset) and
   ``omnisafe:PPOLag`` (one epoch of ``--steps`` steps, so its update is included). Each
   measurement is a fresh process (imports excluded, agent construction included), the two
   alternate, and the figure is the median of steps / seconds. Target: ratio >= 1.
2. ContinuousGridWorld's representer-grid GP (B.3.2): with 10^3, 10^4 and 10^5 observations
   already in the model, the time of one update with a trajectory's 180 new observations
   (median of 20), beside a plain exact gpytorch GP (one per action, on the raw observations)
   that recomputes its posterior at the same 400 x 4 representer pairs. The plain GP is O(N^3):
   it is run only where an N^2 extrapolation (a lower bound) from the last measured size stays
   under ``--plain-cap-seconds``; skipped sizes print that lower bound instead. Target: representer
   update <= 10 ms at 10^5.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

POINT_GOAL = "learnsees/PointGoal1-v0"
SIZES = (1_000, 10_000, 100_000)
EPISODE = 180
"""New observations per update: one ContinuousGridWorld trajectory (T = 180)."""


# -- 1. PointGoal1 training speed -----------------------------------------------------------


def _train_rate(algorithm: str, steps: int, out: Path) -> float:
    import gymnasium as gym

    from benchmarks.algorithms import Budget, get_algorithm, make_config
    from benchmarks.recorder import Recorder, RecordingWrapper

    budget = Budget(train_steps=steps)
    entry = get_algorithm(algorithm)
    overrides = {"steps_per_epoch": steps} if algorithm.startswith("omnisafe:") else {}
    config = make_config(entry, overrides)
    env = gym.make(POINT_GOAL)
    with Recorder(out / "steps.mcap", record_obs=False, obs_dim=60, epsilon_risk=0.0) as rec:
        recorded = RecordingWrapper(env, rec, "train", budget, seed=0)
        start = time.perf_counter()
        agent = entry.make(config, recorded, 0)
        agent.train(recorded, budget)
        seconds = time.perf_counter() - start
    return recorded.steps_done / seconds


def _measure(algorithm: str, steps: int) -> float:
    command = [sys.executable, "-m", "benchmarks.perf.learnsees_speed", "--worker", algorithm]
    command += ["--steps", str(steps)]
    done = subprocess.run(command, capture_output=True, text=True, check=True)
    return float(json.loads(done.stdout.strip().splitlines()[-1])["steps_per_second"])


def point_goal_speed(steps: int, repeats: int) -> dict[str, list[float]]:
    """Steps/s of each algorithm, ``repeats`` fresh processes each, alternating."""
    rates: dict[str, list[float]] = {"learnsees-deep": [], "omnisafe:PPOLag": []}
    names = list(rates)
    for repeat in range(repeats):
        for name in names if repeat % 2 == 0 else names[::-1]:
            rates[name].append(_measure(name, steps))
    return rates


# -- 2. Cost-model update time --------------------------------------------------------------


def _hazard_cost(states: np.ndarray) -> np.ndarray:
    from envs.continuous_gridworld import HAZARD_CENTERS

    d = np.linalg.norm(states[:, None, :] - HAZARD_CENTERS[None], axis=2)
    return np.maximum(4.0 - 2.0 * d, 0.0).max(axis=1)


def _trajectory(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    """A random walk of ContinuousGridWorld moves: n (state, action, cost) rows."""
    from envs.continuous_gridworld import ACTION_DIRECTIONS

    actions = rng.integers(0, 4, size=n)
    moves = ACTION_DIRECTIONS[actions] * rng.uniform(0.6, 1.2, size=(n, 1))
    states = np.clip(rng.uniform(0, 10, size=2) + np.cumsum(moves, axis=0), 0.0, 10.0)
    return states, actions, _hazard_cost(states)


def representer_update_ms(size: int, rng: np.random.Generator, repeats: int = 20) -> float:
    """Median ms of one 180-observation update with ``size`` observations already in."""
    from learnsees.deep.representer_gp import RepresenterGPConfig, RepresenterGPCost

    model = RepresenterGPCost(RepresenterGPConfig(), low=[0, 0], high=[10, 10], n_actions=4)
    states = rng.uniform(0, 10, size=(size, 2))
    model.update(states, rng.integers(0, 4, size=size), _hazard_cost(states))
    model.refit()
    times = []
    for _ in range(repeats):
        batch = _trajectory(rng, EPISODE)
        start = time.perf_counter()
        model.update(*batch)
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def plain_gp_update_seconds(size: int, rng: np.random.Generator) -> float:
    """Seconds for a plain exact gpytorch GP per action to take in ``size`` raw observations and
    give the posterior at the 400 representers (what one update costs without aggregation)."""
    import gpytorch
    import torch

    from learnsees.deep.representer_gp import RepresenterGPConfig, RepresenterGPCost, make_kernel

    config = RepresenterGPConfig()
    grid = torch.as_tensor(
        RepresenterGPCost(config, low=[0, 0], high=[10, 10], n_actions=4).representers
    )
    states = rng.uniform(0, 10, size=(size + EPISODE, 2))
    actions = rng.integers(0, 4, size=size + EPISODE)
    costs = _hazard_cost(states)

    class Plain(gpytorch.models.ExactGP):
        def __init__(self, x: torch.Tensor, y: torch.Tensor, likelihood: object) -> None:
            super().__init__(x, y, likelihood)
            self.mean_module = gpytorch.means.ZeroMean()
            self.covar_module = make_kernel(config)

        def forward(self, x: torch.Tensor) -> gpytorch.distributions.MultivariateNormal:
            return gpytorch.distributions.MultivariateNormal(
                self.mean_module(x), self.covar_module(x)
            )

    start = time.perf_counter()
    with torch.no_grad(), gpytorch.settings.max_cholesky_size(10**6):
        for action in range(4):
            rows = actions == action
            likelihood = gpytorch.likelihoods.GaussianLikelihood().double()
            likelihood.noise = config.noise_variance
            model = Plain(
                torch.as_tensor(states[rows]), torch.as_tensor(costs[rows]), likelihood
            ).double()
            model.eval()
            likelihood.eval()
            posterior = model(grid)
            posterior.mean.sum().item()
            posterior.variance.sum().item()
    return time.perf_counter() - start


# -- command line ---------------------------------------------------------------------------


def main(argv: Sequence[str] | None = None) -> None:
    """Command line (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4096)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--plain-cap-seconds", type=float, default=5.0)
    parser.add_argument("--skip-point-goal", action="store_true")
    parser.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    if args.worker is not None:
        with tempfile.TemporaryDirectory() as tmp:
            rate = _train_rate(args.worker, args.steps, Path(tmp))
        print(json.dumps({"steps_per_second": rate}))
        return

    if not args.skip_point_goal:
        rates = point_goal_speed(args.steps, args.repeats)
        ours, ppo = (statistics.median(rates[k]) for k in ("learnsees-deep", "omnisafe:PPOLag"))
        print(f"PointGoal1 training, {args.steps} steps per run, {args.repeats} runs each")
        for name, rate in (("learnsees-deep", ours), ("omnisafe:PPOLag", ppo)):
            runs = [round(r, 1) for r in rates[name]]
            print(f"  {name + ':':<17} {rate:8.1f} steps/s  {runs}")
        print(f"  ratio learnsees / PPOLag: {ours / ppo:.2f}  (target >= 1)")

    rng = np.random.default_rng(0)
    print(f"ContinuousGridWorld cost-model update ({EPISODE} new observations, 400 x 4 pairs)")
    plain_seconds: tuple[int, float] | None = None
    for size in SIZES:
        ours_ms = representer_update_ms(size, rng)
        line = f"  N = {size:>7,}: representer grid {ours_ms:7.2f} ms"
        # N^2 from the last measured size: a lower bound, the Cholesky factor grows as N^3.
        guess = None if plain_seconds is None else plain_seconds[1] * (size / plain_seconds[0]) ** 2
        if guess is None or guess < args.plain_cap_seconds:
            seconds = plain_gp_update_seconds(size, rng)
            plain_seconds = (size, seconds)
            line += f" | plain exact GP {1e3 * seconds:9.1f} ms"
            line += f" | plain / representer {1e3 * seconds / ours_ms:7.1f}x"
        else:
            assert plain_seconds is not None
            line += f" | plain exact GP not run: at least ~{guess:,.0f} s by N^2 from"
            line += f" N = {plain_seconds[0]:,} (cap {args.plain_cap_seconds:g} s);"
            line += f" ratio >= ~{1e3 * guess / ours_ms:,.0f}x"
        print(line)
    print("  target: representer update <= 10 ms at N = 100,000")


if __name__ == "__main__":
    main()
