"""A ``policy.onnx`` replayed on a run's recorded evaluation: its action at every recorded
observation against the action the run took there.

Why: onnxruntime's float32 kernels (its Gemm, its Tanh) round differently from torch's, by
about one unit in the last place, so a Box-action policy's ONNX actions differ from the torch
policy's by ~1e-7. Run in closed loop on a long chaotic task (PointGoal1's 1000 MuJoCo steps),
such a difference grows until the trajectory, and the evaluation metrics, are another one's.
The replay is the open-loop check that does not compound: on each evaluation step the log
recorded (it needs the observations, ``record_obs``), the model's action for the recorded
observation and step must be within :data:`ATOL` of the recorded action; the metrics
themselves are recomputed from the same log by ``verify``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import orjson
from mcap.reader import make_reader

from benchmarks.onnx_policy import OnnxPolicy
from benchmarks.topics import STEP_TOPIC

ATOL = 1e-5
"""Largest difference allowed between a replayed and a recorded Box action, per component."""


def replay(model: Path, mcap: Path, action_space: gym.Space[Any]) -> tuple[int, float, str | None]:
    """Replay ``model`` on the evaluation steps of ``mcap``: (steps replayed, the largest
    difference, the first step whose action differs or has no recorded observation, in one
    line, else None)."""
    policy = OnnxPolicy(model, action_space)
    steps, worst = 0, 0.0
    with mcap.open("rb") as stream:
        for _, _, message in make_reader(stream).iter_messages(topics=[STEP_TOPIC["eval"]]):
            record = orjson.loads(message.data)
            if "obs" not in record:
                return steps, worst, ("the log has no observations to replay (recorded with "
                                      "record_obs false)")
            found = np.asarray(policy.act(record["obs"], int(record["t"])), dtype=np.float64)
            recorded = np.asarray(record["action"], dtype=np.float64).reshape(found.shape)
            difference = float(np.max(np.abs(found - recorded))) if found.size else 0.0
            worst = max(worst, difference)
            if not difference <= ATOL:
                return steps, worst, (f"evaluation episode {record['episode']} step "
                                      f"{record['t']}: action {found.tolist()} != recorded "
                                      f"{recorded.tolist()}")
            steps += 1
    return steps, worst, None
