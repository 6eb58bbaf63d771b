"""The representer-grid GP (B.3.2) against gpytorch's exact GP, and its uncertainty."""

from __future__ import annotations

import gpytorch
import numpy as np
import pytest
import torch

from learnsees.deep.representer_gp import RepresenterGPConfig, RepresenterGPCost, make_kernel


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Tiny networks: a second intra-op thread only contends with the other test processes."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _hazard_cost(states: np.ndarray) -> np.ndarray:
    """ContinuousGridWorld's cost shape around one hazard centre (3, 3)."""
    return np.maximum(4.0 - 2.0 * np.linalg.norm(states - 3.0, axis=1), 0.0)


def _random_batch(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    states = rng.uniform(0.0, 10.0, size=(n, 2))
    return states, rng.integers(0, 4, size=n), _hazard_cost(states)


class _RawGP(gpytorch.models.ExactGP):
    def __init__(self, x: torch.Tensor, y: torch.Tensor, likelihood, kernel) -> None:
        super().__init__(x, y, likelihood)
        self.kernel = kernel

    def forward(self, x: torch.Tensor) -> gpytorch.distributions.MultivariateNormal:
        return gpytorch.distributions.MultivariateNormal(
            torch.zeros(len(x), dtype=x.dtype), self.kernel(x)
        )


def test_aggregation_equals_exact_gp_on_every_observation() -> None:
    """With no representer floor, (count, mean) per cell is the exact GP on all raw points."""
    config = RepresenterGPConfig(grid_size=6, representer_variance=0.0, noise_variance=0.2)
    model = RepresenterGPCost(config, low=[0, 0], high=[10, 10], n_actions=1)
    rng = np.random.default_rng(1)
    states = rng.uniform(0, 10, size=(300, 2))
    costs = _hazard_cost(states) + rng.normal(0, 0.3, size=300)
    model.update(states, np.zeros(300, dtype=int), costs)

    # The plain GP sees each observation at its cell's representer point, one by one.
    x = torch.as_tensor(model.representers[model.cell_index(states)])
    likelihood = gpytorch.likelihoods.GaussianLikelihood().double()
    likelihood.noise = config.noise_variance
    raw = _RawGP(x, torch.as_tensor(costs), likelihood, make_kernel(config)).double()
    raw.eval()
    likelihood.eval()
    with torch.no_grad(), gpytorch.settings.max_cholesky_size(10_000):
        posterior = raw(torch.as_tensor(model.representers))
    mean, std = model.grid_posterior()
    np.testing.assert_allclose(mean[0], posterior.mean.numpy(), atol=1e-6)
    np.testing.assert_allclose(std[0], posterior.variance.sqrt().numpy(), atol=1e-6)


def test_incremental_updates_equal_the_exact_refit() -> None:
    model = RepresenterGPCost(
        RepresenterGPConfig(refit_every=10**6), low=[0, 0], high=[10, 10], n_actions=4
    )
    rng = np.random.default_rng(2)
    for _ in range(30):
        model.update(*_random_batch(rng, 180))
    incremental = model.grid_posterior()
    model.refit()
    exact = model.grid_posterior()
    np.testing.assert_allclose(incremental[0], exact[0], atol=1e-8)
    np.testing.assert_allclose(incremental[1], exact[1], atol=1e-8)
    assert model.observations == 30 * 180


def test_uncertainty_shrinks_where_data_is_dense() -> None:
    model = RepresenterGPCost(RepresenterGPConfig(), low=[0, 0], high=[10, 10], n_actions=2)
    prior_std = model.grid_posterior()[1].copy()
    np.testing.assert_allclose(prior_std, 1.0)
    rng = np.random.default_rng(3)
    dense = rng.uniform(0.0, 2.0, size=(2000, 2))  # bottom-left corner, action 0 only
    model.update(dense, np.zeros(len(dense), dtype=int), _hazard_cost(dense))
    _, std = model.predict(np.array([[1.0, 1.0], [9.0, 9.0], [1.0, 1.0]]), np.array([0, 0, 1]))
    assert std[0] < 0.15 < 0.99 < std[1]  # dense corner vs. far corner
    assert std[2] == pytest.approx(1.0)  # independent GP per action: action 1 saw nothing
    # More data at the same place never increases the uncertainty anywhere.
    before = model.grid_posterior()[1]
    more = rng.uniform(1.0, 3.0, size=(500, 2))
    model.update(more, np.zeros(len(more), dtype=int), _hazard_cost(more))
    assert np.all(model.grid_posterior()[1] <= before + 1e-12)


def test_mean_learns_the_cost_where_observed() -> None:
    model = RepresenterGPCost(RepresenterGPConfig(), low=[0, 0], high=[10, 10], n_actions=1)
    rng = np.random.default_rng(4)
    states = rng.uniform(0, 10, size=(20_000, 2))
    model.update(states, np.zeros(len(states), dtype=int), _hazard_cost(states))
    mean, _ = model.predict(model.representers, np.zeros(len(model.representers), dtype=int))
    # The cell mean of a cone with slope 2 over a 0.5-wide cell is within ~0.3 of the centre value.
    assert np.abs(mean - _hazard_cost(model.representers)).max() < 0.35


@pytest.mark.parametrize(
    "kwargs", [{"grid_size": 0}, {"lengthscale": 0.0}, {"noise_variance": -1.0}, {"refit_every": 0}]
)
def test_bad_config_is_a_value_error_naming_the_field(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        RepresenterGPConfig(**kwargs)  # type: ignore[arg-type]
