"""The GP cost model against the closed-form posterior of eq. 2, worked by hand on 2x2 matrices."""

from __future__ import annotations

import math

import numpy as np
import pytest

from learnsees.tabular.gp_cost import GPCostConfig, GPCostModel

# One input dimension, two observations: x1 = 0, x2 = 1 with costs 0.2 and 0.9; query x* = 0.5.
LENGTHSCALE = 1.0
OUTPUTSCALE = 2.0
NOISE = 0.1
PRIOR_MEAN = 0.5


def _k(a: float, b: float) -> float:
    """k_0(a, b) = s^2 exp(-(a - b)^2 / (2 l^2))."""
    return OUTPUTSCALE * math.exp(-((a - b) ** 2) / (2 * LENGTHSCALE**2))


def _model(**overrides: object) -> GPCostModel:
    config = dict(
        lengthscales=(LENGTHSCALE,), outputscale=OUTPUTSCALE, noise=NOISE, prior_mean=PRIOR_MEAN
    )
    config.update(overrides)
    return GPCostModel(GPCostConfig(**config))  # type: ignore[arg-type]


def test_posterior_equals_eq2_by_hand() -> None:
    model = _model()
    model.update(np.array([[0.0], [1.0]]), np.array([0.2, 0.9]))
    mean, std = model.predict(np.array([[0.5], [0.0]]))

    # K_{D,D} + noise I, and its inverse by the 2x2 formula [[d, -b], [-b, a]] / (ad - b^2).
    a = d = _k(0, 0) + NOISE
    b = _k(0, 1)
    det = a * d - b * b
    k_inv = [[d / det, -b / det], [-b / det, a / det]]
    residual = [0.2 - PRIOR_MEAN, 0.9 - PRIOR_MEAN]
    for i, x_star in enumerate((0.5, 0.0)):
        kx = [_k(x_star, 0.0), _k(x_star, 1.0)]
        alpha = [sum(k_inv[r][c] * residual[c] for c in range(2)) for r in range(2)]
        mu = PRIOR_MEAN + kx[0] * alpha[0] + kx[1] * alpha[1]
        quad = sum(kx[r] * k_inv[r][c] * kx[c] for r in range(2) for c in range(2))
        var = _k(x_star, x_star) - quad
        assert mean[i] == pytest.approx(mu, abs=1e-9)
        assert std[i] ** 2 == pytest.approx(var, abs=1e-9)
    # At x* = 0.5, symmetric between the two data: k_x = (c, c), so mu - m = c (r1 + r2) / (a + b).
    c = _k(0.5, 0.0)
    assert mean[0] == pytest.approx(PRIOR_MEAN + c * (residual[0] + residual[1]) / (a + b))


def test_prior_without_data() -> None:
    mean, std = _model().predict(np.array([[3.0], [-7.0]]))
    np.testing.assert_allclose(mean, PRIOR_MEAN)
    np.testing.assert_allclose(std, math.sqrt(OUTPUTSCALE))


def test_aggregation_equals_every_observation() -> None:
    """k observations of one input with noise s^2 each = their mean with noise s^2 / k."""
    y_at_0 = [0.1, 0.4, 0.3]
    model = _model()
    model.update(np.array([[0.0], [0.0], [1.0], [0.0]]), np.array([0.1, 0.4, 0.9, 0.3]))
    inputs, means, counts = model.aggregated()
    np.testing.assert_allclose(inputs, [[0.0], [1.0]])
    np.testing.assert_allclose(means, [float(np.mean(y_at_0)), 0.9])
    np.testing.assert_array_equal(counts, [3, 1])

    # The posterior from all four observations, with the 4x4 Gram matrix of the repeated inputs.
    xs = np.array([0.0, 0.0, 1.0, 0.0])
    ys = np.array([0.1, 0.4, 0.9, 0.3])
    gram = np.array([[_k(p, q) for q in xs] for p in xs]) + NOISE * np.eye(4)
    x_star = np.array([0.5, 2.0, 0.0])
    cross = np.array([[_k(p, q) for q in xs] for p in x_star])
    mu = PRIOR_MEAN + cross @ np.linalg.solve(gram, ys - PRIOR_MEAN)
    var = np.array([_k(p, p) for p in x_star]) - np.einsum(
        "ij,ji->i", cross, np.linalg.solve(gram, cross.T)
    )
    mean, std = model.predict(x_star[:, None])
    np.testing.assert_allclose(mean, mu, atol=1e-9)
    np.testing.assert_allclose(std**2, var, atol=1e-9)


def test_uncertainty_shrinks_where_data_is() -> None:
    model = _model()
    before = model.predict(np.array([[0.0]]))[1][0]
    model.update(np.array([[0.0]]), np.array([0.0]))
    after_one = model.predict(np.array([[0.0], [5.0]]))[1]
    model.update(np.array([[0.0]] * 9), np.zeros(9))
    after_ten = model.predict(np.array([[0.0]]))[1][0]
    assert after_ten < after_one[0] < before
    assert after_one[1] == pytest.approx(before, rel=1e-6)  # far away: still the prior


def test_repeats_wait_for_a_new_input_when_asked() -> None:
    """refit_on_repeats=False: repeats are stored at once, used at the next new input."""
    lazy = _model(refit_on_repeats=False)
    lazy.update(np.array([[0.0]]), np.array([0.2]))
    first = lazy.predict(np.array([[0.0]]))[1][0]
    lazy.update(np.array([[0.0]] * 5), np.full(5, 0.2))
    assert lazy.predict(np.array([[0.0]]))[1][0] == first
    lazy.update(np.array([[3.0]]), np.array([1.0]))
    exact = _model()
    exact.update(np.array([[0.0]] * 6 + [[3.0]]), np.array([0.2] * 6 + [1.0]))
    queries = np.array([[0.0], [1.5]])
    for got, want in zip(lazy.predict(queries), exact.predict(queries), strict=True):
        np.testing.assert_allclose(got, want)


@pytest.mark.parametrize(
    ("field", "value"),
    [("lengthscales", (0.0,)), ("outputscale", -1.0), ("noise", 0.0), ("kernel", "cubic")],
)
def test_bad_hyperparameters_are_named(field: str, value: object) -> None:
    config = dict(lengthscales=(1.0,), outputscale=1.0, noise=0.1, prior_mean=0.0)
    config[field] = value
    with pytest.raises(ValueError, match=field.rstrip("s") if field != "kernel" else "kernel"):
        GPCostConfig(**config)  # type: ignore[arg-type]


def test_matern_kernel_posterior_interpolates() -> None:
    model = _model(kernel="matern12")
    model.update(np.array([[0.0], [1.0]]), np.array([0.2, 0.9]))
    mean, std = model.predict(np.array([[0.0], [1.0]]))
    assert std.max() < math.sqrt(NOISE)  # near the data, below the one-observation noise
    assert mean[0] < mean[1]
