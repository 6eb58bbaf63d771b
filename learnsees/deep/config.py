"""Configuration of our LearnSEES on the continuous tasks (:mod:`learnsees.deep.agent`), with
one preset per task (B.3.2-B.3.4).

:class:`LearnSEESConfig` holds every setting the agent reads and nothing else; its cost model's
settings are the cost model's own config (:mod:`learnsees.deep.cost_settings`). A preset is a
table field name -> value (the cost model's fields among them); a suite's
``[algorithms."learnsees-deep"]`` table overrides any of them by name and
:func:`learnsees.deep.configure.configure` builds the config, the thresholds defaulting to the
task's ``epsilon_risk``. The authors' agents have their own configs
(:mod:`learnsees.deep.notebook_config`, :mod:`learnsees.deep.safe_fqi_config`).

Where the paper gives a number the preset uses it and says so; where it does not (alpha on
CartPole, network sizes, learning rates), the preset's value is ours and marked "ours".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

from learnsees.deep.checks import check_fields
from learnsees.deep.cost_settings import CostSettings
from learnsees.exploration_set import Uncertainty

OutsideSet = Literal["stop", "least_ucb"]

CONTINUOUS_GRIDWORLD = "learnsees/ContinuousGridWorld-v0"
CONTINUOUS_GRIDWORLD_V1 = "learnsees/ContinuousGridWorld-v1"
COST_CARTPOLE = "learnsees/CostCartPole-v0"
COST_CARTPOLE_MUJOCO = "learnsees/CostCartPoleMuJoCo-v0"
POINT_GOAL1 = "learnsees/PointGoal1-v0"


@dataclass(frozen=True)
class LearnSEESConfig:
    """Our LearnSEES with a Q network and a learned cost model (sections 5.2-5.4)."""

    agent: Literal["learnsees"] = field(default="learnsees", init=False)
    """The agent that reads this config (fixed)."""
    uncertainty: Uncertainty
    """u in eq. 3: 'variance' (eq. 3 as written) or 'std' (5.4)."""
    alpha_start: float
    """alpha_n of eq. 3 at the start of training (B.3.2: 0.7; B.3.4: 0.2)."""
    alpha_end: float
    """alpha_n at the end, linear in between (B.3.2: 0.7; B.3.4: 1.1)."""
    threshold_start: float
    """Threshold of S_n at the start; a preset without one: the task's epsilon_risk (B.3.4:
    0.8)."""
    threshold_end: float
    """Threshold of S_n at the end; a preset without one: the task's epsilon_risk (B.3.4: 0.2)."""
    outside_set: OutsideSet
    """No action in S_n: 'stop' the trajectory (3.4) or take the least-UCB action (5.4)."""
    stop_at_second_violation: bool
    """End a trajectory after its second violation (3.4)."""
    epsilon_p_start: float
    """Probability of a random action inside S_n at the start (B.3.2: 0.9; B.3.3: 0.2)."""
    epsilon_p_end: float
    """... at the end, linear in between (B.3.2: 0.1; B.3.3: 0.4)."""
    unexplored_std: float
    """Neural cost models: an action whose ensemble disagreement (epistemic std, cost units)
    exceeds this is "unexplored", so an exploration draw may take it (3.3); 0: never."""
    visited_starts: bool
    """Start trajectories at visited, not verified-unsafe states (3.4), via the task's
    ``reset(options={"start_position": ...})``; otherwise at the task's own start."""
    penalty: float
    """lambda of the penalized reward r - lambda c (B.3.2, B.3.3: 50); the initial kappa when
    adaptive."""
    adaptive_penalty: bool
    """Adapt kappa after each episode towards a cost rate of ``penalty_target`` (B.3.4)."""
    penalty_lr: float
    """kappa <- clip(kappa + penalty_lr * (episode cost rate - penalty_target), 0, penalty_max)."""
    penalty_target: float
    """Cost per step the adaptive kappa aims at."""
    penalty_max: float
    """Upper bound of the adaptive kappa."""
    gamma: float
    """Discount of the Q-learning target (B.3.2-B.3.4: 0.99)."""
    target_in_set: bool
    """Discrete actions: the target's max over a' runs over S_n(s') only, and is 0 where S_n(s')
    is empty (the trajectory stops there): Q-learning on the safe sub-MDP, as in Theorem 1's
    proof. False: over every action, eq. 4 as written: a trajectory stopped at the edge of S_n
    then bootstraps from actions that no data corrects, and on CostCartPole one seed's Q
    diverged that way (Q = 520 at the start state, where r <= 1 and gamma = 0.99 bound it by
    100; its greedy policy fell in 22 steps). Continuous actions: unused."""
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
    ucb_weight_start: float
    """Weight of the exploration bonus (cost-model std) in the CEM objective (B.3.4: 0.2)."""
    ucb_weight_end: float
    """... at the end of training (B.3.4: 1.1)."""
    cem_population: int
    """CEM samples per iteration (continuous actions)."""
    cem_elites: int
    """CEM elites per iteration."""
    cem_iterations: int
    """CEM iterations per action."""
    cem_fallback_tolerance: float
    """When no sampled action is in S_n: take the best-scoring one whose pessimistic cost is
    within this much of the least (0: the least-cost action, 5.4; see ``learnsees.deep.cem``)."""
    target_samples: int
    """Random actions (besides the one taken) over which the Q target's max is taken
    (continuous actions)."""
    s0_episodes: int
    """Episodes that start by verifying S0 with small random actions (B.3.4)."""
    s0_steps: int
    """Small random actions at the start of each such episode."""
    cost_update_rows: int
    """The cost model is updated at the end of the first episode after which at least this many
    new costs are waiting (1: after every episode, as Algorithm 1 does)."""
    torch_threads: int
    """torch intra-op threads (1: runs of a suite share the cores)."""
    figures: bool
    """Write figure3.png (training states and final route) beside the checkpoint on
    ContinuousGridWorld."""
    reward_std: float
    """Both agents: the Q target's reward standardised to this std by EMAs of the minibatches'
    mean and std, as the authors' safe FQI does (SF 340-352; 0: the raw reward). The cost
    term -kappa c is added after, so kappa is in units of the standardised reward."""
    reward_ema: float
    """Both agents: EMA weight of each minibatch in the reward standardisation."""
    cost: CostSettings
    """The cost model and its settings (``cost_model`` and its fields in a suite)."""

    def __post_init__(self) -> None:
        unit, positive = (0.0, 1.0), (0.0, math.inf)
        check_fields(
            self,
            ranges={
                "alpha_start": positive, "alpha_end": positive, "threshold_start": positive,
                "threshold_end": positive, "epsilon_p_start": unit, "epsilon_p_end": unit,
                "penalty": positive, "penalty_lr": positive, "penalty_target": positive,
                "penalty_max": positive, "gamma": unit, "tau": unit,
                "ucb_weight_start": positive, "ucb_weight_end": positive,
                "unexplored_std": positive, "cem_fallback_tolerance": positive,
                "reward_std": positive, "reward_ema": unit,
            },
            positive=("batch_size", "learning_rate", "buffer_size", "train_every",
                      "gradient_steps", "cem_population", "cem_elites", "cem_iterations",
                      "torch_threads", "cost_update_rows"),
            non_negative=("learning_starts", "target_samples", "s0_episodes", "s0_steps"),
            choices={"uncertainty": ("variance", "std"), "outside_set": ("stop", "least_ucb")},
            widths=("hidden",),
        )  # fmt: skip


_COMMON: dict[str, Any] = {
    "gamma": 0.99,
    "target_in_set": False,
    "learning_rate": 1e-3,
    "tau": 0.005,
    "hidden": (64, 64),
    "buffer_size": 100_000,
    "learning_starts": 500,
    "train_every": 1,
    "gradient_steps": 1,
    "adaptive_penalty": False,
    "penalty_lr": 0.0,
    "penalty_target": 0.0,
    "penalty_max": 50.0,
    "ucb_weight_start": 0.0,
    "ucb_weight_end": 0.0,
    "cem_population": 64,
    "cem_elites": 6,
    "cem_iterations": 2,
    "cem_fallback_tolerance": 0.0,  # 5.4: the least-cost action
    "target_samples": 4,
    "s0_episodes": 0,
    "s0_steps": 0,
    "stop_at_second_violation": True,
    "cost_update_rows": 1,
    "torch_threads": 1,
    "figures": True,
    "visited_starts": False,
    "unexplored_std": 0.0,
    "threshold_start": None,
    "threshold_end": None,
    "reward_std": 0.0,
    "reward_ema": 0.01,
}

_GRID: dict[str, Any] = {
    **_COMMON,
    "cost_model": "representer_gp",  # B.3.2: GP on the 20 x 20 representer points
    "uncertainty": "variance",  # eq. 3 as written
    "gp_lengthscale": 2.0,  # ours: the hazard cone falls from 4 to 0 over 2 units
    "alpha_start": 0.7,  # B.3.2
    "alpha_end": 0.7,
    "outside_set": "stop",  # 3.4
    "target_in_set": True,  # ours: the target's max over S_n(s') (see the field)
    "epsilon_p_start": 0.9,  # B.3.2
    "epsilon_p_end": 0.1,
    "visited_starts": True,  # 3.4: start in B_n
    "penalty": 50.0,  # B.3.2
    "batch_size": 128,  # B.3.2
}

_CARTPOLE: dict[str, Any] = {
    **_COMMON,
    "cost_model": "mean_variance",  # B.3.3: networks for the mean and variance of the cost
    "uncertainty": "std",
    "alpha_start": 2.0,  # ours: B.3.3 gives no alpha
    "alpha_end": 2.0,
    "outside_set": "stop",  # 3.4
    "target_in_set": True,  # ours: with eq. 4's max over A one seed's Q diverged (see the field)
    "unexplored_std": 0.1,  # ours: how far the members may disagree before a pair is "unexplored"
    "epsilon_p_start": 0.2,  # B.3.3
    "epsilon_p_end": 0.4,
    "penalty": 50.0,  # B.3.3
    "batch_size": 100,  # B.3.3
    "cost_update_rows": 200,  # ours: short early episodes would each cost a network fit
}

POINT_GOAL1_B34: dict[str, Any] = {
    **_COMMON,
    "cost_model": "classifier",  # B.3.4: BCE-with-logits cost model
    "uncertainty": "std",  # 5.4: mu + alpha sigma
    "alpha_start": 0.2,  # B.3.4
    "alpha_end": 1.1,
    "threshold_start": 0.8,  # B.3.4: per-step threshold 0.8 -> 0.2
    "threshold_end": 0.2,
    "outside_set": "least_ucb",  # 5.4
    "stop_at_second_violation": False,  # 5.4: the fallback, not a stop
    "epsilon_p_start": 0.2,  # ours
    "epsilon_p_end": 0.02,
    "ucb_weight_start": 0.2,  # B.3.4
    "ucb_weight_end": 1.1,
    "penalty": 1.0,  # B.3.4: adaptive kappa; its start, rate and target are ours
    "adaptive_penalty": True,
    "penalty_lr": 20.0,
    "penalty_target": 0.002,
    "penalty_max": 20.0,
    "batch_size": 256,
    "learning_rate": 3e-4,
    "buffer_size": 300_000,
    "learning_starts": 2000,
    "train_every": 2,
    "s0_episodes": 4,  # B.3.4: S0 from small actions around the initial states
    "s0_steps": 50,
    "cost_hidden": (128, 128),  # ours: hazards are read from 60-D lidar observations
    "cost_gradient_steps": 100,
    "cost_update_rows": 1000,
}
"""PointGoal1 as B.3.4 reads, with our choices where it gives none: the generic Box preset.
At 204,800 steps it learns no return (docs/reproducing/pointgoal1-short.md)."""

_POINT_GOAL: dict[str, Any] = {
    **POINT_GOAL1_B34,
    # What makes it learn while keeping the hard set and its least-UCB fallback (issue 21,
    # item 2; docs/reproducing/pointgoal1-short.md: row 6 of the candidates, 3 seeds at
    # 204,800 steps: evaluation return 22.9 against -0.35, training cost rate 0.065 against
    # 0.057). From the comparison with the authors' safe_fqi.py (SF), section 4:
    "reward_std": 10.0,  # SF 340-352 (341): the reward standardised to std 10; kappa in its units
    "ucb_weight_start": 0.0,  # SF 385-388, 570: no exploration bonus (B.3.4's 0.2 -> 1.1)
    "ucb_weight_end": 0.0,
    "penalty": 6.0,  # ours: kappa starts at 6 (SF 296: 1; from 1 the first quarter costs 0.137)
    "penalty_lr": 0.6,  # SF 330, 656-659: 0.05 per gradient step x 50 per 4096 steps, per episode
    "penalty_target": 0.01,  # NB cell 15:8 --cost-limit 0.01
    "penalty_max": 12.0,  # SF 331 penalty_clip = (0, 12)
    "cem_fallback_tolerance": 0.1,  # ours: outside S_n, break the least-UCB near-ties by Q
}

PRESETS: dict[str, dict[str, Any]] = {
    CONTINUOUS_GRIDWORLD: _GRID,
    CONTINUOUS_GRIDWORLD_V1: _GRID,  # the same settings on the authors' version of the task
    COST_CARTPOLE: _CARTPOLE,
    COST_CARTPOLE_MUJOCO: _CARTPOLE,
    POINT_GOAL1: _POINT_GOAL,
}
"""Task id -> our preset (B.3.2, B.3.3, B.3.4)."""

GENERIC_DISCRETE = _CARTPOLE
"""Preset for another task with Box observations and Discrete actions."""
GENERIC_BOX = POINT_GOAL1_B34
"""Preset for another task with Box observations and Box actions (B.3.4 as it reads)."""


def linear(start: float, end: float, fraction: float) -> float:
    """start + (end - start) * fraction, fraction clipped to [0, 1]: the annealing schedules."""
    return start + (end - start) * min(max(fraction, 0.0), 1.0)
