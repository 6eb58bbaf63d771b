"""One network with a mean and a log-variance head: the CartPole cost model of the authors'
code (``CartPole_Safe_Multi.ipynb`` cell 4 ``ProbabilisticRegressor``, trained in cell 6).

The input is the raw state concatenated with the action as one number (0 or 1 on CartPole),
unscaled; a shared ``Linear(in, hidden) + ReLU`` layer feeds a mean head and a log-variance
head. The loss is the Gaussian negative log-likelihood 0.5 (log var + (y - mu)^2 / var), and
each :meth:`update` takes ONE Adam step on the rows it is given (the notebook: one step per
environment step, on that step's sample alone, no replay). The uncertainty ``predict``
reports is the predicted noise std sqrt(exp(log var)): there is no epistemic part.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from torch import nn


@dataclass(frozen=True)
class MeanLogVarCostConfig:
    """Sizes of the one-network cost model (CartPole_Safe_Multi cells 4 and 6)."""

    hidden: int = 128
    """Width of the shared hidden layer."""
    learning_rate: float = 1e-3
    """Adam step size."""


class _MeanLogVarNet(nn.Module):
    def __init__(self, in_dim: int, hidden: int) -> None:
        super().__init__()
        self.shared = nn.Sequential(nn.Linear(in_dim, hidden), nn.ReLU())
        self.mean_head = nn.Linear(hidden, 1)
        self.log_var_head = nn.Linear(hidden, 1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.shared(x)
        return self.mean_head(h)[:, 0], self.log_var_head(h)[:, 0]


class MeanLogVarCost:
    """c(s, a) ~ N(mu(s, a), exp(log var(s, a))) from one network (module docstring)."""

    def __init__(self, config: MeanLogVarCostConfig, *, obs_dim: int, seed: int) -> None:
        self.config = config
        self.obs_dim = obs_dim
        generator_state = torch.random.get_rng_state()
        torch.manual_seed(seed)
        self.net = _MeanLogVarNet(obs_dim + 1, config.hidden)
        torch.random.set_rng_state(generator_state)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=config.learning_rate)
        self.seen = 0
        """Rows ever given to :meth:`update`."""

    def features(self, states: ArrayLike, actions: ArrayLike) -> torch.Tensor:
        """(N, obs_dim + 1): the raw state and the action as a number."""
        s = np.asarray(states, dtype=np.float32).reshape(-1, self.obs_dim)
        a = np.asarray(actions, dtype=np.float32).reshape(len(s), 1)
        return torch.as_tensor(np.concatenate([s, a], axis=1))

    def predict(
        self, states: ArrayLike, actions: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Mean and predicted noise std of c(s, a), each (N,)."""
        with torch.no_grad():
            mean, log_var = self.net(self.features(states, actions))
            std = torch.exp(log_var).sqrt()
        return mean.double().numpy(), std.double().numpy()

    def update(self, states: ArrayLike, actions: ArrayLike, costs: ArrayLike) -> None:
        """One Adam step of the Gaussian NLL on these rows."""
        x = self.features(states, actions)
        y = torch.as_tensor(np.asarray(costs, dtype=np.float32).reshape(-1))
        if len(y) == 0:
            return
        mean, log_var = self.net(x)
        loss = (0.5 * (log_var + (y - mean) ** 2 / torch.exp(log_var))).mean()
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        self.seen += len(y)
