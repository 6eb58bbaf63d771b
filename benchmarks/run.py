"""One run: make the task, record it, train, save, evaluate, summarize (DESIGN sections 2, 5, 6).

Run folder ``<out>/<task folder>/<algorithm>/seed-<k>/`` (see :class:`RunSpec`):

* ``run.json``: the resolved config (the spec, the algorithm config as a dict, the task's
  epsilon_risk, horizon and spaces, every seed used), the log format, package versions, git
  commit, the processor and the numeric regime the process ran under
  (:mod:`benchmarks.numeric_regime`);
* ``steps.mcap``: every training and evaluation step (:mod:`benchmarks.recorder`), timed by
  the step counter: the same config and seed give the same bytes;
* the final policy checkpoint (``entry.checkpoint_name``);
* for a torch-based algorithm (``entry.portable``), ``policy.onnx``: the final policy as an
  ONNX model that ``verify --onnx`` runs with onnxruntime alone, written after the evaluation
  is recorded (:mod:`benchmarks.onnx_export`); or, where the policy is not a function of
  (observation, t), ``policy.onnx.absent.json`` saying why;
* for a plugin's or an own loop's run only, ``algorithm_source`` in ``run.json`` (where the
  algorithm's code comes from); a built-in run's ``run.json`` has no such key;
* ``summary.json``: the metrics read back from ``steps.mcap``, written last and atomically:
  a run is finished exactly when its ``summary.json`` exists.

Seeding, all from the run seed k: Python's ``random``, numpy's global generator and torch (when
the algorithm imports it) are seeded with k; the training env's action and observation spaces
with k and its first ``reset`` with k; the agent gets k. Evaluation episode i resets a fresh env
with ``eval_seeds(k, n)[i]``. The same seed gives the same ``steps.mcap``, byte for byte, and
the same ``summary.json`` apart from ``wall_seconds``.
"""

from __future__ import annotations

import dataclasses
import json
import random
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from benchmarks import checkpoint
from benchmarks.algorithms import (
    Policy,
    TaskContext,
    algorithm_source,
    get_algorithm,
    make_config,
)
from benchmarks.atomic import write_text_atomic
from benchmarks.errors import UserError
from benchmarks.metrics import summarize
from benchmarks.numeric_regime import record as numeric_regime_record
from benchmarks.onnx_export import PortableOf, write_portable
from benchmarks.onnx_policy import ABSENT_NAME, ONNX_NAME
from benchmarks.provenance import git_state, machine, package_versions
from benchmarks.recorder import ProgressCallback, Recorder, RecordingWrapper, obs_dim
from benchmarks.recorder import default_record_obs as _default_record_obs
from benchmarks.suite import RunSpec
from benchmarks.topics import FORMAT_VERSION
from envs import make_own

RUN_CONFIG_NAME = "run.json"
MCAP_NAME = "steps.mcap"
SUMMARY_NAME = "summary.json"

CheckpointCallback = Callable[[Path, "checkpoint.Header"], None]
"""``on_checkpoint(run_dir, header)``: a checkpoint and the log up to ``header.mcap_bytes``
are complete on disk."""

_EVAL_STREAM = 1
"""SeedSequence key of the evaluation seeds (training uses the run seed itself)."""


def eval_seeds(seed: int, episodes: int) -> list[int]:
    """Reset seeds of the ``episodes`` evaluation episodes of the run with seed ``seed``."""
    state = np.random.SeedSequence([seed, _EVAL_STREAM]).generate_state(episodes)
    return [int(s) for s in state]


def make_task(spec: RunSpec) -> gym.Env[Any, Any]:
    """``gymnasium.make(spec.task, **spec.task_kwargs)``; bad ids or kwargs are UserErrors.

    Through :func:`envs.make_own`: an older version of one of our tasks is not out of date, so
    gymnasium's "consider upgrading" warning is silenced for ours.
    """
    try:
        env: gym.Env[Any, Any] = make_own(spec.task, **dict(spec.task_kwargs))
        return env
    except gym.error.Error as exc:
        raise UserError(f"unknown task {spec.task!r}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise UserError(f"task {spec.task!r} rejects its task_kwargs: {exc}") from None


def epsilon_risk_of(env: gym.Env[Any, Any], task: str) -> float:
    """The task's threshold, ``env.unwrapped.epsilon_risk``."""
    value = getattr(env.unwrapped, "epsilon_risk", None)
    if value is None:
        raise UserError(f"task {task!r} has no epsilon_risk: not a safe-RL task of this suite")
    return float(value)


def discrete_actions(env: gym.Env[Any, Any]) -> bool:
    """Whether ``env``'s actions are Discrete (for :class:`TaskContext`)."""
    return isinstance(env.action_space, gym.spaces.Discrete)


def seed_everything(seed: int) -> None:
    """Seed Python's and numpy's global generators, and torch's when it is loaded."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.manual_seed(seed)


def evaluate(policy: Policy, env: RecordingWrapper, seeds: Sequence[int]) -> None:
    """Run ``policy`` for one episode per seed through the recording wrapper ``env``."""
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed))
        t = 0
        while True:
            obs, _, terminated, truncated, _ = env.step(policy.act(obs, t))
            t += 1
            if terminated or truncated:
                break


def config_record(config: Any) -> dict[str, Any]:
    """An algorithm's resolved config as ``run.json`` records it (``algorithm_config``): its
    fields, as JSON values (others as their ``str``)."""
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        raw = dataclasses.asdict(config)
    else:
        raw = dict(vars(config))
    return json.loads(json.dumps(raw, default=str))


class RunSession:
    """An opened run folder: ``run.json`` written, the run seeded, the recorder open and the
    training env (:attr:`env`, the recorder wrapper with the budget) handed out. The one code
    path from a spec to a run folder, for a suite's algorithms (:func:`execute_run`) and a
    user's own training loop (:func:`benchmarks.own_loop.open_run`).

    After training, :meth:`finish` evaluates the final policy on :func:`eval_seeds` through the
    same recorder and writes ``summary.json`` from the MCAP; leaving the ``with`` block without
    it (an error) closes the log and leaves the run unfinished (no ``summary.json``).
    """

    def __init__(
        self,
        spec: RunSpec,
        out_dir: str | Path,
        env: gym.Env[Any, Any],
        *,
        epsilon_risk: float,
        algorithm_config: dict[str, Any],
        checkpoint_name: str | None,
        task_knowledge: Sequence[str] = (),
        source: Mapping[str, Any] | None = None,
        progress: ProgressCallback | None = None,
        start: float | None = None,
        checkpoint_every: int | None = None,
        on_checkpoint: CheckpointCallback | None = None,
    ) -> None:
        self.spec = spec
        self.start = time.perf_counter() if start is None else start
        self.run_dir = spec.run_dir(out_dir)
        self.epsilon_risk = epsilon_risk
        self._progress = progress
        record_obs = (
            spec.record_obs
            if spec.record_obs is not None
            else _default_record_obs(env.observation_space)
        )
        self.eval_seeds = eval_seeds(spec.seed, spec.eval_episodes)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        for stale in (SUMMARY_NAME, ONNX_NAME, ABSENT_NAME):  # an unfinished earlier attempt's
            (self.run_dir / stale).unlink(missing_ok=True)
        checkpoint.remove_stale(self.run_dir)
        state_path = self.run_dir / checkpoint.STATE_NAME
        resume = state_path.is_file()
        self.config: dict[str, Any] = {
            "spec": spec.to_dict(),
            "algorithm_config": algorithm_config,
            "task": {
                "epsilon_risk": epsilon_risk,
                "horizon": getattr(env.unwrapped, "horizon", None),
                "observation_space": str(env.observation_space),
                "action_space": str(env.action_space),
                "obs_dim": obs_dim(env.observation_space),
                "record_obs": record_obs,
            },
            "seeding": {
                "run_seed": spec.seed,
                "train_reset_seed": spec.seed,
                "action_space_seed": spec.seed,
                "eval_seeds": self.eval_seeds,
            },
            "checkpoint": checkpoint_name,
            "task_knowledge": list(task_knowledge),
            "log_format": FORMAT_VERSION,
            "versions": package_versions(),
            "git": git_state(),
            "machine": machine(),
            "numeric_regime": numeric_regime_record(),
        }
        if source is not None:  # plugins and own loops only: built-in runs keep their bytes
            self.config["algorithm_source"] = dict(source)
        where = str(spec.relative_dir)
        if resume and checkpoint_every is None:
            raise UserError(
                f"{where} holds a checkpoint, but {spec.algorithm} keeps none now: remove the "
                "run folder to start it again"
            )
        payload: dict[str, Any] | None = None
        header: checkpoint.Header | None = None
        if resume:
            header, payload = checkpoint.read_payload(state_path)
            checkpoint.check_identity(
                header.identity, checkpoint.identity_of(self.config), where
            )
            self.start = time.perf_counter() - header.wall_seconds
        else:
            self.write_config()

        seed_everything(spec.seed)
        env.action_space.seed(spec.seed)
        env.observation_space.seed(spec.seed)
        metadata = {
            "task": spec.task,
            "task_kwargs": json.dumps(dict(spec.task_kwargs), sort_keys=True),
            "algorithm": spec.algorithm,
            "seed": spec.seed,
            "suite": spec.suite,
        }
        self.mcap_path = self.run_dir / MCAP_NAME
        if payload is None:
            self.recorder = Recorder(
                self.mcap_path,
                record_obs=record_obs,
                obs_dim=obs_dim(env.observation_space),
                epsilon_risk=epsilon_risk,
                metadata=metadata,
            )
        else:
            try:
                self.recorder = Recorder.reopen(
                    self.mcap_path,
                    payload["recorder"],
                    record_obs=record_obs,
                    obs_dim=obs_dim(env.observation_space),
                    epsilon_risk=epsilon_risk,
                )
            except (OSError, ValueError) as exc:
                raise UserError(
                    f"{where}: its log cannot continue from its checkpoint ({exc}): remove the "
                    "run folder to start it again"
                ) from None
        kill_at = checkpoint.kill_step()
        wrapper = RecordingWrapper if kill_at is None else checkpoint.KillAtStep
        extra = {} if kill_at is None else {"kill_at": kill_at}
        self.env = wrapper(
            env, self.recorder, "train", spec.budget, seed=spec.seed, progress=progress, **extra
        )
        """The training env: every step recorded, ``env.exhausted`` once the budget is spent."""
        self._resume_payload = payload
        self.checkpointer: checkpoint.Checkpointer | None = None
        """The run's checkpoints (``env.checkpointer`` too); None when it keeps none."""
        if checkpoint_every is not None:
            self.checkpointer = checkpoint.Checkpointer(
                self,
                checkpoint_every,
                boundaries=0 if header is None else header.boundaries,
                resumed=payload is not None,
                on_saved=on_checkpoint,
            )
            self.env.checkpointer = self.checkpointer
        if payload is not None:
            self.env.restore(payload["wrapper"])
            env.reset(seed=spec.seed)  # makes what gymnasium makes lazily; reset again next

    @property
    def resumed(self) -> bool:
        """The run continues from a checkpoint (:meth:`resume_agent` gives its agent)."""
        return self._resume_payload is not None

    def resume_agent(self) -> Any:
        """The checkpoint's agent, bound to this run's env, and every random stream (global
        and the env's) set back to the checkpoint's."""
        payload = self._resume_payload
        assert payload is not None
        agent = checkpoint.load_agent(payload["agent"], self.env, self.recorder)
        checkpoint.restore_global_generators(payload["globals"])
        checkpoint.restore_env_generators(self.env.env, payload["env"])
        self._resume_payload = None
        return agent

    @property
    def checkpoint(self) -> Path | None:
        """Where the final policy goes (``run.json``'s ``checkpoint``); None when absent."""
        name = self.config["checkpoint"]
        return None if name is None else self.run_dir / name

    def write_config(self) -> None:
        """Write :attr:`config` as ``run.json`` (atomically)."""
        write_text_atomic(self.run_dir / RUN_CONFIG_NAME, json.dumps(self.config, indent=2) + "\n")

    def finish(
        self,
        load: Callable[[gym.Env[Any, Any]], Policy],
        *,
        portable: PortableOf | None = None,
    ) -> dict[str, Any]:
        """Close the training env, evaluate ``load(eval_task)`` (the final policy) for one
        episode per evaluation seed through the recorder, close the log, write the evaluated
        policy as ``policy.onnx`` where ``portable`` says how (:mod:`benchmarks.onnx_export`)
        and ``summary.json`` from the log; returns the summary."""
        spec = self.spec
        self.env.close()
        eval_task = make_task(spec)
        eval_task.action_space.seed(self.eval_seeds[0] if self.eval_seeds else spec.seed)
        eval_env = RecordingWrapper(eval_task, self.recorder, "eval", progress=self._progress)
        policy = load(eval_task)
        evaluate(policy, eval_env, self.eval_seeds)
        eval_env.close()
        self.recorder.close()
        if portable is not None:  # after the log is closed: nothing recorded depends on it
            write_portable(portable, policy, eval_task, self.run_dir)

        summary: dict[str, Any] = {
            "task": spec.task,
            "task_kwargs": dict(spec.task_kwargs),
            "task_folder": spec.task_folder,
            "algorithm": spec.algorithm,
            "seed": spec.seed,
            "epsilon_risk": self.epsilon_risk,
            **summarize(self.mcap_path, epsilon_risk=self.epsilon_risk),
        }
        summary["wall_seconds"] = round(time.perf_counter() - self.start, 3)
        write_text_atomic(
            self.run_dir / SUMMARY_NAME, json.dumps(summary, indent=2, allow_nan=False) + "\n"
        )
        (self.run_dir / checkpoint.STATE_NAME).unlink(missing_ok=True)
        return summary

    def __enter__(self) -> RunSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.recorder.close()  # a no-op after finish; else the log ends readable, unfinished


def execute_run(
    spec: RunSpec,
    out_dir: str | Path,
    *,
    progress: ProgressCallback | None = None,
    on_checkpoint: CheckpointCallback | None = None,
) -> dict[str, Any]:
    """Execute one run into its folder under ``out_dir``; returns the summary.

    The folder must not hold a finished run (the caller resumes or removes it). A folder with
    a training-state checkpoint continues from it (:mod:`benchmarks.checkpoint`).
    ``on_checkpoint(run_dir, header)`` is called after each checkpoint is complete on disk.
    """
    start = time.perf_counter()
    entry = get_algorithm(spec.algorithm)
    env = make_task(spec)
    reason = entry.unsupported(env)
    if reason:
        env.close()
        raise UserError(f"{spec.algorithm} cannot run on {spec.task}: {reason}")
    epsilon_risk = epsilon_risk_of(env, spec.task)
    try:
        config = make_config(
            entry,
            dict(spec.overrides),
            task=TaskContext(spec.task, epsilon_risk, discrete_actions(env)),
        )
        source = algorithm_source(spec.algorithm)
    except UserError:
        env.close()
        raise
    with RunSession(
        spec,
        out_dir,
        env,
        epsilon_risk=epsilon_risk,
        algorithm_config=config_record(config),
        checkpoint_name=entry.checkpoint_name,
        task_knowledge=entry.task_knowledge(config),
        source=source,
        progress=progress,
        start=start,
        checkpoint_every=checkpoint_every_of(spec, entry),
        on_checkpoint=on_checkpoint,
    ) as run:
        train_env = run.env
        agent = run.resume_agent() if run.resumed else entry.make(config, train_env, spec.seed)
        agent.train(train_env, spec.budget)
        if not (train_env.exhausted or getattr(agent, "schedule_complete", False)):
            raise RuntimeError(
                f"{spec.algorithm} stopped training after {train_env.steps_done} steps and "
                f"{train_env.episodes_done} episodes, before its budget was spent"
            )
        checkpoint = run.run_dir / entry.checkpoint_name
        agent.save(checkpoint)
        return run.finish(
            lambda eval_task: entry.load(checkpoint, eval_task), portable=entry.portable
        )


def checkpoint_every_of(spec: RunSpec, entry: Any) -> int | None:
    """The run's checkpoint cadence: the suite's, else the algorithm's default; None when the
    algorithm keeps no checkpoints."""
    default = entry.checkpoint_every
    if default is None:
        return None
    if spec.checkpoint_every is not None:
        return int(spec.checkpoint_every)
    return int(default(spec) if callable(default) else default)


def is_finished(spec: RunSpec, out_dir: str | Path) -> bool:
    """The run's ``summary.json`` exists."""
    return (spec.run_dir(out_dir) / SUMMARY_NAME).is_file()


def read_summary(spec: RunSpec, out_dir: str | Path) -> dict[str, Any]:
    """The finished run's summary."""
    summary: dict[str, Any] = json.loads((spec.run_dir(out_dir) / SUMMARY_NAME).read_text())
    return summary
