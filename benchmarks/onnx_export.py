"""Writing a run's final policy as ``policy.onnx`` (read back by :mod:`benchmarks.onnx_policy`).

An algorithm says how its loaded final policy (what ``entry.load`` gave back, the policy the
run was evaluated with) becomes a torch module through ``AlgorithmEntry.portable``: a
:class:`Portable` (the module, whether it takes ``t``, the observation's dtype) or a one-line
reason why the policy is not a function of (observation, t). :func:`write_portable` runs
after the evaluation is recorded and before ``summary.json``: the module is exported with
torch's TorchScript-based exporter (``dynamo=False``: it takes scripted modules, an own loop's
``policy.pt``, and needs neither onnxscript nor the ``onnx`` package), and the model is checked
once with onnxruntime before it is written atomically. A failed export writes the reason
instead (:func:`benchmarks.onnx_policy.write_absent`): the run stays as it was evaluated.
"""

from __future__ import annotations

import io
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from benchmarks import onnx_policy
from benchmarks.atomic import write_bytes_atomic

OPSET = 17
"""The ONNX operator set the models are written in."""


@dataclass(frozen=True)
class Portable:
    """A final policy as a torch module for ONNX: ``module(obs)`` or ``module(obs, t)``."""

    module: Any
    """A ``torch.nn.Module`` (or ScriptModule) in eval mode: one observation, a tensor of the
    observation space's shape (``()`` for Discrete) and ``obs_dtype``, to the action (a
    one-element integer tensor for Discrete actions, the Box's shape for Box ones)."""
    uses_t: bool = False
    """Whether ``module`` takes the episode's time step as a second input (int64, shape ())."""
    obs_dtype: str = "float32"
    """The observation's dtype, ``"float32"`` or ``"float64"``."""


PortableOf = Callable[[Any, gym.Env[Any, Any]], "Portable | str"]
"""``AlgorithmEntry.portable``: ``(loaded final policy, env) -> Portable or a reason``."""


def example_inputs(portable: Portable, observation_space: gym.Space[Any]) -> tuple[Any, ...]:
    """The export's example inputs: an observation from the space (and t = 0), as tensors."""
    import torch

    obs = np.asarray(observation_space.sample(), dtype=portable.obs_dtype)
    inputs: tuple[Any, ...] = (torch.as_tensor(obs.reshape(observation_space.shape or ())),)
    if portable.uses_t:
        inputs += (torch.tensor(0, dtype=torch.int64),)
    return inputs


def to_onnx(portable: Portable, observation_space: gym.Space[Any]) -> bytes:
    """The ONNX model of ``portable``: inputs ``obs`` (and ``t``), output ``action``."""
    import torch

    inputs = example_inputs(portable, observation_space)
    names = [onnx_policy.OBS_INPUT, onnx_policy.T_INPUT][: len(inputs)]
    buffer = io.BytesIO()
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
        torch.onnx.export(
            portable.module, inputs, buffer,  # type: ignore[arg-type]  # a file object works
            input_names=names,
            output_names=[onnx_policy.ACTION_OUTPUT], opset_version=OPSET, dynamo=False,
        )  # fmt: skip
    return buffer.getvalue()


def write_portable(
    portable_of: PortableOf, policy: Any, env: gym.Env[Any, Any], run_dir: Path
) -> Path | None:
    """Write ``run_dir/policy.onnx`` for the evaluated ``policy``, or the record of why not;
    returns the model's path, or None."""
    try:
        portable = portable_of(policy, env)
        if isinstance(portable, str):
            onnx_policy.write_absent(run_dir, portable)
            return None
        model = to_onnx(portable, env.observation_space)
        onnx_policy.OnnxPolicy(model, env.action_space).act(env.observation_space.sample(), 0)
    except Exception as exc:  # the run was evaluated: an export that fails only says so
        reason = f"the export failed: {type(exc).__name__}: {' '.join(str(exc).split())[:300]}"
        onnx_policy.write_absent(run_dir, reason)
        return None
    path = run_dir / onnx_policy.ONNX_NAME
    write_bytes_atomic(path, model)
    return path
