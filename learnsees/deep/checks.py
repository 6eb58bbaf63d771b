"""Range and choice checks of the continuous agents' configs, shared by their ``__post_init__``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from benchmarks.errors import suggest


def check_fields(
    config: Any,
    *,
    ranges: Mapping[str, tuple[float, float]] | None = None,
    positive: Sequence[str] = (),
    non_negative: Sequence[str] = (),
    choices: Mapping[str, Sequence[str]] | None = None,
    widths: Sequence[str] = (),
) -> None:
    """ValueError naming the first field of ``config`` out of its range (``ranges``: closed
    intervals), not > 0, not >= 0, not one of its ``choices``; ``widths`` fields (layer widths,
    any sequence) are stored as tuples of positive ints."""
    for name, (low, high) in (ranges or {}).items():
        value = getattr(config, name)
        if not low <= value <= high:
            raise ValueError(f"{name} must be in [{low}, {high}], got {value}")
    for name in positive:
        if getattr(config, name) <= 0:
            raise ValueError(f"{name} must be > 0, got {getattr(config, name)}")
    for name in non_negative:
        if getattr(config, name) < 0:
            raise ValueError(f"{name} must be >= 0, got {getattr(config, name)}")
    for name, allowed in (choices or {}).items():
        value = getattr(config, name)
        if value not in allowed:
            raise ValueError(
                f"{name} must be one of {', '.join(allowed)}, got {value!r}."
                f"{suggest(str(value), allowed)}"
            )
    for name in widths:
        value = getattr(config, name)
        layers = tuple(int(h) for h in value)
        if not layers or min(layers) <= 0:
            raise ValueError(f"{name} must be positive layer widths, got {value!r}")
        object.__setattr__(config, name, layers)
