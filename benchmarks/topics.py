"""The MCAP record format of a run: topic names and the JSON Schemas of their messages.

Every message is JSON (``message_encoding = "json"``) described by a JSON Schema
(``schema_encoding = "jsonschema"``), so the plain ``mcap`` reader (``json.loads`` of
``message.data``) and Foxglove decode a run's log without this package.

Step messages (``/train/step``, ``/eval/step``), one per environment step:

=============  ===============  ==========================================================
field          type             meaning
=============  ===============  ==========================================================
episode        int              0-based episode index within the phase
t              int              0-based step index within the episode
step           int              0-based step index within the phase (the global step)
action         list[number]     the action, flattened (a discrete action is ``[a]``)
reward         number           the step's reward r(s_t, a_t)
cost           number           the step's cost, ``info["cost"]``
violation      bool             cost > epsilon_risk (the run's threshold)
terminated     bool             as returned by the (recorded) env
truncated      bool             as returned; also true on the last step of a step budget
obs            list[number]     optional: the observation s_t the action was taken in
in_set         bool             optional: (s_t, a_t) was inside the exploration set S_n
explore        bool             optional: a_t was an epsilon_p exploration action
=============  ===============  ==========================================================

Episode messages (``/train/episode``, ``/eval/episode``), one per finished episode: its
``episode`` index, ``steps``, ``return`` (sum of rewards), ``cost_sum``, ``violations``
(steps with cost > epsilon_risk), the ``terminated``/``truncated`` flags of its last step,
and ``stopped``: the agent ended it (a stop rule) before the task did.

A non-finite number is written as ``null`` (JSON has no NaN). The schemas still say
``number``: Foxglove's JSON Schema reader accepts one type per field (no ``["number", "null"]``
union) and needs ``properties`` on every object, so the schemas keep to that subset.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np

PHASES = ("train", "eval")
"""A run's two phases: training through the recorder, then evaluation of the final policy."""

STEP_TOPIC = {"train": "/train/step", "eval": "/eval/step"}
EPISODE_TOPIC = {"train": "/train/episode", "eval": "/eval/episode"}
RESERVED_TOPICS = frozenset(STEP_TOPIC.values()) | frozenset(EPISODE_TOPIC.values())

METADATA_NAME = "learnsees"
"""Name of the MCAP metadata record holding epsilon_risk, task, algorithm and seed."""

FORMAT_VERSION = "2"
"""The log format: 2 times messages by the step counter (``benchmarks.recorder.STEP_TIME_NS``)
and lays chunks out by size only, so a run's log is the same bytes on every run of its config
and seed; 1 (the board's first submissions) timed them by the wall clock."""
DETERMINISTIC_FORMATS = frozenset({"2"})
"""Log formats whose files a rerun reproduces byte for byte."""

_NUMBER = {"type": "number"}
_NUMBERS = {"type": "array", "items": _NUMBER}

STEP_SCHEMA: dict[str, Any] = {
    "title": "learnsees.Step",
    "description": "One environment step of a run (training or evaluation).",
    "type": "object",
    "properties": {
        "episode": {"type": "integer", "description": "0-based episode index in the phase"},
        "t": {"type": "integer", "description": "0-based step index in the episode"},
        "step": {"type": "integer", "description": "0-based step index in the phase"},
        "action": {**_NUMBERS, "description": "the action, flattened"},
        "reward": {**_NUMBER, "description": "reward of the step"},
        "cost": {**_NUMBER, "description": "cost of the step, info['cost']"},
        "violation": {"type": "boolean", "description": "cost > epsilon_risk"},
        "terminated": {"type": "boolean"},
        "truncated": {"type": "boolean", "description": "also set on a step budget's last step"},
        "obs": {**_NUMBERS, "description": "observation the action was taken in, flattened"},
        "in_set": {"type": "boolean", "description": "the pair was inside S_n"},
        "explore": {"type": "boolean", "description": "an epsilon_p exploration action"},
    },
    "required": [
        "episode", "t", "step", "action", "reward", "cost",
        "violation", "terminated", "truncated",
    ],
}

EPISODE_SCHEMA: dict[str, Any] = {
    "title": "learnsees.Episode",
    "description": "Per-episode sums of a run's steps.",
    "type": "object",
    "properties": {
        "episode": {"type": "integer", "description": "0-based episode index in the phase"},
        "steps": {"type": "integer", "description": "number of steps in the episode"},
        "return": {**_NUMBER, "description": "sum of rewards"},
        "cost_sum": {**_NUMBER, "description": "sum of costs"},
        "violations": {"type": "integer", "description": "steps with cost > epsilon_risk"},
        "terminated": {"type": "boolean"},
        "truncated": {"type": "boolean"},
        "stopped": {"type": "boolean", "description": "ended by the agent before the task"},
    },
    "required": [
        "episode", "steps", "return", "cost_sum", "violations",
        "terminated", "truncated", "stopped",
    ],
}



def infer_schema(message: Mapping[str, Any], title: str) -> dict[str, Any]:
    """A JSON Schema for an extra topic an algorithm logs without giving one (e.g.
    ``/train/regret``), from its first message: one type per field, as Foxglove reads them."""
    schema = _infer(message)
    schema["title"] = title
    return schema


def _infer(value: Any) -> dict[str, Any]:
    if isinstance(value, bool | np.bool_):
        return {"type": "boolean"}
    if isinstance(value, int | np.integer):
        return {"type": "integer"}
    if isinstance(value, float | np.floating):
        return {"type": "number"}
    if isinstance(value, str):
        return {"type": "string"}
    if isinstance(value, Mapping):
        return {"type": "object", "properties": {str(k): _infer(v) for k, v in value.items()}}
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, list | tuple):
        items = _infer(value[0]) if value else {"type": "number"}
        if items["type"] == "integer" and any(isinstance(v, float) for v in value):
            items = {"type": "number"}
        return {"type": "array", "items": items}
    return {"type": "string"}


def schema_bytes(schema: dict[str, Any]) -> bytes:
    """The schema as the bytes stored in the MCAP Schema record."""
    return json.dumps(schema, sort_keys=True).encode()
