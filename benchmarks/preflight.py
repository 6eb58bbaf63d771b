"""Check a whole suite before anything is written: tasks, task kwargs, algorithms, options.

Each distinct (task, task_kwargs) is built once with ``gymnasium.make`` (a wrong id gets
gymnasium's own "did you mean"), each algorithm name is resolved, its suite options are applied
to its config dataclass, and the algorithm is asked whether it supports the task. The first
problem is raised as a one-line UserError.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

from benchmarks.algorithms import TaskContext, get_algorithm, make_config
from benchmarks.errors import UserError
from benchmarks.run import discrete_actions, epsilon_risk_of, make_task
from benchmarks.suite import RunSpec


def check_specs(specs: Sequence[RunSpec]) -> None:
    """Raise UserError for the first run of ``specs`` that could not start."""
    envs: dict[str, Any] = {}
    risks: dict[str, float] = {}
    checked: set[tuple[str, str, str]] = set()
    try:
        for spec in specs:
            env_key = spec.task + json.dumps(dict(spec.task_kwargs), sort_keys=True, default=str)
            if env_key not in envs:
                env = make_task(spec)
                envs[env_key] = env
                risks[env_key] = epsilon_risk_of(env, spec.task)
            env = envs[env_key]
            options = json.dumps(dict(spec.overrides), sort_keys=True, default=str)
            key = (env_key, spec.algorithm, options)
            if key in checked:
                continue
            checked.add(key)
            entry = get_algorithm(spec.algorithm)
            make_config(
                entry,
                dict(spec.overrides),
                task=TaskContext(spec.task, risks[env_key], discrete_actions(env)),
            )
            reason = entry.unsupported(env)
            if reason:
                raise UserError(f"{spec.algorithm} cannot run on {spec.task}: {reason}")
    finally:
        for env in envs.values():
            env.close()
