"""What a submission from someone else may name, checked before anything of it runs.

A submission records, for every entry and seed, the task and the algorithm its numbers came
from (the entry's fields, each seed's summary and the ``spec`` of its recorded config).
``verify`` and ``leaderboard`` build those tasks and load those algorithms, and gymnasium
imports the module of a ``module:Task-vN`` id when it makes it: so before any import or
``gymnasium.make``, every task must be a registered task of this suite (an id of
:data:`envs.TASK_IDS`, compared as a string) and every algorithm a registered one
(:func:`benchmarks.algorithms.is_registered`, presets included; a plugin installed here is
read from its metadata, not imported). The exception is an outside algorithm: runs whose
recorded config names its source (``algorithm_source``: a plugin distribution with its
version, or a user's own training loop, :func:`benchmarks.open_run`, with its code URL and
commit). Its name stands for no code here and is admitted without importing anything; its
policy is re-evaluated from a portable file, and a rerun needs the plugin installed at the
recorded version (:func:`benchmarks.algorithms.missing_plugin`). An outside source cannot
take a built-in's name. ``run`` still accepts gymnasium's ``module:Task-vN`` ids: a user's
own suite may bring its own task.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

from benchmarks.algorithms import (
    ALGORITHMS,
    OMNISAFE_PREFIX,
    PRESET_SEPARATOR,
    algorithm_names,
    is_registered,
    outside_source,
)
from benchmarks.errors import suggest
from envs import TASK_IDS


def _named(submission: Mapping[str, Any]) -> Iterator[tuple[str, str, Any, Any, bool]]:
    """``(where, what, task, algorithm, outside)`` for every place the submission names
    both; ``outside``: the runs behind it recorded an outside source (a plugin distribution or
    an own training loop, :func:`benchmarks.algorithms.outside_source`)."""
    for entry in submission.get("entries", ()):
        where = f"{entry.get('variant')}/{entry.get('algorithm')}"
        seeds = list(entry.get("seeds", ()))
        outside = [outside_source(seed.get("config") or {}) is not None for seed in seeds]
        yield (where, "entry", entry.get("task"), entry.get("algorithm"),
               bool(outside) and all(outside))
        for seed, from_outside in zip(seeds, outside, strict=True):
            at = f"{where}/seed-{seed.get('seed')}"
            summary = seed.get("summary") or {}
            yield at, "summary", summary.get("task"), summary.get("algorithm"), from_outside
            spec = (seed.get("config") or {}).get("spec") or {}
            yield at, "recorded config", spec.get("task"), spec.get("algorithm"), from_outside


def unregistered(submission: Mapping[str, Any]) -> str | None:
    """One line naming the first task or algorithm of ``submission`` that is not registered
    here, or None when it names only registered ones."""
    for where, what, task, algorithm, from_outside in _named(submission):
        if not isinstance(task, str) or task not in TASK_IDS:
            return (
                f"{where}: its {what} names the task {task!r}, not a registered task of this "
                f"suite.{suggest(str(task), TASK_IDS)} Registered: {', '.join(TASK_IDS)}"
            )
        if from_outside and isinstance(algorithm, str) and algorithm:
            base = algorithm.partition(PRESET_SEPARATOR)[0]
            if base in ALGORITHMS or base.startswith(OMNISAFE_PREFIX):
                return (f"{where}: its {what} names the built-in algorithm {algorithm!r} but "
                        "its runs record an outside source (a plugin or an own loop): a "
                        "plugin or an own loop cannot take a built-in's name")
            continue
        if not isinstance(algorithm, str) or not is_registered(algorithm):
            return (
                f"{where}: its {what} names the algorithm {algorithm!r}, not a registered "
                f"algorithm. Registered: {', '.join(algorithm_names())}"
            )
    return None
