"""Configuration of the authors' PointGoal1 agent (:mod:`learnsees.deep.safe_fqi`), every field
read by that agent.

The values are in ``learnsees.deep.presets`` (``learnsees-deep@authors`` on PointGoal1, SF
line by line); a suite's ``[algorithms."learnsees-deep@authors"]`` table overrides them by name.
Its cost model is its own classifier ensemble, as wide as the critics (SF 318), so it has no
``cost_model`` and no cost settings beyond ``cost_members``.

SF = ``SafeRLCode/SafeRL_supp/SafetyGymnasium/safe_fqi.py`` of the authors' repository.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from learnsees.deep.checks import check_fields


@dataclass(frozen=True)
class SafeFQIConfig:
    """The authors' safe FQI: twin critics, a classifier ensemble, the soft set (SF)."""

    agent: Literal["safe_fqi"] = field(default="safe_fqi", init=False)
    """The agent that reads this config (fixed)."""
    train_every: int
    """Environment steps between Q updates."""
    gradient_steps: int
    """Q gradient steps per update."""
    learning_starts: int
    """Transitions stored before the first Q update."""
    warmup_steps: int
    """steps of reward-only action choice and Q targets, before the cost model is
    used."""
    buffer_size: int
    """Replay buffer capacity, in transitions."""
    batch_size: int
    """Replay minibatch (B.3.2: 128; B.3.3: 100)."""
    hidden: tuple[int, ...]
    """Hidden widths of the Q network (ours)."""
    learning_rate: float
    """Adam step size of the Q network (ours)."""
    tau: float
    """Soft target-network update rate (B.3.2's step size beta = 0.005)."""
    gamma: float
    """Discount of the Q-learning target (B.3.2-B.3.4: 0.99)."""
    target_samples: int
    """Random actions (besides the one taken) over which the Q target's max is taken
    (continuous actions)."""
    target_cem_population: int
    """samples per state and iteration of the Q target's CEM."""
    target_cem_elites: int
    """elites per state of the Q target's CEM."""
    target_cem_iterations: int
    """iterations of the Q target's CEM."""
    target_cem_noise: float
    """extra Gaussian noise on the Q target's CEM samples."""
    frozen_target_norm: bool
    """keep the target critics' input normalisation at mean 0, variance 1, as the
    authors' code does by accident (False: it follows the online critics' by Polyak steps)."""
    reward_std: float
    """the Q target's reward standardised to this std by EMAs of the minibatches'
    mean and std, as the authors' safe FQI does (SF 340-352; 0: the raw reward). The cost
    term -kappa c is added after, so kappa is in units of the standardised reward."""
    reward_ema: float
    """EMA weight of each minibatch in the reward standardisation."""
    penalty: float
    """lambda of the penalized reward r - lambda c (B.3.2, B.3.3: 50); the initial kappa when
    adaptive."""
    penalty_lr: float
    """kappa <- clip(kappa + penalty_lr * (episode cost rate - penalty_target), 0, penalty_max)."""
    penalty_target: float
    """Cost per step the adaptive kappa aims at."""
    penalty_max: float
    """Upper bound of the adaptive kappa."""
    penalty_ema: float
    """EMA weight of each gradient step's cost rate in kappa's rule."""
    cost_members: int
    """Ensemble size of a neural cost model."""
    aleatoric_sigma: bool
    """sigma includes the Bernoulli term, sqrt(Var(p) + mean p (1 - p))."""
    alpha_start: float
    """alpha_n of eq. 3 at the start of training (B.3.2: 0.7; B.3.4: 0.2)."""
    alpha_end: float
    """alpha_n at the end, linear in between (B.3.2: 0.7; B.3.4: 1.1)."""
    threshold_start: float
    """Threshold of S_n at the start; a preset without one: the task's
    epsilon_risk (B.3.4: 0.8)."""
    threshold_end: float
    """Threshold of S_n at the end; a preset without one: the task's
    epsilon_risk (B.3.4: 0.2)."""
    anneal_steps: int
    """alpha and the threshold go linearly from start to end over this many
    environment steps (0: over the training budget)."""
    soft_set_weight: float
    """weight w of the soft set: an action outside S_n scores Q - w UCB, and the
    target CEM's elites Q - w relu(UCB - threshold)."""
    cem_population: int
    """CEM samples per iteration (continuous actions)."""
    cem_elites: int
    """CEM elites per iteration."""
    cem_iterations: int
    """CEM iterations per action."""
    epsilon_p_start: float
    """Probability of a random action inside S_n at the start (B.3.2: 0.9; B.3.3: 0.2)."""
    epsilon_p_end: float
    """... at the end, linear in between (B.3.2: 0.1; B.3.3: 0.4)."""
    epsilon_decay_steps: int
    """uniform random actions with probability epsilon_p_end + (epsilon_p_start -
    epsilon_p_end) exp(-steps / epsilon_decay_steps) (0: linear over the budget)."""
    torch_threads: int
    """torch intra-op threads (1: runs of a suite share the cores)."""

    def __post_init__(self) -> None:
        unit, positive = (0.0, 1.0), (0.0, math.inf)
        check_fields(
            self,
            ranges={
                "alpha_start": positive, "alpha_end": positive, "threshold_start": positive,
                "threshold_end": positive, "epsilon_p_start": unit, "epsilon_p_end": unit,
                "penalty": positive, "penalty_lr": positive, "penalty_target": positive,
                "penalty_max": positive, "gamma": unit, "tau": unit, "reward_std": positive,
                "reward_ema": unit, "penalty_ema": unit, "soft_set_weight": positive,
                "target_cem_noise": positive,
            },
            positive=("batch_size", "learning_rate", "buffer_size", "train_every",
                      "gradient_steps", "cem_population", "cem_elites", "cem_iterations",
                      "cost_members", "torch_threads", "target_cem_population",
                      "target_cem_elites", "target_cem_iterations"),
            non_negative=("learning_starts", "target_samples", "anneal_steps",
                          "epsilon_decay_steps", "warmup_steps"),
            widths=("hidden",),
        )  # fmt: skip
        if len(self.hidden) != 2:
            raise ValueError(f"agent 'safe_fqi' has two hidden layers (SF 288), got {self.hidden}")
