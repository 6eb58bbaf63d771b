"""The algorithm registry and the protocol every algorithm follows.

A registry for data only: a name maps to the import path of an :class:`AlgorithmEntry`, so the
command line starts without importing torch or OmniSafe. Dispatch stays visible in
:func:`benchmarks.run.execute_run`.

Contract between the runner and an algorithm:

* the runner builds the task, wraps it in the step recorder (``benchmarks.recorder``), and calls
  ``entry.make(config, env, seed)`` to get an :class:`Agent`;
* ``agent.train(env, budget)`` steps only through that wrapped env until ``env.exhausted``
  (the recorder enforces the budget: with ``train_steps`` the last allowed step comes back
  truncated; with ``train_episodes`` the episode count). An agent that runs a fixed schedule
  of its own (the authors' grid loop counts its episodes of no step; ActSafe its exploration
  and exploitation episodes) may return earlier with ``agent.schedule_complete`` True;
  otherwise returning before the budget is spent is an error. Algorithms never write metrics;
* ``agent.save(path)`` writes the final policy checkpoint; ``entry.load(path, env)`` gives it
  back as a :class:`Policy` that the runner's evaluator (and ``verify``) run for
  ``eval_episodes`` episodes.

Plugins (DESIGN 10): an installed distribution adds algorithms through the entry-point group
``learnsees_bench.algorithms`` (:mod:`benchmarks.plugins`); their names resolve here after the
built-ins', from metadata alone until the algorithm is loaded.

Presets (DESIGN 9): an algorithm may carry named, whole sets of its settings. A suite names one
as ``<algorithm>@<preset>`` (``learnsees@authors``); the preset's settings for the run's task
come first, a suite's ``[algorithms."<algorithm>@<preset>"]`` table overrides fields on top, and
the resolved config is recorded as always. The full name is the run folder's, the board row's
and ``verify``'s.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cache
from importlib import metadata
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym

from benchmarks.errors import UserError, suggest
from benchmarks.plugins import PluginRef, discover, load_plugin, source_record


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


PRESET_SEPARATOR = "@"


@dataclass(frozen=True)
class TaskContext:
    """What a preset may depend on: the run's task and its violation threshold."""

    task: str
    """The task id (``learnsees/GridWorld-v1``)."""
    epsilon_risk: float
    """The task's epsilon_risk for this run (its default or the suite's task_kwargs)."""
    discrete_actions: bool | None = None
    """Whether the task's actions are Discrete (None: not known where the context is made)."""


@dataclass(frozen=True)
class Preset:
    """A named set of an algorithm's settings, chosen as ``<algorithm>@<name>``."""

    summary: str
    """One line: where the settings come from (for errors and ``--help``)."""
    settings: Callable[[TaskContext], Mapping[str, Any]]
    """The config fields for a task; a UserError for a task the preset has no settings for."""


def task_table(name: str, table: Mapping[str, Mapping[str, Any]]) -> Callable[..., Any]:
    """``Preset.settings`` from a table task id -> fields (a preset defined per task)."""

    def settings(context: TaskContext) -> Mapping[str, Any]:
        if context.task not in table:
            raise UserError(
                f"preset {name!r} has no settings for task {context.task!r}."
                f"{suggest(context.task, table)} Its tasks: {', '.join(table)}"
            )
        return table[context.task]

    return settings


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
    presets: Mapping[str, Preset] = field(default_factory=dict)
    """Named sets of settings, chosen as ``<name>@<preset>``."""
    preset: str | None = None
    """The chosen preset (set by :func:`get_algorithm` for a ``<name>@<preset>`` name)."""
    portable: Callable[[Any, gym.Env], Any] | None = None
    """``portable(policy, env)``: the loaded final policy as a
    :class:`benchmarks.onnx_export.Portable` (a torch module of the observation, and of t where
    the policy uses it), written as ``policy.onnx`` after the evaluation; a one-line reason
    (a str) where the policy is no function of (observation, t), recorded instead. None: the
    checkpoint is already data (a table) and nothing is written."""
    configure: Callable[[Mapping[str, Any], Mapping[str, Any], TaskContext], Any] | None = None
    """``configure(preset_settings, overrides, task)``: the config of an algorithm that builds
    it itself (one whose preset chooses among config classes, ``learnsees-deep``), from the
    chosen preset's settings for the task ({} without a preset) and a suite's overrides;
    ValueError for a bad value, UserError for a bad name. None: ``config_cls(**settings)``."""
    checkpoint_every: int | Callable[[Any], int] | None = None
    """Training-state checkpoints (:mod:`benchmarks.checkpoint`) every this many iterations of
    the agent's training loop by default (or a function of the run's ``RunSpec`` giving it: an
    episode of one task takes a thousand times as long as one of another), chosen so
    that saving costs at most 2% of a run's time (``benchmarks/perf/checkpoint_overhead.py``);
    a suite's ``checkpoint_every`` overrides it. None: the algorithm keeps none, and
    ``run --resume`` starts an unfinished run of it again from step 0 (:attr:`resume_refusal`
    says why)."""
    resume_refusal: str = "its training loop keeps no training-state checkpoints"
    """Why an algorithm with ``checkpoint_every = None`` cannot continue a run (one line)."""
    task_knowledge: Callable[[Any], tuple[str, ...]] = lambda config: ()
    """What a run with ``config`` takes from the task beyond its steps (its known transition
    model, its cost function), recorded in ``run.json``; () for an algorithm that learns from
    the steps alone."""


# name -> "module:attribute" of an AlgorithmEntry. `omnisafe:<Algo>` is resolved by prefix.
ALGORITHMS: dict[str, str] = {
    "random": "baselines.random_policy:ENTRY",
    "learnsees": "learnsees.tabular.agent:ENTRY",
    "linear-search": "baselines.linear_search:ENTRY",
    "learnsees-deep": "learnsees.deep.agent:ENTRY",
    "dqn": "baselines.dqn:ENTRY",
    "actsafe": "baselines.actsafe:ENTRY",
}
OMNISAFE_PREFIX = "omnisafe:"
OMNISAFE_ENTRY = "baselines.omnisafe_runner:entry_for"


def plugins() -> dict[str, PluginRef]:
    """The plugin algorithms installed here (:func:`benchmarks.plugins.discover`), by name,
    none of them imported; a name clash with a built-in or between plugins is a UserError."""
    return discover(tuple(ALGORITHMS.items()))


def algorithm_names() -> list[str]:
    """Registered names (built-ins, then plugins), for help texts and suggestions."""
    return [*ALGORITHMS, "omnisafe:<Algo>", *plugins()]


OWN_LOOP_KIND = "own loop"
"""``algorithm_source.kind`` of a run made by a user's own loop (:func:`benchmarks.open_run`)."""


def is_own_loop(config: Mapping[str, Any]) -> bool:
    """Whether a run's ``run.json`` (``config``) says an own training loop made it: its
    policy is re-evaluated from its saved TorchScript (:mod:`benchmarks.torch_policy`), and
    nothing of the loop can be imported or re-run here."""
    source = config.get("algorithm_source")
    return isinstance(source, Mapping) and source.get("kind") == OWN_LOOP_KIND


PLUGIN_KIND = "plugin"
"""``algorithm_source.kind`` of a plugin run (:func:`benchmarks.plugins.source_record`)."""


def outside_source(config: Mapping[str, Any]) -> Mapping[str, Any] | None:
    """A run's recorded ``algorithm_source`` when the algorithm came from outside this package
    (a plugin distribution or an own loop), else None (a built-in)."""
    source = config.get("algorithm_source")
    if isinstance(source, Mapping) and source.get("kind") in (PLUGIN_KIND, OWN_LOOP_KIND):
        return source
    return None


def missing_plugin(config: Mapping[str, Any]) -> str | None:
    """For a plugin run whose distribution is not installed here at the version it recorded:
    what is missing and the ``pip install <dist>==<version>`` that brings it (this package
    never installs anything); None when it is installed at that version, or the run is not a
    plugin's."""
    source = config.get("algorithm_source")
    if not isinstance(source, Mapping) or source.get("kind") != PLUGIN_KIND:
        return None
    dist, version = str(source.get("distribution")), str(source.get("version"))
    try:
        here: str | None = metadata.version(dist)
    except metadata.PackageNotFoundError:
        here = None
    if here == version:
        return None
    found = "not installed here" if here is None else f"installed here at version {here}"
    return (f"its algorithm comes from the plugin distribution {dist} {version}, {found}: "
            f"pip install {dist}=={version}")


def algorithm_source(name: str) -> dict[str, Any] | None:
    """``run.json``'s ``algorithm_source`` for the algorithm ``name`` (presets included):
    the plugin's distribution, version, URL and commit (:func:`benchmarks.plugins.source_record`);
    None for a built-in, whose run.json stays as it always was."""
    base = name.partition(PRESET_SEPARATOR)[0]
    ref = None if base in ALGORITHMS or base.startswith(OMNISAFE_PREFIX) else plugins().get(base)
    return None if ref is None else source_record(ref)


def get_algorithm(name: str) -> AlgorithmEntry:
    """Resolve an algorithm name (``<algorithm>`` or ``<algorithm>@<preset>``), with a
    suggestion when it or its preset is unknown."""
    base, separator, preset = name.partition(PRESET_SEPARATOR)
    entry = _base_entry(base)
    if not separator:
        return entry
    if preset not in entry.presets:
        known = ", ".join(f"{base}@{p}" for p in entry.presets) or f"none: use {base!r}"
        raise UserError(
            f"unknown preset {preset!r} of algorithm {base!r}.{suggest(preset, entry.presets)} "
            f"Its presets: {known}"
        )
    return dataclasses.replace(entry, name=name, preset=preset)


def preset_names(name: str) -> list[str]:
    """The full names of an algorithm's presets (``learnsees@authors``); imports its module."""
    return [f"{name}{PRESET_SEPARATOR}{p}" for p in _base_entry(name).presets]


def _base_entry(name: str) -> AlgorithmEntry:
    installed = plugins()  # first: a plugin that clashes with a built-in is refused
    if name.startswith(OMNISAFE_PREFIX):
        factory = _import(OMNISAFE_ENTRY)
        entry: AlgorithmEntry = factory(name[len(OMNISAFE_PREFIX) :])
        return entry
    if name in installed:
        plugin: AlgorithmEntry = load_plugin(installed[name])
        return dataclasses.replace(plugin, name=name)
    if name not in ALGORITHMS:
        raise UserError(
            f"unknown algorithm {name!r}.{suggest(name, [*ALGORITHMS, *installed])} "
            f"Known: {', '.join(algorithm_names())}"
        )
    resolved: AlgorithmEntry = _import(ALGORITHMS[name])
    return resolved


def make_config(
    entry: AlgorithmEntry, overrides: dict[str, Any], *, task: TaskContext | None = None
) -> Any:
    """The algorithm's config: its preset's settings for ``task`` (when ``entry`` names a
    preset), then a suite's ``overrides``; unknown fields are named."""
    if entry.configure is not None:
        if task is None:
            raise UserError(f"{entry.name}: its config needs the run's task to resolve")
        settings = {} if entry.preset is None else entry.presets[entry.preset].settings(task)
        try:
            return entry.configure(settings, overrides, task)
        except (TypeError, ValueError) as exc:
            raise UserError(f"invalid option for algorithm {entry.name!r}: {exc}") from exc
    fields = {f.name for f in dataclasses.fields(entry.config_cls)}
    if entry.preset is not None:
        if task is None:
            raise UserError(f"{entry.name}: a preset needs the run's task to resolve")
        overrides = {**entry.presets[entry.preset].settings(task), **overrides}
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


def is_registered(name: str) -> bool:
    """Whether ``name`` is a registered algorithm, decided without importing any module the
    name itself points to: the base name must be a key of :data:`ALGORITHMS`,
    ``omnisafe:<Algo>`` with ``<Algo>`` in OmniSafe's own algorithm list, or a plugin installed
    here (:func:`plugins`, read from metadata); a preset (``name@preset``) of a built-in must be
    one of the registered entry's ``presets``. A plugin's module is not imported to answer, so
    its presets are checked when the algorithm is loaded (a run, a re-evaluation).

    The one place that decides what a submission from someone else may name (see
    :mod:`benchmarks.admission`): only registered modules are imported to answer. Where such a
    module is not installed here (:func:`is_installed`: OmniSafe absent, a verifier that runs
    ``policy.onnx`` alone), the part it would check (OmniSafe's list, the preset) cannot be,
    and a well-formed name of the registered base is admitted: nothing of it is imported, and
    its seeds are re-evaluated from their ``policy.onnx``.
    """
    base, separator, preset = name.partition(PRESET_SEPARATOR)
    if base.startswith(OMNISAFE_PREFIX):
        algo = base[len(OMNISAFE_PREFIX) :]
        if not algo.isidentifier():
            return False
        if not is_installed(base):
            return not separator or preset.isidentifier()
        if algo not in _omnisafe_algorithms():
            return False
    elif base in plugins():
        return True
    elif base not in ALGORITHMS:
        return False
    if not separator:
        return True
    if not is_installed(base):
        return preset.isidentifier()
    presets = getattr(get_algorithm(base), "presets", None) or {}
    return preset in presets


def is_installed(name: str) -> bool:
    """Whether the algorithm ``name`` (presets included) can be loaded here, decided without
    importing it: a built-in's module and an ``omnisafe:`` name's OmniSafe are found on the
    path (``importlib.util.find_spec``), a plugin is installed (its metadata). ``verify`` then
    re-evaluates a run of an algorithm that is not from its ``policy.onnx``."""
    base = name.partition(PRESET_SEPARATOR)[0]
    if base.startswith(OMNISAFE_PREFIX):
        modules = [OMNISAFE_ENTRY.partition(":")[0], "omnisafe"]
    elif base in ALGORITHMS:
        modules = [ALGORITHMS[base].partition(":")[0]]
    else:
        return base in plugins()
    try:
        return all(importlib.util.find_spec(module) is not None for module in modules)
    except (ImportError, ValueError):  # a parent package that is absent or not a package
        return False


@cache
def _omnisafe_algorithms() -> frozenset[str]:
    """OmniSafe's algorithm names (its ``ALGORITHM2TYPE``), through the registered runner."""
    return frozenset(_import(OMNISAFE_ENTRY.partition(":")[0] + ":ALGORITHM2TYPE"))
