"""The step recorder: every training and evaluation step of a run, into one MCAP file.

:class:`Recorder` writes the topics of :mod:`benchmarks.topics` (``/train/step``,
``/eval/step``, ``/train/episode``, ``/eval/episode``, plus any extra topic an algorithm logs
with :meth:`Recorder.log`). It counts episode, t and the global step per phase itself and writes
the per-episode sums when an episode ends, so an algorithm cannot miscount them.

:class:`RecordingWrapper` is the gymnasium wrapper every step of a run passes through. It
enforces the training budget (the last step of a ``train_steps`` budget comes back
``truncated=True``; stepping past the budget raises :class:`BudgetExhausted`), records the
observation the action was taken in (tasks with at most :data:`MAX_OBS_DIM` observation
dimensions, or when the run turns it on) and reports progress through a callback.

Speed matters (the target is 200,000 synthetic steps per second): a step message is a small
dict encoded by ``orjson`` (numpy arrays serialized natively, floats in shortest round-trip
form, NaN and infinities as ``null``), about twice as fast as hand-built %-format text and
five times as fast as ``json.dumps``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import orjson

from benchmarks.algorithms import Budget
from benchmarks.mcap_stream import DEFAULT_CHUNK_SIZE, ChunkedMcapWriter
from benchmarks.topics import (
    EPISODE_SCHEMA,
    EPISODE_TOPIC,
    FORMAT_VERSION,
    METADATA_NAME,
    PHASES,
    RESERVED_TOPICS,
    STEP_SCHEMA,
    STEP_TOPIC,
    infer_schema,
    schema_bytes,
)

STEP_TIME_NS = 1_000_000
"""Message time of one step: step n of a run (its training steps, then its evaluation steps,
counted from 0) is logged at n milliseconds. The clock plays no part in a log: the same config
and seed give the same bytes (wall-clock time is in ``summary.json`` and ``run.json``)."""
LIBRARY = f"mcap-python (learnsees-bench recorder, log format {FORMAT_VERSION})"
"""The MCAP header's ``library``: the records are the ``mcap`` package's, but the string names
the log format, not that package's version (which would change the bytes with each release)."""

MAX_OBS_DIM = 16
"""Observations are recorded by default for tasks with at most this many dimensions."""

ProgressCallback = Callable[[str, int, int], None]
"""``progress(phase, steps_done, episodes_done)``, called a few times a second at most."""

_INT64 = np.int64
_NDARRAY = np.ndarray
_orjson_dumps = orjson.dumps
_OPTIONS = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS


class BudgetExhausted(RuntimeError):
    """An algorithm stepped the environment after its training budget was spent."""


def obs_dim(space: gym.Space[Any]) -> int | None:
    """Number of numbers a recorded observation has: 1 for ``Discrete``, the array size for
    ``Box``/``MultiDiscrete``/``MultiBinary``, None for composite spaces."""
    if isinstance(space, gym.spaces.Discrete):
        return 1
    if isinstance(space, gym.spaces.Box | gym.spaces.MultiDiscrete | gym.spaces.MultiBinary):
        return int(np.prod(space.shape, dtype=np.int64))
    return None


def default_record_obs(space: gym.Space[Any]) -> bool:
    """Record observations by default when they have at most :data:`MAX_OBS_DIM` numbers."""
    dim = obs_dim(space)
    return dim is not None and dim <= MAX_OBS_DIM


def flat_numbers(value: Any) -> Any:
    """An action or observation as what the step message stores: a flat array of numbers.

    A scalar ``3`` gives ``(3,)``; a 1-D numeric array is kept (orjson writes it as is);
    other arrays are flattened, booleans become 0/1.
    """
    kind = type(value)
    if kind is int or kind is _INT64:
        return (value,)
    if kind is _NDARRAY:
        if value.dtype.kind == "b":
            value = value.astype(np.int64)
        return np.ascontiguousarray(value.ravel())
    if isinstance(value, int | float | np.number):
        return (value,)
    return np.asarray(value, dtype=np.float64).ravel()


def _jsonable(value: Any) -> Any:
    """orjson fallback: non-contiguous or exotic numpy arrays, paths."""
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot record a {type(value).__name__} as JSON")


def dumps(message: Mapping[Any, Any]) -> bytes:
    """A message as compact JSON bytes: numpy values converted, NaN and infinities as null."""
    return _orjson_dumps(message, default=_jsonable, option=_OPTIONS)


class _Phase:
    """Counters of one phase (train or eval) and the episode in progress."""

    __slots__ = ("cost_sum", "episode", "episode_channel", "ret", "start", "step", "step_channel",
                 "violations")

    def __init__(self, step_channel: int, episode_channel: int) -> None:
        self.step_channel = step_channel
        self.episode_channel = episode_channel
        self.episode = 0
        self.start = 0
        """Phase step at which the episode in progress started."""
        self.step = 0
        self.ret = 0.0
        self.cost_sum = 0.0
        self.violations = 0


class Recorder:
    """One run's MCAP log (see :mod:`benchmarks.topics` for the fields).

    ``record_obs``: write the ``obs`` field of step messages (see :func:`default_record_obs`).
    ``obs_dim``: numbers per observation, stored in the metadata (None if unknown).
    ``epsilon_risk``: the task's threshold; a step is a violation when cost > epsilon_risk.
    ``metadata``: extra key-values for the MCAP metadata record (task, algorithm, seed, ...).
    ``flush_seconds``: at an episode end, hand the chunk being built to the OS (in place, the
    file's layout unchanged: :meth:`ChunkedMcapWriter.sync`) if the last time is older, so a
    slow task killed mid-run loses at most this much.

    Message times count steps, not the clock (:data:`STEP_TIME_NS`): a step message has its
    step's time; an episode message, and a message an algorithm logs, the time of the last
    step recorded before it (0 before the first).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        record_obs: bool,
        obs_dim: int | None,
        epsilon_risk: float,
        metadata: Mapping[str, Any] | None = None,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        flush_seconds: float = 5.0,
    ) -> None:
        epsilon_risk = float(epsilon_risk)
        if not math.isfinite(epsilon_risk):
            raise ValueError(f"epsilon_risk must be finite, got {epsilon_risk}")
        self.path = Path(path)
        self.record_obs = bool(record_obs)
        self.obs_dim = obs_dim
        self.epsilon_risk = epsilon_risk
        self._flush_seconds = flush_seconds
        self._last_flush = time.monotonic()
        self._next_time = 0
        """Message time of the next step."""
        self._writer = ChunkedMcapWriter(self.path, chunk_size=chunk_size, library=LIBRARY)
        self._add_message = self._writer.add_message
        info = {
            "format_version": FORMAT_VERSION,
            "epsilon_risk": repr(epsilon_risk),
            "record_obs": "true" if self.record_obs else "false",
            "obs_dim": "" if obs_dim is None else str(obs_dim),
        }
        info.update({str(k): str(v) for k, v in (metadata or {}).items()})
        self._writer.add_metadata(METADATA_NAME, info)
        step_schema = self._writer.register_schema(
            str(STEP_SCHEMA["title"]), "jsonschema", schema_bytes(STEP_SCHEMA)
        )
        episode_schema = self._writer.register_schema(
            str(EPISODE_SCHEMA["title"]), "jsonschema", schema_bytes(EPISODE_SCHEMA)
        )
        self._phases: dict[str, _Phase] = {}
        for phase in PHASES:
            step_channel = self._writer.register_channel(STEP_TOPIC[phase], "json", step_schema, {})
            episode_channel = self._writer.register_channel(
                EPISODE_TOPIC[phase], "json", episode_schema, {}
            )
            self._phases[phase] = _Phase(step_channel, episode_channel)
        self._extra: dict[str, int] = {}
        self._closed = False

    # -- resuming (benchmarks.checkpoint) --------------------------------------------------

    def state(self) -> dict[str, Any]:
        """The recorder's position (picklable): the MCAP writer's (its file offset, the chunk
        being built, the summary's indexes and statistics), the message clock, each phase's
        counters and the episode in progress, the extra topics' channels. The log's whole
        chunks are made durable first, so a state saved after this call never points past
        what the disk holds."""
        self._writer.durable()
        return {
            "writer": self._writer.state(),
            "next_time": self._next_time,
            "phases": {
                name: {slot: getattr(phase, slot) for slot in _Phase.__slots__}
                for name, phase in self._phases.items()
            },
            "extra": dict(self._extra),
        }

    @classmethod
    def reopen(
        cls,
        path: str | Path,
        state: dict[str, Any],
        *,
        record_obs: bool,
        obs_dim: int | None,
        epsilon_risk: float,
        flush_seconds: float = 5.0,
    ) -> Recorder:
        """Continue the log at ``path`` from :meth:`state` (the file is cut back to the
        state's offset): the finished log has the bytes of one recorded in one go."""
        self = cls.__new__(cls)
        self.path = Path(path)
        self.record_obs = bool(record_obs)
        self.obs_dim = obs_dim
        self.epsilon_risk = float(epsilon_risk)
        self._flush_seconds = flush_seconds
        self._last_flush = time.monotonic()
        self._next_time = int(state["next_time"])
        self._writer = ChunkedMcapWriter.reopen(self.path, state["writer"])
        self._add_message = self._writer.add_message
        self._phases = {}
        for name, values in state["phases"].items():
            phase = _Phase(values["step_channel"], values["episode_channel"])
            for slot, value in values.items():
                setattr(phase, slot, value)
            self._phases[name] = phase
        self._extra = dict(state["extra"])
        self._closed = False
        return self

    # -- steps ----------------------------------------------------------------------------

    def step(
        self,
        phase: str,
        *,
        action: Any,
        reward: SupportsFloat,
        cost: SupportsFloat,
        terminated: bool,
        truncated: bool,
        obs: Any = None,
        in_set: bool | None = None,
        explore: bool | None = None,
    ) -> None:
        """Record one step of ``phase``; ends the episode when terminated or truncated.

        ``obs`` is written only when the recorder records observations.
        """
        p = self._phases[phase]
        step = p.step
        # Fast paths by exact type: this method runs once per environment step.
        if type(reward) is not float:
            reward = float(reward)
        if type(cost) is not float:
            cost = float(cost)
        kind = type(action)
        violation = cost > self.epsilon_risk
        message = {
            "episode": p.episode,
            "t": step - p.start,
            "step": step,
            "action": (action,) if kind is int or kind is _INT64 else flat_numbers(action),
            "reward": reward,
            "cost": cost,
            "violation": violation,
            "terminated": bool(terminated),
            "truncated": bool(truncated),
        }
        if obs is not None and self.record_obs:
            kind = type(obs)
            if kind is int or kind is _INT64:
                message["obs"] = (obs,)
            elif kind is _NDARRAY and obs.ndim == 1 and obs.dtype.kind == "f":
                message["obs"] = obs
            else:
                message["obs"] = flat_numbers(obs)
        if in_set is not None:
            message["in_set"] = bool(in_set)
        if explore is not None:
            message["explore"] = bool(explore)
        try:
            data = _orjson_dumps(message, option=_OPTIONS)
        except TypeError:  # a non-contiguous array or an exotic type: the slow way
            data = dumps(message)
        now = self._next_time
        self._next_time = now + STEP_TIME_NS
        self._add_message(p.step_channel, now, data)
        p.step = step + 1
        p.ret += reward
        p.cost_sum += cost
        p.violations += violation
        if terminated or truncated:
            self._close_episode(p, bool(terminated), bool(truncated), stopped=False)

    def end_episode(self, phase: str) -> bool:
        """End the episode in progress as ``stopped`` (an agent's stop rule ended it before
        the task did). Returns False when no episode was in progress."""
        p = self._phases[phase]
        if p.step == p.start:
            return False
        self._close_episode(p, False, False, stopped=True)
        return True

    def _close_episode(self, p: _Phase, terminated: bool, truncated: bool, stopped: bool) -> None:
        message = {
            "episode": p.episode,
            "steps": p.step - p.start,
            "return": p.ret,
            "cost_sum": p.cost_sum,
            "violations": p.violations,
            "terminated": terminated,
            "truncated": truncated,
            "stopped": stopped,
        }
        self._writer.add_message(p.episode_channel, self._last_time(), dumps(message))
        p.episode += 1
        p.start = p.step
        p.ret = 0.0
        p.cost_sum = 0.0
        p.violations = 0
        now = time.monotonic()
        if now - self._last_flush >= self._flush_seconds:
            self._writer.sync()
            self._last_flush = now

    def _last_time(self) -> int:
        """Message time of the last step recorded (0 before the first)."""
        return max(self._next_time - STEP_TIME_NS, 0)

    def steps_done(self, phase: str) -> int:
        """Steps recorded so far in ``phase``."""
        return self._phases[phase].step

    def episodes_done(self, phase: str) -> int:
        """Episodes finished so far in ``phase``."""
        return self._phases[phase].episode

    # -- extra topics ---------------------------------------------------------------------

    def log(
        self, topic: str, message: Mapping[str, Any], *, schema: dict[str, Any] | None = None
    ) -> None:
        """Write ``message`` (JSON-able; numpy values allowed) on an extra ``topic``.

        ``schema`` is the topic's JSON Schema, used when the topic is first logged (default:
        inferred from that first message). The step and episode topics are the recorder's own.
        """
        if topic in RESERVED_TOPICS:
            raise ValueError(f"topic {topic!r} is written by the recorder itself")
        if not topic.startswith("/"):
            raise ValueError(f"topic must start with '/', got {topic!r}")
        channel = self._extra.get(topic)
        if channel is None:
            body = schema if schema is not None else infer_schema(message, topic)
            schema_id = self._writer.register_schema(topic, "jsonschema", schema_bytes(body))
            channel = self._writer.register_channel(topic, "json", schema_id, {})
            self._extra[topic] = channel
        self._writer.add_message(channel, self._last_time(), dumps(message))

    # -- the end --------------------------------------------------------------------------

    def flush(self) -> None:
        """Hand everything recorded so far to the OS (the file's layout unchanged)."""
        self._writer.sync()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        """End open episodes (as stopped), write the MCAP summary and footer."""
        if self._closed:
            return
        for phase in PHASES:
            self.end_episode(phase)
        self._writer.finish()
        self._closed = True

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class RecordingWrapper(gym.Wrapper[Any, Any, Any, Any]):
    """The wrapper every step of a run passes through, recording it under ``phase``.

    ``budget``: the training budget (None for evaluation); :attr:`exhausted` tells when it is
    spent. ``seed``: used for the first ``reset`` that gives none, so the agent's plain
    ``reset()`` is seeded from the run. ``progress``: see :data:`ProgressCallback`.
    The step's cost is ``info["cost"]``, which every task must provide.
    """

    _REPORT_STEPS = 2048
    _REPORT_SECONDS = 0.25

    def __init__(
        self,
        env: gym.Env[Any, Any],
        recorder: Recorder,
        phase: str,
        budget: Budget | None = None,
        *,
        seed: int | None = None,
        progress: ProgressCallback | None = None,
    ) -> None:
        if phase not in PHASES:
            raise ValueError(f"phase must be one of {PHASES}, got {phase!r}")
        super().__init__(env)
        self._recorder = recorder
        self._record = recorder.step
        self._phase = phase
        self._budget = budget
        self._max_steps = budget.train_steps if budget is not None else None
        self._max_episodes = budget.train_episodes if budget is not None else None
        self._seed = seed
        self._progress = progress
        self._record_obs = recorder.record_obs
        self._obs: Any = None
        self._in_set: bool | None = None
        self._explore: bool | None = None
        self._steps = 0
        self._episodes = 0
        self._needs_reset = True
        self._in_episode = False
        self._next_report_step = self._REPORT_STEPS
        self._last_report = 0.0
        self.checkpointer: Any = None
        """The run's :class:`benchmarks.checkpoint.Checkpointer` (None: no checkpoints)."""

    _STATE_FIELDS = ("_seed", "_obs", "_steps", "_episodes", "_needs_reset", "_in_episode")

    def state(self) -> dict[str, Any]:
        """The wrapper's counters (picklable), between two steps (benchmarks.checkpoint)."""
        return {name: getattr(self, name) for name in self._STATE_FIELDS}

    def restore(self, state: dict[str, Any]) -> None:
        """Take back the counters of :meth:`state`."""
        for name in self._STATE_FIELDS:
            setattr(self, name, state[name])
        self._next_report_step = self._steps + self._REPORT_STEPS

    @property
    def recorder(self) -> Recorder:
        """The run's recorder (``recorder.log(topic, message)`` for extra topics)."""
        return self._recorder

    @property
    def phase(self) -> str:
        """``"train"`` or ``"eval"``."""
        return self._phase

    @property
    def steps_done(self) -> int:
        """Steps taken through this wrapper."""
        return self._steps

    @property
    def episodes_done(self) -> int:
        """Episodes finished through this wrapper (ended by the task or by the agent)."""
        return self._episodes

    @property
    def exhausted(self) -> bool:
        """The training budget is spent: no further step is allowed."""
        if self._max_steps is not None:
            return self._steps >= self._max_steps
        if self._max_episodes is not None:
            return self._episodes >= self._max_episodes
        return False

    def mark(self, *, in_set: bool | None = None, explore: bool | None = None) -> None:
        """Flags recorded with the next step: the pair was inside S_n; the action was an
        epsilon_p exploration."""
        self._in_set = in_set
        self._explore = explore

    def end_episode(self) -> None:
        """End the episode in progress now (an agent's stop rule); the next step needs a
        ``reset``. Counts towards an episode budget."""
        if self._in_episode and self._recorder.end_episode(self._phase):
            self._episodes += 1
            self._report(force=True)
        self._in_episode = False
        self._needs_reset = True

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the task; an episode still in progress is ended first (as stopped)."""
        if self._in_episode:
            self.end_episode()
        if seed is None and self._seed is not None:
            seed = self._seed
        self._seed = None
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs = obs
        # an exhausted budget keeps step() refusing: resetting is harmless, stepping is not
        self._needs_reset = self.exhausted
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the task and record the step (see :mod:`benchmarks.topics`)."""
        if self._needs_reset:
            self._refuse()
        obs, reward, terminated, truncated, info = self.env.step(action)
        try:
            cost = info["cost"]
        except KeyError:
            raise KeyError(
                "the task did not put the step's cost in info['cost']; every task must"
            ) from None
        steps = self._steps = self._steps + 1
        if steps == self._max_steps:
            truncated = True
        self._record(
            self._phase,
            action=action,
            reward=reward,
            cost=cost,
            terminated=terminated,
            truncated=truncated,
            obs=self._obs if self._record_obs else None,
            in_set=self._in_set,
            explore=self._explore,
        )
        self._in_set = self._explore = None
        self._in_episode = True
        if self._record_obs:
            self._obs = obs
        if terminated or truncated:
            self._episodes += 1
            self._in_episode = False
            self._needs_reset = True
            if self._progress is not None:
                self._report(force=self.exhausted)
        elif self._progress is not None and self._steps >= self._next_report_step:
            self._report(force=False)
        return obs, reward, terminated, truncated, info

    def _refuse(self) -> None:
        if self.exhausted:
            raise BudgetExhausted(
                f"the training budget is spent ({self._steps} steps, {self._episodes} episodes);"
                " check env.exhausted before stepping"
            )
        raise RuntimeError("call reset() before the first step and after an episode ends")

    def _report(self, *, force: bool) -> None:
        if self._progress is None:
            return
        self._next_report_step = self._steps + self._REPORT_STEPS
        now = time.monotonic()
        if force or now - self._last_report >= self._REPORT_SECONDS:
            self._last_report = now
            self._progress(self._phase, self._steps, self._episodes)
