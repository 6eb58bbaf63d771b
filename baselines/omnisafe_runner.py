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

The final policy is OmniSafe's actor (and its observation normalizer), saved as ``policy.pt``;
:func:`load_policy` gives it back with a deterministic ``act``: the actor's mean action, the
argmax for a discrete task. The same deterministic policy is written as ``policy.onnx``
(:func:`portable`), which ``verify --onnx`` runs without OmniSafe or torch.
"""

from __future__ import annotations

import contextlib
import copy
import io
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch

from benchmarks.algorithms import AlgorithmEntry, Budget
from benchmarks.atomic import write_bytes_atomic
from benchmarks.errors import UserError, suggest
from benchmarks.onnx_export import Portable
from benchmarks.recorder import BudgetExhausted
from envs import omnisafe_adapters as adapters  # first: it prepares Safety-Gymnasium for OmniSafe

# isort: split
from omnisafe.algorithms import ALGORITHM2TYPE
from omnisafe.algorithms.algo_wrapper import AlgoWrapper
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

    def train(self, env: gym.Env[Any, Any], budget: Budget) -> None:
        """Run OmniSafe's ``learn`` with every step through ``env`` (the recorder)."""
        wish = self.config.steps_per_epoch or int(self._defaults.algo_cfgs.steps_per_epoch)
        horizon = _horizon(env)
        total, steps_per_epoch = plan_epochs(budget, horizon, wish)
        check_epoch_length(self.algo, self.task_id, steps_per_epoch, horizon)
        out = _run_dir(env) / "omnisafe"
        out.mkdir(parents=True, exist_ok=True)
        cfgs = self.custom_cfgs(total, steps_per_epoch, out)
        with (
            open(out / "console.log", "a", encoding="utf-8") as console,
            contextlib.redirect_stdout(console),
            _torch_globals_restored(),
        ):
            with adapters.bind_env(
                env, safety_gymnasium_resets=self.config.safety_gymnasium_resets
            ):
                agent = AlgoWrapper(self.algo, self.task_id, custom_cfgs=cfgs)
                if not adapters.binding_consumed(self.task_id):
                    raise RuntimeError(f"OmniSafe built no adapter env for {self.task_id}")
            if _training_cmdp(agent).env is not env:
                raise RuntimeError("OmniSafe's training env is not the recorded env")
            try:
                agent.learn()
            except BudgetExhausted:  # an episode budget, spent inside OmniSafe's epoch
                agent.agent.logger.close()
            agent.agent.logger.torch_save()
        self.log_dir = Path(agent.agent.logger.log_dir)
        checkpoint = self.log_dir / "torch_save" / f"epoch-{agent.agent.logger.current_epoch}.pt"
        self._policy = OmniSafePolicy.from_omnisafe(
            torch.load(checkpoint, weights_only=True), agent.cfgs, self.algo, env
        )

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
