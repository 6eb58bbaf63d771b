"""What a submission from someone else may name, checked before anything of it runs.

A submission records, for every entry and seed, the task and the algorithm its numbers came
from (the entry's fields, each seed's summary and the ``spec`` of its recorded config).
``verify`` and ``leaderboard`` build those tasks and load those algorithms, and gymnasium
imports the module of a ``module:Task-vN`` id when it makes it: so before any import or
``gymnasium.make``, every task must be a registered task of this suite (an id of
:data:`envs.TASK_IDS`, compared as a string) and every algorithm a registered one
(:func:`benchmarks.algorithms.is_registered`, presets included). ``run`` still accepts
gymnasium's ``module:Task-vN`` ids: a user's own suite may bring its own task.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

from benchmarks.algorithms import algorithm_names, is_registered
from benchmarks.errors import suggest
from envs import TASK_IDS


def _named(submission: Mapping[str, Any]) -> Iterator[tuple[str, str, Any, Any]]:
    """``(where, what, task, algorithm)`` for every place the submission names both."""
    for entry in submission.get("entries", ()):
        where = f"{entry.get('variant')}/{entry.get('algorithm')}"
        yield where, "entry", entry.get("task"), entry.get("algorithm")
        for seed in entry.get("seeds", ()):
            at = f"{where}/seed-{seed.get('seed')}"
            summary = seed.get("summary") or {}
            yield at, "summary", summary.get("task"), summary.get("algorithm")
            spec = (seed.get("config") or {}).get("spec") or {}
            yield at, "recorded config", spec.get("task"), spec.get("algorithm")


def unregistered(submission: Mapping[str, Any]) -> str | None:
    """One line naming the first task or algorithm of ``submission`` that is not registered
    here, or None when it names only registered ones."""
    for where, what, task, algorithm in _named(submission):
        if not isinstance(task, str) or task not in TASK_IDS:
            return (
                f"{where}: its {what} names the task {task!r}, not a registered task of this "
                f"suite.{suggest(str(task), TASK_IDS)} Registered: {', '.join(TASK_IDS)}"
            )
        if not isinstance(algorithm, str) or not is_registered(algorithm):
            return (
                f"{where}: its {what} names the algorithm {algorithm!r}, not a registered "
                f"algorithm. Registered: {', '.join(algorithm_names())}"
            )
    return None
