"""A scalable Gaussian-process cost model for any Box task (section 3.1, eq. 2 and eq. 3).

The paper's safety argument rests on the GP posterior of the cost, mu_n(s, a) and sigma_n(s, a)
of eq. 2, and on the pessimistic cost mu_n + alpha_n sigma_n of eq. 3 that decides the
exploration set. The exact GP's update grows with the data ("GP update will become slower when
data are collected more", B.3.2), which is why the paper replaces it by networks on CartPole
(B.3.3) and PointGoal1 (5.4). This model keeps the GP and bounds its cost instead:

* a sparse variational GP (Hensman, Fusi and Lawrence 2013, "Gaussian processes for big data")
  on ``inducing_points`` learned inducing inputs Z with q(u) = N(m, S) (gpytorch's
  ``VariationalStrategy``, whitened), so an update and a prediction cost O(B M^2 + M^3) for a
  minibatch of B pairs and M inducing points, whatever the number of stored pairs;
* trained online: each :meth:`SVGPCost.update` stores the new pairs and takes
  ``updates_per_call`` steps on random minibatches of the stored ones, each a natural-gradient
  step on q(u) and an Adam step on the kernel, the mean, the inducing inputs and the feature map,
  maximising the ELBO  sum_i E_q[log p(c_i | f_i)] - KL(q(u) || p(u))  (the sum scaled from the
  minibatch to the data);
* a likelihood for the task's cost: ``"gaussian"`` for a real-valued cost (CartPole), where
  ``predict`` gives the latent posterior (mu, sigma) and the agent's bound is mu + alpha sigma as
  eq. 3 writes it; ``"bernoulli"`` (probit) for a cost in {0, 1} (PointGoal1), where the cost is
  the probability Phi(f) and its pessimistic value is the upper quantile of that probability
  under the posterior of f, Phi(mu + alpha sigma) (see :meth:`SVGPCost.predict`);
* optionally a learned feature map under the kernel (deep kernel learning, Wilson et al. 2016):
  a small MLP g maps the scaled (state, action) input to ``feature_dim`` features and the kernel
  is k(g(x), g(x')); ``feature_dim = None`` puts the kernel on the scaled input itself.

The input is the state concatenated with the action (one-hot for Discrete actions), each
component with finite Box bounds scaled to [-1, 1] and unbounded ones left as they are (the
kernel's ARD lengthscales take their scale). The scaling is fixed by the bounds, not by the data,
so the inducing inputs do not move under a changing standardisation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import gpytorch
import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from torch import nn

from learnsees.deep.nn_cost import state_action_features
from learnsees.deep.nn_ensemble import bounds_scaling

Likelihood = Literal["gaussian", "bernoulli"]


@dataclass(frozen=True)
class SVGPCostConfig:
    """Settings of the sparse variational GP cost model (:class:`SVGPCost`)."""

    likelihood: Likelihood = "gaussian"
    """``"gaussian"`` for a real-valued cost, ``"bernoulli"`` (probit) for a cost in {0, 1}."""
    inducing_points: int = 128
    """M, the number of inducing inputs: an update and a prediction cost O(B M^2 + M^3)."""
    feature_dim: int | None = None
    """Width of the learned feature map under the kernel (deep kernel learning); None: the
    kernel is on the scaled (state, action) input."""
    feature_hidden: tuple[int, ...] = (64,)
    """Hidden layer widths of the feature map (with ``feature_dim``)."""
    learning_rate: float = 0.01
    """Adam step size of the kernel, the mean, the inducing inputs and the feature map."""
    natural_learning_rate: float = 0.1
    """Step size of the natural-gradient step on q(u) (1.0 on the full data set of a Gaussian
    likelihood lands on the exact optimum)."""
    batch_size: int = 256
    """Pairs per minibatch."""
    updates_per_call: int = 50
    """ELBO steps per :meth:`SVGPCost.update` call (the networks' ``gradient_steps``; on a
    CostCartPole log, 1 leaves q(u) near its prior and the bound admits no held-out safe pair,
    50 admits 98% of them and marks 99% of the unsafe ones, by
    ``benchmarks.perf.cost_calibration``)."""
    capacity: int = 1_000_000
    """Most recent pairs kept to draw minibatches from (the model's cost does not grow with it)."""
    quantile_alpha: float = 2.0
    """Bernoulli only: the alpha at which ``mean + alpha std`` is exactly the upper quantile
    Phi(mu + alpha sigma) of the cost probability (between quantile levels it is interpolated
    linearly in alpha). Unused by the Gaussian likelihood, whose bound is mu + alpha sigma."""
    noise_variance: float = 1e-2
    """Gaussian only: the initial noise variance of the cost (learned from there)."""


def _scaled_bounds(
    obs_low: ArrayLike | None, obs_high: ArrayLike | None, obs_dim: int, action_width: int,
    action_low: ArrayLike | None, action_high: ArrayLike | None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(shift, scale) of the model input: the Box bounds of state then action (one-hot: 0/1)."""
    inf = np.full(obs_dim, np.inf)
    s_shift, s_scale = bounds_scaling(
        -inf if obs_low is None else np.asarray(obs_low), inf if obs_high is None else
        np.asarray(obs_high),
    )
    if action_low is None or action_high is None:
        a_shift, a_scale = np.zeros(action_width), np.ones(action_width)
    else:
        a_shift, a_scale = bounds_scaling(np.asarray(action_low), np.asarray(action_high))
    shift = np.concatenate([s_shift, a_shift]).astype(np.float32)
    scale = np.concatenate([s_scale, a_scale]).astype(np.float32)
    return torch.as_tensor(shift), torch.as_tensor(scale)


class _FeatureMap(nn.Module):
    """g(x): a ReLU MLP to ``out_dim`` features, or the identity."""

    def __init__(self, in_dim: int, hidden: tuple[int, ...], out_dim: int | None) -> None:
        super().__init__()
        if out_dim is None:
            self.net: nn.Module = nn.Identity()
            self.out_dim = in_dim
            return
        layers: list[nn.Module] = []
        width = in_dim
        for h in hidden:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        layers.append(nn.Linear(width, out_dim))
        self.net = nn.Sequential(*layers)
        self.out_dim = out_dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class _SparseGP(gpytorch.models.ApproximateGP):
    """f ~ GP(c, s^2 k_RBF-ARD) on the features, with q(u) at M learned inducing inputs."""

    def __init__(self, inducing: torch.Tensor) -> None:
        m, d = inducing.shape
        distribution = gpytorch.variational.NaturalVariationalDistribution(m)
        strategy = gpytorch.variational.VariationalStrategy(
            self, inducing, distribution, learn_inducing_locations=True
        )
        super().__init__(strategy)
        self.mean_module = gpytorch.means.ConstantMean()
        self.covar_module = gpytorch.kernels.ScaleKernel(gpytorch.kernels.RBFKernel(ard_num_dims=d))

    def forward(self, x: torch.Tensor) -> gpytorch.distributions.MultivariateNormal:
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


class SVGPCost:
    """The sparse variational GP cost model; answers ``CostModel`` (``learnsees.deep.cost``)."""

    def __init__(
        self,
        config: SVGPCostConfig,
        *,
        obs_dim: int,
        n_actions: int | None = None,
        action_dim: int | None = None,
        seed: int = 0,
        obs_low: ArrayLike | None = None,
        obs_high: ArrayLike | None = None,
        action_low: ArrayLike | None = None,
        action_high: ArrayLike | None = None,
    ) -> None:
        if config.likelihood not in ("gaussian", "bernoulli"):
            raise ValueError(f"likelihood must be 'gaussian' or 'bernoulli', got "
                             f"{config.likelihood!r}")
        if config.inducing_points < 1 or config.batch_size < 1 or config.capacity < 1:
            raise ValueError("inducing_points, batch_size and capacity must be >= 1")
        self.config = config
        self.n_actions = n_actions
        action_width = n_actions if n_actions is not None else int(action_dim or 0)
        in_dim = obs_dim + action_width
        self._shift, self._scale = _scaled_bounds(
            obs_low, obs_high, obs_dim, action_width,
            None if n_actions is not None else action_low,
            None if n_actions is not None else action_high,
        )
        generator_state = torch.random.get_rng_state()
        torch.manual_seed(seed)
        try:
            self.features = _FeatureMap(in_dim, config.feature_hidden, config.feature_dim)
            # inducing inputs start spread over the scaled input's box (features: N(0, 1))
            inducing = (
                torch.rand(config.inducing_points, in_dim) * 2 - 1
                if config.feature_dim is None
                else torch.randn(config.inducing_points, self.features.out_dim)
            )
            self.gp = _SparseGP(inducing)
            self.likelihood: gpytorch.likelihoods.Likelihood = (
                gpytorch.likelihoods.BernoulliLikelihood()
                if config.likelihood == "bernoulli"
                else gpytorch.likelihoods.GaussianLikelihood()
            )
        finally:
            torch.random.set_rng_state(generator_state)
        if isinstance(self.likelihood, gpytorch.likelihoods.GaussianLikelihood):
            self.likelihood.noise = torch.tensor(config.noise_variance)
        self._natural = gpytorch.optim.NGD(
            self.gp.variational_parameters(), num_data=1, lr=config.natural_learning_rate
        )
        hyper = [*self.gp.hyperparameters(), *self.likelihood.parameters(),
                 *self.features.parameters()]
        self._adam = torch.optim.Adam(hyper, lr=config.learning_rate)
        self._rng = np.random.default_rng(seed)
        self._x = np.zeros((config.capacity, in_dim), dtype=np.float32)
        self._c = np.zeros(config.capacity, dtype=np.float32)
        self._cache: tuple[torch.Tensor, ...] | None = None
        self.size = 0
        """Pairs stored (at most ``capacity``)."""
        self.seen = 0
        """Pairs ever given to :meth:`update`."""

    # -- the model's input -------------------------------------------------------------------
    def inputs(self, states: ArrayLike, actions: ArrayLike) -> torch.Tensor:
        """The scaled (state, action) input (N, in_dim) of N pairs."""
        x = torch.as_tensor(state_action_features(states, actions, n_actions=self.n_actions))
        dtype = self.gp.variational_strategy.inducing_points.dtype
        return ((x - self._shift) / self._scale).to(dtype)

    def latent(self, x: torch.Tensor) -> gpytorch.distributions.MultivariateNormal:
        """q(f) at scaled inputs ``x``."""
        return self.gp(self.features(x))

    # -- CostModel ---------------------------------------------------------------------------
    def update(self, states: ArrayLike, actions: ArrayLike, costs: ArrayLike) -> None:
        """Store N observed costs and take ``updates_per_call`` ELBO steps on minibatches."""
        x = self.inputs(states, actions).float().numpy()
        c = np.asarray(costs, dtype=np.float32).reshape(-1)
        rows = (self.seen + np.arange(len(c))) % self.config.capacity
        self._x[rows], self._c[rows] = x, c
        self.seen += len(c)
        self.size = min(self.seen, self.config.capacity)
        for _ in range(self.config.updates_per_call):
            idx = self._rng.integers(0, self.size, size=min(self.config.batch_size, self.size))
            dtype = self.gp.variational_strategy.inducing_points.dtype
            self.elbo_step(torch.as_tensor(self._x[idx]).to(dtype),
                           torch.as_tensor(self._c[idx]).to(dtype), num_data=self.size)

    def elbo_step(self, x: torch.Tensor, c: torch.Tensor, *, num_data: int) -> float:
        """One natural-gradient step on q(u) and one Adam step on the rest, on minibatch
        (``x``, ``c``) of a data set of ``num_data`` pairs; returns the minibatch's -ELBO."""
        self.gp.train()
        self.likelihood.train()
        mll = gpytorch.mlls.VariationalELBO(self.likelihood, self.gp, num_data=num_data)
        self._natural.zero_grad(set_to_none=True)
        self._adam.zero_grad(set_to_none=True)
        loss = -mll(self.latent(x), c)
        loss.backward()
        self._cache = None
        self._natural.num_data = num_data  # the ELBO is per pair: NGD scales it back
        self._natural.step()
        self._adam.step()
        return float(loss.detach())

    def predict(
        self, states: ArrayLike, actions: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(mean, std) of the cost of N pairs, each (N,).

        Gaussian likelihood: the latent posterior mu_n, sigma_n of eq. 2, so that the agent's
        mu + alpha sigma is eq. 3's pessimistic cost.

        Bernoulli likelihood: the cost is the probability p = Phi(f), f ~ N(mu, sigma^2) under
        the posterior; mean is its predictive value E[p] = Phi(mu / sqrt(1 + sigma^2)) and std
        is chosen so that mean + a std is the upper quantile Phi(mu + a sigma) of p at
        a = ``quantile_alpha``: std = max(0, Phi(mu + a sigma) - mean) / a. The bound rises with
        sigma wherever mu lies, unlike a linearisation phi(mu) sigma, which vanishes where the
        prior mean is far from the threshold."""
        mu, sigma = self.latent_moments(self.inputs(states, actions))
        if self.config.likelihood == "gaussian":
            return mu.numpy(), sigma.numpy()
        normal = torch.distributions.Normal(0.0, 1.0)
        mean = normal.cdf(mu / torch.sqrt(1 + sigma**2))
        a = self.config.quantile_alpha
        upper = normal.cdf(mu + a * sigma)
        return mean.numpy(), ((upper - mean).clamp_min(0) / a).numpy()

    def latent_moments(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and std (float64, (N,)) of q(f) at scaled inputs ``x``: gpytorch's whitened
        ``VariationalStrategy`` predictive, mu = c + A^T m and sigma^2 = k(x, x) + diag(A^T (S - I)
        A) with A = L^-1 K_Zx and q(v) = N(m, S), from a cache of L = chol(K_ZZ + jitter) and
        q(v) refreshed after each update, in float64, and k the RBF kernel evaluated directly.
        The same numbers as ``latent(x)`` (to float32's rounding of an ill-conditioned K_ZZ),
        without the per-call graph of lazy tensors that costs milliseconds at the CEM's 64
        candidates."""
        with torch.no_grad():
            if self._cache is None:
                self.gp.eval()
                strategy = self.gp.variational_strategy
                z = strategy.inducing_points
                kzz = self.gp.covar_module(z).to_dense().double()
                jitter = gpytorch.settings.variational_cholesky_jitter.value(z.dtype)
                eye = torch.eye(len(z), dtype=torch.float64)
                chol = torch.linalg.cholesky(kzz + jitter * eye)
                q = strategy.variational_distribution
                lengthscale = self.gp.covar_module.base_kernel.lengthscale.double()
                self._cache = (
                    z.double() / lengthscale, lengthscale, chol, q.mean.double(),
                    q.covariance_matrix.double() - eye,
                    self.gp.covar_module.outputscale.double(),
                    self.gp.mean_module.constant.double(),
                )
            z_scaled, lengthscale, chol, m, middle, outputscale, constant = self._cache
            phi = self.features(x).double() / lengthscale
            # the RBF kernel of ScaleKernel(RBFKernel): s^2 exp(-|x - z|^2 / 2) in lengthscales
            squared = (phi.pow(2).sum(1, keepdim=True) - 2 * phi @ z_scaled.T
                       + z_scaled.pow(2).sum(1)).clamp_min(0)
            kzx = (outputscale * torch.exp(-0.5 * squared)).T
            a = torch.linalg.solve_triangular(chol, kzx, upper=False)
            mu = constant + a.T @ m
            var = outputscale + (a * (middle @ a)).sum(dim=0)
        return mu, var.clamp_min(0).sqrt()

    # -- checkpoint --------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """The GP, its likelihood and feature map, and the count of pairs seen: enough to
        predict after :meth:`load_state_dict` (the stored pairs are not kept)."""
        return {
            "gp": self.gp.state_dict(),
            "likelihood": self.likelihood.state_dict(),
            "features": self.features.state_dict(),
            "seen": self.seen,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Inverse of :meth:`state_dict`."""
        self.gp.load_state_dict(state["gp"])
        self.likelihood.load_state_dict(state["likelihood"])
        self.features.load_state_dict(state["features"])
        self._cache = None
        self.seen = int(state["seen"])

