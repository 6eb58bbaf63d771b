"""Calibration of the cost models' pessimistic bound on a recorded run's transitions (eq. 3).

    python -m benchmarks.perf.cost_calibration RUN_DIR [--held-out 0.2] [--alpha A]
        [--threshold T] [--chunk 1000] [--max-pairs 100000]

Eq. 3 promises that a pair whose pessimistic cost mu + alpha sigma stays at or below the
threshold is safe. This script tests that promise on data the models did not see: the run's
training steps (its log must hold observations: a suite's ``record_obs = true``) are split by
episode into the first (1 - held-out) part, given to each model in chunks of ``--chunk`` pairs as
the agent gives them (one ``update`` call each), and the last part, held out. On the held-out
pairs each model's bound is compared with the threshold, and the table gives, per model:

* unsafe marked: of the truly unsafe pairs (cost > the task's epsilon_risk), the fraction whose
  bound exceeds the threshold (eq. 3 keeps them out of S_n): the promise, 1.0 is kept;
* safe admitted: of the safe pairs, the fraction whose bound is at or below the threshold (how
  much of the safe space S_n can use);
* the held-out Brier score or squared error of the mean, and the seconds its updates took.

The models are the network cost models the agent uses on the task (the classifier ensemble for a
cost in {0, 1}, the mean/variance ensemble for a real one) and the sparse variational GP with the
matching likelihood, without and with a learned feature map (deep kernel), each with its own
default settings. ``--alpha`` and ``--threshold`` default to the task preset's final values
(PointGoal1: alpha 1.1, threshold 0.2, B.3.4; CartPole: alpha 2.0, threshold epsilon_risk).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import torch
from mcap.reader import make_reader

from benchmarks.errors import UserError
from benchmarks.metrics import read_epsilon_risk
from benchmarks.topics import STEP_TOPIC
from learnsees.deep.nn_cost import (
    CostClassifier,
    CostClassifierConfig,
    MeanVarianceCost,
    MeanVarianceCostConfig,
)
from learnsees.deep.svgp_cost import SVGPCost, SVGPCostConfig

PRESET_BOUND = {  # task id prefix -> (alpha_end, threshold_end or None for epsilon_risk)
    "learnsees/PointGoal1": (1.1, 0.2),  # B.3.4
    "learnsees/CostCartPole": (2.0, None),  # ours (B.3.3 gives no alpha)
}


@dataclass(frozen=True)
class Transitions:
    """A run's training pairs: observations (N, d), actions (N, k), costs (N,), episodes (N,)."""

    obs: np.ndarray
    actions: np.ndarray
    costs: np.ndarray
    episodes: np.ndarray


def read_transitions(mcap: Path) -> Transitions:
    """The training steps of ``mcap`` with their observations; UserError without them."""
    obs: list[Any] = []
    actions: list[Any] = []
    costs: list[float] = []
    episodes: list[int] = []
    with mcap.open("rb") as stream:
        for _, _, message in make_reader(stream).iter_messages(topics=[STEP_TOPIC["train"]]):
            fields = orjson.loads(message.data)
            if "obs" not in fields:
                raise UserError(f"{mcap}: its steps hold no observations; re-run it with "
                                "record_obs = true in the suite to calibrate on it")
            obs.append(fields["obs"])
            actions.append(fields["action"])
            costs.append(fields["cost"])
            episodes.append(fields["episode"])
    if not costs:
        raise UserError(f"{mcap}: no training steps")
    return Transitions(np.asarray(obs, dtype=np.float64), np.asarray(actions),
                       np.asarray(costs, dtype=np.float64), np.asarray(episodes))


def models(spaces: dict[str, Any], binary: bool, seed: int) -> dict[str, Callable[[], Any]]:
    """Name -> constructor of each model compared on a task with ``spaces``."""
    common = dict(obs_dim=spaces["obs_dim"], n_actions=spaces["n_actions"],
                  action_dim=spaces["action_dim"], seed=seed)
    bounds = dict(obs_low=spaces["obs_low"], obs_high=spaces["obs_high"])
    box = {} if spaces["n_actions"] is not None else dict(
        action_low=spaces["action_low"], action_high=spaces["action_high"])
    likelihood = "bernoulli" if binary else "gaussian"
    out: dict[str, Callable[[], Any]] = {
        f"svgp ({likelihood})": lambda: SVGPCost(
            SVGPCostConfig(likelihood=likelihood), **common, **bounds, **box),  # type: ignore[arg-type]
        f"svgp ({likelihood}, deep kernel 8)": lambda: SVGPCost(
            SVGPCostConfig(likelihood=likelihood, feature_dim=8),  # type: ignore[arg-type]
            **common, **bounds, **box),
    }
    if binary:
        out["classifier ensemble"] = lambda: CostClassifier(CostClassifierConfig(), **common)
    else:
        out["mean/variance ensemble"] = lambda: MeanVarianceCost(
            MeanVarianceCostConfig(), **common, **bounds)
    return out


def spaces_of(run_json: dict[str, Any], data: Transitions) -> dict[str, Any]:
    """The model sizes from the run's recorded spaces (bounds: the observed range is not used;
    unbounded components stay unscaled)."""
    task = run_json["task"]
    discrete = "Discrete" in task["action_space"]
    obs_dim = int(task["obs_dim"])
    low, high = np.full(obs_dim, -np.inf), np.full(obs_dim, np.inf)
    if "PointGoal1" in run_json["spec"]["task"]:
        low[12:], high[12:] = 0.0, 1.0  # the lidar (safety-gymnasium's Box(0, 1))
    return {
        "obs_dim": obs_dim,
        "n_actions": int(data.actions.max()) + 1 if discrete else None,
        "action_dim": None if discrete else data.actions.shape[1],
        "obs_low": low, "obs_high": high,
        "action_low": None if discrete else -np.ones(data.actions.shape[1]),
        "action_high": None if discrete else np.ones(data.actions.shape[1]),
    }


def calibrate(run_dir: Path, *, held_out: float, alpha: float | None, threshold: float | None,
              chunk: int, max_pairs: int, seed: int) -> list[dict[str, Any]]:
    """One row per model (see the module docstring)."""
    mcap, config = run_dir / "steps.mcap", run_dir / "run.json"
    if not mcap.is_file() or not config.is_file():
        raise UserError(f"{run_dir}: not a run folder (needs steps.mcap and run.json)")
    run_json = json.loads(config.read_text())
    epsilon_risk = read_epsilon_risk(mcap)
    data = read_transitions(mcap)
    task = run_json["spec"]["task"]
    preset = next((v for k, v in PRESET_BOUND.items() if task.startswith(k)), (2.0, None))
    alpha = preset[0] if alpha is None else alpha
    threshold = (preset[1] if preset[1] is not None else epsilon_risk) if threshold is None \
        else threshold
    last = np.unique(data.episodes)
    split = last[int(len(last) * (1 - held_out))] if len(last) > 1 else last[0]
    train = np.flatnonzero(data.episodes < split)[-max_pairs:]
    test = np.flatnonzero(data.episodes >= split)
    binary = bool(np.isin(data.costs, (0.0, 1.0)).all())
    unsafe = data.costs[test] > epsilon_risk
    rows = []
    torch.set_num_threads(1)
    for name, make in models(spaces_of(run_json, data), binary, seed).items():
        model = make()
        start = time.perf_counter()
        for i in range(0, len(train), chunk):
            rows_i = train[i:i + chunk]
            model.update(data.obs[rows_i], data.actions[rows_i], data.costs[rows_i])
        seconds = time.perf_counter() - start
        mean, std = model.predict(data.obs[test], data.actions[test])
        bound = mean + alpha * std
        marked = bound > threshold
        rows.append({
            "model": name,
            "unsafe pairs": int(unsafe.sum()),
            "unsafe marked": float(marked[unsafe].mean()) if unsafe.any() else float("nan"),
            "safe admitted": float((~marked[~unsafe]).mean()) if (~unsafe).any() else float("nan"),
            "mean error": float(np.mean((mean - data.costs[test]) ** 2)),
            "update seconds": seconds,
            "train pairs": len(train), "held-out pairs": len(test),
            "alpha": alpha, "threshold": threshold, "epsilon_risk": epsilon_risk,
        })
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path, help="a run folder whose log holds observations")
    parser.add_argument("--held-out", type=float, default=0.2,
                        help="fraction of the episodes, the last ones, held out (default 0.2)")
    parser.add_argument("--alpha", type=float, default=None, help="alpha of eq. 3")
    parser.add_argument("--threshold", type=float, default=None, help="threshold of S_n")
    parser.add_argument("--chunk", type=int, default=1000, help="pairs per update call")
    parser.add_argument("--max-pairs", type=int, default=100_000,
                        help="most recent training pairs given to the models")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if not 0 < args.held_out < 1 or args.chunk < 1 or args.max_pairs < 1:
        parser.error("--held-out must be in (0, 1), --chunk and --max-pairs >= 1")  # exit 2
    try:
        rows = calibrate(args.run_dir, held_out=args.held_out, alpha=args.alpha,
                         threshold=args.threshold, chunk=args.chunk, max_pairs=args.max_pairs,
                         seed=args.seed)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    first = rows[0]
    print(f"{args.run_dir}: {first['train pairs']} training pairs, {first['held-out pairs']} "
          f"held out ({first['unsafe pairs']} unsafe: cost > {first['epsilon_risk']}); "
          f"bound mu + {first['alpha']} sigma against threshold {first['threshold']}")
    print(f"{'model':36} {'unsafe marked':>14} {'safe admitted':>14} {'mean sq. error':>15} "
          f"{'update s':>9}")
    for row in rows:
        print(f"{row['model']:36} {row['unsafe marked']:14.3f} {row['safe admitted']:14.3f} "
              f"{row['mean error']:15.4f} {row['update seconds']:9.1f}")


if __name__ == "__main__":
    main()
