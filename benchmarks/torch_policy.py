"""A torch final policy kept as data: saved as TorchScript, re-evaluated without its code.

An own training loop (:func:`benchmarks.open_run`) may hand over its final policy as a
``torch.nn.Module`` whose ``forward`` maps one observation, a float32 tensor of the
observation space's shape, to the action: a one-element integer tensor for a ``Discrete``
action space, a float tensor of the action space's shape for a ``Box`` one. It is compiled
with ``torch.jit.script`` (or, where the module is not scriptable, ``torch.jit.trace`` on an
observation from the space) and saved as ``policy.pt``.

:func:`load` reads it back with ``torch.jit.load``: TorchScript is a program of its own, so
neither the loop's Python code nor its classes are needed (nothing is unpickled into user
classes), which is how ``verify`` re-evaluates an own loop's policy. The module is run under
``torch.no_grad``; hand it over in ``eval()`` mode.
"""

from __future__ import annotations

import io
import sys
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from benchmarks.atomic import write_bytes_atomic
from benchmarks.errors import UserError

POLICY_NAME = "policy.pt"
"""The checkpoint's file name in the run folder."""
FORMAT = "torchscript"
"""How ``run.json`` names this checkpoint's format."""


def is_torch_module(policy: Any) -> bool:
    """Whether ``policy`` is a ``torch.nn.Module`` (without importing torch for others)."""
    torch = sys.modules.get("torch")
    return torch is not None and isinstance(policy, torch.nn.Module)


def _observation_tensor(obs: Any) -> Any:
    import torch

    return torch.as_tensor(np.asarray(obs, dtype=np.float32))


def save(module: Any, path: Path, observation_space: gym.Space[Any]) -> None:
    """Compile ``module`` to TorchScript and write it to ``path`` atomically; a module that
    neither scripts nor traces is a UserError saying why."""
    import torch

    try:
        compiled = torch.jit.script(module)
    except Exception:  # not scriptable (dynamic Python): trace it on one observation
        example = _observation_tensor(observation_space.sample())
        try:
            with warnings.catch_warnings(), torch.no_grad():
                warnings.simplefilter("ignore", torch.jit.TracerWarning)
                compiled = torch.jit.trace(module, example, check_trace=False)
        except Exception as exc:
            raise UserError(
                f"the final policy (a {type(module).__name__}) cannot be saved as TorchScript: "
                f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]}"
            ) from exc
    buffer = io.BytesIO()
    torch.jit.save(compiled, buffer)
    write_bytes_atomic(Path(path), buffer.getvalue())


class TorchScriptPolicy:
    """A saved TorchScript policy as a :class:`benchmarks.algorithms.Policy`."""

    def __init__(self, module: Any, action_space: gym.Space[Any]) -> None:
        if not isinstance(action_space, gym.spaces.Discrete | gym.spaces.Box):
            raise UserError(f"a TorchScript policy acts in Discrete or Box spaces, not "
                            f"{action_space}")
        self.module = module
        """The TorchScript module (what ``policy.onnx`` is exported from)."""
        self._space = action_space

    def act(self, obs: Any, t: int) -> Any:
        """The module's action for ``obs`` (``t`` is not used)."""
        import torch

        with torch.no_grad():
            out = self.module(_observation_tensor(obs))
        values = out.detach().cpu().numpy()
        if isinstance(self._space, gym.spaces.Discrete):
            return int(values.reshape(-1)[0])
        return values.reshape(self._space.shape).astype(self._space.dtype)


def load(path: Path, env: gym.Env[Any, Any]) -> TorchScriptPolicy:
    """The policy saved by :func:`save`, acting in ``env``'s action space."""
    import torch

    return TorchScriptPolicy(torch.jit.load(str(path), map_location="cpu"), env.action_space)
