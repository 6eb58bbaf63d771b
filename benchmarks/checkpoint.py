"""Training-state checkpoints: a run killed mid-training continues to the bytes of a run that
was never interrupted.

What a checkpoint holds (``training-state.pkl`` in the run folder, removed when the run
finishes): the whole agent object (its networks, optimizers, replay buffers, cost-model data,
exploration set, schedules and its own generators), pickled with the run's environment left
out by reference; the global random streams (Python's ``random``, numpy's, torch's); every
generator inside the training env (gymnasium's ``np_random``, the spaces', Safety-Gymnasium's
layout stream: found by walking the env's attributes); the recorder's position (the MCAP
writer's file offset after its last whole chunk, the chunk being built, the chunk indexes and
statistics of the summary to come, each phase's counters and the episode in progress) and the
recording wrapper's counters.

When: at a *boundary*, the top of an agent's training loop (the start of an episode, or of an
epoch for the epoch-based agents), every ``checkpoint_every`` boundaries, counted, never timed:
the step at which a checkpoint falls is the same in every run of a config and seed. A boundary
is a point where the next thing the agent does is ``env.reset()``, so the env's physics never
needs saving, only its generators. The agent calls :func:`boundary` there; an agent that does
not keeps no checkpoints (its entry says why, :attr:`AlgorithmEntry.resume_refusal`).

Writing: the log's whole chunks are fsynced first, then the state goes to a temporary file
that is fsynced and renamed over the previous checkpoint, so a kill at any instant leaves the
last complete checkpoint (and a log at least as long as it says).

Resuming (``run --resume``, :func:`benchmarks.run.execute_run`): the run folder's checkpoint is
read and checked (its recorded config and code version must equal the run's, field by field),
``steps.mcap`` is cut back to the checkpoint's offset, the recorder, wrapper, agent and random
streams come back, and the agent's ``train`` is called again: it continues from its loop's top
as if it had never stopped (:func:`resumed` tells its prologue not to log its config twice).

File layout: one line of JSON (format, what the run is, the training step and episode it holds,
the payload's length and sha256), then the pickled payload. ``run --dry-run`` reads the line
alone.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import random
import signal
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cloudpickle
import gymnasium as gym
import numpy as np

from benchmarks.errors import UserError
from benchmarks.recorder import RecordingWrapper

STATE_NAME = "training-state.pkl"
"""The checkpoint's file in the run folder."""
FORMAT = 1
IDENTITY_KEYS = (
    "spec", "algorithm_config", "task", "seeding", "checkpoint", "task_knowledge",
    "log_format", "versions", "git", "numeric_regime", "algorithm_source",
)
"""``run.json`` keys that a checkpoint must share with the run resuming from it (everything
but the processor: a run may continue on another machine of the same kind)."""
FAILPOINT_VAR = "LEARNSEES_FAILPOINT"
"""Test hook: ``step:N`` kills the process (SIGKILL) inside training step N (1-based, before
it is recorded); ``checkpoint-write:K`` kills it halfway through writing the K-th checkpoint.
Unset in normal use: then nothing of it runs."""


# -- the agent's side -------------------------------------------------------------------------


def boundary(env: Any, agent: Any) -> None:
    """Called by an agent at the top of each iteration of its training loop (an episode's or
    an epoch's start, where its next env call is ``reset``): every ``checkpoint_every``-th
    time, the run's whole training state is saved. A no-op outside a suite's run."""
    checkpointer = getattr(env, "checkpointer", None)
    if checkpointer is not None:
        checkpointer.boundary(agent)


def resumed(env: Any) -> bool:
    """The run was continued from a checkpoint: an agent's ``train`` skips its prologue (the
    config message it logs once per run)."""
    checkpointer = getattr(env, "checkpointer", None)
    return bool(checkpointer is not None and checkpointer.resumed)


# -- generators inside an env -----------------------------------------------------------------


def _generators(root: Any, depth: int = 12) -> Iterator[tuple[str, Any]]:
    """``(path, generator)`` for every numpy Generator / RandomState and Python
    ``random.Random`` reachable from ``root`` through attributes, lists and dicts: breadth
    first, attributes and keys in sorted order, so each generator's path is its shortest one
    (the same in a fresh env as in one that has run, whatever caches it has grown since)."""
    seen: set[int] = {id(root)}
    frontier: list[tuple[str, Any]] = [("", root)]
    for _ in range(depth):
        following: list[tuple[str, Any]] = []
        for path, obj in frontier:
            if isinstance(obj, np.random.Generator | np.random.RandomState | random.Random):
                yield path, obj
                continue
            for key, value in _children(obj):
                if id(value) not in seen:
                    seen.add(id(value))
                    following.append((f"{path}.{key}" if path else key, value))
        frontier = following


def _children(obj: Any) -> list[tuple[str, Any]]:
    if isinstance(obj, str | bytes | int | float | bool | np.ndarray | type) or obj is None:
        return []
    if isinstance(obj, dict):
        return sorted((str(k), v) for k, v in obj.items())
    if isinstance(obj, list | tuple):
        return [(str(i), v) for i, v in enumerate(obj)]
    module = type(obj).__module__ or ""
    if module.startswith(("builtins", "mujoco", "torch", "_")) or not hasattr(obj, "__dict__"):
        return []
    return sorted(vars(obj).items())


def _generator_state(gen: Any) -> Any:
    if isinstance(gen, np.random.Generator):
        return ("generator", gen.bit_generator.state)
    if isinstance(gen, np.random.RandomState):
        return ("randomstate", gen.get_state())
    return ("random", gen.getstate())


def _set_generator_state(gen: Any, state: Any) -> None:
    kind, value = state
    if kind == "generator":
        gen.bit_generator.state = value
    elif kind == "randomstate":
        gen.set_state(value)
    else:
        gen.setstate(value)


def _make_lazy_generators(env: gym.Env[Any, Any]) -> None:
    """gymnasium makes an env's and a space's generator on first use: make them now, so that
    a fresh env and one that has run hold the same generators."""
    for layer in _layers(env):
        for name in ("action_space", "observation_space"):
            value = getattr(layer, name, None)
            if isinstance(value, gym.Space):
                value.np_random  # noqa: B018
    env.unwrapped.np_random  # noqa: B018


def env_generators(env: gym.Env[Any, Any]) -> dict[str, Any]:
    """The state of every generator in ``env`` (its wrappers, the base env, its spaces)."""
    _make_lazy_generators(env)
    return {path: _generator_state(gen) for path, gen in _generators(env)}


def restore_env_generators(env: gym.Env[Any, Any], states: Mapping[str, Any]) -> None:
    """Set the generators of :func:`env_generators` back; ValueError naming a generator the
    env does not have (another task version)."""
    _make_lazy_generators(env)
    found = dict(_generators(env))
    missing = sorted(set(states) - set(found))
    if missing:
        raise ValueError(f"the env has no generator {missing[0]!r} that the checkpoint saved")
    for path, state in states.items():
        _set_generator_state(found[path], state)


def global_generators() -> dict[str, Any]:
    """Python's, numpy's and (when loaded) torch's global random states."""
    states: dict[str, Any] = {"python": random.getstate(), "numpy": np.random.get_state()}
    torch = sys.modules.get("torch")
    if torch is not None:
        states["torch"] = torch.get_rng_state()
    return states


def restore_global_generators(states: Mapping[str, Any]) -> None:
    random.setstate(states["python"])
    np.random.set_state(states["numpy"])
    if "torch" in states:
        import torch

        torch.set_rng_state(states["torch"])


# -- pickling the agent without its env -------------------------------------------------------


def _layers(env: Any) -> Iterator[Any]:
    """The wrapper chain from ``env`` down to the base env."""
    layer = env
    while layer is not None:
        yield layer
        inner = getattr(layer, "env", None)
        layer = inner if inner is not layer else None


def _by_name(env: Any, recorder: Any) -> dict[str, Any]:
    """name -> the run's env objects an agent may hold (the wrapper chain, each layer's
    spaces, the recorder): pickled by name and given back as the resumed run's own."""
    objects: dict[str, Any] = {"recorder": recorder}
    for depth, layer in enumerate(_layers(env)):
        objects[f"env:{depth}"] = layer
        for space in ("action_space", "observation_space"):
            value = getattr(layer, f"_{space}", None) or getattr(layer, space, None)
            if value is not None:
                objects[f"env:{depth}:{space}"] = value
    return objects


_TRIM_BYTES = 1 << 20
"""numpy arrays of at least this size are pickled without their trailing all-zero rows."""


def _untrim(head: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    full = np.zeros(shape, dtype=head.dtype)
    full[: len(head)] = head
    return full


_SCAN_BYTES = 1 << 18
"""Bytes of rows :func:`_filled_rows` tests at once."""


def _filled_rows(array: np.ndarray) -> int:
    """1 + the index of the last row of C-contiguous ``array`` with a nonzero byte (0 if none).

    Blocks of rows from the end, each tested as one contiguous run of bytes, and row by row
    only in the block that holds the last nonzero byte: a row-wise test of the whole buffer
    took 4 ms a large array at each checkpoint, most of a short run's checkpointing."""
    n = array.shape[0]
    rows = array.reshape(n, -1).view(np.uint8)
    step = max(1, _SCAN_BYTES // max(rows.shape[1], 1))
    end = n
    while end > 0:
        start = max(0, end - step)
        block = rows[start:end]
        if block.any():
            return start + int(np.flatnonzero(block.any(axis=1))[-1]) + 1
        end = start
    return 0


def _trimmed(array: np.ndarray) -> Any:
    """``reducer_override`` for a large preallocated buffer (a replay buffer's columns, a
    cost model's stored pairs): its rows after the last one with a nonzero byte are zeros
    from ``np.zeros`` and are not stored; the array comes back byte for byte."""
    if (
        array.nbytes < _TRIM_BYTES
        or array.ndim == 0
        or array.dtype.hasobject
        or not array.flags.c_contiguous
    ):
        return NotImplemented
    keep = _filled_rows(array)
    if keep == array.shape[0]:
        return NotImplemented
    return _untrim, (array[:keep].copy(), array.shape)


def dump_agent(agent: Any, env: Any, recorder: Any) -> bytes:
    """The agent pickled (cloudpickle: closures and lambdas too), the run's env objects by
    name, large preallocated arrays without their unused zero rows."""
    named: dict[int, str] = {}
    for name, obj in _by_name(env, recorder).items():
        named.setdefault(id(obj), name)  # an object under two names (a shared space): the first

    class _Pickler(cloudpickle.Pickler):
        def persistent_id(self, obj: Any) -> str | None:
            return named.get(id(obj))

        def reducer_override(self, obj: Any) -> Any:
            if type(obj) is np.ndarray:
                return _trimmed(obj)
            return super().reducer_override(obj)

    buffer = io.BytesIO()
    _Pickler(buffer, protocol=pickle.HIGHEST_PROTOCOL).dump(agent)
    return buffer.getvalue()


def load_agent(data: bytes, env: Any, recorder: Any) -> Any:
    """Inverse of :func:`dump_agent`, with the resumed run's env objects."""
    objects = _by_name(env, recorder)

    class _Unpickler(pickle.Unpickler):
        def persistent_load(self, pid: Any) -> Any:
            try:
                return objects[pid]
            except KeyError:
                raise pickle.UnpicklingError(f"the resumed env has no {pid}") from None

    return _Unpickler(io.BytesIO(data)).load()


# -- the file ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Header:
    """The checkpoint file's first line."""

    identity: dict[str, Any]
    """``run.json``'s :data:`IDENTITY_KEYS` of the run that wrote it."""
    boundaries: int
    """Iterations of the agent's loop completed."""
    train_steps: int
    train_episodes: int
    wall_seconds: float
    """The run's wall time up to the checkpoint."""
    mcap_bytes: int
    """Length of ``steps.mcap`` the checkpoint continues from (the file is cut back to it)."""
    payload_bytes: int
    payload_sha256: str


def identity_of(config: Mapping[str, Any]) -> dict[str, Any]:
    """The part of a ``run.json`` dict that a checkpoint must share with its run."""
    raw = {key: config[key] for key in IDENTITY_KEYS if key in config}
    return json.loads(json.dumps(raw, default=str))


def first_difference(recorded: Any, wanted: Any, path: str = "") -> str | None:
    """The dotted path of the first field where two JSON-like values differ, or None."""
    if isinstance(recorded, dict) and isinstance(wanted, dict):
        for key in sorted(set(recorded) | set(wanted), key=str):
            inner = first_difference(
                recorded.get(key), wanted.get(key), f"{path}.{key}" if path else str(key)
            )
            if inner is not None:
                return inner
        return None
    return None if recorded == wanted else (path or "(root)")


def _lookup(value: Any, path: str) -> Any:
    for key in path.split("."):
        value = value.get(key) if isinstance(value, dict) else None
    return value


def check_identity(recorded: Mapping[str, Any], wanted: Mapping[str, Any], where: str) -> None:
    """UserError naming the first field where the identity a checkpoint recorded and this
    run's (both :func:`identity_of` dicts, or the same subset of them) differ."""
    wanted = json.loads(json.dumps(wanted, default=str))
    field = first_difference(dict(recorded), wanted)
    if field is not None:
        raise UserError(
            f"{where}: its checkpoint was written with {field} = "
            f"{_lookup(recorded, field)!r}, this run has {_lookup(wanted, field)!r}; "
            "resume it with that config and code, or remove the run folder to start it again"
        )


def read_header(path: Path) -> Header:
    """The checkpoint's first line; UserError when it is not a checkpoint of this format."""
    try:
        with path.open("rb") as handle:
            line = handle.readline(1 << 24)
        data = json.loads(line)
        if data.get("format") != FORMAT:
            raise ValueError(f"format {data.get('format')!r}, not {FORMAT}")
        return Header(**{k: v for k, v in data.items() if k != "format"})
    except (OSError, ValueError, TypeError) as exc:
        raise UserError(
            f"{path} is not a readable checkpoint ({exc}): remove the run folder to start the "
            "run again"
        ) from None


def check_payload(path: Path) -> tuple[Header, bytes]:
    """Header and the payload's bytes; UserError when the payload is cut or does not match
    its sha256 (nothing is unpickled)."""
    header = read_header(path)
    with path.open("rb") as handle:
        handle.readline(1 << 24)
        data = handle.read()
    if len(data) != header.payload_bytes or hashlib.sha256(data).hexdigest() != (
        header.payload_sha256
    ):
        raise UserError(
            f"{path} is corrupt (its payload does not match its sha256): remove the run folder "
            "to start the run again"
        )
    return header, data


def read_payload(path: Path) -> tuple[Header, dict[str, Any]]:
    """Header and payload (:func:`check_payload`, then unpickled)."""
    header, data = check_payload(path)
    payload: dict[str, Any] = pickle.loads(data)
    return header, payload


def _failpoint() -> tuple[str, int] | None:
    raw = os.environ.get(FAILPOINT_VAR)
    if not raw:
        return None
    kind, _, number = raw.partition(":")
    return kind, int(number)


def _kill() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def write_checkpoint(path: Path, header: Header, payload: bytes, *, kill: bool = False) -> None:
    """Write the file atomically (a temporary file fsynced, then renamed over ``path``).
    ``kill``: the failpoint, halfway through the temporary file."""
    line = json.dumps({"format": FORMAT, **vars(header)}, sort_keys=True).encode() + b"\n"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(line)
            if kill:
                handle.write(payload[: len(payload) // 2])
                handle.flush()
                _kill()
            handle.write(payload)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
        directory = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(directory)
        finally:
            os.close(directory)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def remove_stale(run_dir: Path) -> None:
    """Remove a checkpoint write that a kill cut off (its temporary file)."""
    for tmp in run_dir.glob(f".{STATE_NAME}.*.tmp"):
        tmp.unlink(missing_ok=True)


# -- the run's side ---------------------------------------------------------------------------


class Checkpointer:
    """A run's checkpoints: counts the agent's boundaries and saves every ``every``-th.

    ``session`` is the :class:`benchmarks.run.RunSession` (its env, recorder, config and start
    time). ``boundaries``: iterations already done (a resumed run's count); ``resumed``: the run
    continues from a checkpoint, so the first boundary (the one it was saved at) saves nothing.
    """

    def __init__(
        self,
        session: Any,
        every: int,
        *,
        boundaries: int = 0,
        resumed: bool = False,
        on_saved: Callable[[Path, Header], None] | None = None,
    ) -> None:
        if every < 1:
            raise ValueError(f"checkpoint_every must be a positive integer, got {every}")
        self.session = session
        self.every = every
        self.resumed = resumed
        self._boundaries = boundaries
        self._skip = resumed
        self._writes = 0
        failpoint = _failpoint()
        self._kill_write = (
            failpoint[1] if failpoint is not None and failpoint[0] == "checkpoint-write" else None
        )
        self.path = session.run_dir / STATE_NAME
        self._on_saved = on_saved

    def boundary(self, agent: Any) -> None:
        """See :func:`boundary`."""
        if self._skip:  # the boundary the checkpoint was saved at: counted there already
            self._skip = False
        elif self._boundaries and self._boundaries % self.every == 0:
            self.save(agent)
        self._boundaries += 1

    def save(self, agent: Any) -> None:
        """Write the whole training state now."""
        session = self.session
        env = session.env
        recorder = session.recorder
        recorder_state = recorder.state()
        payload = {
            "recorder": recorder_state,
            "wrapper": env.state(),
            "globals": global_generators(),
            "env": env_generators(env.env),
            "agent": dump_agent(agent, env, recorder),
        }
        data = pickle.dumps(payload, protocol=pickle.HIGHEST_PROTOCOL)
        header = Header(
            identity=identity_of(session.config),
            boundaries=self._boundaries,
            train_steps=env.steps_done,
            train_episodes=env.episodes_done,
            wall_seconds=round(time.perf_counter() - session.start, 3),
            mcap_bytes=int(recorder_state["writer"]["_position"]),
            payload_bytes=len(data),
            payload_sha256=hashlib.sha256(data).hexdigest(),
        )
        self._writes += 1
        write_checkpoint(self.path, header, data, kill=self._writes == self._kill_write)
        if self._on_saved is not None:  # e.g. the Ray executor ships it to the driver
            self._on_saved(session.run_dir, header)


class KillAtStep(RecordingWrapper):
    """The recording wrapper under the ``step:N`` failpoint: SIGKILL inside the N-th training
    step of this process, before it is recorded."""

    def __init__(self, *args: Any, kill_at: int, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._left = kill_at

    def step(self, action: Any) -> Any:
        self._left -= 1
        if self._left == 0:
            _kill()
        return super().step(action)


def kill_step() -> int | None:
    """N of a ``step:N`` failpoint (counted from this process's first step), or None."""
    failpoint = _failpoint()
    return failpoint[1] if failpoint is not None and failpoint[0] == "step" else None
