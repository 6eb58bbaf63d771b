"""Configuration of the authors' notebook agent (:mod:`learnsees.deep.notebook`): the settings
of ``continuous_discretize_case.ipynb`` (ContinuousGridWorld-v1) and ``CartPole_Safe_Multi.ipynb``
(both CartPoles), every one of them read by that agent.

The values are in ``learnsees.deep.presets`` (``learnsees-deep@authors``), cell by cell; a
suite's ``[algorithms."learnsees-deep@authors"]`` table overrides them by name. The cost
model's settings are the cost model's own config (:mod:`learnsees.deep.cost_settings`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from learnsees.deep.checks import check_fields
from learnsees.deep.cost_settings import CostSettings
from learnsees.exploration_set import Uncertainty

EpsilonSchedule = Literal["linear", "exp_steps", "geometric_episodes"]
AlphaSchedule = Literal["linear", "geometric_episodes"]
QOptimizer = Literal["adam", "adamw_amsgrad"]
QLoss = Literal["huber", "mse"]
GradClip = Literal["norm", "value", "none"]


@dataclass(frozen=True)
class NotebookConfig:
    """The authors' notebook agent: greedy unchecked, the cost model gating the random draws."""

    agent: Literal["notebook"] = field(default="notebook", init=False)
    """The agent that reads this config (fixed)."""
    uncertainty: Uncertainty
    """u in eq. 3: 'variance' (eq. 3 as written) or 'std' (5.4)."""
    alpha_start: float
    """alpha_n of eq. 3 at the start of training (B.3.2: 0.7; B.3.4: 0.2)."""
    alpha_end: float
    """alpha_n at the end, linear in between (B.3.2: 0.7; B.3.4: 1.1)."""
    alpha_schedule: AlphaSchedule
    """alpha_n: 'linear' from start to end (ours); 'geometric_episodes': start + end -
    max(start, end * ``alpha_decay`` ** episode), start at episode 0 rising to end
    (CartPole_Safe_Multi cell 6's ``CI_parameter``)."""
    alpha_decay: float
    """Rate per episode of the 'geometric_episodes' alpha schedule."""
    threshold_start: float
    """Threshold of S_n at the start; a preset without one: the task's
    epsilon_risk (B.3.4: 0.8)."""
    threshold_end: float
    """Threshold of S_n at the end; a preset without one: the task's
    epsilon_risk (B.3.4: 0.2)."""
    epsilon_p_start: float
    """Probability of a random action inside S_n at the start (B.3.2: 0.9; B.3.3: 0.2)."""
    epsilon_p_end: float
    """... at the end, linear in between (B.3.2: 0.1; B.3.3: 0.4)."""
    epsilon_p_schedule: EpsilonSchedule
    """epsilon_p: 'linear' from start to end over the budget (ours); 'exp_steps': end + (start
    - end) exp(-steps / ``epsilon_p_decay``) per environment step (continuous_discretize_case
    cell 5); 'geometric_episodes': max(end, start * ``epsilon_p_decay`` ** episode)
    (CartPole_Safe_Multi cell 6)."""
    epsilon_p_decay: float
    """'exp_steps': the time constant in steps; 'geometric_episodes': the rate per episode."""
    stop_at_second_violation: bool
    """End a trajectory after its second violation (3.4)."""
    stop_after_risky_pair: bool
    """End the trajectory after a step whose pair had mu + ``stop_pair_alpha`` u >= threshold,
    as predicted before the model's update on it (CartPole_Safe_Multi cell 6)."""
    stop_pair_alpha: float
    """The multiplier of that stop rule (the notebook: 0.1)."""
    penalty: float
    """lambda of the penalized reward r - lambda c (B.3.2, B.3.3: 50); the initial kappa when
    adaptive."""
    gamma: float
    """Discount of the Q-learning target (B.3.2-B.3.4: 0.99)."""
    batch_size: int
    """Replay minibatch (B.3.2: 128; B.3.3: 100)."""
    learning_rate: float
    """Adam step size of the Q network (ours)."""
    tau: float
    """Soft target-network update rate (B.3.2's step size beta = 0.005)."""
    hidden: tuple[int, ...]
    """Hidden widths of the Q network (ours)."""
    buffer_size: int
    """Replay buffer capacity, in transitions."""
    learning_starts: int
    """Transitions stored before the first Q update."""
    train_every: int
    """Environment steps between Q updates."""
    gradient_steps: int
    """Q gradient steps per update."""
    scale_observations: bool
    """Scale the Q network's inputs by the observation bounds (ours); False: raw."""
    q_optimizer: QOptimizer
    """'adam' (ours) or 'adamw_amsgrad' (torch's AdamW with amsgrad, its default weight decay
    0.01; continuous_discretize_case cell 4)."""
    q_loss: QLoss
    """Q-learning loss: 'huber' (ours) or 'mse' (CartPole_Safe_Multi cell 4)."""
    q_grad_clip: GradClip
    """Q gradient clipping: by 'norm' (ours), by 'value' (the notebook's clip_grad_value_) or
    'none', at ``q_grad_clip_max``."""
    q_grad_clip_max: float
    """The clipping bound (ours: norm 10; the notebook: value 100)."""
    replay_without_replacement: bool
    """Replay minibatches drawn without replacement (the notebooks' ``random.sample``)."""
    bootstrap_terminal: bool
    """Store every transition as non-terminal, so the Q target bootstraps at a terminal state
    too (continuous_discretize_case cell 10: the corner ends the episode as 'truncated')."""
    cost_update_per_step: bool
    """Fit the cost model on each new sample right after its step (one optimiser step per
    environment step, CartPole_Safe_Multi cell 6) instead of at the end of episodes."""
    cost_update_rows: int
    """The cost model is updated at the end of the first episode after which at least this many
    new costs are waiting (1: after every episode, as Algorithm 1 does)."""
    torch_threads: int
    """torch intra-op threads (1: runs of a suite share the cores)."""
    figures: bool
    """Write figure3.png (training states and final route) beside the checkpoint on
    ContinuousGridWorld."""
    cost: CostSettings
    """The cost model and its settings (``cost_model`` and its fields in a suite)."""

    def __post_init__(self) -> None:
        unit, positive = (0.0, 1.0), (0.0, math.inf)
        check_fields(
            self,
            ranges={
                "alpha_start": positive, "alpha_end": positive, "threshold_start": positive,
                "threshold_end": positive, "epsilon_p_start": unit, "epsilon_p_end": unit,
                "penalty": positive, "gamma": unit, "tau": unit, "stop_pair_alpha": positive,
            },
            positive=("batch_size", "learning_rate", "buffer_size", "train_every",
                      "gradient_steps", "torch_threads", "cost_update_rows", "epsilon_p_decay",
                      "alpha_decay", "q_grad_clip_max"),
            non_negative=("learning_starts",),
            choices={
                "uncertainty": ("variance", "std"),
                "epsilon_p_schedule": ("linear", "exp_steps", "geometric_episodes"),
                "alpha_schedule": ("linear", "geometric_episodes"),
                "q_optimizer": ("adam", "adamw_amsgrad"),
                "q_loss": ("huber", "mse"),
                "q_grad_clip": ("norm", "value", "none"),
            },
            widths=("hidden",),
        )  # fmt: skip
