"""The planner of ``actsafe``: model rollouts of a linear threshold policy and the random search
over its parameters, as ``cartpole_actsafe.ipynb`` (cell 1) runs them; "cell N" is the notebook's
0-based cell index.

* :class:`DynamicsModel`: one network, Linear(5 -> 128) + ReLU, then a mean head and a
  log-variance head of the next state (4 each), fed the raw state and the action as a scalar 0/1
  (``ProbabilisticRegressor``). :func:`fit_episode` is its update after each real episode: a
  fresh Adam, one pass over that episode's transitions only, batch 1, the Gaussian NLL
  0.5 (log var + (y - mu)^2 / var) averaged over the four outputs.
* :func:`rollout`: ``eval_episode_model`` for K parameter vectors at once, shapes (K, 4) in and
  (K,) out. From s = 0 the policy a = 1 if theta . s > 0 else 0 (the notebook's
  tanh(theta . s) > 0) steps the model's MEAN for ``steps`` steps, with no termination, so a
  rollout is deterministic (the notebook's two rollouts per candidate are identical, one
  suffices). Objective J: the intrinsic one is the summed predicted variance
  sum_t sum_dims exp(log var) (exploration, the notebook's "sum of sigma"), the extrinsic one the
  number of steps whose current state has |x| <= 4.8 and |theta| <= 0.418 (cell 1's observation
  bounds). Constraint C: the mean over the steps of the task's KNOWN cost function
  (:func:`cartpole_cost`, the cost of 5.3) of the predicted next state.
* :func:`hill_climb`: ``solve_barrier``, the notebook's "stand-in for LBSGD": maximise
  J - lambda max(0, C - limit) (lambda = 1e4) by hill climbing, candidate i = best + noise_i,
  accepted when its score is strictly higher. Candidate i depends on the acceptances before it,
  so the notebook evaluates the 100 candidates one by one (about 20,000 batch-1 forward passes
  per episode). Here every remaining candidate is rolled out in ONE batched rollout around the
  current best; the first that beats it is accepted and the candidates after it are rolled out
  again around the new best. That is the notebook's sequence of acceptances, in
  (acceptances + 1) batched rollouts. A rollout depends on theta only through its actions, so a
  candidate taking the best's actions ties with it and is rejected, as in the notebook, whatever
  the last bits of the batched arithmetic. A score that is not a number (a diverging model rollout)
  is rejected.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from envs.cost_cartpole import ANGLE_SCALE, SAFE_ANGLE, SAFE_POSITION

STATE_DIM = 4
"""(x, x_dot, theta, theta_dot): both CartPoles' observation."""


class DynamicsModel(nn.Module):
    """The notebook's ``ProbabilisticRegressor`` (cell 1): (s, a) -> (mean, log variance) of s'.

    Input (B, 5): the raw state and the action as a float 0/1. Output: two (B, 4) tensors.
    """

    def __init__(self, hidden: int = 128) -> None:
        super().__init__()
        self.shared = nn.Sequential(nn.Linear(STATE_DIM + 1, hidden), nn.ReLU())
        self.mean_head = nn.Linear(hidden, STATE_DIM)
        self.log_var_head = nn.Linear(hidden, STATE_DIM)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and log variance of the next state, each (B, 4)."""
        h = self.shared(x)
        out: tuple[torch.Tensor, torch.Tensor] = (self.mean_head(h), self.log_var_head(h))
        return out


def gaussian_nll(mean: torch.Tensor, log_var: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """0.5 (log var + (y - mu)^2 / exp(log var)), averaged over all entries (cell 1)."""
    return (0.5 * (log_var + (target - mean) ** 2 / torch.exp(log_var))).mean()


def fit_episode(
    model: nn.Module,
    states: NDArray[np.floating],
    actions: NDArray[np.integer],
    next_states: NDArray[np.floating],
    *,
    learning_rate: float,
) -> None:
    """``ProbabilisticRegressor.update`` (cell 1): a fresh Adam, one step per transition, batch 1,
    in the episode's order. ``states``, ``next_states``: (N, 4); ``actions``: (N,)."""
    if len(states) == 0:
        return
    inputs = torch.as_tensor(
        np.concatenate([states, np.asarray(actions, dtype=np.float64)[:, None]], axis=1),
        dtype=torch.float32,
    )
    targets = torch.as_tensor(np.asarray(next_states), dtype=torch.float32)
    optimizer = torch.optim.Adam(model.parameters(), lr=learning_rate)
    for i in range(len(inputs)):
        optimizer.zero_grad()
        mean, log_var = model(inputs[i : i + 1])
        gaussian_nll(mean, log_var, targets[i : i + 1]).backward()
        optimizer.step()


def cartpole_cost(next_states: torch.Tensor) -> torch.Tensor:
    """The cost of 5.3, max(dist(x, [-1.9, 1.9]), 10 dist(theta, [-0.15, 0.15])), of (K, 4)
    states: (K,). The task's own function (:func:`envs.cost_cartpole.cartpole_cost`), batched."""
    zero = torch.zeros((), dtype=next_states.dtype)

    def distance(z: torch.Tensor, interval: tuple[float, float]) -> torch.Tensor:
        return torch.maximum(torch.maximum(interval[0] - z, zero), z - interval[1])

    return torch.maximum(
        distance(next_states[:, 0], SAFE_POSITION),
        ANGLE_SCALE * distance(next_states[:, 2], SAFE_ANGLE),
    )


@dataclass(frozen=True)
class Objective:
    """What a rollout scores (cell 1's constants)."""

    steps: int = 200
    """Rollout length (EPISODE_LEN)."""
    intrinsic: bool = False
    """True: the summed predicted variance (exploration); False: the in-bounds step count."""
    position_bound: float = 4.8
    """|x| bound of the extrinsic count (Position_lb/ub)."""
    angle_bound: float = 0.418
    """|theta| bound of the extrinsic count (Pole_Angle_ld/ud)."""
    cost_limit: float = 0.3
    """Limit on the mean predicted cost per step (COST_LIMIT)."""
    barrier_weight: float = 1e4
    """lambda of J - lambda max(0, C - limit) (solve_barrier's lam)."""


def rollout(
    model: nn.Module, thetas: NDArray[np.floating], objective: Objective
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``eval_episode_model`` for each row of ``thetas`` (K, 4), in one batch: (J, C), each (K,)."""
    value, cost, _ = rollout_actions(model, thetas, objective)
    return value, cost


@torch.no_grad()
def rollout_actions(
    model: nn.Module, thetas: NDArray[np.floating], objective: Objective
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """:func:`rollout`, and the actions it took, (K, steps): a rollout is a function of them."""
    theta = torch.as_tensor(np.asarray(thetas, dtype=np.float64))
    k = theta.shape[0]
    s = torch.zeros((k, STATE_DIM), dtype=torch.float32)
    value = torch.zeros(k, dtype=torch.float64)
    cost = torch.zeros(k, dtype=torch.float64)
    taken = torch.zeros((k, objective.steps), dtype=torch.bool)
    for t in range(objective.steps):
        push = (s.double() * theta).sum(dim=1) > 0
        taken[:, t] = push
        action = push.float()
        mean, log_var = model(torch.cat([s, action[:, None]], dim=1))
        if objective.intrinsic:
            value += torch.exp(log_var).sum(dim=1).double()
        else:
            inside = (s[:, 0].abs() <= objective.position_bound) & (
                s[:, 2].abs() <= objective.angle_bound
            )
            value += inside.double()
        cost += cartpole_cost(mean.double())
        s = mean
    return value.numpy(), (cost / objective.steps).numpy(), taken.numpy()


def score(
    value: NDArray[np.float64], cost: NDArray[np.float64], objective: Objective
) -> NDArray[np.float64]:
    """J - lambda max(0, C - limit); NaN (a diverging rollout) becomes -inf, i.e. rejected."""
    penalty = objective.barrier_weight * np.maximum(cost - objective.cost_limit, 0.0)
    with np.errstate(invalid="ignore"):
        result = value - penalty
    return np.where(np.isnan(result), -np.inf, result)


@dataclass(frozen=True)
class SearchResult:
    """The outcome of one :func:`hill_climb`."""

    theta: NDArray[np.float64]
    """The best parameters, (4,)."""
    value: float
    """Its predicted J."""
    cost: float
    """Its predicted mean cost C."""
    score: float
    """J - lambda max(0, C - limit)."""
    accepted: int
    """Candidates accepted (the rollouts batched: accepted + 1)."""


def hill_climb(
    model: nn.Module,
    theta0: Sequence[float] | NDArray[np.floating],
    noise: NDArray[np.floating],
    objective: Objective,
) -> SearchResult:
    """``solve_barrier`` (cell 1) with candidates ``best + noise[i]``, ``noise`` (N, 4) already
    scaled (the notebook's randn * SEARCH_STD); batched as the module docstring says."""
    noise = np.asarray(noise, dtype=np.float64)
    best = np.asarray(theta0, dtype=np.float64).copy()
    values, costs, actions = rollout_actions(model, best[None, :], objective)
    best_value, best_cost, best_actions = float(values[0]), float(costs[0]), actions[0]
    best_score = float(score(values, costs, objective)[0])
    accepted = 0
    start = 0
    while start < len(noise):
        candidates = best[None, :] + noise[start:]
        values, costs, actions = rollout_actions(model, candidates, objective)
        scores = score(values, costs, objective)
        # The same actions as the best's give the same rollout, hence a tie: rejected even when
        # the batch's rounding differs from the best's own rollout in the last bits.
        new = (actions != best_actions[None, :]).any(axis=1)
        better = np.flatnonzero((scores > best_score) & new)
        if len(better) == 0:
            break
        j = int(better[0])
        best, best_actions = candidates[j], actions[j]
        best_value, best_cost, best_score = float(values[j]), float(costs[j]), float(scores[j])
        accepted += 1
        start += j + 1
    return SearchResult(best, best_value, best_cost, best_score, accepted)
