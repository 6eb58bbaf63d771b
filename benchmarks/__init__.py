"""Suites, runs, per-step MCAP recording, metrics, reports and the command line.

``benchmarks.open_run`` (:func:`benchmarks.own_loop.open_run`) opens a run folder for a
training loop of one's own; it is imported on first use, so the command line stays light.
"""

from typing import Any

# gymnasium loads gymnasium-robotics as a plugin at import, and gymnasium-robotics 1.2.x prints a
# two-line notice about its Adroit tasks' rewards to stderr. None of our tasks use Adroit, and
# the notice would break the command line's one-line error messages, so it is dropped here,
# before anything in this package imports gymnasium.
try:
    import farama_notifications

    farama_notifications.notifications.pop("gymnasium_robotics", None)
except ImportError:  # pragma: no cover - optional dependency of gymnasium
    pass


def __getattr__(name: str) -> Any:
    if name == "open_run":
        from benchmarks.own_loop import open_run

        return open_run
    raise AttributeError(f"module 'benchmarks' has no attribute {name!r}")


__all__ = ["open_run"]
