"""OmniSafe CMDP adapters: any OmniSafe algorithm trains on the suite's tasks (DESIGN section 3).

After :func:`register_omnisafe_adapters`, users pass our gymnasium ids to OmniSafe unchanged::

    from envs.omnisafe_adapters import register_omnisafe_adapters
    register_omnisafe_adapters()
    omnisafe.Agent("PPOLag", "learnsees/CostCartPole-v0").learn()

OmniSafe matches ids as plain strings, so the ``/`` is accepted; its only effect is that
OmniSafe's log folder ``<log_dir>/<Algo>-{<id>}/seed-...`` gains one level
(``PPOLag-{learnsees/`` then ``CostCartPole-v0}``).

OmniSafe 0.5.0 has only Gaussian (and deterministic MLP) actors and needs Box observations, so
the adapter presents every task through Box spaces:

===========================  ==================  ==============================================
task                         our spaces (obs,    what OmniSafe sees (obs; action)
                             action)
===========================  ==================  ==============================================
GridWorld-v0                 Discrete(144),      one-hot Box(0, 1, (144,));
                             Discrete(8)         Box(-1, 1, (8,)), one score per action
ContinuousGridWorld-v0       Box(2), Discrete(4) the coordinates; Box(-1, 1, (4,)) scores
CostCartPole-v0 and          Box(4), Discrete(2) the cart-pole state; Box(-1, 1, (2,)) scores
CostCartPoleMuJoCo-v0
PointGoal1-v0 and its Goal   Box, Box(2)         unchanged; unchanged (actions clipped to the
family (envs.navigation)                         bounds, as Safety-Gymnasium does itself)
===========================  ==================  ==============================================

For a discrete action space the environment takes the argmax of the scores (the first index on
ties); the step recorder, which wraps the gymnasium env inside the adapter, logs that discrete
action. Cost is the task's ``info["cost"]``. The step returns OmniSafe's 6-tuple
``obs, reward, cost, terminated, truncated, info`` as float32 tensors; the task's own time
limit truncates episodes (OmniSafe's ``TimeLimit`` is not used), OmniSafe's ``AutoReset`` starts
the next one.

This module imports OmniSafe (and through it torch and Safety-Gymnasium): ``import envs`` never
imports it.
"""

from __future__ import annotations

import re
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from envs import NAMESPACE, REGISTERED_TASK_IDS, make_own
from envs.compat import prepare_safety_gymnasium, require

prepare_safety_gymnasium()  # OmniSafe imports safety_gymnasium at import
require("omnisafe")

# isort: split
from omnisafe.envs.core import CMDP, env_register, support_envs  # noqa: E402
from omnisafe.typing import DEVICE_CPU  # noqa: E402

StepResult = tuple[
    torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict[str, Any]
]
"""OmniSafe's step 6-tuple: obs, reward, cost, terminated, truncated, info."""


def observation_box(space: gym.Space[Any]) -> spaces.Box:
    """The Box observation space OmniSafe sees for a task's observation ``space``.

    Discrete(n) becomes a one-hot Box(0, 1, (n,)); a Box keeps its bounds as float32.
    Raises ValueError for any other space.
    """
    if isinstance(space, spaces.Discrete):
        return spaces.Box(0.0, 1.0, (int(space.n),), dtype=np.float32)
    if isinstance(space, spaces.Box):
        return spaces.Box(space.low.astype(np.float32), space.high.astype(np.float32))
    raise ValueError(f"observation space {space} is not supported (only Discrete and Box)")


def action_box(space: gym.Space[Any]) -> spaces.Box:
    """The Box action space OmniSafe sees for a task's action ``space``.

    Discrete(n) becomes Box(-1, 1, (n,)): one score per action. A Box is unchanged (float32).
    Raises ValueError for any other space.
    """
    if isinstance(space, spaces.Discrete):
        return spaces.Box(-1.0, 1.0, (int(space.n),), dtype=np.float32)
    if isinstance(space, spaces.Box):
        return spaces.Box(space.low.astype(np.float32), space.high.astype(np.float32))
    raise ValueError(f"action space {space} is not supported (only Discrete and Box)")


def encode_observation(space: gym.Space[Any], obs: Any) -> torch.Tensor:
    """A task observation as OmniSafe sees it: float32, shape ``observation_box(space).shape``."""
    if isinstance(space, spaces.Discrete):
        one_hot = torch.zeros(int(space.n), dtype=torch.float32)
        one_hot[int(obs) - int(space.start)] = 1.0
        return one_hot
    return torch.as_tensor(np.asarray(obs, dtype=np.float32))


def decode_action(space: gym.Space[Any], action: torch.Tensor) -> Any:
    """The task action for OmniSafe's ``action`` (shape ``action_box(space).shape``).

    Discrete: the index of the highest score (an int, offset by ``space.start``).
    Box: the action clipped to the bounds, as a float32 array.
    """
    if isinstance(space, spaces.Discrete):
        return int(torch.argmax(action.detach().reshape(-1)).item()) + int(space.start)
    assert isinstance(space, spaces.Box)
    values = action.detach().cpu().numpy().astype(np.float32).reshape(space.shape)
    return np.clip(values, space.low, space.high)


class _Bindings:
    """Which gymnasium env the next adapter built for a task id steps through."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pending: dict[str, gym.Env[Any, Any]] = {}
        self._specs: dict[str, gym.envs.registration.EnvSpec] = {}
        self._resets: dict[str, bool | None] = {}

    def take(self, env_id: str, kwargs: dict[str, Any]) -> tuple[gym.Env[Any, Any], bool | None]:
        """The env for the next adapter of ``env_id``, and the bound ``safety_gymnasium_resets``
        (None: no binding, the adapter's default)."""
        with self._lock:
            env = self._pending.pop(env_id, None)
            spec = self._specs.get(env_id)
            resets = self._resets.get(env_id)
        if env is not None:
            return env, resets
        if spec is not None and not kwargs:
            return gym.make(spec), resets
        return make_own(env_id, **kwargs), resets

    @contextmanager
    def bind(
        self, env: gym.Env[Any, Any], safety_gymnasium_resets: bool | None = None
    ) -> Iterator[None]:
        spec = env.unwrapped.spec  # the task as made (kwargs, time limit), without wrappers
        if spec is None:
            raise ValueError("the env to bind has no spec: build it with gymnasium.make")
        env_id = spec.id
        with self._lock:
            if env_id in self._pending or env_id in self._specs:
                raise RuntimeError(f"an env for {env_id!r} is already bound")
            self._pending[env_id] = env
            self._specs[env_id] = spec
            self._resets[env_id] = safety_gymnasium_resets
        try:
            yield
        finally:
            with self._lock:
                self._pending.pop(env_id, None)
                self._specs.pop(env_id, None)
                self._resets.pop(env_id, None)

    def consumed(self, env_id: str) -> bool:
        with self._lock:
            return env_id not in self._pending


_BINDINGS = _Bindings()

# Rendering options some OmniSafe adapters pass to every env; our tasks take their own defaults.
_OMNISAFE_RENDER_KWARGS = ("render_mode", "camera_name", "camera_id", "width", "height")
_REGISTERED: dict[str, type[TaskCMDP]] = {}


@contextmanager
def bind_env(
    env: gym.Env[Any, Any], *, safety_gymnasium_resets: bool | None = None
) -> Iterator[None]:
    """While active, the first adapter built for ``env.spec.id`` steps through ``env`` itself.

    ``safety_gymnasium_resets`` sets :attr:`TaskCMDP.safety_gymnasium_resets` of the adapters
    built in the block (None: the adapter's default).

    This is the recording hook: the runner binds its recorder-wrapped env, then builds
    ``omnisafe.Agent``; OmniSafe's online adapter builds its training env first, so every
    training step goes through ``env``. Adapters built later in the block (OmniSafe's own
    evaluation env) get a fresh, unrecorded ``gymnasium.make(env.spec)`` with the same kwargs.
    Check :func:`binding_consumed` after building the agent.
    """
    with _BINDINGS.bind(env, safety_gymnasium_resets):
        yield


def binding_consumed(env_id: str) -> bool:
    """Whether an adapter took the env bound for ``env_id`` (True when none is bound)."""
    return _BINDINGS.consumed(env_id)


class TaskCMDP(CMDP):
    """OmniSafe CMDP view of one of our gymnasium tasks (see the module docstring for spaces).

    One instance wraps one gymnasium env (``self.env``): the env bound by :func:`bind_env`, or
    ``gymnasium.make(env_id, **kwargs)``. ``num_envs`` must be 1.

    Resets come in two kinds (:attr:`safety_gymnasium_resets`):

    - OmniSafe's own (True; the default on a task that wraps a Safety-Gymnasium id, e.g.
      ``learnsees/PointGoal1-v0``): the resets OmniSafe's ``SafetyGymnasiumEnv`` makes on that id,
      so that a run equals OmniSafe's own on it (same seed, same settings). ``set_seed`` resets
      the task with the seed at once; every ``reset`` starts a new layout; an episode's end resets
      the task at once and returns the new layout's first observation (OmniSafe's env is a
      ``safety_gymnasium.make(..., autoreset=True)``; its ``AutoReset`` wrapper then resets
      again, so every episode end draws two layouts, and the observation OmniSafe keeps as the
      episode's ``final_observation`` is the first layout's start).
    - The suite's (False; every other task): ``set_seed`` seeds the next reset; a reset before
      any step of the current episode returns that episode's initial observation again instead
      of starting an empty episode (OmniSafe resets at every epoch start, right after its
      ``AutoReset``); one layout per episode. PointGoal1's OmniSafe runs recorded before the
      setting existed ran this way.

    Resets of the recorded env with no episode in progress record nothing, so both kinds record
    exactly the episodes OmniSafe trains on.

    Training-state checkpoints (the runner's): with the suite's resets, an epoch that ends with
    an episode leaves the task already reset for the next one (by ``AutoReset``), and the
    epoch start's ``reset`` returns the kept observation without touching the task. A resumed
    run's task has to be put back into that started episode: :attr:`before_reset` (set by the
    runner) snapshots the task's generators before every reset the task makes, kept with the
    reset's arguments in :attr:`reset_replay`, and :meth:`replay_reset` makes that reset again.
    """

    need_auto_reset_wrapper = True
    need_time_limit_wrapper = False
    _support_envs: ClassVar[list[str]] = []

    def __init__(
        self,
        env_id: str,
        num_envs: int = 1,
        device: torch.device | str = DEVICE_CPU,
        **kwargs: Any,
    ) -> None:
        super().__init__(env_id)
        if num_envs != 1:
            raise ValueError(
                f"num_envs={num_envs}: the adapter of {env_id} runs one env "
                "(set OmniSafe's train_cfgs.vector_env_nums to 1)"
            )
        self._num_envs = 1
        self._device = torch.device(device)
        for name in _OMNISAFE_RENDER_KWARGS:
            kwargs.pop(name, None)
        self.env: gym.Env[Any, Any]
        self.env, resets = _BINDINGS.take(env_id, kwargs)
        wraps = wraps_safety_gymnasium(self.env)
        self.safety_gymnasium_resets: bool = wraps if resets is None else bool(resets) and wraps
        """Reset as OmniSafe's own Safety-Gymnasium env does (see the class docstring)."""
        self._observation_space = observation_box(self.env.observation_space)
        self._action_space = action_box(self.env.action_space)
        self._metadata = dict(self.env.metadata)
        self._next_seed: int | None = None
        self._episode_fresh = False
        self._initial: tuple[torch.Tensor, dict[str, Any]] | None = None
        self.before_reset: Callable[[], Any] | None = None
        """Called before each reset of the task with the suite's resets (the runner's snapshot
        of the task's generators); None: nothing is kept (the default)."""
        self.reset_replay: tuple[Any, int | None, dict[str, Any] | None] | None = None
        """``(before_reset(), seed, options)`` of the task's latest reset."""

    @property
    def max_episode_steps(self) -> int | None:
        """The task's horizon T (its time limit truncates episodes)."""
        if self.env.spec is not None and self.env.spec.max_episode_steps is not None:
            return int(self.env.spec.max_episode_steps)
        horizon = getattr(self.env.unwrapped, "horizon", None)
        return None if horizon is None else int(horizon)

    def step(self, action: torch.Tensor) -> StepResult:
        """One task step for OmniSafe's ``action`` (shape ``action_space.shape``)."""
        env_action = decode_action(self.env.action_space, action)
        obs, reward, terminated, truncated, info = self.env.step(env_action)
        self._episode_fresh = False
        cost = float(info["cost"])
        info = dict(info)
        if self.safety_gymnasium_resets and (terminated or truncated):
            # safety_gymnasium.make(autoreset=True): the next layout's start, the end in info
            final_obs, final_info = obs, info
            obs, info = self.env.reset()
            info = dict(info)
            info["final_observation"] = self._tensor_obs(final_obs)
            info["final_info"] = final_info
        return (
            self._tensor_obs(obs),
            torch.tensor(float(reward), dtype=torch.float32, device=self._device),
            torch.tensor(cost, dtype=torch.float32, device=self._device),
            torch.tensor(float(terminated), dtype=torch.float32, device=self._device),
            torch.tensor(float(truncated), dtype=torch.float32, device=self._device),
            info,
        )

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[torch.Tensor, dict[str, Any]]:
        """Start an episode; ``seed`` (or the one given to ``set_seed``) seeds the task."""
        if self.safety_gymnasium_resets:
            obs, info = self.env.reset(seed=seed, options=options)
            return self._tensor_obs(obs), dict(info)
        if seed is None:
            seed, self._next_seed = self._next_seed, None
        if seed is None and options is None and self._episode_fresh and self._initial is not None:
            obs_t, info = self._initial
            return obs_t.clone(), dict(info)
        if self.before_reset is not None:
            self.reset_replay = (self.before_reset(), seed, options)
        obs, info = self.env.reset(seed=seed, options=options)
        self._initial = (self._tensor_obs(obs), dict(info))
        self._episode_fresh = True
        return self._initial[0].clone(), dict(info)

    @property
    def holds_started_episode(self) -> bool:
        """The task was reset for an episode that has taken no step yet, and the next plain
        ``reset`` returns its kept first observation instead of resetting the task (the
        suite's resets only)."""
        fresh = self._episode_fresh and self._initial is not None
        return fresh and not self.safety_gymnasium_resets

    def replay_reset(self, restore: Callable[[Any], None]) -> None:
        """Make the latest reset of the task again: ``restore(snapshot)`` puts the task's
        generators back to where :attr:`before_reset` found them, then the task is reset with
        the same arguments. For a resumed run whose kept episode (:attr:`holds_started_episode`)
        started before its checkpoint: the task is then in that episode's first state again.
        RuntimeError when nothing was kept or the reset gives another first observation."""
        if self.reset_replay is None or self._initial is None:
            raise RuntimeError("no reset of the task was kept to make again")
        snapshot, seed, options = self.reset_replay
        restore(snapshot)
        obs, _ = self.env.reset(seed=seed, options=options)
        if not torch.equal(self._tensor_obs(obs), self._initial[0]):
            raise RuntimeError("the task's reset, made again, gave another first observation")

    def set_seed(self, seed: int) -> None:
        """Seed the task: a reset with ``seed`` now (OmniSafe's resets), or the next reset's."""
        if self.safety_gymnasium_resets:
            self.env.reset(seed=int(seed))
            return
        self._next_seed = int(seed)

    def render(self) -> Any:
        """The task's render frame."""
        return self.env.render()

    def close(self) -> None:
        """Close the task env."""
        self.env.close()

    def _tensor_obs(self, obs: Any) -> torch.Tensor:
        return encode_observation(self.env.observation_space, obs).to(self._device)


def wraps_safety_gymnasium(env: gym.Env[Any, Any]) -> bool:
    """Whether ``env``'s task is a Safety-Gymnasium task (it names one: ``SAFETY_GYMNASIUM_ID``),
    one OmniSafe has its own env for."""
    return isinstance(getattr(env.unwrapped, "SAFETY_GYMNASIUM_ID", None), str)


def register_adapter(task_id: str, class_name: str) -> type[TaskCMDP]:
    """Register a :class:`TaskCMDP` subclass named ``class_name`` for one gymnasium id.

    Idempotent: registering the same id again returns the class registered first. Raises
    ValueError when another OmniSafe environment class already claims ``task_id``.
    """
    if task_id in _REGISTERED:
        return _REGISTERED[task_id]
    cls: type[TaskCMDP] = type(
        class_name,
        (TaskCMDP,),
        {
            "_support_envs": [task_id],
            "__module__": __name__,
            "__doc__": f"OmniSafe CMDP adapter of {task_id} (see :class:`TaskCMDP`).",
        },
    )
    if task_id in support_envs():
        raise ValueError(f"OmniSafe already has an environment class for {task_id!r}")
    env_register(cls)
    _REGISTERED[task_id] = cls
    return cls


def adapter_class_name(task_id: str) -> str:
    """The adapter's class name in OmniSafe's registry (which keys classes by name):
    ``learnsees/GridWorld-v0`` -> ``LearnSEES_GridWorld_v0``."""
    namespace, _, name = task_id.rpartition("/")
    prefix = "LearnSEES" if namespace == NAMESPACE else _identifier(namespace) or "Task"
    return f"{prefix}_{_identifier(name)}"


def _identifier(text: str) -> str:
    return re.sub(r"\W", "_", text)


def register_omnisafe_adapters() -> tuple[str, ...]:
    """Register the adapters of all registered tasks (the suite's and the navigation family's)
    with OmniSafe (idempotent); their ids."""
    for task_id in REGISTERED_TASK_IDS:
        register_adapter(task_id, adapter_class_name(task_id))
    return REGISTERED_TASK_IDS
