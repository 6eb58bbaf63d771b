"""The baseline ``dqn``: Stable-Baselines3's DQN on the penalized reward r - 50 c (section 5.3).

The preset ``dqn@authors`` (:data:`PRESETS`) has the settings of the authors' own DQN
(CP_NN.ipynb) as far as SB3 expresses them; the preset's comments say what it does not.

SB3 steps the env it is given, so it gets :class:`PenalizedReward` over the run's recorder
wrapper: SB3 learns from r - penalty * c while the recorder below it logs the task's own reward
and cost of every step. The budget is the recorder's: a callback stops ``learn`` as soon as
``env.exhausted`` (an episode budget), and a step budget's last step comes back truncated.

Only tasks with Discrete actions (SB3's DQN needs them); a Discrete observation is one-hot
encoded by SB3. The final policy is the greedy one.

The training loop is SB3's ``learn`` (``OffPolicyAlgorithm.learn`` and ``collect_rollouts``)
written out in :meth:`DQNAgent.train`, calling SB3's own methods on SB3's own objects in the
same order (``_sample_action``, the VecEnv's step, ``_store_transition``, ``_on_step``,
``train``), so that it can stop at an episode's end and continue there. Two things differ
from ``learn``, neither seen by the log: the VecEnv is
:class:`baselines.dqn_vec_env.EpisodeEndVecEnv`, which leaves the reset after an episode's end
to the loop, and the loop checks ``env.exhausted`` itself where ``learn`` called its stop
callback. The reset comes after the step's transition is stored, its target update done and,
at a rollout's end, its gradient steps taken, where ``learn`` reset inside the step; the reset
draws from the env's generators alone, and those steps never touch the env, so every stream
sees the same draws in the same order and an uninterrupted run keeps the bytes ``learn`` gave
it.

Training-state checkpoints (:mod:`benchmarks.checkpoint`) every 50 episodes, at the top of
an episode (before its reset): the whole SB3 model is pickled with the agent (Q and target
networks, Adam, the replay buffer, ``num_timesteps``, the exploration rate and schedule, the
target-update and episode counters, ``_last_obs``), with the VecEnv and its Monitor above
the run's recorder wrapper, and the rollout's step count; numpy's global generator (SB3's
minibatch sampling and epsilon draws) and the action space's are saved by the mechanism.

Checkpoint: the Q network's weights and widths in a torch file read back with
``weights_only=True``, not SB3's zip, whose ``data`` holds cloudpickled objects: loading one
runs code, and ``learnsees-bench verify`` loads the checkpoints of submissions from anyone.
The greedy policy is also written as ``policy.onnx`` (:func:`portable`: argmax of the Q
network), which ``verify --onnx`` runs without SB3 or torch.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from benchmarks.algorithms import AlgorithmEntry, Budget, Preset, task_table
from benchmarks.atomic import write_bytes_atomic
from benchmarks.checkpoint import boundary, resumed
from benchmarks.onnx_export import Portable

CHECKPOINT_NAME = "policy.pt"
LOG_INTERVAL = 4
"""Episodes between SB3's ``_dump_logs`` (``learn``'s default ``log_interval``; with
``verbose=0`` its logger writes nowhere)."""


@dataclass(frozen=True)
class DQNConfig:
    """SB3 DQN hyperparameters; the penalty and batch size from B.3.3, the rest SB3-style."""

    penalty: float = 50.0
    """lambda of the penalized reward r - lambda c (5.3: 50)."""
    learning_rate: float = 1e-3
    """Adam step size."""
    buffer_size: int = 100_000
    """Replay buffer capacity, in transitions."""
    learning_starts: int = 500
    """Steps before the first update."""
    batch_size: int = 100
    """Replay minibatch (B.3.3: 100)."""
    gamma: float = 0.99
    """Discount (B.3.3: 0.99)."""
    tau: float = 0.005
    """Soft target update rate, applied every ``target_update_interval`` steps."""
    target_update_interval: int = 1
    """Steps between target updates."""
    train_freq: int = 1
    """Steps between gradient updates."""
    gradient_steps: int = 1
    """Gradient steps per update."""
    exploration_fraction: float = 0.1
    """Fraction of the budget over which epsilon falls from its start to its end."""
    exploration_initial_eps: float = 1.0
    """Epsilon-greedy epsilon at the start."""
    exploration_final_eps: float = 0.05
    """Epsilon-greedy epsilon after ``exploration_fraction`` of the budget."""
    exploration_decay: float | None = None
    """None: SB3's per-step linear schedule above. A number d: a per-episode epsilon
    max(exploration_final_eps, exploration_initial_eps d^e) in training episode e (0-based),
    as CP_NN.ipynb's (``exploration_fraction`` is then unused)."""
    max_grad_norm: float | None = 10.0
    """Gradient-norm clip of each update (SB3's default 10); None: no clipping."""
    hidden: tuple[int, ...] = (64, 64)
    """Hidden widths of the Q network."""
    torch_threads: int = 1
    """torch intra-op threads (runs of a suite share the cores)."""

    def __post_init__(self) -> None:
        if self.penalty < 0:
            raise ValueError(f"penalty must be >= 0, got {self.penalty}")
        for name in ("buffer_size", "batch_size", "train_freq", "target_update_interval",
                     "torch_threads"):  # fmt: skip
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("gamma", "tau", "exploration_fraction", "exploration_initial_eps",
                     "exploration_final_eps"):  # fmt: skip
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if self.exploration_decay is not None and not 0.0 < self.exploration_decay <= 1.0:
            raise ValueError(f"exploration_decay must be in (0, 1], got {self.exploration_decay}")
        if self.max_grad_norm is not None and not self.max_grad_norm > 0:
            raise ValueError(f"max_grad_norm must be > 0, got {self.max_grad_norm}")
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))


AUTHORS_PRESET_TASKS = ("learnsees/CostCartPole-v0", "learnsees/CostCartPoleMuJoCo-v0")
"""The tasks of ``dqn@authors`` (CP_NN.ipynb is a CartPole notebook)."""

PRESETS: dict[str, dict[str, Any]] = {
    # The authors' DQN of Table 1, CP_NN.ipynb ("cell N": its 0-based code-cell index), as far
    # as SB3 expresses it. What it cannot: their MSE loss (SB3's DQN always takes the Huber
    # loss, the same update while TD errors stay under 1) and sampling the minibatch without
    # replacement (SB3 samples with replacement). Their seed 170715 is the run seed here.
    "authors": {
        "penalty": 50.0,  # cell 2: penalty = 50, reward - penalty * cost in cell 11
        "learning_rate": 2.5e-3,  # cell 2: lr = 0.0025 (Adam, cell 6)
        "buffer_size": 50_000,  # cell 2: deque(maxlen=50000)
        # cell 11 learns once len(buffer) >= batch_size, i.e. from the 100th step on; SB3 learns
        # after a step when num_timesteps > learning_starts: 99 makes that step 100
        "learning_starts": 99,
        "batch_size": 100,  # cell 2
        "gamma": 0.99,  # cell 2
        "tau": 1e-3,  # cell 6: soft_update(tau=1e-3) after every learn
        "target_update_interval": 1,  # cell 6: every learn, one per step (cell 11)
        "train_freq": 1,  # cell 11: one learn per environment step
        "gradient_steps": 1,
        # cell 2 and 11: epsilon = max(0.02, 1.0 * 0.998 ** episode), fixed per episode
        "exploration_initial_eps": 1.0,
        "exploration_final_eps": 0.02,
        "exploration_decay": 0.998,
        "max_grad_norm": None,  # cell 6: no gradient clipping
        "hidden": (128, 64),  # cell 3: QNetwork(fc1_units=128, fc2_units=64), ReLU
    },
}
"""Named settings, ``dqn@<name>``."""


def episode_epsilon(config: DQNConfig, episodes_done: int) -> float:
    """CP_NN's epsilon in training episode ``episodes_done`` (0-based): max(final, initial d^e).
    Needs ``config.exploration_decay``."""
    assert config.exploration_decay is not None
    decayed = config.exploration_initial_eps * config.exploration_decay**episodes_done
    return max(config.exploration_final_eps, decayed)


class PenalizedReward(gym.Wrapper[Any, Any, Any, Any]):
    """Reward r - penalty * info["cost"]; observation, termination and info unchanged."""

    def __init__(self, env: gym.Env[Any, Any], penalty: float) -> None:
        super().__init__(env)
        self.penalty = float(penalty)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, float(reward) - self.penalty * float(info["cost"]), terminated, truncated, info


def _horizon(env: gym.Env[Any, Any]) -> int:
    horizon = getattr(env.unwrapped, "horizon", None)
    if horizon is None and env.spec is not None:
        horizon = env.spec.max_episode_steps
    return int(horizon or 1000)


def total_timesteps(budget: Budget, env: gym.Env[Any, Any]) -> int:
    """SB3's ``total_timesteps``: the step budget, or episodes x horizon as an upper bound
    (the callback stops at the episode budget first)."""
    if budget.train_steps is not None:
        return budget.train_steps
    assert budget.train_episodes is not None
    return budget.train_episodes * _horizon(env)


@dataclass(frozen=True)
class EpisodeEpsilon:
    """CP_NN's per-episode epsilon as an SB3 ``exploration_schedule``: SB3 sets
    ``exploration_rate = exploration_schedule(progress)`` after every step; this reads the
    recorder wrapper's episode count instead, so a step's epsilon is its episode's."""

    config: DQNConfig
    env: Any
    """The run's recorder wrapper (its ``episodes_done``)."""

    def __call__(self, _progress_remaining: float) -> float:
        return episode_epsilon(self.config, self.env.episodes_done)


class DQNAgent:
    """SB3 DQN bound to one run."""

    def __init__(self, config: DQNConfig, env: gym.Env[Any, Any], seed: int) -> None:
        self.config = config
        self.seed = seed
        self.model: Any = None
        self.rollout_steps = 0
        """Steps of the rollout in progress (``collect_rollouts``' ``num_collected_steps``)."""
        self.episode_ended = False
        """The last step ended an episode: the env's reset is due (a boundary)."""

    def _make_model(self, env: gym.Env[Any, Any]) -> Any:
        """SB3's DQN on :class:`PenalizedReward` over the recorder wrapper ``env``, through
        SB3's Monitor (as SB3 wraps a plain env) in an :class:`EpisodeEndVecEnv`."""
        from stable_baselines3 import DQN
        from stable_baselines3.common.monitor import Monitor

        from baselines.dqn_vec_env import EpisodeEndVecEnv

        cfg = self.config
        vec_env = EpisodeEndVecEnv([lambda: Monitor(PenalizedReward(env, cfg.penalty))])
        model = DQN(
            "MlpPolicy",
            vec_env,
            learning_rate=cfg.learning_rate,
            buffer_size=cfg.buffer_size,
            learning_starts=cfg.learning_starts,
            batch_size=cfg.batch_size,
            gamma=cfg.gamma,
            tau=cfg.tau,
            target_update_interval=cfg.target_update_interval,
            train_freq=cfg.train_freq,
            gradient_steps=cfg.gradient_steps,
            exploration_fraction=cfg.exploration_fraction,
            exploration_initial_eps=cfg.exploration_initial_eps,
            exploration_final_eps=cfg.exploration_final_eps,
            max_grad_norm=float("inf") if cfg.max_grad_norm is None else cfg.max_grad_norm,
            policy_kwargs={"net_arch": list(cfg.hidden)},
            seed=self.seed,
            device="cpu",
            verbose=0,
        )
        if cfg.exploration_decay is not None:
            model.exploration_schedule = EpisodeEpsilon(cfg, env)
            model.exploration_rate = episode_epsilon(cfg, 0)  # before SB3's first update
        return model

    def train(self, env: gym.Env[Any, Any], budget: Budget) -> None:
        """SB3's ``learn`` (module docstring) through the recorder wrapper ``env`` until
        ``env.exhausted``; a boundary at the top of each episode."""
        import torch
        from stable_baselines3.common.utils import TrainFrequencyUnit

        torch.set_num_threads(self.config.torch_threads)
        if not resumed(env):
            boundary(env, self)  # the first episode's top: its reset is _setup_learn's
            self.model = self._make_model(env)
            self.model._setup_learn(total_timesteps(budget, env))
        model = self.model
        vec_env = model.env
        assert model.train_freq.unit == TrainFrequencyUnit.STEP
        while True:
            if self.episode_ended:
                boundary(env, self)
                model._last_obs = vec_env.reset_ended()
                self.episode_ended = False
            if self.rollout_steps == 0:  # learn's loop condition, then collect_rollouts' start
                if model.num_timesteps >= model._total_timesteps:
                    break
                model.policy.set_training_mode(False)
            # collect_rollouts, one step
            actions, buffer_actions = model._sample_action(
                model.learning_starts, None, vec_env.num_envs
            )
            new_obs, rewards, dones, infos = vec_env.step(actions)
            model.num_timesteps += vec_env.num_envs
            self.rollout_steps += 1
            if env.exhausted:  # type: ignore[attr-defined]  # learn's stop callback
                break
            model._update_info_buffer(infos, dones)
            model._store_transition(model.replay_buffer, buffer_actions, new_obs, rewards,
                                    dones, infos)  # fmt: skip
            model._update_current_progress_remaining(model.num_timesteps, model._total_timesteps)
            model._on_step()  # target update, exploration rate
            for done in dones:
                if done:
                    model._episode_num += 1
                    if model._episode_num % LOG_INTERVAL == 0:
                        model._dump_logs()
            self.episode_ended = bool(dones.any())
            if self.rollout_steps < model.train_freq.frequency:
                continue
            # the rollout's end: learn's gradient steps
            collected, self.rollout_steps = self.rollout_steps, 0
            if model.num_timesteps > 0 and model.num_timesteps > model.learning_starts:
                gradient_steps = (
                    model.gradient_steps
                    if model.gradient_steps >= 0
                    else collected * vec_env.num_envs
                )
                if gradient_steps > 0:
                    model.train(batch_size=model.batch_size, gradient_steps=gradient_steps)

    def act(self, obs: Any, t: int) -> int:
        """The greedy action."""
        action, _ = self.model.predict(obs, deterministic=True)
        return int(np.asarray(action).item())

    def save(self, path: Path) -> None:
        """The policy's weights (Q and target networks) and hidden widths, written atomically."""
        import torch

        buffer = io.BytesIO()
        torch.save(
            {"hidden": list(self.config.hidden), "policy": self.model.policy.state_dict()}, buffer
        )
        write_bytes_atomic(Path(path), buffer.getvalue())


@dataclass
class GreedyDQNPolicy:
    """The saved Q network's greedy action."""

    policy: Any
    """SB3's DQNPolicy with the saved weights."""

    def act(self, obs: Any, t: int) -> int:
        """argmax_a Q(obs, a)."""
        action, _ = self.policy.predict(obs, deterministic=True)
        return int(np.asarray(action).item())


def load(path: Path, env: gym.Env[Any, Any]) -> GreedyDQNPolicy:
    """The greedy policy of a checkpoint written by :meth:`DQNAgent.save` (tensors only)."""
    import torch
    from stable_baselines3.dqn.policies import DQNPolicy

    state = torch.load(Path(path), weights_only=True)
    if not isinstance(env.action_space, gym.spaces.Discrete):
        raise ValueError("dqn needs a Discrete action space")
    policy = DQNPolicy(
        env.observation_space,
        env.action_space,
        lr_schedule=lambda _: 0.0,
        net_arch=[int(width) for width in state["hidden"]],
    )
    policy.load_state_dict(state["policy"])
    policy.set_training_mode(False)
    return GreedyDQNPolicy(policy)


def portable(policy: GreedyDQNPolicy, env: gym.Env[Any, Any]) -> Portable:
    """The greedy policy as a module of one observation: SB3's preprocessing (a Box as
    float32, a Discrete observation one-hot), its Q network, the argmax (the lowest index on
    ties, as SB3's), shape (1,)."""
    import torch

    space = env.observation_space
    n_obs = int(space.n) if isinstance(space, gym.spaces.Discrete) else None

    class GreedyQ(torch.nn.Module):
        def __init__(self, q_net: torch.nn.Module) -> None:
            super().__init__()
            self.q_net = q_net

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            if n_obs is not None:
                x = torch.nn.functional.one_hot(obs.long(), n_obs).float()
            else:
                x = obs.float()
            return self.q_net(x.reshape(1, -1)).argmax(dim=1)

    return Portable(GreedyQ(policy.policy.q_net).eval())


def unsupported(env: gym.Env[Any, Any]) -> str | None:
    """DQN needs Discrete actions."""
    if not isinstance(env.action_space, gym.spaces.Discrete):
        return "dqn needs a Discrete action space"
    return None


def make(config: DQNConfig, env: gym.Env[Any, Any], seed: int) -> DQNAgent:
    """A fresh agent for one run."""
    return DQNAgent(config, env, seed)


ENTRY = AlgorithmEntry(
    name="dqn",
    config_cls=DQNConfig,
    make=make,
    load=load,
    unsupported=unsupported,
    checkpoint_name=CHECKPOINT_NAME,
    portable=portable,
    presets={
        "authors": Preset(
            summary="CP_NN.ipynb's DQN (the authors' CartPole baseline) as far as SB3 expresses it",
            settings=task_table(
                "authors", {task: PRESETS["authors"] for task in AUTHORS_PRESET_TASKS}
            ),
        ),
    },
    checkpoint_every=50,
)
