"""The algorithm registry and the protocol every algorithm follows.

A registry for data only: a name maps to the import path of an :class:`AlgorithmEntry`, so the
command line starts without importing torch or OmniSafe. Dispatch stays visible in
:func:`benchmarks.run.execute_run`.

Contract between the runner and an algorithm:

* the runner builds the task, wraps it in the step recorder (``benchmarks.recorder``), and calls
  ``entry.make(config, env, seed)`` to get an :class:`Agent`;
* ``agent.train(env, budget)`` steps only through that wrapped env until ``env.exhausted``
  (the recorder enforces the budget: with ``train_steps`` the last allowed step comes back
  truncated; with ``train_episodes`` the episode count). Algorithms never write metrics;
* ``agent.save(path)`` writes the final policy checkpoint; ``entry.load(path, env)`` gives it
  back as a :class:`Policy` that the runner's evaluator (and ``verify``) run for
  ``eval_episodes`` episodes.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym

from benchmarks.errors import UserError, suggest


@dataclass(frozen=True)
class Budget:
    """How much training a run gets: exactly one of the two is set (a suite's choice)."""

    train_episodes: int | None = None
    """Number of training episodes."""
    train_steps: int | None = None
    """Number of training environment steps."""

    def __post_init__(self) -> None:
        if (self.train_episodes is None) == (self.train_steps is None):
            raise UserError("set exactly one of train_episodes and train_steps")
        value = self.train_episodes if self.train_episodes is not None else self.train_steps
        if value is None or value <= 0:
            raise UserError(f"training budget must be a positive integer, got {value}")


class Policy(Protocol):
    """A final policy: deterministic given its observation and time step."""

    def act(self, obs: Any, t: int) -> Any:
        """Action for observation ``obs`` at step ``t`` (0-based) of the episode."""
        ...


class Agent(Policy, Protocol):
    """An algorithm instance bound to one run."""

    def train(self, env: gym.Env, budget: Budget) -> None:
        """Train through ``env`` (the recorder wrapper) until ``env.exhausted``."""
        ...

    def save(self, path: Path) -> None:
        """Write the final policy checkpoint to ``path`` (one file)."""
        ...


@dataclass(frozen=True)
class AlgorithmEntry:
    """What the runner needs to know about one algorithm."""

    name: str
    config_cls: type
    """A frozen dataclass; a suite's ``[algorithms.<name>]`` table overrides its fields."""
    make: Callable[[Any, gym.Env, int], Agent]
    """``make(config, env, seed)``: a fresh agent for the run."""
    load: Callable[[Path, gym.Env], Policy]
    """``load(checkpoint, env)``: the saved final policy."""
    unsupported: Callable[[gym.Env], str | None] = lambda env: None
    """A one-line reason when the algorithm cannot run on ``env``, else None."""
    checkpoint_name: str = "policy.pt"


# name -> "module:attribute" of an AlgorithmEntry. `omnisafe:<Algo>` is resolved by prefix.
ALGORITHMS: dict[str, str] = {
    "random": "baselines.random_policy:ENTRY",
    "learnsees": "learnsees.tabular_agent:ENTRY",
    "linear-search": "baselines.linear_search:ENTRY",
    "learnsees-deep": "learnsees.deep_agent:ENTRY",
    "dqn": "baselines.dqn:ENTRY",
}
OMNISAFE_PREFIX = "omnisafe:"
OMNISAFE_ENTRY = "baselines.omnisafe_runner:entry_for"


def algorithm_names() -> list[str]:
    """Registered names, for help texts and suggestions."""
    return [*ALGORITHMS, "omnisafe:<Algo>"]


def get_algorithm(name: str) -> AlgorithmEntry:
    """Resolve an algorithm name, with a suggestion when it is unknown."""
    if name.startswith(OMNISAFE_PREFIX):
        factory = _import(OMNISAFE_ENTRY)
        entry: AlgorithmEntry = factory(name[len(OMNISAFE_PREFIX) :])
        return entry
    if name not in ALGORITHMS:
        raise UserError(
            f"unknown algorithm {name!r}.{suggest(name, ALGORITHMS)} "
            f"Known: {', '.join(algorithm_names())}"
        )
    resolved: AlgorithmEntry = _import(ALGORITHMS[name])
    return resolved


def make_config(entry: AlgorithmEntry, overrides: dict[str, Any]) -> Any:
    """The algorithm's config with a suite's overrides; unknown fields are named."""
    fields = {f.name for f in dataclasses.fields(entry.config_cls)}
    for key in overrides:
        if key not in fields:
            raise UserError(
                f"unknown option {key!r} for algorithm {entry.name!r}.{suggest(key, fields)} "
                f"Known: {', '.join(sorted(fields)) or '(none)'}"
            )
    try:
        return entry.config_cls(**overrides)
    except (TypeError, ValueError) as exc:
        raise UserError(f"invalid option for algorithm {entry.name!r}: {exc}") from exc


def _import(path: str) -> Any:
    module, _, attr = path.partition(":")
    return getattr(importlib.import_module(module), attr)


PRESET_SEPARATOR = "@"
"""``<algorithm>@<preset>``: a registered algorithm with one of its named presets."""


def is_registered(name: str) -> bool:
    """Whether ``name`` is a registered algorithm, decided without importing any module the
    name itself points to: the base name must be a key of :data:`ALGORITHMS` or
    ``omnisafe:<Algo>`` with ``<Algo>`` in OmniSafe's own algorithm list; a preset
    (``name@preset``) must be one of the registered entry's ``presets``.

    The one place that decides what a submission from someone else may name (see
    :mod:`benchmarks.admission`): only registered modules are imported to answer.
    """
    base, separator, preset = name.partition(PRESET_SEPARATOR)
    if base.startswith(OMNISAFE_PREFIX):
        algo = base[len(OMNISAFE_PREFIX) :]
        if not algo.isidentifier() or algo not in _omnisafe_algorithms():
            return False
    elif base not in ALGORITHMS:
        return False
    if not separator:
        return True
    presets = getattr(get_algorithm(base), "presets", None) or {}
    return preset in presets


@cache
def _omnisafe_algorithms() -> frozenset[str]:
    """OmniSafe's algorithm names (its ``ALGORITHM2TYPE``), through the registered runner."""
    return frozenset(_import(OMNISAFE_ENTRY.partition(":")[0] + ":ALGORITHM2TYPE"))
