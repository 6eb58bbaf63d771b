"""Q networks on the penalized reward r - kappa c, with a replay buffer (5.2-5.4, B.3.2-B.3.4).

The tabular update of eq. 4 becomes the usual neural Q-learning step on replayed transitions:

    y = (r - kappa c) + gamma (1 - terminated) max_a' Q_target(s', a'),
    loss = Huber(Q(s, a) - y)   (or MSE: ``QTraining``),

where the max runs over every action, as eq. 4 writes it, or (discrete actions,
``target_in_set``) over S_n(s') only, 0 where S_n(s') is empty. The target network follows the
online one by soft updates of rate ``tau`` (B.3.2's step size beta = 0.005). Reward and cost
are stored apart, so an adaptive kappa (B.3.4) applies to every replayed transition. A
trajectory stopped by the agent (3.4) is not terminal: its last transition bootstraps.

* :class:`DiscreteQ`: Q(s, .) over ``n_actions`` outputs (ContinuousGridWorld, CartPole).
* :class:`ContinuousQ`: Q(s, a) for a Box action; the target's max over a' is taken over the
  action the trajectory took at s' (the CEM policy's choice there) and ``target_samples``
  uniform actions: a cheap stand-in for a CEM search per replayed transition.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from torch import nn
from torch.nn import functional

from learnsees.deep.nn_ensemble import bounds_scaling


def mlp(in_dim: int, out_dim: int, hidden: Sequence[int]) -> nn.Sequential:
    """ReLU MLP in_dim -> hidden... -> out_dim."""
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(in_dim, width), nn.ReLU()]
        in_dim = width
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


class ObsScaler:
    """Maps a Box's finite bounds to [-1, 1]; unbounded components pass unchanged
    (:func:`~learnsees.deep.nn_ensemble.bounds_scaling`)."""

    def __init__(self, low: ArrayLike, high: ArrayLike) -> None:
        shift, scale = bounds_scaling(np.asarray(low), np.asarray(high))
        self.shift = torch.as_tensor(shift, dtype=torch.float32)
        self.scale = torch.as_tensor(scale, dtype=torch.float32)

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        return (obs - self.shift) / self.scale


class ReplayBuffer:
    """Ring buffer of transitions (s, a, r, c, s', terminated); ``action_dim`` 0 for Discrete.

    ``next_actions`` holds the action the trajectory took at s' (the transition's own action
    when the trajectory ended at s'), for the continuous Q target.
    """

    def __init__(self, capacity: int, obs_dim: int, action_dim: int, seed: int) -> None:
        self.capacity = capacity
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        if action_dim == 0:
            self.actions: NDArray[np.generic] = np.zeros(capacity, dtype=np.int64)
        else:
            self.actions = np.zeros((capacity, action_dim), dtype=np.float32)
        self.next_actions = np.zeros_like(self.actions)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.costs = np.zeros(capacity, dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=np.float32)
        self.size = 0
        self._next = 0
        self._previous: int | None = None
        self._rng = np.random.default_rng(seed)

    def add(
        self, obs: ArrayLike, action: ArrayLike, reward: float, cost: float, next_obs: ArrayLike,
        terminated: bool, *, continues: bool = False,
    ) -> None:  # fmt: skip
        """Store one transition; ``continues``: it follows the previous one in a trajectory."""
        i = self._next
        if continues and self._previous is not None:
            self.next_actions[self._previous] = action
        self._previous = i
        self.obs[i] = np.asarray(obs, dtype=np.float32).ravel()
        self.actions[i] = action
        self.next_actions[i] = action
        self.rewards[i] = reward
        self.costs[i] = cost
        self.next_obs[i] = np.asarray(next_obs, dtype=np.float32).ravel()
        self.terminated[i] = float(terminated)
        self._next = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, *, replace: bool = True) -> dict[str, torch.Tensor]:
        """A uniform minibatch as tensors, with replacement, or without it (``replace`` False,
        the notebooks' ``random.sample``; at most ``size`` rows)."""
        if replace:
            idx = self._rng.integers(0, self.size, size=batch_size)
        else:
            idx = self._rng.choice(self.size, size=min(batch_size, self.size), replace=False)
        return {
            "obs": torch.as_tensor(self.obs[idx]),
            "actions": torch.as_tensor(self.actions[idx]),
            "next_actions": torch.as_tensor(self.next_actions[idx]),
            "rewards": torch.as_tensor(self.rewards[idx]),
            "costs": torch.as_tensor(self.costs[idx]),
            "next_obs": torch.as_tensor(self.next_obs[idx]),
            "terminated": torch.as_tensor(self.terminated[idx]),
        }


@dataclass(frozen=True)
class QTraining:
    """How the Q network takes a step: optimiser, loss and gradient clipping. The defaults are
    ours; the authors' notebooks use AdamW with amsgrad and value clipping at 100
    (continuous_discretize_case cells 4, 13), or Adam, MSE and no clipping (CartPole_Safe_Multi
    cell 4)."""

    optimizer: str = "adam"
    """'adam' or 'adamw_amsgrad' (torch's AdamW, amsgrad, default weight decay 0.01)."""
    loss: str = "huber"
    """'huber' (smooth L1) or 'mse'."""
    grad_clip: str = "norm"
    """'norm', 'value' or 'none'."""
    grad_clip_max: float = 10.0
    """The bound of the clipping."""


class _SoftTargetQ:
    """Online network, its soft-updated target and the optimiser."""

    def __init__(
        self, net: nn.Module, learning_rate: float, tau: float, training: QTraining
    ) -> None:
        self.net = net
        self.target = copy.deepcopy(net).requires_grad_(False)
        self.training = training
        # The fused CPU kernels: one call per step instead of one per parameter tensor.
        if training.optimizer == "adamw_amsgrad":
            self.optimizer: torch.optim.Optimizer = torch.optim.AdamW(
                net.parameters(), lr=learning_rate, amsgrad=True, fused=True
            )
        else:
            self.optimizer = torch.optim.Adam(net.parameters(), lr=learning_rate, fused=True)
        self.tau = tau
        self._params: list[torch.Tensor] = list(net.parameters())
        self._target_params: list[torch.Tensor] = list(self.target.parameters())

    def loss(self, q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        if self.training.loss == "mse":
            return functional.mse_loss(q, target)
        return functional.smooth_l1_loss(q, target)

    def step(self, loss: torch.Tensor) -> float:
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        clip, bound = self.training.grad_clip, self.training.grad_clip_max
        if clip == "norm":
            nn.utils.clip_grad_norm_(self._params, bound, foreach=True)
        elif clip == "value":
            nn.utils.clip_grad_value_(self._params, bound, foreach=True)
        self.optimizer.step()
        with torch.no_grad():
            torch._foreach_lerp_(self._target_params, self._params, self.tau)
        return float(loss.detach())


class DiscreteQ:
    """Q(s, .) for ``n_actions`` discrete actions; observations scaled by ``scaler``."""

    def __init__(
        self, obs_dim: int, n_actions: int, *, hidden: Sequence[int], learning_rate: float,
        tau: float, scaler: ObsScaler, training: QTraining | None = None,
    ) -> None:  # fmt: skip
        self.n_actions = n_actions
        self.scaler = scaler
        self._q = _SoftTargetQ(
            mlp(obs_dim, n_actions, hidden), learning_rate, tau, training or QTraining()
        )

    @property
    def net(self) -> nn.Module:
        """The online network (what the policy uses and the checkpoint saves)."""
        return self._q.net

    def values(self, obs: ArrayLike) -> NDArray[np.float32]:
        """Q(s, a) for every action: ``obs`` (N, obs_dim) -> (N, n_actions)."""
        with torch.no_grad():
            x = self.scaler(
                torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(
                    -1, self.scaler.shift.numel()
                )
            )
            out: NDArray[np.float32] = self._q.net(x).numpy()
        return out

    def targets(
        self,
        batch: dict[str, torch.Tensor],
        *,
        penalty: float,
        gamma: float,
        next_mask: NDArray[np.bool_] | None = None,
    ) -> torch.Tensor:
        """y = (r - penalty c) + gamma (1 - terminated) max_a' Q_target(s', a') per transition.

        ``next_mask`` (batch, n_actions): the max runs over these actions of s' only (S_n at
        s'), and is 0 where none is (the trajectory stops there, 3.4); None: over every action,
        as eq. 4 writes it.
        """
        with torch.no_grad():
            next_all = self._q.target(self.scaler(batch["next_obs"]))
            if next_mask is None:
                next_q = next_all.max(dim=1).values
            else:
                allowed = torch.as_tensor(next_mask)
                masked = next_all.masked_fill(~allowed, -torch.inf).max(dim=1).values
                next_q = torch.where(allowed.any(dim=1), masked, torch.zeros_like(masked))
            reward = batch["rewards"] - penalty * batch["costs"]
            return reward + gamma * (1.0 - batch["terminated"]) * next_q

    def train_step(
        self,
        batch: dict[str, torch.Tensor],
        *,
        penalty: float,
        gamma: float,
        next_mask: NDArray[np.bool_] | None = None,
    ) -> float:
        """One Q-learning step on ``batch`` towards :meth:`targets`; returns the loss."""
        target = self.targets(batch, penalty=penalty, gamma=gamma, next_mask=next_mask)
        q = self._q.net(self.scaler(batch["obs"])).gather(1, batch["actions"].long()[:, None])[:, 0]
        return self._q.step(self._q.loss(q, target))


class ContinuousQ:
    """Q(s, a) for a Box action in [low, high]; observations scaled by ``scaler``."""

    def __init__(
        self, obs_dim: int, low: ArrayLike, high: ArrayLike, *, hidden: Sequence[int],
        learning_rate: float, tau: float, scaler: ObsScaler, target_samples: int, seed: int,
    ) -> None:  # fmt: skip
        self.low = torch.as_tensor(np.asarray(low, dtype=np.float32).ravel())
        self.high = torch.as_tensor(np.asarray(high, dtype=np.float32).ravel())
        self.action_dim = self.low.numel()
        self.scaler = scaler
        self.action_scaler = ObsScaler(self.low.numpy(), self.high.numpy())
        self.target_samples = target_samples
        self._generator = torch.Generator().manual_seed(seed)
        self._q = _SoftTargetQ(
            mlp(obs_dim + self.action_dim, 1, hidden), learning_rate, tau, QTraining()
        )

    @property
    def net(self) -> nn.Module:
        """The online network."""
        return self._q.net

    def _inputs(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.scaler(obs), self.action_scaler(actions)], dim=-1)

    def values(self, obs: ArrayLike, actions: ArrayLike) -> NDArray[np.float32]:
        """Q(s, a_i) of one state ``obs`` (obs_dim,) for ``actions`` (P, action_dim) -> (P,)."""
        a = torch.as_tensor(np.asarray(actions, dtype=np.float32)).reshape(-1, self.action_dim)
        s = torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(1, -1).expand(len(a), -1)
        with torch.no_grad():
            out: NDArray[np.float32] = self._q.net(self._inputs(s, a))[:, 0].numpy()
        return out

    def train_step(self, batch: dict[str, torch.Tensor], *, penalty: float, gamma: float) -> float:
        """One Q-learning step; max over a' from sampled actions (see the module docstring)."""
        obs, actions, next_obs = batch["obs"], batch["actions"], batch["next_obs"]
        n, m = len(obs), self.target_samples
        with torch.no_grad():
            uniform = torch.rand(n, m, self.action_dim, generator=self._generator)
            sampled = self.low + (self.high - self.low) * uniform
            candidates = torch.cat([sampled, batch["next_actions"][:, None]], 1)
            s_next = next_obs[:, None].expand(-1, m + 1, -1)
            next_q = self._q.target(self._inputs(s_next, candidates))[..., 0].max(dim=1).values
            reward = batch["rewards"] - penalty * batch["costs"]
            target = reward + gamma * (1.0 - batch["terminated"]) * next_q
        q = self._q.net(self._inputs(obs, actions))[:, 0]
        return self._q.step(functional.smooth_l1_loss(q, target))
