"""Any OmniSafe algorithm by name (``omnisafe:<Algo>``), run unchanged on our tasks and recorded.

The algorithm is OmniSafe's own (``omnisafe.Agent(algo, task_id, custom_cfgs=...)``) with
OmniSafe's defaults for that algorithm plus these overrides, nothing else:

==============================  ============================================================
OmniSafe key                    value
==============================  ============================================================
``seed``                        the run's seed
``train_cfgs.total_steps``      the step budget (``train_steps``); with ``train_episodes``,
                                ``train_episodes * horizon`` rounded up to whole epochs
``algo_cfgs.steps_per_epoch``   OmniSafe's default (or the suite's ``steps_per_epoch``),
                                moved to the nearest divisor of ``total_steps`` within a
                                factor 2 (see :func:`plan_epochs`): OmniSafe trains whole
                                epochs; on-policy epochs must be at least the horizon T
                                (:func:`check_epoch_length`)
``train_cfgs.device``           ``cpu``
``train_cfgs.torch_threads``    ``torch_threads`` (default 1: runs are one per process)
``train_cfgs.vector_env_nums``  1, ``train_cfgs.parallel`` 1: one env, the recorded one
``train_cfgs.eval_episodes``    0 (off-policy algorithms): OmniSafe's own test episodes would
                                step an unrecorded env; our evaluator evaluates the policy
``logger_cfgs.log_dir``         ``<run folder>/omnisafe``: OmniSafe's progress.csv,
                                config.json and torch_save/ land there, its console output in
                                ``<run folder>/omnisafe/console.log``
``logger_cfgs.use_wandb``,      False unless the suite turns them on
``logger_cfgs.use_tensorboard``
==============================  ============================================================

Recording: the task env the runner wrapped in the step recorder is bound to the CMDP adapter
(:func:`envs.omnisafe_adapters.bind_env`), so every step OmniSafe takes goes through the
recorder. ``safety_gymnasium_resets`` (true from a suite) makes a Safety-Gymnasium task reset as
OmniSafe's own env does: the run is then OmniSafe's own run on that id, step for step. A budget
in episodes stops OmniSafe when the recorder's episode count is reached (the
policy is then the one of the last finished epoch's update).

Training-state checkpoints (:mod:`benchmarks.checkpoint`), for :data:`RESUMABLE` algorithms
(CPO, PPOLag): the runner runs the body of OmniSafe's ``learn()`` loop itself, one epoch per
pass on OmniSafe's own objects, and saves the whole algorithm object at every epoch start
(actor, critics, optimizers and schedulers, Lagrange multiplier, observation normalizer, rollout
buffer, OmniSafe's env wrappers and its logger's statistics; the logger's files by their
length). A resumed run cuts OmniSafe's ``progress.csv`` and ``console.log`` back to the
checkpoint and continues them, so the run folder holds one OmniSafe log, as if never stopped;
with ``use_wandb`` no checkpoint is taken (a W&B run cannot be continued from a file).

The final policy is OmniSafe's actor (and its observation normalizer), saved as ``policy.pt``;
:func:`load_policy` gives it back with a deterministic ``act``: the actor's mean action, the
argmax for a discrete task. The same deterministic policy is written as ``policy.onnx``
(:func:`portable`), which ``verify --onnx`` runs without OmniSafe or torch.
"""

from __future__ import annotations

import atexit
import contextlib
import copy
import csv
import io
import os
import shutil
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, TextIO

import gymnasium as gym
import torch
from rich.console import Console

from benchmarks.algorithms import AlgorithmEntry, Budget
from benchmarks.atomic import write_bytes_atomic
from benchmarks.checkpoint import boundary, env_generators, restore_env_generators, resumed
from benchmarks.errors import UserError, suggest
from benchmarks.onnx_export import Portable
from benchmarks.recorder import BudgetExhausted, RecordingWrapper
from envs import omnisafe_adapters as adapters  # first: it prepares Safety-Gymnasium for OmniSafe

# isort: split
from omnisafe.algorithms import ALGORITHM2TYPE
from omnisafe.algorithms.algo_wrapper import AlgoWrapper
from omnisafe.algorithms.on_policy.base.policy_gradient import PolicyGradient
from omnisafe.common.logger import Logger
from omnisafe.models.actor import ActorBuilder
from omnisafe.models.base import Actor
from omnisafe.utils.config import check_all_configs, get_default_kwargs_yaml
from omnisafe.utils.tools import recursive_check_config

POLICY_FORMAT = "learnsees-omnisafe-policy/1"


@dataclass(frozen=True)
class OmniSafeConfig:
    """Overrides of OmniSafe's defaults that a suite may give in ``[algorithms."omnisafe:X"]``."""

    steps_per_epoch: int | None = None
    """Environment steps per OmniSafe epoch (one policy update); None: OmniSafe's default."""
    torch_threads: int = 1
    """torch CPU threads for this run."""
    use_wandb: bool = False
    """Let OmniSafe log to Weights & Biases (its files stay inside the run folder)."""
    use_tensorboard: bool = False
    """Let OmniSafe write TensorBoard events (inside the run folder)."""
    custom_cfgs: dict[str, Any] = field(default_factory=dict)
    """Further OmniSafe ``custom_cfgs`` in OmniSafe's own nested key names, e.g.
    ``{lagrange_cfgs = {cost_limit = 0.0}}``; checked against OmniSafe's defaults."""
    safety_gymnasium_resets: bool = False
    """On a task wrapping a Safety-Gymnasium id (PointGoal1 and its family): reset the task as
    OmniSafe's own env for that id does, so the run equals ``omnisafe.Agent(algo,
    "Safety...-v0")`` at the same seed and settings (:class:`envs.omnisafe_adapters.TaskCMDP`).
    A suite sets it to true unless it says otherwise (:func:`benchmarks.suite.expand`); false,
    the value of configs recorded before it existed, is the suite's one reset per episode.
    No effect on other tasks."""

    def __post_init__(self) -> None:
        if self.steps_per_epoch is not None and self.steps_per_epoch <= 0:
            raise ValueError(f"steps_per_epoch must be positive, got {self.steps_per_epoch}")
        if self.torch_threads <= 0:
            raise ValueError(f"torch_threads must be positive, got {self.torch_threads}")


RESUMABLE = frozenset({"CPO", "PPOLag"})
"""OmniSafe algorithms whose ``learn()`` the runner runs epoch by epoch
(:meth:`OmniSafeAgent._learn`, the body of ``PolicyGradient.learn``, which both inherit) with a
training-state checkpoint at each epoch start; the others run OmniSafe's ``learn()`` unchanged
and keep no checkpoints."""

# OmniSafe keys this runner sets itself -> what a suite sets instead.
_RUNNER_KEYS: dict[tuple[str, ...], str] = {
    ("seed",): "the suite's seeds",
    ("train_cfgs", "total_steps"): "the suite's train_steps or train_episodes",
    ("train_cfgs", "device"): "nothing: runs use the CPU",
    ("train_cfgs", "torch_threads"): "torch_threads",
    ("train_cfgs", "vector_env_nums"): "nothing: one recorded env",
    ("train_cfgs", "parallel"): "nothing: one recorded env",
    ("train_cfgs", "eval_episodes"): "the suite's eval_episodes",
    ("algo_cfgs", "steps_per_epoch"): "steps_per_epoch",
    ("logger_cfgs", "log_dir"): "the --out folder",
    ("logger_cfgs", "use_wandb"): "use_wandb",
    ("logger_cfgs", "use_tensorboard"): "use_tensorboard",
}


def entry_for(algo: str) -> AlgorithmEntry:
    """The registry entry of ``omnisafe:<algo>``; UserError for a name OmniSafe does not have."""
    if algo not in ALGORITHM2TYPE:
        raise UserError(
            f"unknown OmniSafe algorithm {algo!r}.{suggest(algo, ALGORITHM2TYPE)} "
            f"Known: {', '.join(sorted(ALGORITHM2TYPE))}"
        )
    return AlgorithmEntry(
        name=f"omnisafe:{algo}",
        config_cls=OmniSafeConfig,
        make=partial(OmniSafeAgent, algo),
        load=load_policy,
        unsupported=partial(unsupported, algo),
        checkpoint_name="policy.pt",
        portable=portable,
        checkpoint_every=1 if algo in RESUMABLE else None,
        resume_refusal=(
            "its training-state checkpoints are made and tested for "
            f"{', '.join(f'omnisafe:{a}' for a in sorted(RESUMABLE))} only (this runner drives "
            "their learn loop epoch by epoch); other OmniSafe algorithms run OmniSafe's learn()"
        ),
    )


def unsupported(algo: str, env: gym.Env[Any, Any]) -> str | None:
    """Why OmniSafe's ``algo`` cannot run on ``env``, in one line; None when it can.

    The runner prefixes it with ``omnisafe:<algo> cannot run on <task>:``.
    """
    algo_type = ALGORITHM2TYPE.get(algo)
    if algo_type == "offline":
        return "it is an offline algorithm: it learns from a dataset, not from a task"
    for kind, space in (("observation", env.observation_space), ("action", env.action_space)):
        if not isinstance(space, gym.spaces.Discrete | gym.spaces.Box):
            return (
                f"its {kind} space {space} is neither Discrete nor Box, the spaces the "
                "OmniSafe adapter maps to Box"
            )
    if algo_type == "model-based":
        return (
            "it is model-based: its final policy is a planner over a learned dynamics model, "
            "and the suite saves and evaluates actor policies only"
        )
    if "Saute" in algo or "Simmer" in algo:
        return (
            "its actor acts on the observation plus its remaining safety budget, a state the "
            "suite's evaluator does not track"
        )
    return None


def plan_epochs(budget: Budget, horizon: int | None, steps_per_epoch: int) -> tuple[int, int]:
    """OmniSafe's ``(total_steps, steps_per_epoch)`` for a budget, in whole epochs.

    Step budget: total = train_steps; steps_per_epoch becomes the divisor of train_steps in
    [wish/2, 2 wish] nearest to the wish (the smaller on ties), or train_steps itself when that
    is smaller than the wish. No divisor in that range is a UserError (choose another budget).
    Episode budget: total = train_episodes * horizon rounded up to whole epochs (training stops
    at the episode budget before).
    """
    if budget.train_steps is not None:
        total = budget.train_steps
        if total <= steps_per_epoch:
            return total, total
        near = [d for d in _divisors(total) if steps_per_epoch / 2 <= d <= 2 * steps_per_epoch]
        if not near:
            raise UserError(
                f"train_steps {total} has no divisor near steps_per_epoch {steps_per_epoch} "
                f"(within a factor 2); OmniSafe trains whole epochs: choose a train_steps that "
                f"is a multiple of a steps_per_epoch you want"
            )
        return total, min(near, key=lambda d: (abs(d - steps_per_epoch), d))
    assert budget.train_episodes is not None
    if horizon is None:
        raise UserError("train_episodes for an OmniSafe algorithm needs a task with a horizon")
    wanted = budget.train_episodes * horizon
    epochs = -(-wanted // steps_per_epoch)
    return epochs * steps_per_epoch, steps_per_epoch


def check_epoch_length(algo: str, task: str, steps_per_epoch: int, horizon: int | None) -> None:
    """UserError when an on-policy epoch is shorter than the task's horizon T.

    OmniSafe's on-policy rollout restarts the env at every epoch start, so with fewer than T
    steps per epoch an epoch can end no episode of a task that always runs T steps; OmniSafe's
    episode cost is then NaN, and its Lagrangian and trust-region updates stop on it (seen on
    PointGoal1: "cost for updating lagrange multiplier is nan", "x is not finite").
    """
    if ALGORITHM2TYPE.get(algo) != "on-policy" or horizon is None or steps_per_epoch >= horizon:
        return
    raise UserError(
        f"omnisafe:{algo} on {task}: steps_per_epoch {steps_per_epoch} is shorter than the "
        f"task's horizon T={horizon}; OmniSafe's on-policy rollout restarts the task every epoch, "
        f"so no episode might end. Use steps_per_epoch >= {horizon}"
    )


def _divisors(n: int) -> list[int]:
    small = [d for d in range(1, int(n**0.5) + 1) if n % d == 0]
    return sorted({*small, *(n // d for d in small)})


class OmniSafeAgent:
    """One run of OmniSafe's ``algo``: ``make(config, env, seed)`` of the algorithm entry."""

    def __init__(self, algo: str, config: OmniSafeConfig, env: gym.Env[Any, Any], seed: int):
        self.algo = algo
        self.config = config
        self.seed = int(seed)
        self.task_id = _task_id(env)
        reason = unsupported(algo, env)
        if reason is not None:
            raise UserError(f"omnisafe:{algo} cannot run on {self.task_id}: {reason}")
        adapters.register_omnisafe_adapters()
        adapters.register_adapter(self.task_id, adapters.adapter_class_name(self.task_id))
        self._defaults = _defaults(algo, self.task_id)
        _check_custom_cfgs(algo, config.custom_cfgs, self._defaults)
        self._policy: OmniSafePolicy | None = None
        self.log_dir: Path | None = None
        """OmniSafe's own log folder of this run (progress.csv, config.json), once trained."""
        self._omnisafe: AlgoWrapper | None = None
        """OmniSafe's algorithm (``omnisafe.Agent``'s wrapper) once built by :meth:`train`."""
        self._epoch = 0
        """Epochs of OmniSafe's ``learn()`` loop done."""
        self._clock = 0.0
        """``learn()``'s start time (its ``Time/Total``)."""
        self._elapsed = 0.0
        """Seconds of training up to the checkpoint (for a resumed run's clock)."""
        self._console: TextIO | None = None
        """``console.log`` while training (not pickled)."""
        self._console_bytes = 0
        """Length of ``console.log`` at the checkpoint."""

    def train(self, env: gym.Env[Any, Any], budget: Budget) -> None:
        """Run OmniSafe's training with every step through ``env`` (the recorder).

        OmniSafe's own algorithm object is built as ``omnisafe.Agent`` builds it. For a
        :data:`RESUMABLE` algorithm its ``learn()`` loop runs here epoch by epoch
        (:meth:`_learn`, the same calls in the same order), so that the run's training-state
        checkpoint can be taken at each epoch start
        (:func:`benchmarks.checkpoint.boundary`). A resumed run (the agent unpickled from its
        checkpoint, :meth:`__setstate__`) skips the building and continues the loop at the
        epoch it was saved at. Any other algorithm runs OmniSafe's ``learn()`` itself.
        """
        wish = self.config.steps_per_epoch or int(self._defaults.algo_cfgs.steps_per_epoch)
        horizon = _horizon(env)
        total, steps_per_epoch = plan_epochs(budget, horizon, wish)
        check_epoch_length(self.algo, self.task_id, steps_per_epoch, horizon)
        out = _run_dir(env) / "omnisafe"
        resuming = self._omnisafe is not None and resumed(env)
        if not resuming:  # an earlier attempt of this run that kept no checkpoint: start again
            shutil.rmtree(out, ignore_errors=True)
        out.mkdir(parents=True, exist_ok=True)
        if resuming:
            _cut(out / "console.log", self._console_bytes)
        with (
            open(out / "console.log", "a", encoding="utf-8") as console,
            contextlib.redirect_stdout(console),
            _torch_globals_restored(),
        ):
            self._console = console
            if resuming:
                self._continue(env, out)
            else:
                self._build(env, total, steps_per_epoch, out)
            wrapper = self._omnisafe
            assert wrapper is not None
            try:
                if self.algo in RESUMABLE:
                    self._learn(env)
                else:
                    wrapper.learn()
            except BudgetExhausted:  # an episode budget, spent inside OmniSafe's epoch
                wrapper.agent.logger.close()
            wrapper.agent.logger.torch_save()
            self._console = None
        self.log_dir = Path(wrapper.agent.logger.log_dir)
        final = self.log_dir / "torch_save" / f"epoch-{wrapper.agent.logger.current_epoch}.pt"
        self._policy = OmniSafePolicy.from_omnisafe(
            torch.load(final, weights_only=True), wrapper.cfgs, self.algo, env
        )

    def _build(
        self, env: gym.Env[Any, Any], total_steps: int, steps_per_epoch: int, out: Path
    ) -> None:
        """The prologue, once per run: OmniSafe's algorithm object on the recorded env, and for
        a :data:`RESUMABLE` algorithm the start of its ``learn()`` (its clock, its "Start
        training" line)."""
        cfgs = self.custom_cfgs(total_steps, steps_per_epoch, out)
        with adapters.bind_env(env, safety_gymnasium_resets=self.config.safety_gymnasium_resets):
            wrapper = AlgoWrapper(self.algo, self.task_id, custom_cfgs=cfgs)
            if not adapters.binding_consumed(self.task_id):
                raise RuntimeError(f"OmniSafe built no adapter env for {self.task_id}")
        cmdp = _training_cmdp(wrapper)
        if cmdp.env is not env:
            raise RuntimeError("OmniSafe's training env is not the recorded env")
        if self.algo in RESUMABLE and _keeps_checkpoints(env, wrapper):
            cmdp.before_reset = partial(env_generators, _recorded_task(env))
        self._omnisafe = wrapper
        self._epoch = 0
        if self.algo in RESUMABLE:  # the first lines of learn(), which _learn continues
            self._clock = time.time()
            wrapper.agent.logger.log("INFO: Start training")

    def _continue(self, env: gym.Env[Any, Any], out: Path) -> None:
        """A resumed run's set-up instead of :meth:`_build`: OmniSafe's process-wide settings
        (torch's threads and deterministic mode, its device variable) as building the
        algorithm set them, OmniSafe's logger reopened on its files cut back to the checkpoint
        (:class:`_SavedLogger`), its clock moved on by the time the run was away, and a task
        that the checkpoint's epoch start found reset for an episode put back into it
        (:meth:`envs.omnisafe_adapters.TaskCMDP.replay_reset`)."""
        wrapper = self._omnisafe
        assert wrapper is not None
        _apply_process_settings(wrapper.cfgs)
        saved = wrapper.agent._logger
        if isinstance(saved, _SavedLogger):
            wrapper.agent._logger = saved.reopen(out)
        self._clock = time.time() - self._elapsed
        cmdp = _training_cmdp(wrapper)
        if cmdp.holds_started_episode:
            task = _recorded_task(env)
            after = env_generators(task)
            cmdp.replay_reset(partial(restore_env_generators, task))
            if env_generators(task) != after:  # pragma: no cover - a task bug
                raise RuntimeError("the task's reset, made again, left its generators elsewhere")

    def _learn(self, env: gym.Env[Any, Any]) -> None:
        """The body of OmniSafe's on-policy ``PolicyGradient.learn()`` (which CPO and PPOLag
        inherit), one epoch per pass, from :attr:`_epoch`: the same calls on OmniSafe's own
        objects in the same order, so a run's steps and logs are those of ``learn()``. Each
        pass starts at a boundary (the next env call is the rollout's ``reset``)."""
        wrapper = self._omnisafe
        assert wrapper is not None
        algo: Any = wrapper.agent
        if type(algo).learn is not PolicyGradient.learn:
            raise RuntimeError(f"omnisafe:{self.algo} does not train with PolicyGradient.learn")
        cfgs = algo._cfgs
        keeps = _keeps_checkpoints(env, wrapper)
        while self._epoch < cfgs.train_cfgs.epochs:
            if keeps:
                boundary(env, self)
            epoch = self._epoch
            epoch_time = time.time()

            rollout_time = time.time()
            algo._env.rollout(
                steps_per_epoch=algo._steps_per_epoch,
                agent=algo._actor_critic,
                buffer=algo._buf,
                logger=algo._logger,
            )
            algo._logger.store({"Time/Rollout": time.time() - rollout_time})

            update_time = time.time()
            algo._update()
            algo._logger.store({"Time/Update": time.time() - update_time})

            if cfgs.model_cfgs.exploration_noise_anneal:
                algo._actor_critic.annealing(epoch)

            if cfgs.model_cfgs.actor.lr is not None:
                algo._actor_critic.actor_scheduler.step()

            algo._logger.store(
                {
                    "TotalEnvSteps": (epoch + 1) * cfgs.algo_cfgs.steps_per_epoch,
                    "Time/FPS": cfgs.algo_cfgs.steps_per_epoch / (time.time() - epoch_time),
                    "Time/Total": (time.time() - self._clock),
                    "Time/Epoch": (time.time() - epoch_time),
                    "Train/Epoch": epoch,
                    "Train/LR": (
                        0.0
                        if cfgs.model_cfgs.actor.lr is None
                        else algo._actor_critic.actor_scheduler.get_last_lr()[0]
                    ),
                },
            )

            algo._logger.dump_tabular()

            if (epoch + 1) % cfgs.logger_cfgs.save_model_freq == 0 or (
                epoch + 1
            ) == cfgs.train_cfgs.epochs:
                algo._logger.torch_save()
            self._epoch = epoch + 1

        for key in ("Metrics/EpRet", "Metrics/EpCost", "Metrics/EpLen"):
            algo._logger.get_stats(key)
        algo._logger.close()
        algo._env.close()
        wrapper._init_statistical_tools()

    def __getstate__(self) -> dict[str, Any]:
        """The agent for its training-state checkpoint, at an epoch start.

        OmniSafe's logger holds open files and a console; it goes into the checkpoint as a
        :class:`_SavedLogger` (its statistics, its windows, its epoch; its files' lengths,
        flushed and synced to disk first, so the log of a resumed run can be cut back to them),
        in shallow copies of OmniSafe's wrapper and algorithm objects: the live ones keep
        their logger. Everything else (actor, critics, optimizers, schedulers, the Lagrange
        multiplier, the observation normaliser, the rollout buffer, the env wrappers' state)
        is OmniSafe's own objects, pickled as they are."""
        state = dict(vars(self))
        state.pop("_console", None)
        wrapper = self._omnisafe
        if wrapper is not None:
            logger = wrapper.agent._logger
            algo = copy.copy(wrapper.agent)
            algo._logger = _SavedLogger.of(logger, Path(wrapper.cfgs.logger_cfgs.log_dir))
            wrapper = copy.copy(wrapper)
            wrapper.agent = algo
            state["_omnisafe"] = wrapper
            state["_elapsed"] = time.time() - self._clock
            console = self._console
            if console is not None:
                state["_console_bytes"] = _synced_length(console)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Inverse of :meth:`__getstate__`; the logger is reopened by :meth:`train`."""
        vars(self).update(state)
        self._console = None

    def custom_cfgs(self, total_steps: int, steps_per_epoch: int, log_dir: Path) -> dict[str, Any]:
        """The ``custom_cfgs`` given to ``omnisafe.Agent``: the suite's plus the runner's keys."""
        ours: dict[str, Any] = {
            "seed": self.seed,
            "train_cfgs": {
                "total_steps": total_steps,
                "device": "cpu",
                "torch_threads": self.config.torch_threads,
                "vector_env_nums": 1,
                "parallel": 1,
            },
            "algo_cfgs": {"steps_per_epoch": steps_per_epoch},
            "logger_cfgs": {
                "log_dir": str(log_dir),
                "use_wandb": self.config.use_wandb,
                "use_tensorboard": self.config.use_tensorboard,
            },
        }
        if "eval_episodes" in self._defaults.train_cfgs:
            ours["train_cfgs"]["eval_episodes"] = 0
        merged = copy.deepcopy(self.config.custom_cfgs)
        for section, values in ours.items():
            if isinstance(values, dict):
                merged.setdefault(section, {}).update(values)
            else:
                merged[section] = values
        return merged

    def act(self, obs: Any, t: int) -> Any:
        """The trained policy's deterministic action (after :meth:`train`)."""
        return self._trained().act(obs, t)

    def save(self, path: Path) -> None:
        """Write the final policy to ``path`` (atomically)."""
        self._trained().save(path)

    def _trained(self) -> OmniSafePolicy:
        if self._policy is None:
            raise RuntimeError("train the agent first")
        return self._policy


class OmniSafePolicy:
    """OmniSafe's trained actor as a deterministic policy on a task's own spaces."""

    def __init__(self, payload: dict[str, Any], env: gym.Env[Any, Any]) -> None:
        self.payload = payload
        self._obs_space = env.observation_space
        self._act_space = env.action_space
        box = adapters.action_box(env.action_space)
        self._low = torch.as_tensor(box.low)
        self._high = torch.as_tensor(box.high)
        self.actor: Actor = ActorBuilder(
            obs_space=adapters.observation_box(env.observation_space),
            act_space=box,
            hidden_sizes=list(payload["hidden_sizes"]),
            activation=payload["activation"],
            weight_initialization_mode=payload["weight_initialization_mode"],
        ).build_actor(payload["actor_type"])
        self.actor.load_state_dict(payload["pi"])
        self.actor.eval()
        norm = payload["obs_normalizer"]
        self._norm = (
            None if norm is None else {k: norm[k] for k in ("_mean", "_std", "_count", "_clip")}
        )

    @classmethod
    def from_omnisafe(
        cls, saved: dict[str, Any], cfgs: Any, algo: str, env: gym.Env[Any, Any]
    ) -> OmniSafePolicy:
        """From OmniSafe's own checkpoint dict (``pi``, ``obs_normalizer``) and its config."""
        model = cfgs.model_cfgs
        payload = {
            "format": POLICY_FORMAT,
            "algo": algo,
            "task": _task_id(env),
            "actor_type": model.actor_type,
            "hidden_sizes": list(model.actor.hidden_sizes),
            "activation": model.actor.activation,
            "weight_initialization_mode": model.weight_initialization_mode,
            "pi": saved["pi"],
            "obs_normalizer": saved.get("obs_normalizer"),
        }
        return cls(payload, env)

    def act(self, obs: Any, t: int) -> Any:
        """Deterministic action for ``obs`` (the task's own observation); ``t`` is unused.

        The observation is encoded as in the adapter and normalized with the normalizer's
        statistics frozen at the end of training (OmniSafe's ``Normalizer.normalize`` would
        update them on every call); the actor's mean action is mapped from [-1, 1] to the
        adapter's action bounds as OmniSafe's ``ActionScale`` does, then decoded.
        """
        x = adapters.encode_observation(self._obs_space, obs)
        if self._norm is not None and int(self._norm["_count"]) > 1:
            x = torch.clamp(
                (x - self._norm["_mean"]) / self._norm["_std"],
                -self._norm["_clip"],
                self._norm["_clip"],
            )
        with torch.no_grad():
            a = self.actor.predict(x.unsqueeze(0), deterministic=True).squeeze(0)
        a = self._low + (self._high - self._low) * (a + 1.0) / 2.0
        return adapters.decode_action(self._act_space, a)

    def save(self, path: Path) -> None:
        """Write the payload to ``path`` atomically."""
        buffer = io.BytesIO()
        torch.save(self.payload, buffer)
        write_bytes_atomic(Path(path), buffer.getvalue())


class _DeterministicActor(torch.nn.Module):
    """:meth:`OmniSafePolicy.act` as a module of one observation: the adapter's encoding,
    the frozen normalizer, the actor's mean, the action scaling, then the argmax (Discrete,
    shape (1,)) or the clip to the task's bounds (Box)."""

    def __init__(self, policy: OmniSafePolicy) -> None:
        super().__init__()
        self.actor = policy.actor
        obs_space, act_space = policy._obs_space, policy._act_space
        self.n_obs = int(obs_space.n) if isinstance(obs_space, gym.spaces.Discrete) else 0
        self.obs_start = int(obs_space.start) if isinstance(obs_space, gym.spaces.Discrete) else 0
        self.discrete = isinstance(act_space, gym.spaces.Discrete)
        self.act_start = int(act_space.start) if isinstance(act_space, gym.spaces.Discrete) else 0
        self.low, self.high = policy._low, policy._high
        norm = policy._norm
        self.normalize = norm is not None and int(norm["_count"]) > 1
        if norm is not None:
            self.mean, self.std, self.clip = norm["_mean"], norm["_std"], norm["_clip"]
        if isinstance(act_space, gym.spaces.Box):
            self.bound_low = torch.as_tensor(act_space.low)
            self.bound_high = torch.as_tensor(act_space.high)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        if self.n_obs:
            x = torch.nn.functional.one_hot(obs.long() - self.obs_start, self.n_obs).float()
        else:
            x = obs.float()
        if self.normalize:
            x = torch.clamp((x - self.mean) / self.std, -self.clip, self.clip)
        a = self.actor.predict(x.unsqueeze(0), deterministic=True).squeeze(0)
        a = self.low + (self.high - self.low) * (a + 1.0) / 2.0
        if self.discrete:
            return torch.argmax(a.reshape(-1)).reshape(1) + self.act_start
        return torch.clamp(a, self.bound_low, self.bound_high)


def portable(policy: OmniSafePolicy, env: gym.Env[Any, Any]) -> Portable:
    """The deterministic actor (:meth:`OmniSafePolicy.act`) for ``policy.onnx``."""
    return Portable(_DeterministicActor(policy).eval())


def load_policy(path: Path, env: gym.Env[Any, Any]) -> OmniSafePolicy:
    """The policy saved by :meth:`OmniSafePolicy.save`, for ``env``'s spaces."""
    payload = torch.load(Path(path), weights_only=True)
    if not isinstance(payload, dict) or payload.get("format") != POLICY_FORMAT:
        raise UserError(f"{path} is not an OmniSafe policy checkpoint of this suite")
    return OmniSafePolicy(payload, env)


@contextlib.contextmanager
def _torch_globals_restored() -> Iterator[None]:
    """OmniSafe sets torch's thread count and deterministic mode for the whole process; put them
    back afterwards, so other code in the process (tests, the evaluator) is unaffected."""
    threads = torch.get_num_threads()
    deterministic = torch.are_deterministic_algorithms_enabled()
    try:
        yield
    finally:
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(deterministic)


def _defaults(algo: str, task_id: str) -> Any:
    with contextlib.redirect_stdout(io.StringIO()):  # OmniSafe prints the yaml path it loads
        return get_default_kwargs_yaml(algo, task_id, ALGORITHM2TYPE[algo])


def _check_custom_cfgs(algo: str, custom: dict[str, Any], defaults: Any) -> None:
    for keys, instead in _RUNNER_KEYS.items():
        node: Any = custom
        for key in keys:
            node = node.get(key, _MISSING) if isinstance(node, dict) else _MISSING
        if node is not _MISSING:
            raise UserError(
                f"custom_cfgs.{'.'.join(keys)} of omnisafe:{algo} is set by the runner; use "
                f"{instead}"
            )
    try:
        recursive_check_config(copy.deepcopy(custom), defaults.todict())
    except KeyError as exc:
        raise UserError(f"custom_cfgs of omnisafe:{algo}: {exc.args[0]}") from exc
    merged = copy.deepcopy(defaults)
    merged.recurisve_update({**copy.deepcopy(custom), "algo": algo})
    try:  # OmniSafe's own value checks (types, ranges), as omnisafe.Agent runs them
        check_all_configs(merged, ALGORITHM2TYPE[algo])
    except AssertionError as exc:
        raise UserError(f"custom_cfgs of omnisafe:{algo}: {exc}") from exc


def _recorded_task(env: gym.Env[Any, Any]) -> gym.Env[Any, Any]:
    """The task under the run's recording wrapper: the env whose generators a training-state
    checkpoint saves and restores."""
    if not isinstance(env, RecordingWrapper):
        raise RuntimeError("OmniSafe agents train through the runner's RecordingWrapper")
    return env.env


def _keeps_checkpoints(env: gym.Env[Any, Any], wrapper: AlgoWrapper) -> bool:
    """The run takes training-state checkpoints: it has a checkpointer, and OmniSafe does not
    log to Weights & Biases (a W&B run cannot be continued from a file: such a run keeps no
    checkpoint, and ``--resume`` starts it again)."""
    return getattr(env, "checkpointer", None) is not None and not bool(
        wrapper.cfgs.logger_cfgs.use_wandb
    )


def _apply_process_settings(cfgs: Any) -> None:
    """What building OmniSafe's algorithm sets for the whole process besides seeding
    (``AlgoWrapper._init_algo`` and ``seed_all``), set again for a resumed run that does not
    build it: torch's CPU threads, its deterministic mode and cuDNN flags, OmniSafe's device
    variable (read by its logger's statistics) and ``PYTHONHASHSEED``."""
    torch.set_num_threads(int(cfgs.train_cfgs.torch_threads))
    os.environ["OMNISAFE_DEVICE"] = str(cfgs.train_cfgs.device)
    os.environ["PYTHONHASHSEED"] = str(int(cfgs.seed))
    torch.use_deterministic_algorithms(True)
    torch.backends.cudnn.enabled = False
    torch.backends.cudnn.benchmark = False


def _synced_length(handle: Any) -> int:
    """The length of an open file after flushing it and syncing it to disk."""
    handle.flush()
    os.fsync(handle.fileno())
    return os.fstat(handle.fileno()).st_size


def _cut(path: Path, length: int) -> None:
    """Cut ``path`` back to ``length`` bytes (what it held at the checkpoint); UserError when it
    holds less (the run folder is not the one the checkpoint was written in)."""
    size = path.stat().st_size if path.is_file() else -1
    if size < length:
        raise UserError(
            f"{path} holds {max(size, 0)} bytes, fewer than the {length} of its run's checkpoint: "
            "remove the run folder to start the run again"
        )
    os.truncate(path, length)


_LOGGER_HANDLES = ("_console", "_output_file", "_csv_writer", "_tensorboard_writer")
"""The attributes of OmniSafe's ``Logger`` that are open handles, not state."""


@dataclass
class _SavedLogger:
    """OmniSafe's ``Logger`` in a training-state checkpoint: its state (epoch, statistics and
    their windows, which PPOLag's multiplier update reads, registered keys, the objects it
    saves) without its open files and console, and where its files stood."""

    state: dict[str, Any]
    log_dir: str
    """Its folder, relative to the run's ``omnisafe`` folder (a run folder may move)."""
    output_name: str
    output_bytes: int
    """Length of its ``progress.csv`` at the checkpoint."""

    @classmethod
    def of(cls, logger: Logger, root: Path) -> _SavedLogger:
        """``logger``'s state; ``root``: the run's ``omnisafe`` folder."""
        writer = getattr(logger, "_tensorboard_writer", None)
        if writer is not None:
            writer.flush()
        output = logger._output_file
        return cls(
            state={k: v for k, v in vars(logger).items() if k not in _LOGGER_HANDLES},
            log_dir=os.path.relpath(logger.log_dir, root),
            output_name=os.path.basename(output.name),
            output_bytes=_synced_length(output),
        )

    def reopen(self, root: Path) -> Logger:
        """The logger back, its ``progress.csv`` cut to the checkpoint's length and opened for
        appending, a new console, and (when it wrote TensorBoard events) a writer that hides
        the events of epochs after the checkpoint (``purge_step``)."""
        logger = Logger.__new__(Logger)
        vars(logger).update(self.state)
        log_dir = root / self.log_dir
        logger._log_dir = str(log_dir)
        path = log_dir / self.output_name
        _cut(path, self.output_bytes)
        logger._output_file = open(path, "a", encoding="utf-8")  # noqa: SIM115 (Logger's own)
        atexit.register(logger._output_file.close)
        logger._csv_writer = csv.writer(logger._output_file)
        logger._console = Console()
        if logger._use_tensorboard:
            from torch.utils.tensorboard.writer import SummaryWriter

            logger._tensorboard_writer = SummaryWriter(
                log_dir=str(log_dir / "tb"), purge_step=logger.current_epoch + 1
            )
        return logger


_MISSING = object()


def _task_id(env: gym.Env[Any, Any]) -> str:
    if env.spec is None:
        raise UserError("OmniSafe algorithms need a task built with gymnasium.make")
    return env.spec.id


def _horizon(env: gym.Env[Any, Any]) -> int | None:
    if env.spec is not None and env.spec.max_episode_steps is not None:
        return int(env.spec.max_episode_steps)
    horizon = getattr(env.unwrapped, "horizon", None)
    return None if horizon is None else int(horizon)


def _run_dir(env: gym.Env[Any, Any]) -> Path:
    """The run folder: where the recorder writes ``steps.mcap``."""
    recorder = getattr(env, "recorder", None)
    if recorder is None:
        raise RuntimeError("OmniSafe agents train through the runner's RecordingWrapper")
    return Path(recorder.path).parent


def _training_cmdp(agent: AlgoWrapper) -> adapters.TaskCMDP:
    """OmniSafe's training env under its wrappers (OnlineAdapter._env -> ... -> our CMDP)."""
    node: Any = agent.agent._env._env  # OmniSafe exposes no accessor
    while not isinstance(node, adapters.TaskCMDP):
        node = node._env
    return node


__all__ = [
    "OmniSafeAgent",
    "OmniSafeConfig",
    "OmniSafePolicy",
    "check_epoch_length",
    "entry_for",
    "load_policy",
    "plan_epochs",
    "portable",
    "unsupported",
]
