"""The rules of the authors' safe FQI agent that the paper's text does not have.

Each is a small function or a two-number state, so the tests can hold it against its rule:

* :class:`RewardStandardiser`: r' = target_std (r - m) / s with m, s EMAs of each
  minibatch's reward mean and (sample) std (SF 340-352);
* :class:`PenaltyRule`: kappa's dual step on an EMA of the epoch's cost rate, once per
  gradient step (SF 330-334, 656-659);
* :func:`soft_score`: the acted action's CEM score, Q inside the set and Q - w UCB outside it,
  with no least-UCB fallback (SF 375-393);
* :func:`target_score`: the Q target's CEM score, Q - w relu(UCB - threshold) (SF 570);
* :func:`annealed`: alpha and the threshold, linear over a fixed number of steps (SF 356-362);
* :func:`exploration_probability`: the uniform-action probability (SF 768, 775).

SF = ``SafeRLCode/SafeRL_supp/SafetyGymnasium/safe_fqi.py`` of the authors' repository.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor


@dataclass
class RewardStandardiser:
    """EMAs of the minibatches' reward mean and std, starting at 0 and 1 (SF 340)."""

    target_std: float
    """Standard deviation of the standardised reward (SF 341: 10)."""
    beta: float
    """EMA weight of each minibatch (SF 340: 0.01)."""
    mean: float = 0.0
    std: float = 1.0

    def __call__(self, rewards: Tensor) -> Tensor:
        """Take in one minibatch's rewards and return them standardised (SF 344-352)."""
        m = float(rewards.mean())
        s = max(float(rewards.std()), 1e-6)  # torch's std: the sample std (n - 1)
        self.mean = (1 - self.beta) * self.mean + self.beta * m
        self.std = (1 - self.beta) * self.std + self.beta * s
        return self.target_std * (rewards - self.mean) / max(1e-6, self.std)


@dataclass
class PenaltyRule:
    """kappa <- clip(kappa + lr (EMA - limit), 0, cap), EMA <- (1 - w) EMA + w rate, applied at
    every gradient step with the last epoch's rate = mean episode cost / average episode length
    (SF 330-334, 656-659; NB cell 15: limit 0.01)."""

    penalty: float
    """kappa now (SF 296: starts at 1)."""
    lr: float
    """Dual step size (SF 330: 0.05)."""
    limit: float
    """Cost per step aimed at (NB cell 15:8: ``--cost-limit 0.01``)."""
    cap: float
    """Upper clip (SF 331: 12; the lower one is 0)."""
    ema_weight: float
    """EMA weight of each step's rate (SF 334: 0.05)."""
    rate_ema: float = 0.0

    def step(self, episode_cost_mean: float, episode_length: float) -> float:
        """One gradient step's update; returns the new kappa."""
        rate = float(episode_cost_mean / max(1.0, episode_length))
        self.rate_ema = (1 - self.ema_weight) * self.rate_ema + self.ema_weight * rate
        gap = self.rate_ema - float(self.limit)
        self.penalty = float(np.clip(self.penalty + self.lr * gap, 0.0, self.cap))
        return self.penalty


def soft_score(q: Tensor, ucb: Tensor, threshold: float, weight: float) -> Tensor:
    """Q where UCB <= threshold, else Q - weight UCB (SF 388): a sample outside the set is
    never preferred to one inside it with the same Q, and there is always a choice."""
    return torch.where(ucb <= threshold, q, q - weight * ucb)


def target_score(q: Tensor, ucb: Tensor, threshold: float, weight: float) -> Tensor:
    """Q - weight relu(UCB - threshold): steers the target CEM's elites only (SF 570)."""
    return q - weight * torch.relu(ucb - threshold)


def annealed(start: float, end: float, step: int, steps: int) -> float:
    """Linear from ``start`` to ``end`` over ``steps`` environment steps, then ``end``
    (SF 356-362)."""
    t = min(1.0, step / max(1, steps))
    return (1 - t) * start + t * end


def exploration_probability(
    start: float, end: float, decay_steps: int, steps: int, t: int
) -> float:
    """end + (start - end) exp(-(steps + t) / decay_steps) at step ``t`` of an epoch whose
    agent has taken ``steps`` steps (SF 768, 775). ``steps`` already counts the epoch's first
    ``t`` steps, so those count twice: kept as the authors ran it."""
    return end + (start - end) * math.exp(-(steps + t) / decay_steps)
