"""Initial safe sets S0 of the continuous tasks (section 3: pairs known to be safe at the start).

GridWorld's S0 is a ``frozenset[int]`` of states (every action in them is safe, since its cost is
state-only). The continuous tasks describe S0 with the small objects below.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class StateBox:
    """S0 = {(s, a) : low <= s <= high componentwise, any action a}: every action is known safe."""

    low: tuple[float, ...]
    """Lower corner, one entry per observation dimension."""
    high: tuple[float, ...]
    """Upper corner, same length as ``low``."""

    def __post_init__(self) -> None:
        if len(self.low) != len(self.high) or not self.low:
            raise ValueError(
                f"initial_safe_set: low and high need the same non-zero length, got "
                f"{self.low!r} and {self.high!r}"
            )
        if any(lo > hi for lo, hi in zip(self.low, self.high, strict=True)):
            raise ValueError(f"initial_safe_set: low must be <= high, got {self.low} > {self.high}")

    def contains(self, state: ArrayLike) -> bool:
        """True when ``state`` (shape (d,)) lies in the box."""
        return bool(self.contains_rows(np.reshape(state, (1, -1)))[0])

    def contains_rows(self, states: ArrayLike) -> NDArray[np.bool_]:
        """Whether each row of ``states`` (N, d) lies in the box: (N,)."""
        x = np.asarray(states, dtype=np.float64)
        inside: NDArray[np.bool_] = np.all((x >= self.low) & (x <= self.high), axis=1)
        return inside

    @classmethod
    def coerce(cls, value: object, *, dim: int) -> StateBox:
        """A ``StateBox`` from a box or a pair ``(low, high)`` of length-``dim`` sequences."""
        if isinstance(value, StateBox):
            box = value
        else:
            try:
                corners: Any = value
                lower, upper = corners
                box = cls(tuple(map(float, lower)), tuple(map(float, upper)))
            except (TypeError, ValueError) as err:
                raise ValueError(
                    f"initial_safe_set must be a StateBox or a pair (low, high), got {value!r}"
                ) from err
        if len(box.low) != dim:
            raise ValueError(f"initial_safe_set must have dimension {dim}, got {len(box.low)}")
        return box


@dataclass(frozen=True)
class InitialActions:
    """S0 = {(s_1, a) : s_1 the state ``reset`` returns, max_i |a_i| <= radius} (B.3.4).

    These are candidates: B.3.4 admits a pair into S0 only once its observed cost is zero, and
    that check belongs to the algorithm, not to the task.
    """

    radius: float
    """Largest admitted action magnitude (infinity norm, in action units)."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.radius) and self.radius >= 0.0):
            raise ValueError(f"initial_safe_set radius must be finite and >= 0, got {self.radius}")

    def contains(self, action: Sequence[float] | np.ndarray) -> bool:
        """True when ``action`` (shape (2,)) is within ``radius`` in every component."""
        return bool(np.max(np.abs(np.asarray(action, dtype=np.float64))) <= self.radius)
