"""From a suite's settings to the config of the agent that runs: ``learnsees-deep``'s configs.

``learnsees-deep`` is one algorithm with three agents, each with its own frozen config:

* ``learnsees``: our LearnSEES (:class:`~learnsees.deep.config.LearnSEESConfig`), the agent of
  ``learnsees-deep`` and ``learnsees-deep@b34``;
* ``notebook``: the authors' notebooks (:class:`~learnsees.deep.notebook_config.NotebookConfig`),
  ``learnsees-deep@authors`` on ContinuousGridWorld-v1 and both CartPoles;
* ``safe_fqi``: the authors' PointGoal1 agent
  (:class:`~learnsees.deep.safe_fqi_config.SafeFQIConfig`), ``learnsees-deep@authors`` on
  PointGoal1.

The preset chooses the agent (its ``agent`` entry); the settings are the agent's preset for the
task, the named preset's settings over it, and a suite's ``[algorithms."<name>"]`` table over
both, every one by its field name, the cost model's fields among them (``cost_model`` names
its kind, :mod:`learnsees.deep.cost_settings`). A name that no setting of this run's agent or
cost model has is refused in one line that says whose setting it is.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from benchmarks.errors import UserError, suggest
from learnsees.deep.config import GENERIC_BOX, GENERIC_DISCRETE, PRESETS, LearnSEESConfig
from learnsees.deep.cost_settings import COST_SETTINGS
from learnsees.deep.notebook_config import NotebookConfig
from learnsees.deep.presets import NOTEBOOK_PRESETS, SAFE_FQI_PRESETS
from learnsees.deep.safe_fqi_config import SafeFQIConfig

AgentConfig = LearnSEESConfig | NotebookConfig | SafeFQIConfig

AGENT_CONFIGS: dict[str, type[AgentConfig]] = {
    "learnsees": LearnSEESConfig,
    "notebook": NotebookConfig,
    "safe_fqi": SafeFQIConfig,
}
"""Agent name -> its config class."""

AGENT_RUNS: dict[str, str] = {
    "learnsees": "learnsees-deep",
    "notebook": "learnsees-deep@authors on ContinuousGridWorld-v1 and the CartPoles",
    "safe_fqi": "learnsees-deep@authors on PointGoal1",
}
"""Agent name -> the runs it makes (for the errors)."""

COST_MODEL = "cost_model"
"""The suite's name of the cost model's kind."""


def agent_fields(agent: str) -> tuple[str, ...]:
    """The suite names of ``agent``'s own settings (its cost model's apart)."""
    return tuple(f.name for f in dataclasses.fields(AGENT_CONFIGS[agent])
                 if f.init and f.name != "cost")  # fmt: skip


def has_cost_model(agent: str) -> bool:
    """Whether ``agent`` learns with one of the cost models of
    :data:`~learnsees.deep.cost_settings.COST_SETTINGS`."""
    return "cost" in {f.name for f in dataclasses.fields(AGENT_CONFIGS[agent])}


def cost_fields(kind: str) -> tuple[str, ...]:
    """The suite names of the ``kind`` cost model's settings."""
    return tuple(f.name for f in dataclasses.fields(COST_SETTINGS[kind]) if f.init)


def preset_values(
    agent: str, task: str, *, discrete_actions: bool | None = None
) -> dict[str, Any]:
    """Every setting ``agent`` reads on ``task`` (and its cost model's), by name; other tasks
    get our generic preset of their action space (the authors' agents have none)."""
    tables = {"learnsees": PRESETS, "notebook": NOTEBOOK_PRESETS, "safe_fqi": SAFE_FQI_PRESETS}
    if task in tables[agent]:
        return dict(tables[agent][task])
    if agent != "learnsees":
        raise UserError(f"the {agent} agent has no settings for task {task!r}: it runs "
                        f"{AGENT_RUNS[agent]}")  # fmt: skip
    if discrete_actions is None:
        raise UserError(f"no LearnSEES preset for task {task!r}.{suggest(task, PRESETS)} "
                        f"Presets: {', '.join(PRESETS)}")  # fmt: skip
    return dict(GENERIC_DISCRETE if discrete_actions else GENERIC_BOX)


def configure(
    preset_settings: Mapping[str, Any],
    overrides: Mapping[str, Any],
    *,
    task: str,
    epsilon_risk: float,
    discrete_actions: bool | None = None,
) -> AgentConfig:
    """The resolved config of the agent ``preset_settings["agent"]`` chooses (ours without
    one): its preset for ``task``, ``preset_settings`` over it, ``overrides`` (a suite's table)
    over both; ValueError for a value out of range, UserError for a name this agent or its cost
    model has no setting of."""
    settings = dict(preset_settings)
    agent = str(settings.pop("agent", "learnsees"))
    if "agent" in overrides:
        raise UserError("'agent' is chosen by the preset, not set by a suite: "
                        f"{'; '.join(f'{a}: {runs}' for a, runs in AGENT_RUNS.items())}")
    values = {**preset_values(agent, task, discrete_actions=discrete_actions), **settings}
    kind = overrides.get(COST_MODEL, values.get(COST_MODEL))
    if has_cost_model(agent) and kind not in COST_SETTINGS:
        raise ValueError(f"{COST_MODEL} must be one of {', '.join(COST_SETTINGS)}, got "
                         f"{kind!r}.{suggest(str(kind), COST_SETTINGS)}")  # fmt: skip
    for name in overrides:
        refusal = inapplicable(name, agent, str(kind) if has_cost_model(agent) else None)
        if refusal is not None:
            raise UserError(refusal)
    return build(agent, {**values, **overrides}, epsilon_risk=epsilon_risk)


def build(agent: str, values: Mapping[str, Any], *, epsilon_risk: float) -> AgentConfig:
    """``agent``'s config from ``values`` (every one of its settings by name, a threshold None
    for the task's ``epsilon_risk``; names it has no setting of are left out)."""
    chosen = {name: values[name] for name in agent_fields(agent)}
    for name in ("threshold_start", "threshold_end"):
        if chosen[name] is None:
            chosen[name] = float(epsilon_risk)
    cls: Any = AGENT_CONFIGS[agent]
    if not has_cost_model(agent):
        config: AgentConfig = cls(**chosen)
        return config
    kind = str(values[COST_MODEL])
    cost = COST_SETTINGS[kind](**{n: values[n] for n in cost_fields(kind) if n in values})
    config = cls(**chosen, cost=cost)
    return config


def inapplicable(name: str, agent: str, kind: str | None) -> str | None:
    """Why the setting ``name`` is not one of this run's (``agent`` with the ``kind`` cost
    model, None: no cost model of that registry), or None when it is."""
    cost_names = () if kind is None else (COST_MODEL, *cost_fields(kind))
    if name in agent_fields(agent) or name in cost_names:
        return None
    if name == COST_MODEL:
        return (f"{COST_MODEL!r} is not a setting of the {agent} agent ({AGENT_RUNS[agent]}): "
                "its cost model is its own classifier ensemble (cost_members)")
    others = [a for a in AGENT_CONFIGS if a != agent and name in agent_fields(a)]
    if others:
        whose = " and ".join(f"the {a} agent ({AGENT_RUNS[a]})" for a in others)
        return f"{name!r} is a setting of {whose}, not of this run's agent ({agent})"
    kinds = [k for k in COST_SETTINGS if name in cost_fields(k)]
    if kinds:
        whose = ", ".join(kinds)
        return (f"{name!r} is a setting of the {whose} cost model, not of this run's "
                f"({COST_MODEL} = {kind!r})")
    if name == "action_rule":
        return ("'action_rule' is no setting: the authors' 'gated_random' rule is their "
                f"notebook agent, run as {AGENT_RUNS['notebook']}")
    known = [*agent_fields(agent), *((COST_MODEL, *cost_fields(kind)) if kind else ())]
    return (f"unknown option {name!r} for the {agent} agent of learnsees-deep."
            f"{suggest(name, known)} Known: {', '.join(sorted(known))}")
