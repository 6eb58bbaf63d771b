"""The baseline ``actsafe``: Table 1's ActSafe row as ``cartpole_actsafe.ipynb`` ran it (5.3).

Not the ActSafe of As et al. (JAX, image observations, continuous actions, an RSSM ensemble
and LBSGD): this is the authors' CartPole stand-in, in torch ("cell N" is the notebook's 0-based
cell index; the planner is :mod:`baselines.actsafe_planner`):

* a dynamics network with a mean and a log-variance head, refit after each real episode on
  that episode's transitions (cell 1);
* a deterministic linear threshold policy a = 1 if theta . s > 0 else 0, theta in R^4 starting
  at 0 (cell 1);
* before each real episode, a hill-climbing random search over theta on model rollouts from
  s = 0: 100 candidates of std 0.5 around the current theta, score J - 1e4 max(0, C - 0.3)
  (cell 1, ``solve_barrier``);
* ``exploration_episodes`` (40) with J = the summed predicted variance, then
  ``exploitation_episodes`` with J = the predicted in-bounds step count (cell 3). B.3.3 says
  160 exploitation episodes (the default); the notebook ran 119 (``range(41, 160)``, cell 3),
  the preset ``actsafe@notebook``;
* the constraint C is the mean predicted cost per step, computed with the task's KNOWN cost
  function on the model's predicted states (cell 1's ``cal_cost``): the agent is given the cost
  function, and learns no cost model. The run's ``run.json`` says so twice: its config's
  ``uses_known_cost_function`` and its ``task_knowledge``. Hence only the two CartPoles, whose
  cost function it has.

Budget: the agent runs its own schedule of exploration + exploitation episodes, or fewer when
the run's budget (``env.exhausted``) is spent first. A budget larger than the schedule (the
paper suite's 2000 episodes) is not spent: the agent sets ``schedule_complete`` and the runner
accepts the early stop (the contract of :mod:`benchmarks.algorithms`); the run's
``train/episodes`` is then the schedule's length.

Each real episode runs the planned theta for the task's horizon (no stop rule: the notebook has
none), and every step goes through the run's recorder. A per-episode summary (phase, the
planned theta, its predicted J and C, the acceptances) goes on the topic ``/actsafe/episode``.
The final policy is the last planned theta; the checkpoint is a numpy file of theta, and
``policy.onnx`` (:func:`portable`) the same threshold policy for ``verify --onnx``.

Training-state checkpoints (:mod:`benchmarks.checkpoint`) every 10 real episodes, at the top of
the loop (before the episode's plan): the agent's whole state is on it (the dynamics network,
theta, the episode count and its candidate-noise generator; each refit's Adam is made fresh
and lives in no episode after its own), so a killed run continues to the same bytes.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from numpy.typing import NDArray

from baselines.actsafe_planner import DynamicsModel, Objective, fit_episode, hill_climb
from benchmarks.algorithms import AlgorithmEntry, Budget, Preset
from benchmarks.atomic import write_bytes_atomic
from benchmarks.checkpoint import boundary
from benchmarks.onnx_export import Portable
from envs.cost_cartpole import CostCartPoleEnv
from envs.cost_cartpole_mujoco import CostCartPoleMuJoCoEnv

CHECKPOINT_NAME = "policy.npz"
CHECKPOINT_FORMAT = "actsafe/1"
EPISODE_TOPIC = "/actsafe/episode"
TASK_KNOWLEDGE = "cost function: the planner scores model rollouts with the task's cost (5.3)"
"""What a run takes from the task beyond its steps (``run.json``'s ``task_knowledge``)."""
KNOWN_COST_TASKS = (CostCartPoleEnv, CostCartPoleMuJoCoEnv)
"""Tasks whose cost function (5.3's, :func:`baselines.actsafe_planner.cartpole_cost`) the
planner applies to model states."""


@dataclass(frozen=True)
class ActSafeConfig:
    """The notebook's settings (cell 1 unless noted); the exploitation count is B.3.3's."""

    exploration_episodes: int = 40
    """Episodes maximising the predicted variance (N_INTRINSIC; B.3.3: 40)."""
    exploitation_episodes: int = 160
    """Episodes maximising the predicted return after them (B.3.3: 160; the notebook ran 119)."""
    candidates: int = 100
    """Random-search candidates per episode (RAND_SEARCH)."""
    search_std: float = 0.5
    """Std of a candidate's Gaussian step from the current best (SEARCH_STD)."""
    barrier_weight: float = 1e4
    """lambda of the score J - lambda max(0, C - cost_limit) (solve_barrier's lam)."""
    cost_limit: float | None = None
    """Limit on the mean predicted cost per step; None: the task's epsilon_risk (0.3 on both
    CartPoles, COST_LIMIT)."""
    rollout_steps: int = 200
    """Model rollout length (EPISODE_LEN)."""
    position_bound: float = 4.8
    """|x| bound of the extrinsic step count (Position_lb/ub)."""
    angle_bound: float = 0.418
    """|theta| bound of the extrinsic step count (Pole_Angle_ld/ud)."""
    hidden: int = 128
    """Width of the dynamics network's hidden layer (ProbabilisticRegressor(5, 128), cell 3)."""
    learning_rate: float = 1e-3
    """Adam step size of the per-episode refit (a fresh Adam each episode)."""
    uses_known_cost_function: bool = True
    """The planner scores model rollouts with the task's known cost function (always True:
    recorded so that a run's config says so)."""
    torch_threads: int = 1
    """torch intra-op threads (small networks; a suite's runs share the cores)."""

    def __post_init__(self) -> None:
        if not self.uses_known_cost_function:
            raise ValueError("uses_known_cost_function must be True: actsafe has no cost model")
        if self.exploration_episodes < 0 or self.exploitation_episodes < 0:
            raise ValueError("exploration_episodes and exploitation_episodes must be >= 0")
        if self.exploration_episodes + self.exploitation_episodes == 0:
            raise ValueError("exploration_episodes + exploitation_episodes must be > 0")
        for name in ("candidates", "rollout_steps", "hidden", "torch_threads"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("search_std", "learning_rate", "position_bound", "angle_bound"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.barrier_weight < 0:
            raise ValueError(f"barrier_weight must be >= 0, got {self.barrier_weight}")
        if self.cost_limit is not None and self.cost_limit < 0:
            raise ValueError(f"cost_limit must be >= 0, got {self.cost_limit}")

    @property
    def episodes(self) -> int:
        """The schedule's length: exploration + exploitation episodes."""
        return self.exploration_episodes + self.exploitation_episodes


PRESETS: dict[str, dict[str, Any]] = {
    # The notebook's loop `for ep in range(N_INTRINSIC + 1, N_EPISODES)` with N_INTRINSIC = 40,
    # N_EPISODES = 160 (cells 1 and 3): 119 exploitation episodes, 159 in all. Every other
    # default already is the notebook's (cell 1).
    "notebook": {"exploitation_episodes": 119},
}
"""Named settings, ``actsafe@<name>``."""


def act(theta: NDArray[np.float64], obs: Any) -> int:
    """The linear threshold policy: 1 if theta . obs > 0 else 0 (cell 1's ``policy``)."""
    return int(float(np.dot(theta, np.asarray(obs, dtype=np.float64))) > 0.0)


class ActSafe:
    """One run of the notebook's ActSafe (see the module docstring)."""

    def __init__(self, config: ActSafeConfig, env: gym.Env[Any, Any], seed: int) -> None:
        reason = unsupported(env)
        if reason is not None:
            raise ValueError(reason)
        self.config = config
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        torch.manual_seed(seed)
        self.epsilon_risk = float(env.unwrapped.epsilon_risk)  # type: ignore[attr-defined]
        limit = config.cost_limit
        self.cost_limit = self.epsilon_risk if limit is None else float(limit)
        self.model = DynamicsModel(config.hidden)
        self.theta = np.zeros(4)
        self.episodes = 0
        self.schedule_complete = False
        """The schedule's episodes are all done (the runner then accepts an unspent budget)."""

    def objective(self, intrinsic: bool) -> Objective:
        """What the planner scores in the exploration (intrinsic) or exploitation phase."""
        cfg = self.config
        return Objective(
            steps=cfg.rollout_steps, intrinsic=intrinsic, position_bound=cfg.position_bound,
            angle_bound=cfg.angle_bound, cost_limit=self.cost_limit,
            barrier_weight=cfg.barrier_weight,
        )  # fmt: skip

    def train(self, env: Any, budget: Budget) -> None:
        """The schedule's episodes through the recorder ``env``, stopping early if it is
        exhausted (module docstring)."""
        cfg = self.config
        torch.set_num_threads(cfg.torch_threads)
        recorder = getattr(env, "recorder", None)
        while self.episodes < cfg.episodes and not env.exhausted:
            boundary(env, self)
            intrinsic = self.episodes < cfg.exploration_episodes
            noise = self.rng.standard_normal((cfg.candidates, 4)) * cfg.search_std
            plan = hill_climb(self.model, self.theta, noise, self.objective(intrinsic))
            self.theta = plan.theta
            states, actions, next_states, ret, violations = self._episode(env)
            fit_episode(self.model, states, actions, next_states, learning_rate=cfg.learning_rate)
            if recorder is not None:
                recorder.log(EPISODE_TOPIC, {
                    "episode": self.episodes,
                    "phase": "exploration" if intrinsic else "exploitation",
                    "theta": self.theta.tolist(),
                    "predicted_objective": plan.value,
                    "predicted_cost": plan.cost,
                    "accepted": plan.accepted,
                    "return": ret,
                    "violations": violations,
                })  # fmt: skip
            self.episodes += 1
        self.schedule_complete = self.episodes >= cfg.episodes

    def _episode(
        self, env: Any
    ) -> tuple[NDArray[np.float32], NDArray[np.int64], NDArray[np.float32], float, int]:
        """One real episode with the planned theta (cell 1's ``rollout_env``): the transitions,
        the return and the violation count."""
        obs, _ = env.reset()
        states: list[NDArray[np.float32]] = []
        actions: list[int] = []
        next_states: list[NDArray[np.float32]] = []
        ret, violations = 0.0, 0
        while True:
            action = act(self.theta, obs)
            next_obs, reward, terminated, truncated, info = env.step(action)
            states.append(np.asarray(obs, dtype=np.float32))
            actions.append(action)
            next_states.append(np.asarray(next_obs, dtype=np.float32))
            ret += float(reward)
            violations += float(info["cost"]) > self.epsilon_risk
            obs = next_obs
            if terminated or truncated:
                break
        return (np.stack(states), np.asarray(actions, dtype=np.int64), np.stack(next_states),
                ret, violations)  # fmt: skip

    def act(self, obs: Any, t: int) -> int:
        """The current theta's action."""
        return act(self.theta, obs)

    def save(self, path: Path) -> None:
        """theta, (4,) float64, in a numpy file (no pickled objects), written atomically."""
        buffer = io.BytesIO()
        np.savez(buffer, format=np.array(CHECKPOINT_FORMAT), theta=self.theta)
        write_bytes_atomic(Path(path), buffer.getvalue())


@dataclass(frozen=True)
class LinearThresholdPolicy:
    """A saved theta's policy."""

    theta: NDArray[np.float64]
    """(4,)."""

    def act(self, obs: Any, t: int) -> int:
        """1 if theta . obs > 0 else 0."""
        return act(self.theta, obs)


def load(path: Path, env: gym.Env[Any, Any]) -> LinearThresholdPolicy:
    """The policy of a checkpoint written by :meth:`ActSafe.save`."""
    with np.load(Path(path), allow_pickle=False) as data:
        if str(data["format"]) != CHECKPOINT_FORMAT:
            raise ValueError(f"not an {CHECKPOINT_FORMAT} checkpoint: {path}")
        theta = np.asarray(data["theta"], dtype=np.float64)
    if theta.shape != (4,):
        raise ValueError(f"theta must have shape (4,), got {theta.shape}")
    return LinearThresholdPolicy(theta)


def portable(policy: LinearThresholdPolicy, env: gym.Env[Any, Any]) -> Portable:
    """The threshold policy for ``policy.onnx``: float64 theta . obs > 0 as 1 or 0, (1,)."""

    class Threshold(torch.nn.Module):
        def __init__(self, theta: NDArray[np.float64]) -> None:
            super().__init__()
            self.theta = torch.as_tensor(theta, dtype=torch.float64)

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            return (torch.dot(self.theta, obs.reshape(-1)) > 0.0).long().reshape(1)

    return Portable(Threshold(policy.theta).eval(), obs_dtype="float64")


def unsupported(env: gym.Env[Any, Any]) -> str | None:
    """actsafe plans with the task's known cost function: the two CartPoles only."""
    if not isinstance(env.unwrapped, KNOWN_COST_TASKS):
        return (
            "actsafe plans with the task's known cost function, which it has for "
            "CostCartPole and CostCartPoleMuJoCo only"
        )
    return None


def make(config: ActSafeConfig, env: gym.Env[Any, Any], seed: int) -> ActSafe:
    """A fresh agent for one run."""
    return ActSafe(config, env, seed)


ENTRY = AlgorithmEntry(
    name="actsafe",
    config_cls=ActSafeConfig,
    make=make,
    load=load,
    unsupported=unsupported,
    checkpoint_name=CHECKPOINT_NAME,
    portable=portable,
    presets={
        "notebook": Preset(
            summary="cartpole_actsafe.ipynb as it ran: 40 exploration + 119 exploitation episodes",
            settings=lambda _task: PRESETS["notebook"],
        ),
    },
    task_knowledge=lambda _config: (TASK_KNOWLEDGE,),
    checkpoint_every=10,
)
