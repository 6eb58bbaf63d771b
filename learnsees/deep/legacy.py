"""The flat config of ``learnsees-deep`` before each agent had its own, and the one mapping
between it and the agents' configs.

Until the split, the three agents shared one 77-field config. Runs made then recorded it
flat: ``run.json``'s ``algorithm_config`` (the preset's and the suite's fields, None for "the
task preset"), the resolved record on the log's ``/learnsees/config`` topic and the
checkpoint's ``config``. The log and the checkpoint still carry that flat record
(:func:`to_flat`), so a run writes the bytes it wrote before; ``run.json`` records the agent's
own config.

The mapping, both ways:

* names: every field of an agent's config and of its cost model's config
  (:mod:`learnsees.deep.cost_settings`) is the flat field of the same name; the safe_fqi
  agent's cost members are as wide as its critics (flat ``cost_hidden`` = ``hidden``);
* the agent: flat ``agent = "safe_fqi"`` is the safe_fqi agent, flat
  ``action_rule = "gated_random"`` the notebook agent, any other record ours;
* the flat fields an agent does not read hold a fixed value in its records
  (:data:`FLAT_DEFAULTS`, then the agent's :data:`AGENT_FLAT`; a cost model's settings of a
  kind the run did not use: its task preset's, else :data:`FLAT_DEFAULTS`). :func:`from_flat`
  refuses a record where one of them holds another value: no agent ran it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from learnsees.deep.configure import (
    COST_MODEL,
    AgentConfig,
    agent_fields,
    build,
    cost_fields,
    has_cost_model,
    preset_values,
)
from learnsees.deep.cost_settings import COST_SETTINGS

FLAT_DEFAULTS: dict[str, Any] = {
    "agent": "learnsees", "cost_model": None, "uncertainty": None, "alpha_start": None,
    "alpha_end": None, "threshold_start": None, "threshold_end": None, "outside_set": None,
    "stop_at_second_violation": True, "epsilon_p_start": None, "epsilon_p_end": None,
    "unexplored_std": 0.0, "visited_starts": False, "penalty": None, "adaptive_penalty": False,
    "penalty_lr": 0.0, "penalty_target": 0.0, "penalty_max": 50.0, "gamma": 0.99,
    "target_in_set": False, "batch_size": None, "learning_rate": 0.001, "tau": 0.005,
    "hidden": (64, 64), "buffer_size": 100000, "learning_starts": 500, "train_every": 1,
    "gradient_steps": 1, "ucb_weight_start": 0.0, "ucb_weight_end": 0.0, "cem_population": 64,
    "cem_elites": 6, "cem_iterations": 2, "cem_fallback_tolerance": 0.0, "target_samples": 4,
    "s0_episodes": 0, "s0_steps": 0, "cost_members": 5, "cost_hidden": (64, 64),
    "cost_gradient_steps": 50, "cost_update_rows": 1, "state_only_cost": False, "grid_size": 20,
    "gp_lengthscale": 1.0, "gp_noise_variance": 0.1, "torch_threads": 1, "figures": True,
    "action_rule": "in_set", "epsilon_p_schedule": "linear", "epsilon_p_decay": 1.0,
    "alpha_schedule": "linear", "alpha_decay": 1.0, "cost_at_arrival": False,
    "gp_update": "pooled", "cost_update_per_step": False, "stop_after_risky_pair": False,
    "stop_pair_alpha": 0.1, "scale_observations": True, "q_optimizer": "adam",
    "q_loss": "huber", "q_grad_clip": "norm", "q_grad_clip_max": 10.0,
    "replay_without_replacement": False, "bootstrap_terminal": False, "anneal_steps": 0,
    "epsilon_decay_steps": 0, "warmup_steps": 0, "reward_std": 0.0, "reward_ema": 0.01,
    "penalty_ema": 0.05, "soft_set_weight": 2.0, "aleatoric_sigma": False,
    "target_cem_population": 256, "target_cem_elites": 64, "target_cem_iterations": 3,
    "target_cem_noise": 0.05, "frozen_target_norm": False,
}  # fmt: skip
"""The flat fields in their order, each with the value the old config gave it where no preset
did (None: every preset did)."""

FLAT_FIELDS = tuple(FLAT_DEFAULTS)
"""The 77 flat fields, in the order the records list them."""

AGENT_FLAT: dict[str, dict[str, Any]] = {
    "learnsees": {},
    "notebook": {"action_rule": "gated_random", "outside_set": "stop"},
    "safe_fqi": {
        "agent": "safe_fqi", "cost_model": "classifier", "uncertainty": "std",
        "outside_set": "least_ucb", "stop_at_second_violation": False, "adaptive_penalty": True,
        "cem_fallback_tolerance": 0.1, "cost_gradient_steps": 100, "cost_update_rows": 1000,
    },
}  # fmt: skip
"""Per agent, the flat fields it does not read whose value in its records is not
:data:`FLAT_DEFAULTS`' (what its old preset chain left there)."""

_COST_NAMES = frozenset(name for kind in COST_SETTINGS for name in cost_fields(kind))


def own_fields(config: AgentConfig) -> dict[str, Any]:
    """The flat fields ``config`` holds: its agent's settings and its cost model's."""
    values = {name: getattr(config, name) for name in agent_fields(config.agent)}
    cost = getattr(config, "cost", None)
    if cost is not None:
        values[COST_MODEL] = cost.cost_model
        values.update({name: getattr(cost, name) for name in cost_fields(cost.cost_model)})
    if config.agent == "safe_fqi":  # a tuple of its own, as the flat config held (the
        # checkpoint's pickle would otherwise refer to hidden's)
        values["cost_hidden"] = tuple(int(width) for width in config.hidden)
    return values


def to_flat(
    config: AgentConfig, task: str, *, discrete_actions: bool | None = None
) -> dict[str, Any]:
    """The flat record of a run of ``config`` on ``task``: what the log's config topic and the
    checkpoint hold (the fields in :data:`FLAT_FIELDS`' order)."""
    preset = preset_values(config.agent, task, discrete_actions=discrete_actions)
    flat = {**FLAT_DEFAULTS, **AGENT_FLAT[config.agent]}
    flat.update({name: value for name, value in preset.items() if name in _COST_NAMES})
    flat.update(own_fields(config))
    missing = [name for name, value in flat.items() if value is None]
    if missing:
        raise AssertionError(f"flat record without {', '.join(missing)}")
    return flat


def agent_of(flat: Mapping[str, Any]) -> str:
    """Which agent a flat record is of (the module docstring)."""
    if flat.get("agent") == "safe_fqi":
        return "safe_fqi"
    if flat.get("action_rule") == "gated_random":
        return "notebook"
    return "learnsees"


def from_flat(
    flat: Mapping[str, Any], task: str | None = None, *, discrete_actions: bool | None = None
) -> AgentConfig:
    """The agent config of a resolved flat record (a checkpoint's ``config``, the log's
    config topic); ValueError where a field the agent does not read holds another value than
    its records do (the module docstring). A record of a run made before one of its agent's
    fields existed lacks it: the field takes the agent's preset for ``task``, as the flat
    config's resolution did (a missing field and no ``task``: ValueError)."""
    agent = agent_of(flat)
    unknown = sorted(set(flat) - set(FLAT_FIELDS) - _COST_NAMES)  # a newer cost model's
    if unknown:
        raise ValueError(f"not a flat learnsees-deep config: unknown field {unknown[0]!r}")
    values = dict(flat)
    missing = [name for name in agent_fields(agent) if name not in flat]
    if missing:
        if task is None:
            raise ValueError(f"flat config without {', '.join(missing)} and no task to fill it")
        preset = preset_values(agent, task, discrete_actions=discrete_actions)
        values = {**preset, **values}
    config = build(agent, values, epsilon_risk=0.0)  # the record's thresholds are resolved
    read = own_fields(config)
    kind_fields = _COST_NAMES if has_cost_model(agent) else frozenset()
    fixed = {**FLAT_DEFAULTS, **AGENT_FLAT[agent]}
    for name in FLAT_FIELDS:
        if name in read or name in kind_fields:
            continue
        if name in flat and flat[name] != fixed[name]:
            raise ValueError(f"flat config field {name} = {flat[name]!r} is not read by the "
                             f"{agent} agent, whose records hold {fixed[name]!r}")  # fmt: skip
    if agent == "safe_fqi" and tuple(flat.get("cost_hidden") or ()) != config.hidden:
        raise ValueError("agent 'safe_fqi' needs cost_hidden = hidden (SF 318)")
    return config


