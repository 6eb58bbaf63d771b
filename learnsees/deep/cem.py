"""Cross-entropy method over a Box action space, restricted to the UCB safe set (5.4, B.3.4).

At one state, the agent wants argmax_a Q~(s, a) over the actions whose pessimistic cost
mu(s, a) + alpha sigma(s, a) is at most the threshold (eq. 3 with u = sigma, section 5.4).
CEM searches for it by sampling a Gaussian over actions, keeping the best safe samples (the
elites) and refitting the Gaussian to them. Section 5.4's fallback: when no sampled action is
in the safe set, the action of least pessimistic cost is taken instead (and the elites are the
least-cost samples, so the search moves towards safety). With ``fallback_tolerance`` > 0 the
fallback is the best-scoring sample among those whose pessimistic cost is within that much of
the least one: inside a hazard every action's one-step cost is about 1, the least of them is a
toss-up, and the score (Q~, whose penalized reward counts the cost still to come) picks the way
out.

``evaluate(actions (P, d)) -> (score (P,), ucb_cost (P,))`` is called once per iteration with
all candidates of that iteration, so the agent batches its Q and cost networks.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

Evaluate = Callable[[NDArray[np.float32]], tuple[NDArray[np.floating], NDArray[np.floating]]]
"""``evaluate(actions (P, d)) -> (score (P,), pessimistic cost (P,))``."""


@dataclass(frozen=True)
class CEMConfig:
    """Sampling budget of one CEM search."""

    population: int = 64
    """Actions sampled per iteration."""
    elites: int = 6
    """Best samples the Gaussian is refitted to."""
    iterations: int = 2
    """Sample-and-refit rounds."""
    init_std: float = 0.5
    """Initial standard deviation, as a fraction of the action range (high - low)."""
    min_std: float = 0.02
    """Floor on the standard deviation, as a fraction of the action range."""
    fallback_tolerance: float = 0.0
    """The fallback's slack in pessimistic cost: the best-scoring sample within this much of
    the least cost (0: the least-cost sample, section 5.4)."""

    def __post_init__(self) -> None:
        if self.population < 1 or self.iterations < 1:
            raise ValueError(
                f"population and iterations must be >= 1, got {self.population}, {self.iterations}"
            )
        if not 1 <= self.elites <= self.population:
            raise ValueError(f"elites must be in [1, population], got {self.elites}")
        if self.fallback_tolerance < 0:
            raise ValueError(f"fallback_tolerance must be >= 0, got {self.fallback_tolerance}")
        if self.init_std <= 0 or self.min_std < 0:
            raise ValueError(
                f"init_std must be > 0 and min_std >= 0, got {self.init_std}, {self.min_std}"
            )


@dataclass(frozen=True)
class CEMResult:
    """Outcome of one search."""

    action: NDArray[np.float32]
    """The chosen action, shape (d,), inside [low, high]."""
    in_set: bool
    """True when ``action`` is in the safe set; False when it is the least-cost fallback."""
    score: float
    """Its score (Q~ value)."""
    ucb_cost: float
    """Its pessimistic cost."""


def safe_cem(
    evaluate: Evaluate,
    *,
    low: ArrayLike,
    high: ArrayLike,
    threshold: float,
    config: CEMConfig,
    rng: np.random.Generator,
    mean: ArrayLike | None = None,
    anchors: ArrayLike | None = None,
) -> CEMResult:
    """Best-scoring sampled action with pessimistic cost <= ``threshold``, else the least-cost one.

    ``low``/``high`` (d,) bound the actions; ``mean`` (d,) centres the first Gaussian (default the
    box centre); ``anchors`` (K, d) are evaluated in the first iteration besides the samples
    (actions known to be safe, such as S0's, make the fallback rarer).
    """
    lo = np.asarray(low, dtype=np.float32)
    hi = np.asarray(high, dtype=np.float32)
    span = hi - lo
    centre = (lo + hi) / 2 if mean is None else np.clip(np.asarray(mean, dtype=np.float32), lo, hi)
    std = config.init_std * span
    best_safe: tuple[float, NDArray[np.float32], float] | None = None
    seen: list[tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float32]]] = []
    for iteration in range(config.iterations):
        samples = centre + std * rng.standard_normal((config.population, len(lo))).astype(
            np.float32
        )
        candidates = np.clip(samples, lo, hi)
        if iteration == 0 and anchors is not None:
            extra = np.clip(np.asarray(anchors, dtype=np.float32).reshape(-1, len(lo)), lo, hi)
            candidates = np.concatenate([candidates, extra])
        score, cost = (np.asarray(v, dtype=np.float64) for v in evaluate(candidates))
        safe = cost <= threshold
        seen.append((cost, score, candidates))
        if safe.any():
            safe_idx = np.flatnonzero(safe)
            i_best = int(safe_idx[np.argmax(score[safe_idx])])
            if best_safe is None or score[i_best] > best_safe[0]:
                best_safe = (float(score[i_best]), candidates[i_best], float(cost[i_best]))
            order = safe_idx[np.argsort(-score[safe_idx])]
        else:
            order = np.argsort(cost)
        elites = candidates[order[: config.elites]]
        centre = elites.mean(axis=0)
        std = np.maximum(elites.std(axis=0), config.min_std * span)
    if best_safe is not None:
        return CEMResult(best_safe[1].copy(), True, best_safe[0], best_safe[2])
    cost = np.concatenate([c for c, _, _ in seen])
    score = np.concatenate([s for _, s, _ in seen])
    candidates = np.concatenate([a for _, _, a in seen])
    i = int(np.argmin(cost))
    if config.fallback_tolerance > 0:
        near = np.flatnonzero(cost <= cost[i] + config.fallback_tolerance)
        i = int(near[np.argmax(score[near])])
    return CEMResult(candidates[i].copy(), False, float(score[i]), float(cost[i]))
