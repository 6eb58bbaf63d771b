"""Neural cost models with epistemic uncertainty (sections 3.1 and 5.4, B.3.3, B.3.4).

Both replace the GP of eq. 2 where the state is continuous and high-dimensional; both answer
``predict(states, actions) -> (mean, std)`` and ``update(states, actions, costs)`` like the
representer GP, so the exploration set of eq. 3 is built the same way from any of them.

* :class:`MeanVarianceCost` (CartPole, B.3.3): each ensemble member has a mean head and a
  variance head trained with the Gaussian negative log-likelihood; the prediction's mean is
  avg mu_k, its std the members' disagreement std_k mu_k (the epistemic part, 3.1), or with
  ``epistemic_only = False`` the mixture's std, sqrt(avg (sigma_k^2 + mu_k^2) - mean^2),
  which adds the cost's predicted noise.
* :class:`CostClassifier` (PointGoal1, B.3.4): the cost is 0 or 1, so each member outputs one
  logit trained with ``BCEWithLogitsLoss``; mean = avg sigmoid(logit_k) is the probability of a
  cost and std = the members' standard deviation of that probability is the epistemic spread.

The input is the state concatenated with the action: one-hot for a discrete action space
(``n_actions``), the raw vector for a continuous one (``action_dim``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar, Generic, TypeVar

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from torch.nn import functional

from learnsees.deep.nn_ensemble import EnsembleRegressor, bounds_scaling


@dataclass(frozen=True)
class MeanVarianceCostConfig:
    """Ensemble of mean/variance networks for a real-valued cost (B.3.3)."""

    members: int = 5
    """Ensemble size; their disagreement is the epistemic part of the variance."""
    hidden: tuple[int, ...] = (64, 64)
    """Hidden layer widths of each member."""
    learning_rate: float = 1e-3
    """Adam step size."""
    batch_size: int = 128
    """Minibatch rows per member and step."""
    gradient_steps: int = 50
    """Adam steps per ``update`` call."""
    capacity: int = 200_000
    """Most recent cost observations kept for training."""
    min_std: float = 1e-3
    """Floor on each member's predicted noise standard deviation (cost units)."""
    standardize: bool = False
    """Scale inputs by the stored data's mean and std; otherwise by the observation bounds
    given to the model (finite ones to [-1, 1], infinite ones unscaled)."""
    epistemic_only: bool = True
    """``predict``'s std is the members' disagreement alone (3.1: an epistemic uncertainty);
    False: the mixture's std, which adds the predicted noise variance."""


@dataclass(frozen=True)
class CostClassifierConfig:
    """Ensemble of cost classifiers for a cost in {0, 1} (B.3.4)."""

    members: int = 5
    """Ensemble size; the spread of their probabilities is the epistemic uncertainty."""
    hidden: tuple[int, ...] = (128, 128)
    """Hidden layer widths of each member."""
    learning_rate: float = 1e-3
    """Adam step size."""
    batch_size: int = 256
    """Minibatch rows per member and step."""
    gradient_steps: int = 50
    """Adam steps per ``update`` call."""
    capacity: int = 300_000
    """Most recent cost observations kept for training."""
    positive_weight: float = 1.0
    """``pos_weight`` of BCEWithLogitsLoss: weight of the rare cost-1 rows."""
    standardize: bool = True
    """Scale inputs by the stored data's mean and std; otherwise by the observation bounds."""


def state_action_features(
    states: ArrayLike, actions: ArrayLike, *, n_actions: int | None
) -> NDArray[np.float32]:
    """Model input (N, obs_dim + n_actions or + action_dim) for ``states`` (N, obs_dim)."""
    s = np.asarray(states, dtype=np.float32)
    s = s.reshape(len(s), -1)
    if n_actions is None:
        a = np.asarray(actions, dtype=np.float32).reshape(len(s), -1)
    else:
        a = np.eye(n_actions, dtype=np.float32)[np.asarray(actions, dtype=np.int64).reshape(-1)]
    return np.concatenate([s, a], axis=1)


ConfigT = TypeVar("ConfigT", MeanVarianceCostConfig, CostClassifierConfig)


class _EnsembleCost(Generic[ConfigT]):
    """What both cost models share: the ensemble (``heads`` outputs per member) on the
    (state, action) features of ``obs_dim`` states and ``n_actions`` discrete or
    ``action_dim`` Box actions."""

    heads: ClassVar[int]
    """Outputs per member: its loss reads them."""

    def __init__(
        self,
        config: ConfigT,
        *,
        obs_dim: int,
        n_actions: int | None = None,
        action_dim: int | None = None,
        seed: int = 0,
        obs_low: ArrayLike | None = None,
        obs_high: ArrayLike | None = None,
    ) -> None:
        self.config: ConfigT = config
        self.n_actions = n_actions
        self.ensemble = _ensemble(
            config,
            out_dim=self.heads,
            obs_dim=obs_dim,
            action_width=_action_width(n_actions, action_dim),
            seed=seed,
            obs_low=obs_low,
            obs_high=obs_high,
        )

    def features(self, states: ArrayLike, actions: ArrayLike) -> NDArray[np.float32]:
        """The ensemble's input (:func:`state_action_features`)."""
        return state_action_features(states, actions, n_actions=self.n_actions)


class MeanVarianceCost(_EnsembleCost[MeanVarianceCostConfig]):
    """Cost model of B.3.3: mean and variance heads per member."""

    heads = 2

    def update(self, states: ArrayLike, actions: ArrayLike, costs: ArrayLike) -> None:
        """Add observations (N rows) and take ``gradient_steps`` Gaussian-NLL steps."""
        x = self.features(states, actions)
        self.ensemble.add(x, np.asarray(costs, dtype=np.float32).reshape(-1))
        self.ensemble.fit_steps(self.config.gradient_steps, self._loss)

    def predict(
        self, states: ArrayLike, actions: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Mixture mean and standard deviation of c(s, a), each (N,), in cost units."""
        x = self.features(states, actions)
        with torch.no_grad():
            mu, var = self._member_moments(self.ensemble.forward(x))
            mean = mu.mean(0)
            spread = mu.var(0, correction=0)
            if not self.config.epistemic_only:
                spread = spread + var.mean(0)
        return mean.double().numpy(), spread.clamp(min=0.0).sqrt().double().numpy()

    def epistemic_std(self, states: ArrayLike, actions: ArrayLike) -> NDArray[np.float64]:
        """The members' disagreement alone, std over k of mu_k(s, a), (N,), in cost units."""
        x = self.features(states, actions)
        with torch.no_grad():
            mu, _ = self._member_moments(self.ensemble.forward(x))
            spread: NDArray[np.float64] = mu.std(0, correction=0).double().numpy()
        return spread

    def _member_moments(self, out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        std = functional.softplus(out[..., 1]) + self.config.min_std
        return out[..., 0], std.square()

    def _loss(self, out: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        mu, var = self._member_moments(out)
        return functional.gaussian_nll_loss(mu, y, var, full=False)


class CostClassifier(_EnsembleCost[CostClassifierConfig]):
    """Cost model of B.3.4 for a cost in {0, 1}; ``predict`` gives P(cost = 1) and its spread."""

    heads = 1

    def update(self, states: ArrayLike, actions: ArrayLike, costs: ArrayLike) -> None:
        """Add observations (costs are clipped to [0, 1]) and take BCE-with-logits steps."""
        x = self.features(states, actions)
        y = np.clip(np.asarray(costs, dtype=np.float32).reshape(-1), 0.0, 1.0)
        self.ensemble.add(x, y)
        self.ensemble.fit_steps(self.config.gradient_steps, self._loss)

    def predict(
        self, states: ArrayLike, actions: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Mean and std over members of P(cost = 1 | s, a), each (N,)."""
        x = self.features(states, actions)
        return self.predict_features(x)

    def predict_features(
        self, x: NDArray[np.float32] | torch.Tensor
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """:meth:`predict` on ready-made inputs ``x`` (N, obs_dim + action_dim)."""
        with torch.no_grad():
            p = torch.sigmoid(self.ensemble.forward(x)[..., 0])
            mean = p.mean(0)
            std = p.std(0, correction=0)
        return mean.double().numpy(), std.double().numpy()

    def epistemic_std(self, states: ArrayLike, actions: ArrayLike) -> NDArray[np.float64]:
        """The members' spread of P(cost = 1), (N,): the std of :meth:`predict`."""
        return self.predict(states, actions)[1]

    def _loss(self, out: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        return functional.binary_cross_entropy_with_logits(
            out[..., 0], y, pos_weight=self._pos_weight
        )

    @cached_property
    def _pos_weight(self) -> torch.Tensor:
        return torch.tensor(self.config.positive_weight)


def _action_width(n_actions: int | None, action_dim: int | None) -> int:
    if (n_actions is None) == (action_dim is None):
        raise ValueError("give exactly one of n_actions (discrete) and action_dim (Box)")
    width = n_actions if n_actions is not None else action_dim
    assert width is not None
    if width < 1:
        raise ValueError(f"action width must be >= 1, got {width}")
    return width


def _bounds_scaling(
    obs_dim: int,
    action_width: int,
    low: ArrayLike | None,
    high: ArrayLike | None,
    standardize: bool,
) -> tuple[NDArray[np.float64] | None, NDArray[np.float64] | None]:
    """(shift, scale) of the model input from the observation bounds, or (None, None) for data
    standardisation. Finite bounds map to [-1, 1]; the action part is left as it is."""
    if standardize:
        return None, None
    lo = np.full(obs_dim, -np.inf) if low is None else np.asarray(low, dtype=np.float64)
    hi = np.full(obs_dim, np.inf) if high is None else np.asarray(high, dtype=np.float64)
    shift, scale = bounds_scaling(lo, hi)
    return (
        np.concatenate([shift, np.zeros(action_width)]),
        np.concatenate([scale, np.ones(action_width)]),
    )


def _ensemble(
    config: MeanVarianceCostConfig | CostClassifierConfig,
    *,
    out_dim: int,
    obs_dim: int,
    action_width: int,
    seed: int,
    obs_low: ArrayLike | None,
    obs_high: ArrayLike | None,
) -> EnsembleRegressor:
    """The ensemble both cost models train: inputs (state, action features), ``out_dim`` heads."""
    shift, scale = _bounds_scaling(obs_dim, action_width, obs_low, obs_high, config.standardize)
    return EnsembleRegressor(
        input_shift=shift,
        input_scale=scale,
        in_dim=obs_dim + action_width,
        out_dim=out_dim,
        members=config.members,
        hidden=config.hidden,
        learning_rate=config.learning_rate,
        batch_size=config.batch_size,
        capacity=config.capacity,
        seed=seed,
    )
