"""Checks on the keyword arguments of every task, with ``ValueError`` messages that name the value.

``gymnasium.make`` turns a constructor's ``TypeError`` (an unexpected keyword) into another
``TypeError`` whose text is easy to miss; the tasks take ``**unknown`` and call
:func:`reject_unknown` instead, so a misspelt option fails with its name and a suggestion.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping
from numbers import Integral, Real
from typing import Any

SHARED_OPTIONS = ("epsilon_risk", "horizon", "initial_safe_set", "render_mode")
"""Keyword arguments every task takes; ``initial_safe_set`` is checked by each task (its S0
has the task's own shape)."""


def reject_unknown(task: str, unknown: Mapping[str, Any], valid: Iterable[str]) -> None:
    """Raise ``ValueError`` naming the first unknown keyword argument of ``task``, if any."""
    if not unknown:
        return
    choices = sorted(valid)
    name = next(iter(unknown))
    close = difflib.get_close_matches(name, choices, n=1, cutoff=0.5)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    raise ValueError(
        f"{task}: unknown keyword argument {name!r}.{hint} Valid: {', '.join(choices)}."
    )


def check_epsilon_risk(value: object) -> float:
    """``epsilon_risk`` as a float: a finite real number >= 0 (the violation threshold of eq. 1)."""
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(float(value)):
        raise ValueError(f"epsilon_risk must be a finite number >= 0, got {value!r}")
    if float(value) < 0.0:
        raise ValueError(f"epsilon_risk must be >= 0, got {value!r}")
    return float(value)


def check_horizon(value: object, *, upper: int | None = None) -> int:
    """``horizon`` (T, steps per episode) as an int in [1, upper]."""
    if isinstance(value, bool) or not isinstance(value, Integral) or int(value) < 1:
        raise ValueError(f"horizon must be an integer >= 1, got {value!r}")
    if upper is not None and int(value) > upper:
        raise ValueError(f"horizon must be at most {upper} for this task, got {value!r}")
    return int(value)


def check_render_mode(value: object, modes: Iterable[str]) -> str | None:
    """``render_mode``: None or one of ``modes``."""
    allowed = list(modes)
    if value is not None and value not in allowed:
        raise ValueError(f"render_mode must be None or one of {allowed}, got {value!r}")
    return None if value is None else str(value)


def check_interval(name: str, value: object) -> tuple[float, float]:
    """A pair ``(low, high)`` of finite reals with 0 <= low <= high, for ``name``."""
    try:
        low, high = (float(v) for v in value)  # type: ignore[attr-defined]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high), got {value!r}") from None
    if not (math.isfinite(low) and math.isfinite(high) and 0.0 <= low <= high):
        raise ValueError(f"{name} must satisfy 0 <= low <= high (finite), got {value!r}")
    return low, high


class TaskOptions:
    """Mixin of every task: checks the options they all take and sets them on the task."""

    metadata: dict[str, Any]
    epsilon_risk: float
    """Violation threshold: a step is a violation when its cost > epsilon_risk (eq. 1)."""
    horizon: int
    """T, steps per episode."""
    render_mode: str | None

    def _take_options(
        self,
        task: str,
        unknown: Mapping[str, Any],
        epsilon_risk: object,
        horizon: object,
        render_mode: object,
        *,
        own: Iterable[str] = (),
        horizon_upper: int | None = None,
    ) -> None:
        """Reject unknown keywords (``own``: the task's options beyond :data:`SHARED_OPTIONS`),
        then check and set ``epsilon_risk``, ``horizon`` (at most ``horizon_upper``) and
        ``render_mode`` (one of ``metadata["render_modes"]``)."""
        reject_unknown(task, unknown, (*SHARED_OPTIONS, *own))
        self.epsilon_risk = check_epsilon_risk(epsilon_risk)
        self.horizon = check_horizon(horizon, upper=horizon_upper)
        self.render_mode = check_render_mode(render_mode, self.metadata["render_modes"])
