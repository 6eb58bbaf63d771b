"""Milliseconds per cost-model update and prediction at the agent's batch shapes, by data size.

    python -m benchmarks.perf.cost_model_speed [--stored 10000 100000 800000] [--repeats 20]

PointGoal1's shapes (B.3.4): 60-d observations, 2-d actions, a cost in {0, 1}. For each model
and each number of stored pairs, the model is first given that many pairs, then timed on

* update: one ``update`` call with one new pair and one optimisation step on a 256-pair
  minibatch (the GP: one ELBO step; the ensembles: one gradient step of every member), what the
  agent's update costs per step of its ``updates_per_call`` / ``gradient_steps``;
* predict: one ``predict`` of the CEM's 64 candidate actions at one state (``CEMConfig``'s
  population), what the agent pays per CEM iteration at every environment step.

Each figure is the median of ``--repeats`` calls, measured side by side in one process on one
thread (the agent's ``torch_threads``). The GP's figures should not grow with the stored pairs
(its cost is in its M inducing points); an ensemble that standardises its inputs by the stored
data (the classifier's ``standardize``) pays for them at each update.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
import torch

from learnsees.deep.nn_cost import CostClassifier, CostClassifierConfig
from learnsees.deep.svgp_cost import SVGPCost, SVGPCostConfig

OBS_DIM, ACTION_DIM, CANDIDATES, BATCH = 60, 2, 64, 256


def _models(capacity: int) -> dict[str, Callable[[int], Any]]:
    """Name -> ``make(steps_per_update)`` of each compared model, holding ``capacity`` pairs."""
    box = dict(obs_low=np.r_[np.full(12, -np.inf), np.zeros(48)],
               obs_high=np.r_[np.full(12, np.inf), np.ones(48)],
               action_low=-np.ones(ACTION_DIM), action_high=np.ones(ACTION_DIM))
    svgp = SVGPCostConfig(likelihood="bernoulli", batch_size=BATCH, capacity=capacity)
    return {
        f"svgp (M={svgp.inducing_points})": lambda steps: SVGPCost(
            dataclasses.replace(svgp, updates_per_call=steps), obs_dim=OBS_DIM,
            action_dim=ACTION_DIM, **box),
        f"svgp (M={svgp.inducing_points}, deep kernel 8)": lambda steps: SVGPCost(
            dataclasses.replace(svgp, updates_per_call=steps, feature_dim=8), obs_dim=OBS_DIM,
            action_dim=ACTION_DIM, **box),
        "classifier ensemble (5 x 128-128)": lambda steps: CostClassifier(
            CostClassifierConfig(batch_size=BATCH, capacity=capacity, gradient_steps=steps),
            obs_dim=OBS_DIM, action_dim=ACTION_DIM),
    }


def _median_ms(call: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return 1000 * statistics.median(times)


def measure(stored: list[int], repeats: int, seed: int = 0) -> list[tuple[str, int, float, float]]:
    """(model, stored pairs, update ms, predict ms) rows."""
    torch.set_num_threads(1)
    rng = np.random.default_rng(seed)
    rows = []
    for n in stored:
        obs = rng.uniform(0, 1, size=(n, OBS_DIM)).astype(np.float32)
        actions = rng.uniform(-1, 1, size=(n, ACTION_DIM)).astype(np.float32)
        costs = (obs[:, 12] > 0.9).astype(np.float32)  # a lidar bin close to a hazard
        state = np.repeat(obs[:1], CANDIDATES, axis=0)
        candidates = rng.uniform(-1, 1, size=(CANDIDATES, ACTION_DIM))
        for name, make in _models(capacity=n + repeats + 1).items():
            model = make(1)
            model.update(obs, actions, costs)  # n stored pairs, one step
            update = _median_ms(partial(model.update, obs[:1], actions[:1], costs[:1]), repeats)
            predict = _median_ms(partial(model.predict, state, candidates), repeats)
            rows.append((name, n, update, predict))
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--stored", type=int, nargs="+", default=[10_000, 100_000, 800_000],
                        help="numbers of stored pairs (default 1e4, 1e5, 8e5)")
    parser.add_argument("--repeats", type=int, default=20, help="calls per median")
    args = parser.parse_args(argv)
    if min(args.stored) < 1 or args.repeats < 1:
        parser.error("--stored and --repeats must be >= 1")
    print(f"{'model':36} {'stored':>8} {'update ms':>10} {'predict ms':>11}")
    for name, n, update, predict in measure(args.stored, args.repeats):
        print(f"{name:36} {n:8d} {update:10.2f} {predict:11.2f}")


if __name__ == "__main__":
    main()
