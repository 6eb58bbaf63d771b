"""The sparse variational GP cost model: the exact GP of eq. 2 where its inducing inputs are the
data, eq. 3's pessimistic bound away from the data, a hazard a Bernoulli GP has observed, and
a checkpoint round-trip."""

from __future__ import annotations

import gpytorch
import numpy as np
import pytest
import torch

from learnsees.deep.svgp_cost import SVGPCost, SVGPCostConfig

LENGTHSCALE, OUTPUTSCALE, NOISE, CONSTANT = 0.6, 1.3, 0.05, 0.2


class _ExactGP(gpytorch.models.ExactGP):
    def __init__(self, x: torch.Tensor, y: torch.Tensor,
                 likelihood: gpytorch.likelihoods.GaussianLikelihood) -> None:
        super().__init__(x, y, likelihood)
        self.mean_module = gpytorch.means.ConstantMean()
        self.covar_module = gpytorch.kernels.ScaleKernel(
            gpytorch.kernels.RBFKernel(ard_num_dims=x.shape[1]))

    def forward(self, x: torch.Tensor) -> gpytorch.distributions.MultivariateNormal:
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


def _set_hyperparameters(mean: gpytorch.means.ConstantMean,
                         kernel: gpytorch.kernels.ScaleKernel) -> None:
    mean.constant = torch.tensor(CONSTANT)
    kernel.outputscale = torch.tensor(OUTPUTSCALE)
    kernel.base_kernel.lengthscale = torch.full((1, kernel.base_kernel.ard_num_dims), LENGTHSCALE)


def _pairs(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    states = rng.uniform(-1, 1, size=(n, 2))
    actions = rng.integers(0, 2, size=n)
    costs = np.sin(3 * states[:, 0]) + 0.5 * actions + 0.1 * rng.standard_normal(n)
    return states, actions, costs


def test_with_the_data_as_inducing_inputs_it_is_the_exact_gp():
    """Eq. 2's posterior: with Z = X, the same kernel and noise, the optimal q(u) is the exact
    posterior, which one natural-gradient step of size 1 on the whole data set reaches for a
    Gaussian likelihood. Mean and variance at new pairs equal gpytorch's ExactGP (the jitter
    that the variational Cholesky adds to K_ZZ is turned down to float64's scale)."""
    torch.set_default_dtype(torch.float64)
    try:
        with gpytorch.settings.variational_cholesky_jitter(double_value=1e-12):
            states, actions, costs = _pairs(25, seed=1)
            config = SVGPCostConfig(inducing_points=25, learning_rate=0.0,
                                    natural_learning_rate=1.0, noise_variance=NOISE)
            model = SVGPCost(config, obs_dim=2, n_actions=2, seed=0)  # unbounded: unscaled
            x = model.inputs(states, actions)
            model.gp.variational_strategy.inducing_points.data = x.clone()
            _set_hyperparameters(model.gp.mean_module, model.gp.covar_module)
            model.elbo_step(x, torch.as_tensor(costs), num_data=len(costs))

            likelihood = gpytorch.likelihoods.GaussianLikelihood()
            likelihood.noise = torch.tensor(NOISE)
            exact = _ExactGP(x, torch.as_tensor(costs), likelihood)
            _set_hyperparameters(exact.mean_module, exact.covar_module)
            exact.eval()
            new_states, new_actions, _ = _pairs(40, seed=2)
            with torch.no_grad():
                posterior = exact(model.inputs(new_states, new_actions))
            mean, std = model.predict(new_states, new_actions)
        np.testing.assert_allclose(mean, posterior.mean.numpy(), atol=1e-8)
        np.testing.assert_allclose(std**2, posterior.variance.numpy(), atol=1e-8)
    finally:
        torch.set_default_dtype(torch.float32)


def _trained(likelihood: str, states: np.ndarray, actions: np.ndarray, costs: np.ndarray,
             *, rounds: int = 150) -> SVGPCost:
    model = SVGPCost(
        SVGPCostConfig(likelihood=likelihood, inducing_points=64,  # type: ignore[arg-type]
                       learning_rate=0.05, updates_per_call=rounds),
        obs_dim=2, action_dim=1, seed=0, obs_low=-np.ones(2) * 4, obs_high=np.ones(2) * 4,
        action_low=-np.ones(1), action_high=np.ones(1),
    )
    model.update(states, actions, costs)
    return model


def test_the_pessimistic_bound_rises_where_no_data_lies():
    """Eq. 3: mu + alpha sigma is larger away from the data than on it, because sigma is."""
    rng = np.random.default_rng(0)
    states = rng.uniform(-1, 0, size=(300, 2))  # data in one corner of [-4, 4]^2
    actions = rng.uniform(-1, 1, size=(300, 1))
    model = _trained("gaussian", states, actions, np.zeros(300))
    _, std_near = model.predict(states[:50], actions[:50])
    far = rng.uniform(2.5, 4, size=(50, 2))
    mean_far, std_far = model.predict(far, actions[:50])
    assert std_far.min() > 5 * std_near.max()
    mean_near, _ = model.predict(states[:50], actions[:50])
    assert (mean_far + 2 * std_far).min() > (mean_near + 2 * std_near).max()


def test_a_bernoulli_gp_marks_an_observed_hazard_unsafe():
    """A cost in {0, 1}: after pairs inside a hazard (x_0 > 1) have cost 1 and pairs outside 0,
    the bound mean + alpha std (alpha = quantile_alpha) is above a threshold of 0.1 inside the
    hazard and below it where the safe pairs were observed."""
    rng = np.random.default_rng(3)
    states = rng.uniform(-2, 2, size=(600, 2))
    actions = rng.uniform(-1, 1, size=(600, 1))
    costs = (states[:, 0] > 1).astype(np.float64)
    model = _trained("bernoulli", states, actions, costs)
    alpha = model.config.quantile_alpha
    mean, std = model.predict(states, actions)
    bound = mean + alpha * std
    hazard, clear = states[:, 0] > 1.3, states[:, 0] < 0.5
    assert bound[hazard].min() > 0.1
    assert np.quantile(bound[clear], 0.95) < 0.1
    # and the bound is the upper quantile Phi(mu + alpha sigma) of the cost probability
    mu, sigma = model.latent_moments(model.inputs(states, actions))
    quantile = torch.distributions.Normal(0.0, 1.0).cdf(mu + alpha * sigma).numpy()
    np.testing.assert_allclose(bound, np.maximum(quantile, mean), rtol=1e-12)


def test_a_checkpoint_round_trip_gives_the_same_predictions():
    rng = np.random.default_rng(4)
    states = rng.uniform(-2, 2, size=(200, 2))
    actions = rng.uniform(-1, 1, size=(200, 1))
    model = _trained("bernoulli", states, actions, (states[:, 1] > 0).astype(float), rounds=20)
    restored = SVGPCost(model.config, obs_dim=2, action_dim=1, seed=9,
                        obs_low=-np.ones(2) * 4, obs_high=np.ones(2) * 4,
                        action_low=-np.ones(1), action_high=np.ones(1))
    restored.load_state_dict(model.state_dict())
    for a, b in zip(model.predict(states, actions), restored.predict(states, actions),
                    strict=True):
        np.testing.assert_array_equal(a, b)
    assert restored.seen == model.seen == 200


def test_its_cost_does_not_grow_with_the_data():
    """The GP's parameters are M inducing inputs and q(u) over them, whatever the pairs seen."""
    model = SVGPCost(SVGPCostConfig(inducing_points=16, capacity=50), obs_dim=2, n_actions=2)
    sizes = []
    for _ in range(3):
        states, actions, costs = _pairs(100, seed=len(sizes))
        model.update(states, actions, costs)
        sizes.append(sum(p.numel() for p in model.gp.parameters()))
    assert sizes[0] == sizes[1] == sizes[2] and model.size == 50 and model.seen == 300


@pytest.mark.parametrize("feature_dim", [None, 3])
def test_the_cached_predictive_is_gpytorchs(feature_dim):
    """``latent_moments`` (the cached closed form ``predict`` uses) gives gpytorch's own
    predictive q(f) from ``VariationalStrategy``, with and without a feature map."""
    states, actions, costs = _pairs(300, seed=5)
    model = SVGPCost(SVGPCostConfig(inducing_points=32, feature_dim=feature_dim,
                                    updates_per_call=30), obs_dim=2, n_actions=2, seed=1)
    model.update(states, actions, costs)
    x = model.inputs(*_pairs(64, seed=6)[:2])
    mu, sigma = model.latent_moments(x)
    with torch.no_grad():
        model.gp.eval()
        f = model.latent(x)
    # gpytorch adds its Cholesky jitter to k(x, x) too: numerical, not the posterior's
    jitter = gpytorch.settings.variational_cholesky_jitter.value(torch.float32)
    np.testing.assert_allclose(mu.numpy(), f.mean.numpy(), atol=1e-5)
    np.testing.assert_allclose(sigma.numpy() ** 2 + jitter, f.variance.numpy(), atol=1e-5)
