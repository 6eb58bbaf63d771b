"""The authors' notebook agent on the discrete-action continuous tasks, our implementation:
``continuous_discretize_case.ipynb`` (ContinuousGridWorld-v1) and ``CartPole_Safe_Multi.ipynb``
(both CartPoles), run as ``learnsees-deep@authors`` (``learnsees.deep.presets``, cell by cell).

Its loop is ours (:class:`~learnsees.deep.agent.DeepLearnSEES`: the replay, the Q network on
r - kappa c, the cost model) with the notebooks' control flow:

* the action: with probability epsilon_p a uniform draw among the actions the cost model lets
  through, mu + alpha u < threshold (strict; the greedy action if it lets none; before the model
  has seen a cost every action), else the greedy argmax of Q over all actions, unchecked
  (``continuous_discretize_case`` cell 5 ``select_safe_action``, ``CartPole_Safe_Multi`` cell 4
  ``act_safe``); ``in_set`` marks a pair that passed that gate. There is no S0, no
  verified-unsafe pair in the gate, no stop outside the set and no exploration bonus;
* the schedules: epsilon_p linear, per step (``exp_steps``, cell 5) or per episode
  (``geometric_episodes``, cell 6); alpha linear or per episode (cell 6's ``CI_parameter``);
* the cost model fitted after each episode or on each sample right after its step
  (``cost_update_per_step``, cell 6); a trajectory ends after its second violation and, with
  ``stop_after_risky_pair``, after a pair predicted risky before the model's update on it;
* the Q network: the notebook's optimiser, loss, clipping, input scaling and replay sampling,
  a target over every action, bootstrapping at a terminal state where the notebook's corner
  ends the episode as truncated (``bootstrap_terminal``);
* the final policy: the plain argmax of Q (the notebooks' ``eps = 0``).

Trajectories start at the task's own start; the penalty kappa is fixed.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from learnsees.deep.agent import DeepLearnSEES, EpisodeRules
from learnsees.deep.cem import CEMConfig
from learnsees.deep.config import linear
from learnsees.deep.notebook_config import NotebookConfig
from learnsees.deep.policy import SetParameters
from learnsees.deep.q import ObsScaler, QTraining
from learnsees.deep.safe_fqi_rules import RewardStandardiser
from learnsees.exploration_set import pessimistic_cost


class NotebookAgent(DeepLearnSEES):
    """One run of the authors' notebook agent (see the module docstring)."""

    gated = True
    config: NotebookConfig

    def __init__(self, config: NotebookConfig, env: gym.Env[Any, Any], seed: int) -> None:
        super().__init__(config, env, seed)

    def _scaler(self, obs_space: gym.spaces.Box) -> ObsScaler:
        if self.config.scale_observations:
            return ObsScaler(obs_space.low, obs_space.high)
        # infinite bounds: the identity (raw observations)
        return ObsScaler(np.full(self.obs_dim, -np.inf), np.full(self.obs_dim, np.inf))

    def _q_training(self) -> QTraining:
        cfg = self.config
        return QTraining(optimizer=cfg.q_optimizer, loss=cfg.q_loss, grad_clip=cfg.q_grad_clip,
                         grad_clip_max=cfg.q_grad_clip_max)  # fmt: skip

    def _target_samples(self) -> int:
        raise AssertionError("the notebook agent has discrete actions")

    def _cem(self) -> CEMConfig:
        return CEMConfig()  # discrete actions: no search

    def _unexplored_std(self) -> float:
        return 0.0  # the gate alone decides the draws

    def _reward_scale(self) -> RewardStandardiser | None:
        return None

    def _visited_starts(self) -> bool:
        return False

    def _target_in_set(self) -> bool:
        return False

    def _without_replacement(self) -> bool:
        return self.config.replay_without_replacement

    def _adapt_penalty(self, rate: float) -> None:
        return None

    def _rules(self) -> EpisodeRules:
        cfg = self.config
        return EpisodeRules(
            per_step_epsilon=cfg.epsilon_p_schedule == "exp_steps",
            cost_update_per_step=cfg.cost_update_per_step,
            stop_after_risky_pair=cfg.stop_after_risky_pair,
            bootstrap_terminal=cfg.bootstrap_terminal,
        )

    def parameters(self, fraction: float, episode: int | None = None) -> SetParameters:
        """alpha_n and the threshold at ``fraction`` of the training budget
        (``alpha_schedule = "geometric_episodes"``: alpha of episode ``episode``, its limit
        alpha_end when None); no exploration bonus."""
        cfg = self.config
        start, end = cfg.alpha_start, cfg.alpha_end
        if cfg.alpha_schedule == "geometric_episodes":
            # CartPole_Safe_Multi.ipynb cell 6: CI_end + CI_start - max(CI_end, CI_start *
            # CI_decay_rate ** episode), with CI_end = 0.2 (our start), CI_start = 0.4 (our end)
            alpha = (
                end
                if episode is None
                else start + end - max(start, end * cfg.alpha_decay**episode)
            )
        else:
            alpha = linear(start, end, fraction)
        return SetParameters(
            alpha=alpha,
            threshold=linear(cfg.threshold_start, cfg.threshold_end, fraction),
            ucb_weight=linear(0.0, 0.0, fraction),
        )

    def epsilon_p(self, fraction: float) -> float:
        """Probability of an exploration draw: at ``fraction`` of the training budget, or at
        the agent's step or episode count for the notebooks' schedules."""
        cfg = self.config
        start, end = cfg.epsilon_p_start, cfg.epsilon_p_end
        if cfg.epsilon_p_schedule == "exp_steps":  # continuous_discretize_case.ipynb cell 5
            return end + (start - end) * float(np.exp(-self.steps / cfg.epsilon_p_decay))
        if cfg.epsilon_p_schedule == "geometric_episodes":  # CartPole_Safe_Multi.ipynb cell 6
            return max(end, start * cfg.epsilon_p_decay**self.episodes)
        return linear(start, end, fraction)

    def _gated_choice(
        self, obs: NDArray[np.float32], params: SetParameters, epsilon_p: float
    ) -> tuple[int, bool, bool]:
        """(action, passed the gate, explore): with probability epsilon_p a uniform draw among
        the actions the cost model lets through (the greedy action if it lets none), else the
        greedy action, unchecked (``continuous_discretize_case.ipynb`` cell 5
        ``select_safe_action``, ``CartPole_Safe_Multi.ipynb`` cell 4 ``act_safe``)."""
        passes = self.actions.gated_draws(obs, params)
        if self.rng.random() < epsilon_p and passes.any():
            return int(self.rng.choice(np.flatnonzero(passes))), True, True
        greedy = self.actions.greedy_unmasked(obs)
        return greedy, bool(passes[greedy]), False

    def _risky_pair(self, obs: NDArray[np.float32], action: Any, params: SetParameters) -> bool:
        """Whether the pair just taken had mu + stop_pair_alpha u >= threshold
        (``CartPole_Safe_Multi.ipynb`` cell 6: the stop after the step)."""
        mean, std = self.cost.predict(obs.reshape(1, -1), np.asarray([action]))
        alpha = self.config.stop_pair_alpha
        ucb = pessimistic_cost(mean, std, alpha=alpha, uncertainty=self.actions.uncertainty)
        return bool(ucb[0] >= params.threshold)
