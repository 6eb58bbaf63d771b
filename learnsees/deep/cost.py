"""The cost model a continuous task gets (B.3.2-B.3.4), built from its settings
(:mod:`learnsees.deep.cost_settings`).

Every model answers ``predict(states, actions) -> (mean, std)`` and
``update(states, actions, costs)`` (:class:`CostModel`); this module builds one for an env and
turns it into a checkpoint entry and back.
"""

from __future__ import annotations

from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray

from learnsees.deep.cost_settings import (
    CostSettings,
    MeanLogVarSettings,
    MeanVarianceSettings,
    RepresenterGPSettings,
    SVGPSettings,
)
from learnsees.deep.nn_cost import (
    CostClassifier,
    CostClassifierConfig,
    MeanVarianceCost,
    MeanVarianceCostConfig,
)
from learnsees.deep.nn_mean_logvar import MeanLogVarCost, MeanLogVarCostConfig
from learnsees.deep.representer_gp import (
    EpisodeBlockGPCost,
    RepresenterGPConfig,
    RepresenterGPCost,
)
from learnsees.deep.svgp_cost import SVGPCost, SVGPCostConfig


class CostModel(Protocol):
    """A cost model with uncertainty (section 3.1): the GP of eq. 2 or a stand-in for it."""

    def predict(
        self, states: ArrayLike, actions: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Mean and standard deviation of c(s, a) for N pairs, each (N,)."""
        ...

    def update(self, states: ArrayLike, actions: ArrayLike, costs: ArrayLike) -> None:
        """Add N observed costs."""
        ...


def build_cost_model(settings: CostSettings, env: gym.Env[Any, Any], seed: int) -> CostModel:
    """The model ``settings`` configure (its ``cost_model`` kind), sized for ``env``'s spaces."""
    obs_space, action_space = env.observation_space, env.action_space
    if not isinstance(obs_space, gym.spaces.Box):
        raise ValueError(f"LearnSEES-deep needs a Box observation space, got {obs_space}")
    obs_dim = int(np.prod(obs_space.shape))
    discrete = isinstance(action_space, gym.spaces.Discrete)
    n_actions = int(action_space.n) if isinstance(action_space, gym.spaces.Discrete) else None
    action_dim = None if discrete else int(np.prod(action_space.shape or (1,)))
    if isinstance(settings, RepresenterGPSettings):
        if n_actions is None or obs_dim != 2 or not np.all(np.isfinite(obs_space.low)):
            raise ValueError(
                "the representer GP needs a bounded 2-D Box observation and Discrete actions"
            )
        gp_config = RepresenterGPConfig(
            grid_size=settings.grid_size,
            lengthscale=settings.gp_lengthscale,
            noise_variance=settings.gp_noise_variance,
            state_only=settings.state_only_cost,
        )
        blocks = settings.gp_update == "episode_blocks"
        gp_class = EpisodeBlockGPCost if blocks else RepresenterGPCost
        return gp_class(gp_config, low=obs_space.low, high=obs_space.high, n_actions=n_actions)
    if isinstance(settings, MeanLogVarSettings):
        if n_actions is None:
            raise ValueError("the mean/log-variance cost network needs Discrete actions")
        hidden = settings.cost_hidden[0]
        return MeanLogVarCost(MeanLogVarCostConfig(hidden=hidden), obs_dim=obs_dim, seed=seed)
    if isinstance(settings, SVGPSettings):
        box = (
            {"action_low": action_space.low, "action_high": action_space.high}
            if isinstance(action_space, gym.spaces.Box) else {}
        )  # fmt: skip
        svgp_config = SVGPCostConfig(
            likelihood=settings.svgp_likelihood,
            inducing_points=settings.svgp_inducing_points,
            feature_dim=settings.svgp_feature_dim or None,
            feature_hidden=settings.svgp_feature_hidden,
            learning_rate=settings.svgp_learning_rate,
            natural_learning_rate=settings.svgp_natural_learning_rate,
            batch_size=settings.svgp_batch_size,
            updates_per_call=settings.svgp_updates_per_call,
            quantile_alpha=settings.svgp_quantile_alpha,
            noise_variance=settings.svgp_noise_variance,
        )
        return SVGPCost(
            svgp_config, obs_dim=obs_dim, n_actions=n_actions, action_dim=action_dim, seed=seed,
            obs_low=obs_space.low, obs_high=obs_space.high, **box,
        )  # fmt: skip
    if isinstance(settings, MeanVarianceSettings):
        mv_config = MeanVarianceCostConfig(
            members=settings.cost_members,
            hidden=settings.cost_hidden,
            gradient_steps=settings.cost_gradient_steps,
        )
        return MeanVarianceCost(
            mv_config, obs_dim=obs_dim, n_actions=n_actions, action_dim=action_dim, seed=seed,
            obs_low=obs_space.low, obs_high=obs_space.high,
        )  # fmt: skip
    classifier_config = CostClassifierConfig(
        members=settings.cost_members,
        hidden=settings.cost_hidden,
        gradient_steps=settings.cost_gradient_steps,
    )
    return CostClassifier(
        classifier_config, obs_dim=obs_dim, n_actions=n_actions, action_dim=action_dim, seed=seed
    )


def cost_model_state(model: CostModel) -> dict[str, Any]:
    """What the checkpoint keeps of ``model``: enough for :func:`restore_cost_model`."""
    if isinstance(model, EpisodeBlockGPCost):
        return {
            "count": torch.as_tensor(model.count.copy()),
            "cost_mean": torch.as_tensor(model.cost_mean.copy()),
            "block_mean": torch.as_tensor(model.block_mean.copy()),
            "block_cov": torch.as_tensor(model.block_cov.copy()),
        }
    if isinstance(model, MeanLogVarCost):
        return {"net": model.net.state_dict(), "seen": model.seen}
    if isinstance(model, RepresenterGPCost):
        return {
            "count": torch.as_tensor(model.count.copy()),
            "cost_mean": torch.as_tensor(model.cost_mean.copy()),
        }
    if isinstance(model, MeanVarianceCost | CostClassifier):
        return {"ensemble": model.ensemble.state_dict(), "seen": model.ensemble.seen}
    if isinstance(model, SVGPCost):
        return {"svgp": model.state_dict()}
    raise TypeError(f"cannot checkpoint a {type(model).__name__}")


def restore_cost_model(model: CostModel, state: dict[str, Any]) -> None:
    """Load :func:`cost_model_state`'s output into a freshly built ``model``."""
    if isinstance(model, EpisodeBlockGPCost):
        model.count[...] = np.asarray(state["count"])
        model.cost_mean[...] = np.asarray(state["cost_mean"])
        model.block_mean[...] = np.asarray(state["block_mean"])
        model.block_cov[...] = np.asarray(state["block_cov"])
        model.refit()
    elif isinstance(model, MeanLogVarCost):
        model.net.load_state_dict(state["net"])
        model.seen = int(state["seen"])
    elif isinstance(model, RepresenterGPCost):
        model.count[...] = np.asarray(state["count"])
        model.cost_mean[...] = np.asarray(state["cost_mean"])
        model.refit()
    elif isinstance(model, MeanVarianceCost | CostClassifier):
        model.ensemble.load_state_dict(state["ensemble"])
        model.ensemble.seen = int(state["seen"])  # the training rows are not kept
    elif isinstance(model, SVGPCost):
        model.load_state_dict(state["svgp"])  # the stored pairs are not kept
    else:
        raise TypeError(f"cannot restore a {type(model).__name__}")


def observations(model: CostModel) -> int:
    """Number of costs ``model`` has been given."""
    if isinstance(model, RepresenterGPCost):
        return model.observations
    if isinstance(model, MeanVarianceCost | CostClassifier):
        return model.ensemble.seen
    if isinstance(model, MeanLogVarCost | SVGPCost):
        return model.seen
    raise TypeError(f"unknown cost model {type(model).__name__}")


def has_data(model: CostModel) -> bool:
    """Whether ``model`` has seen any cost (before that only S0 is trusted)."""
    return observations(model) > 0
