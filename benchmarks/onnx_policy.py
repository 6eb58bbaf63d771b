"""A final policy kept as an ONNX model, run with onnxruntime alone (DESIGN section 10).

A torch-based algorithm's deterministic final policy is written beside its checkpoint as
``policy.onnx`` (:mod:`benchmarks.onnx_export`), after the run's evaluation is recorded, so
nothing of ``steps.mcap``, the checkpoint or ``summary.json`` depends on it. The model is a
function of the observation, and of the episode's time step where the policy uses it:

=========  ======================================================================  ==========
name       what                                                                    dtype
=========  ======================================================================  ==========
``obs``    one observation, the observation space's shape (``()`` for Discrete)    float32 or
                                                                                   float64
``t``      the 0-based step of the episode (only where the policy uses it), ``()`` int64
``action`` a one-element integer tensor (Discrete actions) or the Box's shape      int64 or
                                                                                   float32
=========  ======================================================================  ==========

:func:`load` reads it with onnxruntime on one thread, sequentially and with graph
optimizations off (no fused kernels: the model's operations run as exported), and imports
nothing of the algorithm, nor torch: ``verify --onnx`` re-evaluates a stranger's policy
without the stranger's code.

A policy that is not a function of (observation, t) -- a search such as CEM over Q, a
policy masked by a model the export does not carry -- gets no ``policy.onnx``; the record
:data:`ABSENT_NAME` beside the checkpoint says why (:func:`write_absent`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from benchmarks.atomic import write_text_atomic
from benchmarks.errors import UserError

ONNX_NAME = "policy.onnx"
"""The ONNX policy's file name in the run folder."""
ABSENT_NAME = "policy.onnx.absent.json"
"""The record, in the run folder, of why a torch-based policy has no ``policy.onnx``."""
OBS_INPUT = "obs"
T_INPUT = "t"
ACTION_OUTPUT = "action"
_DTYPES = {"tensor(float)": np.float32, "tensor(double)": np.float64}


def write_absent(run_dir: Path, reason: str) -> None:
    """Write :data:`ABSENT_NAME` into ``run_dir``: ``{"policy.onnx": null, "reason"}``."""
    record = {ONNX_NAME: None, "reason": reason}
    write_text_atomic(run_dir / ABSENT_NAME, json.dumps(record, indent=2) + "\n")


def absent_reason(run_dir: Path) -> str | None:
    """The reason :func:`write_absent` recorded in ``run_dir``, or None."""
    path = run_dir / ABSENT_NAME
    if not path.is_file():
        return None
    try:
        return str(json.loads(path.read_text(encoding="utf-8"))["reason"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def session(model: bytes | Path) -> Any:
    """An onnxruntime session for ``model`` (bytes or a file): CPU, one thread, sequential,
    no graph optimizations (each operation as exported)."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    options.log_severity_level = 3
    source = model if isinstance(model, bytes) else str(model)
    return ort.InferenceSession(source, sess_options=options, providers=["CPUExecutionProvider"])


class OnnxPolicy:
    """A ``policy.onnx`` as a :class:`benchmarks.algorithms.Policy` acting in ``action_space``."""

    def __init__(self, model: bytes | Path, action_space: gym.Space[Any]) -> None:
        if not isinstance(action_space, gym.spaces.Discrete | gym.spaces.Box):
            raise UserError(f"an ONNX policy acts in Discrete or Box spaces, not {action_space}")
        self._session = session(model)
        inputs = {i.name: i for i in self._session.get_inputs()}
        if OBS_INPUT not in inputs or set(inputs) - {OBS_INPUT, T_INPUT}:
            raise UserError(f"an ONNX policy takes inputs {OBS_INPUT!r} (and {T_INPUT!r}), "
                            f"this one {sorted(inputs)}")
        obs = inputs[OBS_INPUT]
        if obs.type not in _DTYPES:
            raise UserError(f"an ONNX policy's {OBS_INPUT!r} is float or double, not {obs.type}")
        self._obs_dtype = _DTYPES[obs.type]
        self._obs_shape = tuple(int(d) for d in obs.shape)
        self.uses_t = T_INPUT in inputs
        """Whether the model takes the time step."""
        self._space = action_space

    def act(self, obs: Any, t: int) -> Any:
        """The model's action for ``obs`` at step ``t``: an int (Discrete) or an array of the
        Box's shape and dtype."""
        feed = {OBS_INPUT: np.asarray(obs, dtype=self._obs_dtype).reshape(self._obs_shape)}
        if self.uses_t:
            feed[T_INPUT] = np.asarray(t, dtype=np.int64)
        (values,) = self._session.run([ACTION_OUTPUT], feed)
        if isinstance(self._space, gym.spaces.Discrete):
            return int(np.asarray(values).reshape(-1)[0])
        return np.asarray(values).reshape(self._space.shape).astype(self._space.dtype)


def load(path: Path, env: gym.Env[Any, Any]) -> OnnxPolicy:
    """The ``policy.onnx`` at ``path``, acting in ``env``'s action space."""
    return OnnxPolicy(Path(path), env.action_space)
