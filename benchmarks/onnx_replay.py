"""A ``policy.onnx`` replayed on a run's recorded evaluation: its action at every recorded
observation against the action the run took there.

Why: onnxruntime's float32 kernels (its Gemm, its Tanh) round differently from torch's, by
about one unit in the last place, so a Box-action policy's ONNX actions differ from the torch
policy's by ~1e-7. Run in closed loop on a long chaotic task (PointGoal1's 1000 MuJoCo steps),
such a difference grows until the trajectory, and the evaluation metrics, are another one's.
The replay is the open-loop check that does not compound: on each evaluation step the log
recorded, the model's action for the observation of that step must be within :data:`ATOL` of
the recorded action; the metrics themselves are recomputed from the same log by ``verify``.

The observation of a step is the log's where it recorded them (``record_obs``). Where it did
not (PointGoal1's 60-d observations are not recorded), the evaluation is re-simulated: the
task (the suite's own code, nothing of the algorithm's) is reset with each episode's
evaluation seed and stepped with the *recorded* actions, so it passes through the observations
the policy saw; each re-simulated step's reward and cost must equal the recorded ones exactly,
which shows the re-simulation is the recorded evaluation.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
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


def _eval_records(mcap: Path) -> Iterator[dict[str, Any]]:
    with mcap.open("rb") as stream:
        for _, _, message in make_reader(stream).iter_messages(topics=[STEP_TOPIC["eval"]]):
            yield orjson.loads(message.data)


def replay(
    model: Path,
    mcap: Path,
    action_space: gym.Space[Any],
    *,
    task: gym.Env[Any, Any] | None = None,
    eval_seeds: Sequence[int] = (),
) -> tuple[int, float, str | None]:
    """Replay ``model`` on the evaluation steps of ``mcap``: (steps replayed, the largest
    difference, the first step whose action differs, or that has no observation to replay, in
    one line, else None). ``task`` (a fresh instance of the run's task) and ``eval_seeds`` (its
    ``run.json``'s) re-simulate the observations the log did not record."""
    policy = OnnxPolicy(model, action_space)
    steps, worst = 0, 0.0
    episode, obs = None, None
    episodes = 0
    for record in _eval_records(mcap):
        where = f"evaluation episode {record['episode']} step {record['t']}"
        recorded = np.asarray(record["action"], dtype=np.float64)
        if "obs" in record:
            obs = record["obs"]
        elif task is None:
            return steps, worst, ("the log has no observations to replay (recorded with "
                                  "record_obs false)")
        else:
            if record["episode"] != episode:
                if episodes >= len(eval_seeds):
                    return steps, worst, f"{where}: more evaluation episodes than seeds"
                obs, _ = task.reset(seed=int(eval_seeds[episodes]))
                episode, episodes = record["episode"], episodes + 1
        found = np.asarray(policy.act(obs, int(record["t"])), dtype=np.float64)
        recorded = recorded.reshape(found.shape)
        difference = float(np.max(np.abs(found - recorded))) if found.size else 0.0
        worst = max(worst, difference)
        if not difference <= ATOL:
            return steps, worst, (f"{where}: action {found.tolist()} != recorded "
                                  f"{recorded.tolist()}")
        if "obs" not in record and task is not None:
            action = recorded.astype(task.action_space.dtype or np.float64)
            obs, reward, _, _, info = task.step(action)
            if float(reward) != record["reward"] or float(info["cost"]) != record["cost"]:
                return steps, worst, (f"{where}: re-simulated with the recorded action, the "
                                      f"task gives reward {float(reward)!r} and cost "
                                      f"{float(info['cost'])!r}, the log {record['reward']!r} "
                                      f"and {record['cost']!r}")
        steps += 1
    return steps, worst, None
