"""Suite files (TOML, DESIGN section 6) validated into frozen dataclasses, and their runs.

.. code-block:: toml

    name = "gridworld"
    seeds = [0, 1, 2]            # or seeds = 10 for 0..9
    eval_episodes = 100          # default 100

    [[runs]]
    task = "learnsees/GridWorld-v0"
    task_kwargs = { epsilon_risk = 0.75 }
    algorithms = ["learnsees", "linear-search"]
    train_episodes = 1000        # or train_steps = 819200; exactly one of the two
    # optional: seeds, eval_episodes (override the suite's), record_obs (true/false: record
    # observations whatever their size), label (names the task folder instead of task_kwargs),
    # checkpoint_every (training-state checkpoints every N episodes or epochs of the agent's
    # loop, for run --resume; default: the algorithm's own, see benchmarks.checkpoint)

    [runs.overrides.learnsees]   # optional, this group only, over [algorithms.learnsees]
    start_distribution = "uniform"

    [algorithms.learnsees]       # optional overrides of an algorithm's config, by field name
    ucb_coefficient = 20.0

Every key is checked: an unknown one is an error that names it and suggests the closest
known key. :func:`expand` turns a suite into one :class:`RunSpec` per (group, algorithm, seed).

Run folders: ``<out>/<task folder>/<algorithm>/seed-<k>/``; the task folder is the task id with
``/`` replaced by ``__``, followed by ``+<label>``, or by ``+key=value`` for each task kwarg,
so two groups of one task with different kwargs never share a folder.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from benchmarks.algorithms import Budget
from benchmarks.errors import UserError, suggest
from envs import NAVIGATION_TASK_IDS

DEFAULT_EVAL_EPISODES = 100

_SUITE_KEYS = ("name", "description", "seeds", "eval_episodes", "runs", "algorithms")
_GROUP_KEYS = (
    "task", "task_kwargs", "algorithms", "train_episodes", "train_steps",
    "seeds", "eval_episodes", "overrides", "record_obs", "label", "checkpoint_every",
)
_LABEL = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._=,-]*$")
_UNSAFE_FOLDER_CHARS = re.compile(r"[^A-Za-z0-9._=,+@-]")


@dataclass(frozen=True)
class RunGroup:
    """One ``[[runs]]`` table: a task, its algorithms and their shared budget."""

    task: str
    """Registered gymnasium id, e.g. ``learnsees/GridWorld-v0``."""
    algorithms: tuple[str, ...]
    """Algorithm names (``benchmarks.algorithms``), each run with every seed."""
    budget: Budget
    """Training budget of every run of the group."""
    task_kwargs: Mapping[str, Any] = field(default_factory=dict)
    """Keyword arguments of ``gymnasium.make``."""
    seeds: tuple[int, ...] | None = None
    """Seeds of this group; None: the suite's."""
    eval_episodes: int | None = None
    """Evaluation episodes of this group; None: the suite's."""
    overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """Per algorithm, config fields set for this group only (over the suite's)."""
    record_obs: bool | None = None
    """Record observations (True/False); None: when they have at most 16 numbers."""
    label: str | None = None
    """Task folder suffix naming this group's variant; None: derived from task_kwargs."""
    checkpoint_every: int | None = None
    """Training-state checkpoints every this many iterations of the agent's loop; None: the
    algorithm's default (:mod:`benchmarks.checkpoint`)."""


@dataclass(frozen=True)
class Suite:
    """A validated suite file."""

    name: str
    """Suite name, used in reports."""
    seeds: tuple[int, ...]
    """Seeds every run group uses unless it sets its own."""
    runs: tuple[RunGroup, ...]
    """The ``[[runs]]`` groups, in file order."""
    eval_episodes: int = DEFAULT_EVAL_EPISODES
    """Evaluation episodes of the final policy, per run."""
    algorithms: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """Per algorithm, config fields set for every run of it."""
    description: str = ""
    """Free text."""


@dataclass(frozen=True)
class RunSpec:
    """Everything one run needs; ``execute_run`` turns it into a run folder."""

    task: str
    """Registered gymnasium id."""
    algorithm: str
    """Algorithm name."""
    seed: int
    """Run seed; every random stream of the run derives from it."""
    budget: Budget
    """Training budget."""
    eval_episodes: int = DEFAULT_EVAL_EPISODES
    """Evaluation episodes of the final policy."""
    task_kwargs: Mapping[str, Any] = field(default_factory=dict)
    """Keyword arguments of ``gymnasium.make``."""
    overrides: Mapping[str, Any] = field(default_factory=dict)
    """Algorithm config fields set by the suite."""
    record_obs: bool | None = None
    """Record observations; None: when they have at most 16 numbers."""
    label: str | None = None
    """Task folder suffix; None: derived from task_kwargs."""
    suite: str = ""
    """Name of the suite the run belongs to."""
    checkpoint_every: int | None = field(default=None, compare=False)
    """Training-state checkpoints every this many iterations of the agent's loop (None: the
    algorithm's default). How a run is executed, not what it records: not in :meth:`to_dict`
    (``run.json``'s spec), so it changes neither a run's identity nor its bytes."""

    @property
    def task_folder(self) -> str:
        """``learnsees__GridWorld-v0`` or ``learnsees__GridWorld-v0+epsilon_risk=0.75``."""
        base = self.task.replace("/", "__")
        if self.label is not None:
            return f"{base}+{self.label}"
        if not self.task_kwargs:
            return base
        kwargs = self.task_kwargs
        parts = [f"{key}={_folder_value(kwargs[key])}" for key in sorted(kwargs)]
        return _UNSAFE_FOLDER_CHARS.sub("_", base + "+" + "+".join(parts))

    @property
    def relative_dir(self) -> Path:
        """``<task folder>/<algorithm>/seed-<k>``."""
        algorithm = _UNSAFE_FOLDER_CHARS.sub("_", self.algorithm)
        return Path(self.task_folder) / algorithm / f"seed-{self.seed}"

    def run_dir(self, out_dir: str | Path) -> Path:
        """The run folder under ``out_dir``."""
        return Path(out_dir) / self.relative_dir

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (``run.json``); :meth:`from_dict` reads it back."""
        return {
            "task": self.task,
            "algorithm": self.algorithm,
            "seed": self.seed,
            "train_episodes": self.budget.train_episodes,
            "train_steps": self.budget.train_steps,
            "eval_episodes": self.eval_episodes,
            "task_kwargs": dict(self.task_kwargs),
            "overrides": dict(self.overrides),
            "record_obs": self.record_obs,
            "label": self.label,
            "suite": self.suite,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RunSpec:
        """Inverse of :meth:`to_dict`."""
        return cls(
            task=data["task"],
            algorithm=data["algorithm"],
            seed=int(data["seed"]),
            budget=Budget(
                train_episodes=data.get("train_episodes"), train_steps=data.get("train_steps")
            ),
            eval_episodes=int(data.get("eval_episodes", DEFAULT_EVAL_EPISODES)),
            task_kwargs=dict(data.get("task_kwargs") or {}),
            overrides=dict(data.get("overrides") or {}),
            record_obs=data.get("record_obs"),
            label=data.get("label"),
            suite=data.get("suite", ""),
        )


def _folder_value(value: Any) -> str:
    if isinstance(value, list | tuple):
        return ",".join(_folder_value(v) for v in value)
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


# -- loading and validation -------------------------------------------------------------------


def load_suite(path: str | Path) -> Suite:
    """Read and validate a suite file; every problem is a one-line UserError."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"{path}: no such suite file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{path}: malformed TOML: {exc}") from None
    return parse_suite(data, source=str(path))


def parse_suite(data: Mapping[str, Any], *, source: str = "suite") -> Suite:
    """Validate the parsed TOML of a suite."""
    _check_keys(data, _SUITE_KEYS, source, "the suite")
    name = data.get("name")
    if not isinstance(name, str) or not name.strip():
        raise UserError(f"{source}: 'name' must be a non-empty string")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise UserError(f"{source}: 'description' must be a string")
    if "seeds" not in data:
        raise UserError(f"{source}: 'seeds' is missing (a list of seeds, or a count)")
    seeds = _seeds(data["seeds"], source, "seeds")
    eval_episodes = _positive_int(
        data.get("eval_episodes", DEFAULT_EVAL_EPISODES), source, "eval_episodes"
    )
    algorithms = _overrides(data.get("algorithms", {}), source, "algorithms")
    runs = data.get("runs")
    if not isinstance(runs, list) or not runs:
        raise UserError(f"{source}: no [[runs]] tables (a suite needs at least one)")
    groups = tuple(_group(run, source, f"runs[{i}]") for i, run in enumerate(runs))
    used = {name for group in groups for name in group.algorithms}
    for algorithm in algorithms:
        if algorithm not in used:
            raise UserError(
                f"{source}: [algorithms.{algorithm}] sets options for an algorithm no run "
                f"uses.{suggest(algorithm, used)}"
            )
    return Suite(
        name=name,
        seeds=seeds,
        runs=groups,
        eval_episodes=eval_episodes,
        algorithms=algorithms,
        description=description,
    )


def _group(data: Any, source: str, where: str) -> RunGroup:
    if not isinstance(data, dict):
        raise UserError(f"{source}: {where} must be a table")
    _check_keys(data, _GROUP_KEYS, source, where)
    task = data.get("task")
    if not isinstance(task, str) or not task:
        raise UserError(f"{source}: {where}.task must be a task id string")
    algorithms = data.get("algorithms")
    if (
        not isinstance(algorithms, list)
        or not algorithms
        or not all(isinstance(a, str) and a for a in algorithms)
    ):
        raise UserError(f"{source}: {where}.algorithms must be a non-empty list of names")
    if len(set(algorithms)) != len(algorithms):
        raise UserError(f"{source}: {where}.algorithms lists a name twice")
    has_episodes, has_steps = "train_episodes" in data, "train_steps" in data
    if has_episodes == has_steps:
        raise UserError(f"{source}: {where} must set exactly one of train_episodes, train_steps")
    budget_key = "train_episodes" if has_episodes else "train_steps"
    value = _positive_int(data[budget_key], source, f"{where}.{budget_key}")
    budget = Budget(**{budget_key: value})
    task_kwargs = data.get("task_kwargs", {})
    if not isinstance(task_kwargs, dict):
        raise UserError(f"{source}: {where}.task_kwargs must be a table")
    _check_finite(task_kwargs, source, f"{where}.task_kwargs")
    seeds = _seeds(data["seeds"], source, f"{where}.seeds") if "seeds" in data else None
    eval_episodes = (
        _positive_int(data["eval_episodes"], source, f"{where}.eval_episodes")
        if "eval_episodes" in data
        else None
    )
    overrides = _overrides(data.get("overrides", {}), source, f"{where}.overrides")
    for algorithm in overrides:
        if algorithm not in algorithms:
            raise UserError(
                f"{source}: {where}.overrides.{algorithm} is for an algorithm this group does "
                f"not run.{suggest(algorithm, algorithms)}"
            )
    record_obs = data.get("record_obs")
    if record_obs is not None and not isinstance(record_obs, bool):
        raise UserError(f"{source}: {where}.record_obs must be true or false")
    checkpoint_every = (
        _positive_int(data["checkpoint_every"], source, f"{where}.checkpoint_every")
        if "checkpoint_every" in data
        else None
    )
    label = data.get("label")
    if label is not None and (not isinstance(label, str) or not _LABEL.match(label)):
        raise UserError(
            f"{source}: {where}.label must be letters, digits and . _ = , - "
            f"(it names a folder), got {label!r}"
        )
    return RunGroup(
        task=task,
        algorithms=tuple(algorithms),
        budget=budget,
        task_kwargs=task_kwargs,
        seeds=seeds,
        eval_episodes=eval_episodes,
        overrides=overrides,
        record_obs=record_obs,
        label=label,
        checkpoint_every=checkpoint_every,
    )


def _check_keys(data: Mapping[str, Any], known: tuple[str, ...], source: str, where: str) -> None:
    for key in data:
        if key not in known:
            raise UserError(
                f"{source}: unknown key {key!r} in {where}.{suggest(key, known)} "
                f"Known: {', '.join(known)}"
            )


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _positive_int(value: Any, source: str, where: str) -> int:
    if not _is_int(value) or value <= 0:
        raise UserError(f"{source}: {where} must be a positive integer, got {value!r}")
    return int(value)


def _seeds(value: Any, source: str, where: str) -> tuple[int, ...]:
    if _is_int(value):
        if value <= 0:
            raise UserError(
                f"{source}: {where} = {value} is not a positive count (seeds = N means 0..N-1)"
            )
        return tuple(range(value))
    if not isinstance(value, list) or not value:
        raise UserError(f"{source}: {where} must be a positive count or a non-empty list")
    for seed in value:
        if not _is_int(seed) or seed < 0:
            raise UserError(f"{source}: {where} must hold non-negative integers, got {seed!r}")
    if len(set(value)) != len(value):
        raise UserError(f"{source}: {where} lists a seed twice")
    return tuple(int(seed) for seed in value)


def _overrides(value: Any, source: str, where: str) -> dict[str, dict[str, Any]]:
    if not isinstance(value, dict):
        raise UserError(f"{source}: {where} must be a table of tables ([{where}.<name>])")
    for name, table in value.items():
        if not isinstance(table, dict):
            raise UserError(f"{source}: {where}.{name} must be a table of config fields")
        _check_finite(table, source, f"{where}.{name}")
    return {name: dict(table) for name, table in value.items()}


def _check_finite(table: Mapping[str, Any], source: str, where: str) -> None:
    for key, value in table.items():
        if isinstance(value, float) and not math.isfinite(value):
            raise UserError(f"{source}: {where}.{key} must be finite, got {value}")


# -- expansion --------------------------------------------------------------------------------


def expand(suite: Suite) -> list[RunSpec]:
    """One RunSpec per (group, algorithm, seed), in file order; folder clashes are errors."""
    specs: list[RunSpec] = []
    owner: dict[Path, int] = {}
    for index, group in enumerate(suite.runs):
        seeds = group.seeds if group.seeds is not None else suite.seeds
        eval_episodes = (
            group.eval_episodes if group.eval_episodes is not None else suite.eval_episodes
        )
        for algorithm in group.algorithms:
            overrides = {
                **_implied_overrides(algorithm, group.task),
                **suite.algorithms.get(algorithm, {}),
                **group.overrides.get(algorithm, {}),
            }
            for seed in seeds:
                spec = RunSpec(
                    task=group.task,
                    algorithm=algorithm,
                    seed=seed,
                    budget=group.budget,
                    eval_episodes=eval_episodes,
                    task_kwargs=dict(group.task_kwargs),
                    overrides=overrides,
                    record_obs=group.record_obs,
                    label=group.label,
                    suite=suite.name,
                    checkpoint_every=group.checkpoint_every,
                )
                folder = spec.relative_dir
                if folder in owner:
                    raise UserError(
                        f"runs[{owner[folder]}] and runs[{index}] both write {folder}: give one "
                        "of them a different label"
                    )
                owner[folder] = index
                specs.append(spec)
    return specs


def _implied_overrides(algorithm: str, task: str) -> dict[str, Any]:
    """Config fields a suite sets unless it says otherwise; written into the run's spec, so a
    recorded config keeps the value it ran with when the field's default is for old records.

    ``omnisafe:<Algo>`` on a Safety-Gymnasium task (PointGoal1 and its family):
    ``safety_gymnasium_resets = true``, OmniSafe's own resets (docs/omnisafe.md); runs recorded
    before the field existed lack it and rerun with its default, false, as they ran.
    """
    if algorithm.startswith("omnisafe:") and task in NAVIGATION_TASK_IDS:
        return {"safety_gymnasium_resets": True}
    return {}


def task_named(task: str, names: Sequence[str]) -> bool:
    """Whether the task id ``task`` is one of ``names``, each an id
    (``learnsees/CostCartPole-v0``) or a name without the namespace (``CostCartPole-v0``);
    True for every task when ``names`` is empty."""
    return not names or task in names or task.split("/", 1)[-1] in names


def check_task_names(names: Sequence[str], known: Sequence[str], *, missing: str) -> None:
    """UserError for the first of ``names`` (``--task``, see :func:`task_named`) that names
    none of the ``known`` task ids; ``missing`` says where it was looked for."""
    for name in names:
        if not any(task_named(task, [name]) for task in known):
            raise UserError(
                f"--task {name!r} {missing}.{suggest(name, known)} Its tasks: {', '.join(known)}"
            )


def check_algorithm_names(names: Sequence[str], known: Sequence[str], *, missing: str) -> None:
    """UserError for the first of ``names`` (``--algorithm``) not among the ``known``
    algorithms; ``missing`` says where it was looked for."""
    for name in names:
        if name not in known:
            raise UserError(
                f"--algorithm {name!r} {missing}.{suggest(name, known)} "
                f"Its algorithms: {', '.join(known)}"
            )


def check_seed_names(seeds: Sequence[int], known: Sequence[int], *, missing: str) -> None:
    """UserError for the first of ``seeds`` (``--seed``) not among the ``known`` seeds;
    ``missing`` says where it was looked for."""
    for seed in seeds:
        if seed not in known:
            raise UserError(f"--seed {seed} {missing}. Its seeds: {', '.join(map(str, known))}")


def select(
    specs: list[RunSpec],
    *,
    tasks: Sequence[str] = (),
    algorithms: Sequence[str] = (),
    seeds: Sequence[int] = (),
) -> list[RunSpec]:
    """The runs of ``specs`` on one of ``tasks``, with one of ``algorithms`` and one of ``seeds``
    (each empty: all).

    A task is named by its id (``learnsees/CostCartPole-v0``) or without the namespace
    (``CostCartPole-v0``). A name that matches no run of the suite is a UserError.
    """

    check_task_names(tasks, sorted({spec.task for spec in specs}),
                     missing="is not a task of this suite")  # fmt: skip
    check_algorithm_names(algorithms, sorted({spec.algorithm for spec in specs}),
                          missing="is not an algorithm of this suite")  # fmt: skip
    check_seed_names(seeds, sorted({spec.seed for spec in specs}),
                     missing="is not a seed of this suite")  # fmt: skip
    return [
        spec
        for spec in specs
        if task_named(spec.task, tasks)
        and (not algorithms or spec.algorithm in algorithms)
        and (not seeds or spec.seed in seeds)
    ]

