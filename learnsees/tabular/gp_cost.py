"""GP cost model: the exact posterior of eq. 2 on gpytorch, with observations aggregated per input.

Eq. 2 updates the posterior episode by episode,

    mu_{n+1}(x)     = mu_n(x) + k_{x,D}^T K_{D,D}^{-1} (y_D - mu_{n,D})
    k_{n+1}(x, x')  = k_n(x, x') - k_{x,D}^T K_{D,D}^{-1} k_{x',D},

which is the batch posterior of the prior (constant mean, scaled RBF kernel) given all data seen so
far, with K_{D,D} including the observation noise. That batch posterior is what this module
computes, with gpytorch's exact GP.

Aggregation. k observations y_1..y_k of one input x with noise variance sigma^2 each carry the same
information about f(x) as their mean with noise variance sigma^2 / k (the Gaussian likelihood of f
factorizes through the mean). So the model keeps, per distinct input, a count and a running mean
and gives gpytorch one training point per distinct input with a fixed noise of noise / count: the
posterior is exact and the GP's size is bounded by the number of distinct inputs, not by the data.

Hyperparameters are fixed, not fitted: a cost model fitted by marginal likelihood on the first few
(all-safe, all-alike) observations shrinks its variance and becomes overconfident exactly where the
exploration set is decided. The agent's config documents the values it uses and why.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import gpytorch
import numpy as np
import torch
from numpy.typing import NDArray

Kernel = Literal["rbf", "matern12", "matern32", "matern52"]
"""Squared-exponential, or Matern with nu = 1/2, 3/2, 5/2 (rougher: less overshoot at steps)."""
_MATERN_NU = {"matern12": 0.5, "matern32": 1.5, "matern52": 2.5}

NOISE_FLOOR = 1e-6
"""gpytorch's smallest fixed noise; the noise of a mean of k observations, noise / k, stops here."""


@dataclass(frozen=True)
class GPCostConfig:
    """Fixed hyperparameters of the GP prior over the cost function c(x)."""

    lengthscales: tuple[float, ...]
    """RBF lengthscale per input dimension (ARD), in the units of the features."""
    outputscale: float
    """Prior variance of c(x), k_0(x, x)."""
    noise: float
    """Variance of one cost observation around c(x) (a jitter for a deterministic cost)."""
    prior_mean: float
    """Constant prior mean mu_0(x) of the cost."""
    refit_on_repeats: bool = True
    """Recompute the posterior when only repeat observations of known inputs arrived."""
    kernel: Kernel = "rbf"
    """Stationary kernel k_0 (scaled by ``outputscale``)."""

    def __post_init__(self) -> None:
        if self.kernel != "rbf" and self.kernel not in _MATERN_NU:
            raise ValueError(
                f"kernel must be one of rbf, {', '.join(_MATERN_NU)}, got {self.kernel!r}"
            )
        if not self.lengthscales or min(self.lengthscales) <= 0:
            raise ValueError(f"lengthscales must be positive, got {self.lengthscales}")
        if self.outputscale <= 0:
            raise ValueError(f"outputscale must be positive, got {self.outputscale}")
        if self.noise <= 0:
            raise ValueError(f"noise must be positive, got {self.noise}")


class _ExactCostGP(gpytorch.models.ExactGP):
    """Constant mean, scaled ARD RBF or Matern kernel; hyperparameters set once and frozen."""

    def __init__(
        self,
        inputs: torch.Tensor,
        targets: torch.Tensor,
        likelihood: gpytorch.likelihoods.FixedNoiseGaussianLikelihood,
        config: GPCostConfig,
    ) -> None:
        super().__init__(inputs, targets, likelihood)
        dim = inputs.shape[-1]
        self.mean_module = gpytorch.means.ConstantMean()
        base: gpytorch.kernels.Kernel
        if config.kernel == "rbf":
            base = gpytorch.kernels.RBFKernel(ard_num_dims=dim)
        else:
            base = gpytorch.kernels.MaternKernel(nu=_MATERN_NU[config.kernel], ard_num_dims=dim)
        self.covar_module = gpytorch.kernels.ScaleKernel(base)
        # Set the values in the inputs' precision (a float32 softplus round trip is off by 1e-7).
        self.to(inputs.dtype)
        self.mean_module.initialize(constant=config.prior_mean)
        self.covar_module.outputscale = config.outputscale
        self.covar_module.base_kernel.lengthscale = torch.tensor(
            config.lengthscales, dtype=inputs.dtype
        )

    def forward(self, x: torch.Tensor) -> gpytorch.distributions.MultivariateNormal:
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


class GPCostModel:
    """The GP posterior (mu_n, k_n) of the cost over d-dimensional inputs (eq. 2).

    ``update`` adds observations; ``predict`` gives the posterior mean and standard deviation of
    the latent cost (no observation noise). The posterior is recomputed only when data arrived
    since the last prediction (with ``refit_on_repeats=False``: only when a new distinct input
    arrived; repeats are stored at once and enter at the next recompute), and a prediction at the
    same inputs with no new data is served from a cache, so asking for all pairs once per episode
    is cheap.
    """

    def __init__(self, config: GPCostConfig) -> None:
        self.config = config
        self.dim = len(config.lengthscales)
        self._index: dict[bytes, int] = {}
        self._inputs: list[NDArray[np.float64]] = []
        self._sums: list[float] = []
        self._counts: list[int] = []
        self._model: _ExactCostGP | None = None
        self._stale = True
        self._cache: tuple[bytes, NDArray[np.float64], NDArray[np.float64]] | None = None

    @property
    def num_distinct(self) -> int:
        """Number of distinct inputs seen (the GP's training-set size)."""
        return len(self._inputs)

    @property
    def num_observations(self) -> int:
        """Number of observations seen, counting repeats."""
        return int(sum(self._counts))

    def update(self, x: NDArray[np.floating], y: NDArray[np.floating]) -> None:
        """Add observations ``y`` (shape (b,)) at inputs ``x`` (shape (b, d))."""
        x = np.asarray(x, dtype=np.float64).reshape(-1, self.dim)
        y = np.asarray(y, dtype=np.float64).reshape(-1)
        if len(x) != len(y):
            raise ValueError(f"x has {len(x)} rows but y has {len(y)} values")
        if not np.all(np.isfinite(y)):
            raise ValueError("cost observations must be finite")
        new_inputs = False
        for row, value in zip(x, y, strict=True):
            key = row.tobytes()
            i = self._index.get(key)
            if i is None:
                self._index[key] = len(self._inputs)
                self._inputs.append(row.copy())
                self._sums.append(float(value))
                self._counts.append(1)
                new_inputs = True
            else:
                self._sums[i] += float(value)
                self._counts[i] += 1
        if new_inputs or (len(y) and self.config.refit_on_repeats):
            self._stale = True
            self._cache = None

    def aggregated(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
        """The GP's training set: distinct inputs (n, d), mean cost (n,), count (n,)."""
        counts = np.asarray(self._counts, dtype=np.int64)
        inputs = np.asarray(self._inputs, dtype=np.float64).reshape(-1, self.dim)
        means = np.asarray(self._sums, dtype=np.float64) / np.maximum(counts, 1)
        return inputs, means, counts

    def predict(self, x: NDArray[np.floating]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Posterior mean mu_n(x) and standard deviation sqrt(k_n(x, x)), each of shape (m,).

        ``x`` has shape (m, d). With no data yet this is the prior.
        """
        x = np.ascontiguousarray(np.asarray(x, dtype=np.float64).reshape(-1, self.dim))
        key = x.tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1].copy(), self._cache[2].copy()
        if not self._inputs:
            mean = np.full(len(x), self.config.prior_mean)
            std = np.full(len(x), np.sqrt(self.config.outputscale))
        else:
            # Repeated query inputs (many pairs with one feature vector) are predicted once.
            unique, inverse = np.unique(x, axis=0, return_inverse=True)
            mean_u, std_u = self._posterior(torch.from_numpy(np.ascontiguousarray(unique)))
            inverse = inverse.reshape(-1)
            mean, std = mean_u[inverse], std_u[inverse]
        self._cache = (key, mean, std)
        return mean.copy(), std.copy()

    def _posterior(self, x: torch.Tensor) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        if self._stale or self._model is None:
            self._model = self._build()
            self._stale = False
        # Exact Cholesky-based prediction (no CG, no LOVE) up to a few thousand distinct inputs.
        with (
            torch.no_grad(),
            gpytorch.settings.max_cholesky_size(10_000),
            gpytorch.settings.fast_pred_var(False),
            gpytorch.settings.skip_posterior_variances(False),
        ):
            posterior = self._model(x)
            mean = posterior.mean.numpy().astype(np.float64)
            var = posterior.variance.clamp_min(0.0).numpy().astype(np.float64)
        return mean, np.sqrt(var)

    def _build(self) -> _ExactCostGP:
        inputs, means, counts = self.aggregated()
        train_x = torch.from_numpy(inputs)
        train_y = torch.from_numpy(means)
        # gpytorch rounds a noise below its floor up to it (with a warning): do it here, silently.
        noise = torch.from_numpy(
            np.maximum(self.config.noise / counts.astype(np.float64), NOISE_FLOOR)
        )
        likelihood = gpytorch.likelihoods.FixedNoiseGaussianLikelihood(noise=noise)
        model = _ExactCostGP(train_x, train_y, likelihood.double(), self.config)
        model.eval()
        likelihood.eval()
        return model
