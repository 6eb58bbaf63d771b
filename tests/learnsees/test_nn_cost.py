"""Neural cost models (B.3.3, B.3.4): they learn the cost and are uncertain only away from data."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from learnsees.deep.nn_cost import (
    CostClassifier,
    CostClassifierConfig,
    MeanVarianceCost,
    MeanVarianceCostConfig,
    state_action_features,
)
from learnsees.deep.nn_ensemble import EnsembleMLP


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Tiny networks: a second intra-op thread only contends with the other test processes."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _cartpole_like_cost(states: np.ndarray) -> np.ndarray:
    """CostCartPole's shape: max(dist(x, [-1.9, 1.9]), 10 dist(theta, [-0.15, 0.15]))."""
    x, theta = states[:, 0], states[:, 2]
    return np.maximum(
        np.maximum(np.abs(x) - 1.9, 0.0), 10.0 * np.maximum(np.abs(theta) - 0.15, 0.0)
    )


_CARTPOLE_SPACE = gym.make("CartPole-v1").observation_space
assert isinstance(_CARTPOLE_SPACE, gym.spaces.Box)
_LOW, _HIGH = _CARTPOLE_SPACE.low, _CARTPOLE_SPACE.high


def _states(rng: np.random.Generator, n: int, spread: float) -> np.ndarray:
    return rng.normal(0.0, 1.0, size=(n, 4)) * np.array([1.0, 1.0, 0.1, 1.0]) * spread


def test_mean_variance_model_learns_the_cost_and_is_unsure_far_away() -> None:
    rng = np.random.default_rng(0)
    model = MeanVarianceCost(
        MeanVarianceCostConfig(gradient_steps=40),
        obs_dim=4,
        n_actions=2,
        seed=0,
        obs_low=_LOW,
        obs_high=_HIGH,
    )
    for _ in range(15):
        s = _states(rng, 400, spread=1.5)
        model.update(s, rng.integers(0, 2, len(s)), _cartpole_like_cost(s))
    near = _states(rng, 200, spread=0.5)
    far = _states(rng, 200, spread=1.0) + np.array([6.0, 0.0, 0.0, 6.0])
    mean_near, std_near = model.predict(near, np.zeros(len(near), dtype=int))
    _, std_far = model.predict(far, np.zeros(len(far), dtype=int))
    assert np.abs(mean_near - _cartpole_like_cost(near)).mean() < 0.1
    assert np.median(std_near) < 0.1
    assert np.median(std_far) > 5 * np.median(std_near)


def test_mean_variance_uncertainty_shrinks_as_data_accumulates() -> None:
    rng = np.random.default_rng(1)
    model = MeanVarianceCost(
        MeanVarianceCostConfig(gradient_steps=40),
        obs_dim=4,
        n_actions=2,
        seed=1,
        obs_low=_LOW,
        obs_high=_HIGH,
    )
    probe = _states(rng, 200, spread=1.0)
    actions = np.ones(len(probe), dtype=int)
    stds = []
    for _ in range(3):
        for _ in range(5):
            s = _states(rng, 200, spread=1.5)
            model.update(s, rng.integers(0, 2, len(s)), _cartpole_like_cost(s))
        stds.append(np.median(model.predict(probe, actions)[1]))
    assert stds[2] < stds[0]


def test_classifier_spread_shrinks_where_data_is_dense() -> None:
    """Same distance to the hazard's edge: sure where observed, unsure where never observed."""
    rng = np.random.default_rng(2)
    model = CostClassifier(CostClassifierConfig(gradient_steps=40), obs_dim=2, action_dim=1, seed=2)

    def observe(low: float, high: float, keep) -> None:
        s = rng.uniform(low, high, size=(4000, 2))
        s = s[keep(s)]
        cost = (np.linalg.norm(s, axis=1) < 0.4).astype(float)  # one hazard disc
        model.update(s, np.zeros((len(s), 1)), cost)

    def unseen_corner(s: np.ndarray) -> np.ndarray:
        return ~((s[:, 0] > 0.1) & (s[:, 1] > 0.1))

    for _ in range(8):
        observe(-1.0, 1.0, unseen_corner)
    # Observed inside, observed outside, never-observed outside (same distance to the edge).
    probes = np.array([[-0.2, -0.2], [-0.6, 0.6], [0.6, 0.6]])
    mean, std = model.predict(probes, np.zeros((3, 1)))
    assert mean[0] > 0.8 and mean[1] < 0.05 and mean[2] < 0.05
    assert std[2] > 10 * std[1]
    # Observing the corner removes that uncertainty.
    for _ in range(8):
        observe(0.0, 1.0, lambda s: np.ones(len(s), dtype=bool))
    _, std_after = model.predict(probes, np.zeros((3, 1)))
    assert std_after[2] < std[2] / 10


def test_features_one_hot_for_discrete_and_raw_for_box() -> None:
    s = np.arange(6, dtype=float).reshape(2, 3)
    np.testing.assert_array_equal(
        state_action_features(s, [1, 0], n_actions=2)[:, 3:], [[0, 1], [1, 0]]
    )
    np.testing.assert_array_equal(
        state_action_features(s, np.array([[0.5, -0.5], [1, 2]]), n_actions=None)[:, 3:],
        [[0.5, -0.5], [1, 2]],
    )


def test_ensemble_members_are_independent_networks() -> None:
    net = EnsembleMLP(3, 2, 1, (8,))
    x = torch.randn(5, 2)
    out = net(x)
    for k in range(3):
        w0, b0 = net.weights[0][k], net.biases[0][k]
        w1, b1 = net.weights[1][k], net.biases[1][k]
        expected = torch.relu(x @ w0 + b0) @ w1 + b1
        torch.testing.assert_close(out[k], expected)
    assert not torch.allclose(out[0], out[1])


def test_exactly_one_action_space_kind() -> None:
    with pytest.raises(ValueError, match="exactly one"):
        CostClassifier(CostClassifierConfig(), obs_dim=3, n_actions=2, action_dim=2)
