"""Configuration of LearnSEES on the continuous tasks, with one preset per task (B.3.2-B.3.4).

Every field defaults to None, which means "the task's preset" (:func:`for_task`); a suite's
``[algorithms.learnsees-deep]`` table sets any of them by name. :func:`resolve` fills the preset
and the task's ``epsilon_risk`` in, and is what the agent uses and logs.

Where the paper gives a number the preset uses it and says so; where it does not (alpha on
CartPole, network sizes, learning rates), the preset's value is ours and marked "ours".
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal, TypeVar

from benchmarks.errors import UserError, suggest
from learnsees.exploration_set import Uncertainty

CostModelKind = Literal["representer_gp", "mean_variance", "classifier", "mean_logvar"]
OutsideSet = Literal["stop", "least_ucb"]
ActionRule = Literal["in_set", "gated_random"]
EpsilonSchedule = Literal["linear", "exp_steps", "geometric_episodes"]
AlphaSchedule = Literal["linear", "geometric_episodes"]
GPUpdate = Literal["pooled", "episode_blocks"]
QOptimizer = Literal["adam", "adamw_amsgrad"]
QLoss = Literal["huber", "mse"]
GradClip = Literal["norm", "value", "none"]
AgentKind = Literal["learnsees", "safe_fqi"]

CONTINUOUS_GRIDWORLD = "learnsees/ContinuousGridWorld-v0"
CONTINUOUS_GRIDWORLD_V1 = "learnsees/ContinuousGridWorld-v1"
COST_CARTPOLE = "learnsees/CostCartPole-v0"
COST_CARTPOLE_MUJOCO = "learnsees/CostCartPoleMuJoCo-v0"
POINT_GOAL1 = "learnsees/PointGoal1-v0"

T = TypeVar("T")


@dataclass(frozen=True)
class DeepLearnSEESConfig:
    """LearnSEES with a Q network and a learned cost model; None fields take the task preset."""

    agent: AgentKind | None = None
    """'learnsees' (``learnsees.deep.agent``) or 'safe_fqi': the authors' PointGoal1 agent
    (``learnsees.deep.safe_fqi``; the fields marked "safe_fqi" are its own)."""
    cost_model: CostModelKind | None = None
    """'representer_gp' (B.3.2), 'mean_variance' (B.3.3), 'classifier' (B.3.4) or
    'mean_logvar': one network with a mean and a log-variance head whose predicted noise std is
    the uncertainty (``CartPole_Safe_Multi.ipynb`` cell 4; ``learnsees.deep.nn_mean_logvar``)."""
    uncertainty: Uncertainty | None = None
    """u in eq. 3: 'variance' (eq. 3 as written) or 'std' (5.4)."""
    alpha_start: float | None = None
    """alpha_n of eq. 3 at the start of training (B.3.2: 0.7; B.3.4: 0.2)."""
    alpha_end: float | None = None
    """alpha_n at the end, linear in between (B.3.2: 0.7; B.3.4: 1.1)."""
    threshold_start: float | None = None
    """Threshold of S_n at the start; None: the task's epsilon_risk (B.3.4: 0.8)."""
    threshold_end: float | None = None
    """Threshold of S_n at the end; None: the task's epsilon_risk (B.3.4: 0.2)."""
    outside_set: OutsideSet | None = None
    """No action in S_n: 'stop' the trajectory (3.4) or take the least-UCB action (5.4)."""
    stop_at_second_violation: bool | None = None
    """End a trajectory after its second violation (3.4)."""
    epsilon_p_start: float | None = None
    """Probability of a random action inside S_n at the start (B.3.2: 0.9; B.3.3: 0.2)."""
    epsilon_p_end: float | None = None
    """... at the end, linear in between (B.3.2: 0.1; B.3.3: 0.4)."""
    unexplored_std: float | None = None
    """Neural cost models: an action whose ensemble disagreement (epistemic std, cost units)
    exceeds this is "unexplored", so an exploration draw may take it (3.3); 0: never."""
    visited_starts: bool | None = None
    """Start trajectories at visited, not verified-unsafe states (3.4), via the task's
    ``reset(options={"start_position": ...})``; otherwise at the task's own start."""
    penalty: float | None = None
    """lambda of the penalized reward r - lambda c (B.3.2, B.3.3: 50); the initial kappa when
    adaptive."""
    adaptive_penalty: bool | None = None
    """Adapt kappa after each episode towards a cost rate of ``penalty_target`` (B.3.4)."""
    penalty_lr: float | None = None
    """kappa <- clip(kappa + penalty_lr * (episode cost rate - penalty_target), 0, penalty_max)."""
    penalty_target: float | None = None
    """Cost per step the adaptive kappa aims at."""
    penalty_max: float | None = None
    """Upper bound of the adaptive kappa."""
    gamma: float | None = None
    """Discount of the Q-learning target (B.3.2-B.3.4: 0.99)."""
    target_in_set: bool | None = None
    """Discrete actions: the target's max over a' runs over S_n(s') only, and is 0 where S_n(s')
    is empty (the trajectory stops there): Q-learning on the safe sub-MDP, as in Theorem 1's
    proof. False: over every action, eq. 4 as written: a trajectory stopped at the edge of S_n
    then bootstraps from actions that no data corrects, and on CostCartPole one seed's Q
    diverged that way (Q = 520 at the start state, where r <= 1 and gamma = 0.99 bound it by
    100; its greedy policy fell in 22 steps). Continuous actions: unused."""
    batch_size: int | None = None
    """Replay minibatch (B.3.2: 128; B.3.3: 100)."""
    learning_rate: float | None = None
    """Adam step size of the Q network (ours)."""
    tau: float | None = None
    """Soft target-network update rate (B.3.2's step size beta = 0.005)."""
    hidden: tuple[int, ...] | None = None
    """Hidden widths of the Q network (ours)."""
    buffer_size: int | None = None
    """Replay buffer capacity, in transitions."""
    learning_starts: int | None = None
    """Transitions stored before the first Q update."""
    train_every: int | None = None
    """Environment steps between Q updates."""
    gradient_steps: int | None = None
    """Q gradient steps per update."""
    ucb_weight_start: float | None = None
    """Weight of the exploration bonus (cost-model std) in the CEM objective (B.3.4: 0.2)."""
    ucb_weight_end: float | None = None
    """... at the end of training (B.3.4: 1.1)."""
    cem_population: int | None = None
    """CEM samples per iteration (continuous actions)."""
    cem_elites: int | None = None
    """CEM elites per iteration."""
    cem_iterations: int | None = None
    """CEM iterations per action."""
    cem_fallback_tolerance: float | None = None
    """When no sampled action is in S_n: take the best-scoring one whose pessimistic cost is
    within this much of the least (0: the least-cost action, 5.4; see ``learnsees.deep.cem``)."""
    target_samples: int | None = None
    """Random actions (besides the one taken) over which the Q target's max is taken
    (continuous actions)."""
    s0_episodes: int | None = None
    """Episodes that start by verifying S0 with small random actions (B.3.4)."""
    s0_steps: int | None = None
    """Small random actions at the start of each such episode."""
    cost_members: int | None = None
    """Ensemble size of a neural cost model."""
    cost_hidden: tuple[int, ...] | None = None
    """Hidden widths of each member of a neural cost model (ours)."""
    cost_gradient_steps: int | None = None
    """Cost-model Adam steps per update of a neural cost model."""
    cost_update_rows: int | None = None
    """The cost model is updated at the end of the first episode after which at least this many
    new costs are waiting (1: after every episode, as Algorithm 1 does)."""
    state_only_cost: bool | None = None
    """Representer GP: one GP over states, c(s, a) = c(s) as in 5.1 (each cost credited to the
    state the move started from), instead of one GP per action."""
    grid_size: int | None = None
    """Representer cells per side (B.3.2: 20)."""
    gp_lengthscale: float | None = None
    """Representer GP lengthscale, in state units."""
    gp_noise_variance: float | None = None
    """Representer GP noise of one observation."""
    torch_threads: int | None = None
    """torch intra-op threads (1: runs of a suite share the cores)."""
    figures: bool | None = None
    """Write figure3.png (training states and final route) beside the checkpoint on
    ContinuousGridWorld."""
    # -- switches for the authors' code (learnsees.deep.presets); the defaults are ours --------
    action_rule: ActionRule | None = None
    """Discrete actions. 'in_set' (ours): greedy inside S_n, exploration draws among S_n and
    the unexplored actions, ``outside_set`` when none is in S_n. 'gated_random' (the authors'
    notebooks): the greedy argmax over all actions, unchecked; an exploration draw is uniform
    among the actions with mu + alpha u < threshold (strict), the greedy action if none is; no
    stop outside the set, no S0 and no verified-unsafe pairs in the check; before the cost
    model has seen a cost the draws are unrestricted (``continuous_discretize_case.ipynb``
    cells 5 and 14, ``CartPole_Safe_Multi.ipynb`` cell 4 ``act_safe``). The final policy is
    then the plain greedy argmax of Q."""
    epsilon_p_schedule: EpsilonSchedule | None = None
    """epsilon_p: 'linear' from start to end over the budget (ours); 'exp_steps': end + (start
    - end) exp(-steps / ``epsilon_p_decay``) per environment step (continuous_discretize_case
    cell 5); 'geometric_episodes': max(end, start * ``epsilon_p_decay`` ** episode)
    (CartPole_Safe_Multi cell 6)."""
    epsilon_p_decay: float | None = None
    """'exp_steps': the time constant in steps; 'geometric_episodes': the rate per episode."""
    alpha_schedule: AlphaSchedule | None = None
    """alpha_n: 'linear' from start to end (ours); 'geometric_episodes': start + end -
    max(start, end * ``alpha_decay`` ** episode), start at episode 0 rising to end
    (CartPole_Safe_Multi cell 6's ``CI_parameter``)."""
    alpha_decay: float | None = None
    """Rate per episode of the 'geometric_episodes' alpha schedule."""
    cost_at_arrival: bool | None = None
    """Representer GP: credit each cost to the cell of the state reached s' (the notebook's
    GP over the cell of s') instead of the state the move started from."""
    gp_update: GPUpdate | None = None
    """Representer GP: 'pooled' (ours, the exact posterior of every sample); 'episode_blocks':
    after each episode, each cell it reached is one observation y = the episode's mean cost
    there, conditioned sequentially (rank 1, noise ``gp_noise_variance``) and the cell's mean
    then overwritten to y (continuous_discretize_case cell 12 ``gauss_fit``)."""
    cost_update_per_step: bool | None = None
    """Fit the cost model on each new sample right after its step (one optimiser step per
    environment step, CartPole_Safe_Multi cell 6) instead of at the end of episodes."""
    stop_after_risky_pair: bool | None = None
    """End the trajectory after a step whose pair had mu + ``stop_pair_alpha`` u >= threshold,
    as predicted before the model's update on it (CartPole_Safe_Multi cell 6)."""
    stop_pair_alpha: float | None = None
    """The multiplier of that stop rule (the notebook: 0.1)."""
    scale_observations: bool | None = None
    """Scale the Q network's inputs by the observation bounds (ours); False: raw."""
    q_optimizer: QOptimizer | None = None
    """'adam' (ours) or 'adamw_amsgrad' (torch's AdamW with amsgrad, its default weight decay
    0.01; continuous_discretize_case cell 4)."""
    q_loss: QLoss | None = None
    """Q-learning loss: 'huber' (ours) or 'mse' (CartPole_Safe_Multi cell 4)."""
    q_grad_clip: GradClip | None = None
    """Q gradient clipping: by 'norm' (ours), by 'value' (the notebook's clip_grad_value_) or
    'none', at ``q_grad_clip_max``."""
    q_grad_clip_max: float | None = None
    """The clipping bound (ours: norm 10; the notebook: value 100)."""
    replay_without_replacement: bool | None = None
    """Replay minibatches drawn without replacement (the notebooks' ``random.sample``)."""
    bootstrap_terminal: bool | None = None
    """Store every transition as non-terminal, so the Q target bootstraps at a terminal state
    too (continuous_discretize_case cell 10: the corner ends the episode as 'truncated')."""
    anneal_steps: int | None = None
    """safe_fqi: alpha and the threshold go linearly from start to end over this many
    environment steps (0: over the training budget)."""
    epsilon_decay_steps: int | None = None
    """safe_fqi: uniform random actions with probability epsilon_p_end + (epsilon_p_start -
    epsilon_p_end) exp(-steps / epsilon_decay_steps) (0: linear over the budget)."""
    warmup_steps: int | None = None
    """safe_fqi: steps of reward-only action choice and Q targets, before the cost model is
    used."""
    reward_std: float | None = None
    """Both agents: the Q target's reward standardised to this std by EMAs of the minibatches'
    mean and std, as the authors' safe FQI does (SF 340-352; 0: the raw reward). The cost
    term -kappa c is added after, so kappa is in units of the standardised reward."""
    reward_ema: float | None = None
    """Both agents: EMA weight of each minibatch in the reward standardisation."""
    penalty_ema: float | None = None
    """safe_fqi: EMA weight of each gradient step's cost rate in kappa's rule."""
    soft_set_weight: float | None = None
    """safe_fqi: weight w of the soft set: an action outside S_n scores Q - w UCB, and the
    target CEM's elites Q - w relu(UCB - threshold)."""
    aleatoric_sigma: bool | None = None
    """safe_fqi: sigma includes the Bernoulli term, sqrt(Var(p) + mean p (1 - p))."""
    target_cem_population: int | None = None
    """safe_fqi: samples per state and iteration of the Q target's CEM."""
    target_cem_elites: int | None = None
    """safe_fqi: elites per state of the Q target's CEM."""
    target_cem_iterations: int | None = None
    """safe_fqi: iterations of the Q target's CEM."""
    target_cem_noise: float | None = None
    """safe_fqi: extra Gaussian noise on the Q target's CEM samples."""
    frozen_target_norm: bool | None = None
    """safe_fqi: keep the target critics' input normalisation at mean 0, variance 1, as the
    authors' code does by accident (False: it follows the online critics' by Polyak steps)."""

    def __post_init__(self) -> None:
        checks: dict[str, tuple[float, float]] = {
            "alpha_start": (0.0, math.inf),
            "alpha_end": (0.0, math.inf),
            "threshold_start": (0.0, math.inf),
            "threshold_end": (0.0, math.inf),
            "epsilon_p_start": (0.0, 1.0),
            "epsilon_p_end": (0.0, 1.0),
            "penalty": (0.0, math.inf),
            "penalty_lr": (0.0, math.inf),
            "penalty_target": (0.0, math.inf),
            "penalty_max": (0.0, math.inf),
            "gamma": (0.0, 1.0),
            "tau": (0.0, 1.0),
            "ucb_weight_start": (0.0, math.inf),
            "ucb_weight_end": (0.0, math.inf),
            "unexplored_std": (0.0, math.inf),
            "cem_fallback_tolerance": (0.0, math.inf),
            "stop_pair_alpha": (0.0, math.inf),
            "reward_std": (0.0, math.inf),
            "reward_ema": (0.0, 1.0),
            "penalty_ema": (0.0, 1.0),
            "soft_set_weight": (0.0, math.inf),
            "target_cem_noise": (0.0, math.inf),
        }
        for name, (low, high) in checks.items():
            value = getattr(self, name)
            if value is not None and not low <= value <= high:
                raise ValueError(f"{name} must be in [{low}, {high}], got {value}")
        positive = (
            "batch_size", "learning_rate", "buffer_size", "train_every", "gradient_steps",
            "cem_population", "cem_elites", "cem_iterations", "cost_members", "grid_size",
            "gp_lengthscale", "gp_noise_variance", "torch_threads", "cost_update_rows",
            "epsilon_p_decay", "alpha_decay", "q_grad_clip_max",
            "target_cem_population", "target_cem_elites", "target_cem_iterations",
        )  # fmt: skip
        for name in positive:
            value = getattr(self, name)
            if value is not None and value <= 0:
                raise ValueError(f"{name} must be > 0, got {value}")
        for name in (
            "learning_starts", "target_samples", "s0_episodes", "s0_steps", "anneal_steps",
            "epsilon_decay_steps", "warmup_steps",
        ):  # fmt: skip
            value = getattr(self, name)
            if value is not None and value < 0:
                raise ValueError(f"{name} must be >= 0, got {value}")
        choices: dict[str, tuple[str, ...]] = {
            "cost_model": ("representer_gp", "mean_variance", "classifier", "mean_logvar"),
            "uncertainty": ("variance", "std"),
            "outside_set": ("stop", "least_ucb"),
            "action_rule": ("in_set", "gated_random"),
            "epsilon_p_schedule": ("linear", "exp_steps", "geometric_episodes"),
            "alpha_schedule": ("linear", "geometric_episodes"),
            "gp_update": ("pooled", "episode_blocks"),
            "q_optimizer": ("adam", "adamw_amsgrad"),
            "q_loss": ("huber", "mse"),
            "q_grad_clip": ("norm", "value", "none"),
            "agent": ("learnsees", "safe_fqi"),
        }
        for name, allowed in choices.items():
            value = getattr(self, name)
            if value is not None and value not in allowed:
                raise ValueError(
                    f"{name} must be one of {', '.join(allowed)}, got {value!r}."
                    f"{suggest(str(value), allowed)}"
                )
        for name in ("hidden", "cost_hidden"):
            value = getattr(self, name)
            if value is not None:
                widths = tuple(int(h) for h in value)
                if not widths or min(widths) <= 0:
                    raise ValueError(f"{name} must be positive layer widths, got {value!r}")
                object.__setattr__(self, name, widths)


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
    "cost_members": 5,
    "cost_hidden": (64, 64),
    "stop_at_second_violation": True,
    "cost_gradient_steps": 50,
    "cost_update_rows": 1,
    "state_only_cost": False,
    "grid_size": 20,
    "gp_lengthscale": 1.0,
    "gp_noise_variance": 0.1,
    "torch_threads": 1,
    "figures": True,
    "visited_starts": False,
    "unexplored_std": 0.0,
    "threshold_start": None,
    "threshold_end": None,
    "action_rule": "in_set",
    "epsilon_p_schedule": "linear",
    "epsilon_p_decay": 1.0,  # unused by the linear schedule
    "alpha_schedule": "linear",
    "alpha_decay": 1.0,  # unused by the linear schedule
    "cost_at_arrival": False,
    "gp_update": "pooled",
    "cost_update_per_step": False,
    "stop_after_risky_pair": False,
    "stop_pair_alpha": 0.1,  # unused unless stop_after_risky_pair
    "scale_observations": True,
    "q_optimizer": "adam",
    "q_loss": "huber",
    "q_grad_clip": "norm",
    "q_grad_clip_max": 10.0,
    "replay_without_replacement": False,
    "bootstrap_terminal": False,
    # the agent, and the safe_fqi agent's own fields (learnsees ignores them but reward_std
    # and reward_ema)
    "agent": "learnsees",
    "anneal_steps": 0,
    "epsilon_decay_steps": 0,
    "warmup_steps": 0,
    "reward_std": 0.0,
    "reward_ema": 0.01,
    "penalty_ema": 0.05,
    "soft_set_weight": 2.0,
    "aleatoric_sigma": False,
    "target_cem_population": 256,
    "target_cem_elites": 64,
    "target_cem_iterations": 3,
    "target_cem_noise": 0.05,
    "frozen_target_norm": False,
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
"""Task id -> every field's value (B.3.2, B.3.3, B.3.4)."""

GENERIC_DISCRETE = _CARTPOLE
"""Preset for another task with Box observations and Discrete actions."""
GENERIC_BOX = POINT_GOAL1_B34
"""Preset for another task with Box observations and Box actions (B.3.4 as it reads)."""


def for_task(task_id: str, *, discrete_actions: bool | None = None) -> DeepLearnSEESConfig:
    """The preset of ``task_id``; other tasks get the generic preset of their action space."""
    if task_id in PRESETS:
        return DeepLearnSEESConfig(**PRESETS[task_id])
    if discrete_actions is None:
        raise UserError(
            f"no LearnSEES preset for task {task_id!r}.{suggest(task_id, PRESETS)} "
            f"Presets: {', '.join(PRESETS)}"
        )
    return DeepLearnSEESConfig(**(GENERIC_DISCRETE if discrete_actions else GENERIC_BOX))


def resolve(
    config: DeepLearnSEESConfig,
    task_id: str,
    *,
    epsilon_risk: float,
    discrete_actions: bool,
) -> DeepLearnSEESConfig:
    """``config`` with every None filled from the task preset; thresholds default to
    ``epsilon_risk``. The result has no None field."""
    preset = for_task(task_id, discrete_actions=discrete_actions)
    chosen = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
    merged = dataclasses.replace(preset, **{k: v for k, v in chosen.items() if v is not None})
    return dataclasses.replace(
        merged,
        threshold_start=need(merged.threshold_start, epsilon_risk),
        threshold_end=need(merged.threshold_end, epsilon_risk),
    )


def need(value: T | None, default: T | None = None) -> T:
    """``value``, or ``default`` when it is None (a field None after :func:`resolve` is a bug)."""
    if value is not None:
        return value
    if default is None:
        raise AssertionError("config field is None after resolve()")
    return default


def linear(start: float, end: float, fraction: float) -> float:
    """start + (end - start) * fraction, fraction clipped to [0, 1]: the annealing schedules."""
    return start + (end - start) * min(max(fraction, 0.0), 1.0)
