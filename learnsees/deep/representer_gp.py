"""GP cost model on a grid of representer points (Appendix B.3.2, eq. 2).

The state square is cut into ``grid_size x grid_size`` identical cells; the cell centres are the
representer points. Every observed cost c(s, a, s') is credited to the pair (cell of s, a), and
per pair only the count n and the running mean ybar are kept. A GP with kernel k on the cell
centres (one independent GP per discrete action) then sees one observation of f(cell, a) per
observed pair, with noise variance

    D(cell, a) = representer_variance + noise_variance / n(cell, a),

which is exactly what n i.i.d. observations with noise ``noise_variance`` at the centre give
(the ``representer_variance`` floor stands for the spread of the true cost inside one cell and
does not shrink with n). The GP therefore never has more than ``grid_size**2`` points per action,
whatever the number of observations.

The posterior of eq. 2 is kept in natural form per action: covariance Sigma = (K^-1 + W)^-1 over
the representers, with W = diag(1 / D) on observed pairs (0 elsewhere), and mean
mu = m0 + Sigma b with b = W (ybar - m0). An update that changes W on the set C of pairs it
touched is the sequential update of eq. 2 written with Woodbury's identity,

    Sigma' = Sigma - Sigma[:, C] (diag(1 / dW_C) + Sigma[C, C])^-1 Sigma[C, :],

so it costs O(grid_size**4 |C|), independent of the number of observations. Every
``refit_every`` updates (and on demand) the posterior is recomputed from scratch by gpytorch's
exact GP with fixed noise, which removes round-off drift and keeps gpytorch the reference.
Hyperparameters are fixed (no marginal-likelihood fitting).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import gpytorch
import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class RepresenterGPConfig:
    """Fixed hyperparameters of the representer-grid GP (B.3.2: 20 x 20 grid)."""

    grid_size: int = 20
    """Cells per side of the state square; the GP has grid_size**2 points per action."""
    lengthscale: float = 1.0
    """RBF lengthscale, in state units (the square is 10 wide in ContinuousGridWorld)."""
    outputscale: float = 1.0
    """Prior variance of the cost at a representer point (cost units squared)."""
    prior_mean: float = 0.0
    """Prior mean m0 of the cost."""
    noise_variance: float = 0.1
    """Variance of one cost observation around its cell's value (cost units squared)."""
    representer_variance: float = 0.01
    """Floor on the noise of a cell's mean: the cost's spread inside one cell."""
    refit_every: int = 50
    """Recompute the posterior exactly with gpytorch after this many incremental updates."""
    state_only: bool = False
    """c(s, a) = c(s) as in 5.1: one GP for all actions, each cost credited to the state the
    action was taken in; otherwise one independent GP per action."""

    def __post_init__(self) -> None:
        if self.grid_size < 1:
            raise ValueError(f"grid_size must be >= 1, got {self.grid_size}")
        for name in ("lengthscale", "outputscale", "noise_variance"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.representer_variance < 0:
            raise ValueError(f"representer_variance must be >= 0, got {self.representer_variance}")
        if self.refit_every < 1:
            raise ValueError(f"refit_every must be >= 1, got {self.refit_every}")


class _ExactGP(gpytorch.models.ExactGP):
    """Zero-mean exact GP with the model's fixed kernel (used for the exact refit)."""

    def __init__(
        self,
        train_x: torch.Tensor,
        train_y: torch.Tensor,
        likelihood: gpytorch.likelihoods.Likelihood,
        kernel: gpytorch.kernels.Kernel,
    ) -> None:
        super().__init__(train_x, train_y, likelihood)
        self.mean_module = gpytorch.means.ZeroMean()
        self.covar_module = kernel

    def forward(self, x: torch.Tensor) -> gpytorch.distributions.MultivariateNormal:
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


def make_kernel(config: RepresenterGPConfig) -> gpytorch.kernels.ScaleKernel:
    """The fixed kernel k = outputscale * RBF(lengthscale), in float64."""
    kernel = gpytorch.kernels.ScaleKernel(gpytorch.kernels.RBFKernel()).double()
    kernel.base_kernel.lengthscale = config.lengthscale
    kernel.outputscale = config.outputscale
    kernel.requires_grad_(False)
    return kernel


class RepresenterGPCost:
    """Cost model c(s, a) for a 2-D state square and ``n_actions`` discrete actions.

    ``low`` and ``high`` (shape (2,)) bound the square; states outside it are credited to the
    nearest border cell.
    """

    def __init__(
        self,
        config: RepresenterGPConfig,
        *,
        low: ArrayLike,
        high: ArrayLike,
        n_actions: int,
    ) -> None:
        self.config = config
        self.low = np.asarray(low, dtype=np.float64).reshape(2)
        self.high = np.asarray(high, dtype=np.float64).reshape(2)
        if not np.all(self.high > self.low):
            raise ValueError(f"need high > low, got low={self.low}, high={self.high}")
        if n_actions < 1:
            raise ValueError(f"n_actions must be >= 1, got {n_actions}")
        self.n_actions = n_actions
        self.n_models = 1 if config.state_only else n_actions
        """Independent GPs: 1 (state-only cost) or one per action."""
        g = config.grid_size
        self.n_points = g * g
        centres = [
            self.low[d] + (np.arange(g) + 0.5) * (self.high[d] - self.low[d]) / g for d in (0, 1)
        ]
        # Flat index = i * g + j for cell i along the first state coordinate, j along the second.
        grid_x, grid_y = np.meshgrid(centres[0], centres[1], indexing="ij")
        self.representers: NDArray[np.float64] = np.stack([grid_x.ravel(), grid_y.ravel()], -1)
        self._kernel = make_kernel(config)
        with torch.no_grad():
            x = torch.as_tensor(self.representers)
            self._prior_cov = self._kernel(x).to_dense()
        self.count = np.zeros((self.n_models, self.n_points))
        """Observations per (model, representer); the model is the action unless state-only."""
        self.cost_mean = np.zeros((self.n_models, self.n_points))
        """Running mean of the observed cost per (model, representer)."""
        self._precision = torch.zeros(self.n_models, self.n_points, dtype=torch.float64)
        self._cov = self._prior_cov.expand(self.n_models, -1, -1).clone()
        self._since_refit = 0
        self._mean = np.full((self.n_models, self.n_points), config.prior_mean)
        self._std = np.sqrt(np.diagonal(self._cov.numpy(), axis1=1, axis2=2)).copy()

    @property
    def observations(self) -> int:
        """Total number of cost observations received."""
        return int(self.count.sum())

    def cell_index(self, states: ArrayLike) -> NDArray[np.int64]:
        """Representer index of each state; ``states`` (N, 2) -> (N,) in [0, grid_size**2)."""
        s = np.asarray(states, dtype=np.float64).reshape(-1, 2)
        g = self.config.grid_size
        ij = np.floor((s - self.low) / (self.high - self.low) * g).astype(np.int64)
        ij = np.clip(ij, 0, g - 1)
        return ij[:, 0] * g + ij[:, 1]

    def update(self, states: ArrayLike, actions: ArrayLike, costs: ArrayLike) -> None:
        """Add cost observations: ``states`` (N, 2), ``actions`` (N,) ints, ``costs`` (N,)."""
        a = np.asarray(actions, dtype=np.int64).reshape(-1)
        y = np.asarray(costs, dtype=np.float64).reshape(-1)
        cells = self.cell_index(states)
        if not (len(a) == len(y) == len(cells)):
            raise ValueError(f"got {len(cells)} states, {len(a)} actions, {len(y)} costs")
        if len(a) == 0:
            return
        if a.min() < 0 or a.max() >= self.n_actions:
            raise ValueError(f"actions must be in [0, {self.n_actions}), got {a.min()}..{a.max()}")
        if self.config.state_only:
            a = np.zeros_like(a)
        pair = a * self.n_points + cells
        touched, inverse = np.unique(pair, return_inverse=True)
        added = np.bincount(inverse).astype(np.float64)
        added_sum = np.bincount(inverse, weights=y)
        ta, tc = np.divmod(touched, self.n_points)
        n_old = self.count[ta, tc]
        n_new = n_old + added
        self.cost_mean[ta, tc] = (self.cost_mean[ta, tc] * n_old + added_sum) / n_new
        self.count[ta, tc] = n_new
        self._since_refit += 1
        if self._since_refit >= self.config.refit_every:
            self.refit()
            return
        new_precision = torch.as_tensor(self._pair_precision(n_new))
        for action in np.unique(ta):
            sel = ta == action
            cells_a = torch.as_tensor(tc[sel])
            delta = new_precision[torch.as_tensor(sel)] - self._precision[action, cells_a]
            self._woodbury(int(action), cells_a, delta)
            self._precision[action, cells_a] = new_precision[torch.as_tensor(sel)]
        self._refresh()

    def refit(self) -> None:
        """Recompute the posterior exactly with gpytorch (eq. 2 from the prior, all data)."""
        self._since_refit = 0
        self._precision.zero_()
        x_all = torch.as_tensor(self.representers)
        exact = gpytorch.settings.max_cholesky_size(10 * self.n_points)
        with torch.no_grad(), exact, warnings.catch_warnings():
            # Predicting at all representers repeats the training inputs once every cell is seen.
            warnings.simplefilter("ignore", gpytorch.utils.warnings.GPInputWarning)
            for action in range(self.n_models):
                observed = np.flatnonzero(self.count[action] > 0)
                if len(observed) == 0:
                    self._cov[action] = self._prior_cov
                    continue
                noise = 1.0 / self._pair_precision(self.count[action, observed])
                self._precision[action, torch.as_tensor(observed)] = torch.as_tensor(1.0 / noise)
                likelihood = gpytorch.likelihoods.FixedNoiseGaussianLikelihood(
                    noise=torch.as_tensor(noise)
                ).double()
                train_y = torch.as_tensor(self.cost_mean[action, observed] - self.config.prior_mean)
                model = _ExactGP(x_all[observed], train_y, likelihood, self._kernel).double()
                model.eval()
                likelihood.eval()
                posterior = model(x_all)
                self._cov[action] = posterior.covariance_matrix
        self._refresh()

    def grid_posterior(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Posterior mean and standard deviation at every representer, each (n_models, g*g)."""
        return self._mean.copy(), self._std.copy()

    def predict(
        self, states: ArrayLike, actions: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Posterior mean and std of c(s, a): ``states`` (N, 2), ``actions`` (N,) -> (N,), (N,)."""
        cells = self.cell_index(states)
        a = np.asarray(actions, dtype=np.int64).reshape(-1)
        if self.config.state_only:
            a = np.zeros_like(a)
        return self._mean[a, cells], self._std[a, cells]

    def predict_all_actions(
        self, states: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Mean and std for every action: ``states`` (N, 2) -> (N, n_actions) each."""
        cells = self.cell_index(states)
        shape = (len(cells), self.n_actions)
        mean = np.broadcast_to(self._mean[:, cells].T, shape)
        return mean.copy(), np.broadcast_to(self._std[:, cells].T, shape).copy()

    def _pair_precision(self, count: NDArray[np.float64]) -> NDArray[np.float64]:
        cfg = self.config
        result: NDArray[np.float64] = 1.0 / (cfg.representer_variance + cfg.noise_variance / count)
        return result

    def _woodbury(self, action: int, cells: torch.Tensor, delta: torch.Tensor) -> None:
        """Sigma <- (Sigma^-1 + diag_C(delta))^-1 for the representers ``cells`` of ``action``."""
        cov = self._cov[action]
        cols = cov[:, cells]
        inner = cols[cells] + torch.diag(1.0 / delta)
        factor = torch.linalg.cholesky(inner)
        half = torch.linalg.solve_triangular(factor, cols.T, upper=False)
        cov -= half.T @ half

    def _refresh(self) -> None:
        """Recompute mean and std from the covariance and the natural mean vector."""
        m0 = self.config.prior_mean
        b = self._precision * torch.as_tensor(self.cost_mean - m0)
        mean = m0 + torch.einsum("aij,aj->ai", self._cov, b)
        var = torch.diagonal(self._cov, dim1=1, dim2=2).clamp(min=0.0)
        self._mean = mean.numpy()
        self._std = torch.sqrt(var).numpy()


class EpisodeBlockGPCost(RepresenterGPCost):
    """The representer GP as ``continuous_discretize_case.ipynb`` updates it (cell 12
    ``gauss_fit``, called once per episode in cell 14).

    One :meth:`update` call is one episode. Every cell the call touches is one observation
    y = the mean of the call's costs in that cell; the cells are conditioned one after another,
    in increasing cell index (the notebook's row-major loop, row = the first coordinate's cell),
    each by the rank-1 update

        mu <- mu + Sigma[:, c] (y - mu[c]) / (Sigma[c, c] + noise),  then mu[c] <- y,
        Sigma <- Sigma - Sigma[:, c] Sigma[c, :] / (Sigma[c, c] + noise),

    with ``noise = noise_variance`` and no ``representer_variance`` floor. Overwriting mu[c]
    makes this a sequential rule rather than a posterior, and re-observing a cell in a later
    episode shrinks its variance again: the variance falls per (cell, episode), not per
    sample. ``count`` and ``cost_mean`` are kept as in the parent (they count samples) but do
    not enter the prediction; :meth:`refit` cannot replay the sequence and only refreshes.
    """

    def __init__(
        self,
        config: RepresenterGPConfig,
        *,
        low: ArrayLike,
        high: ArrayLike,
        n_actions: int,
    ) -> None:
        super().__init__(config, low=low, high=high, n_actions=n_actions)
        self.block_mean = np.full((self.n_models, self.n_points), config.prior_mean)
        """mu per (model, cell), as the sequence of updates left it."""
        self.block_cov = np.repeat(self._prior_cov.numpy()[None], self.n_models, axis=0)
        """Sigma per model, (n_models, cells, cells)."""
        self._refresh()

    def update(self, states: ArrayLike, actions: ArrayLike, costs: ArrayLike) -> None:
        """One episode's costs: ``states`` (N, 2) (the cells credited), ``actions`` (N,),
        ``costs`` (N,)."""
        a = np.asarray(actions, dtype=np.int64).reshape(-1)
        y = np.asarray(costs, dtype=np.float64).reshape(-1)
        cells = self.cell_index(states)
        if not (len(a) == len(y) == len(cells)):
            raise ValueError(f"got {len(cells)} states, {len(a)} actions, {len(y)} costs")
        if len(a) == 0:
            return
        if a.min() < 0 or a.max() >= self.n_actions:
            raise ValueError(f"actions must be in [0, {self.n_actions}), got {a.min()}..{a.max()}")
        if self.config.state_only:
            a = np.zeros_like(a)
        pair = a * self.n_points + cells
        touched, inverse = np.unique(pair, return_inverse=True)
        added = np.bincount(inverse).astype(np.float64)
        episode_mean = np.bincount(inverse, weights=y) / added
        ta, tc = np.divmod(touched, self.n_points)
        n_old = self.count[ta, tc]
        self.cost_mean[ta, tc] = (self.cost_mean[ta, tc] * n_old + episode_mean * added) / (
            n_old + added
        )
        self.count[ta, tc] = n_old + added
        noise = self.config.noise_variance
        for model, cell, target in zip(ta, tc, episode_mean, strict=True):
            mu, cov = self.block_mean[model], self.block_cov[model]
            column = cov[:, cell].copy()
            denominator = column[cell] + noise
            mu += column * ((target - mu[cell]) / denominator)
            mu[cell] = target
            cov -= np.outer(column, column) / denominator
        self._refresh()

    def refit(self) -> None:
        """Nothing to recompute (the sequence is the model); refreshes mean and std."""
        self._refresh()

    def _refresh(self) -> None:
        if not hasattr(self, "block_cov"):  # the parent's constructor, before ours ran
            super()._refresh()
            return
        self._mean = self.block_mean.copy()
        var = np.clip(np.diagonal(self.block_cov, axis1=1, axis2=2), 0.0, None)
        self._std = np.sqrt(var)
