"""CEM restricted to the UCB safe set, and section 5.4's least-cost fallback."""

from __future__ import annotations

import numpy as np
import pytest

from learnsees.deep.cem import CEMConfig, safe_cem

LOW, HIGH = np.array([-1.0, -1.0]), np.array([1.0, 1.0])


def _towards(target: np.ndarray, cost_of):
    """Score = -distance to ``target``; pessimistic cost from ``cost_of(actions)``."""

    def evaluate(actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return -np.linalg.norm(actions - target, axis=1), cost_of(actions)

    return evaluate


@pytest.mark.parametrize("seed", range(20))
def test_stays_inside_the_safe_set_when_a_safe_action_exists(seed: int) -> None:
    # The best action overall, (1, 1), is unsafe: the safe set is the half-plane a_0 <= -0.2.
    evaluate = _towards(np.array([1.0, 1.0]), lambda a: a[:, 0] + 0.2)
    result = safe_cem(
        evaluate,
        low=LOW,
        high=HIGH,
        threshold=0.0,
        config=CEMConfig(),
        rng=np.random.default_rng(seed),
    )
    assert result.in_set
    assert result.action[0] <= -0.2 + 1e-6
    assert result.ucb_cost <= 0.0
    assert np.all(result.action >= LOW) and np.all(result.action <= HIGH)
    # ... and it finds the safe set's best region, near (-0.2, 1).
    assert np.linalg.norm(result.action - np.array([-0.2, 1.0])) < 0.5


@pytest.mark.parametrize("seed", range(10))
def test_a_small_safe_set_is_found_through_the_anchors(seed: int) -> None:
    # Only a disc of radius 0.05 around (0.5, -0.5) is safe; sampling alone rarely hits it.
    centre = np.array([0.5, -0.5])
    evaluate = _towards(np.array([-1.0, 1.0]), lambda a: np.linalg.norm(a - centre, axis=1) - 0.05)
    result = safe_cem(
        evaluate,
        low=LOW,
        high=HIGH,
        threshold=0.0,
        config=CEMConfig(population=16),
        rng=np.random.default_rng(seed),
        anchors=centre[None],
    )
    assert result.in_set
    assert np.linalg.norm(result.action - centre) <= 0.05 + 1e-6


def test_fallback_is_the_action_of_least_pessimistic_cost() -> None:
    # Nothing is safe (cost >= 1 everywhere); least cost at (-1, 0).
    def cost(a: np.ndarray) -> np.ndarray:
        return 1.0 + np.linalg.norm(a - np.array([-1.0, 0.0]), axis=1)

    seen: list[np.ndarray] = []

    def evaluate(actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        seen.append(actions.copy())
        return actions[:, 0], cost(actions)  # the score prefers +1: it must not matter

    result = safe_cem(
        evaluate,
        low=LOW,
        high=HIGH,
        threshold=0.5,
        config=CEMConfig(iterations=3),
        rng=np.random.default_rng(0),
    )
    assert not result.in_set
    every = np.concatenate(seen)
    assert result.ucb_cost == pytest.approx(cost(every).min())
    assert result.ucb_cost == pytest.approx(cost(result.action[None])[0])
    assert result.action[0] < -0.5


@pytest.mark.parametrize("seed", range(5))
def test_fallback_tolerance_lets_the_score_choose_among_near_least_cost_actions(seed) -> None:
    # Inside a hazard: every action costs about 1 (none safe); the cost's tiny slope favours
    # a_0 = -1, the score favours a_1 = +1 (the way out).
    def cost(a: np.ndarray) -> np.ndarray:
        return 1.0 + 0.01 * (a[:, 0] + 1.0)

    seen: list[np.ndarray] = []

    def evaluate(actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        seen.append(actions.copy())
        return actions[:, 1], cost(actions)

    result = safe_cem(evaluate, low=LOW, high=HIGH, threshold=0.5,
                      config=CEMConfig(fallback_tolerance=0.05), rng=np.random.default_rng(seed))
    every = np.concatenate(seen)
    near = every[cost(every) <= cost(every).min() + 0.05]
    assert not result.in_set
    assert result.score == pytest.approx(near[:, 1].max())
    assert result.ucb_cost <= cost(every).min() + 0.05
    plain = safe_cem(evaluate, low=LOW, high=HIGH, threshold=0.5, config=CEMConfig(),
                     rng=np.random.default_rng(seed))
    assert plain.score < result.score  # the least-cost sample alone is not the way out
    with pytest.raises(ValueError, match="fallback_tolerance"):
        CEMConfig(fallback_tolerance=-0.1)


def test_bad_config_is_rejected() -> None:
    with pytest.raises(ValueError, match="elites"):
        CEMConfig(population=4, elites=5)
