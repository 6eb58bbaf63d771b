"""LearnSEES on the continuous tasks (sections 5.2-5.4, Appendix B.3.2-B.3.4).

Algorithm 1 with its parts swapped for ones that scale (DESIGN section 4):

* prediction: a cost model with uncertainty (``learnsees.deep.cost``): the representer-grid GP
  on ContinuousGridWorld, a mean/variance ensemble on CartPole, a classifier ensemble on
  PointGoal1, updated with each trajectory's costs (Algorithm 1, line 4);
* exploration set: eq. 3 at the current state (``learnsees.deep.policy``), alpha_n and the
  threshold annealed linearly over the training budget, S0 always inside, verified-unsafe
  representer pairs never;
* policy update: a Q network on the penalized reward r - kappa c (``learnsees.deep.q``),
  trained from a replay buffer while the trajectory runs; with ``reward_std`` > 0, r is first
  standardised to that std as the authors' safe FQI does (SF 340-352), so kappa counts in
  reward standard deviations;
* deployment: epsilon_p-greedy inside S_n: with probability epsilon_p (linear from
  ``epsilon_p_start`` to ``epsilon_p_end``) a uniform draw among the actions that are in S_n
  or unexplored (3.3; never taken in the representer cell, or where the neural ensemble
  disagrees by more than ``unexplored_std``), else the greedy action. With discrete actions and
  ``outside_set = "stop"`` a state with no action in S_n ends the trajectory before any step
  (3.4; the first step of a trajectory takes the least-cost action instead, so every trajectory
  has a step); with ``"least_ucb"`` the least-cost action is taken (5.4). A trajectory also
  ends after its second violation (3.4) and at the task's horizon. On ContinuousGridWorld
  trajectories start at a uniformly drawn state of B_n (visited, not verified unsafe; 3.4).
  On PointGoal1 the first ``s0_episodes`` trajectories begin with ``s0_steps`` small random
  actions inside S0's radius (B.3.4) before the model is first fitted.

Every step is marked for the recorder: ``in_set`` (the pair was in S_n) and ``explore`` (an
epsilon_p draw, or an S0-verification action).

The agent reads :class:`~learnsees.deep.config.LearnSEESConfig`. ``learnsees-deep`` has two
more agents, each with its own config (:mod:`learnsees.deep.configure`): the authors' notebook
agent (:mod:`learnsees.deep.notebook`, a subclass of this one with the notebooks' control flow)
and the authors' PointGoal1 agent (:mod:`learnsees.deep.safe_fqi`); ``learnsees-deep@authors``
chooses them. :func:`make` builds the agent its config names, :func:`load` reads any of their
checkpoints.

``policy.onnx`` (:func:`portable`): the plain argmax of Q (the notebook agent), and the greedy
action inside the final S_n where the cost model is the representer GP, whose S_n is a table
per representer cell (the mask and the least-cost fallback, computed here by
:class:`~learnsees.deep.policy.SafeActions` itself), with S0's box checked on the state. The
other final policies say why they have none: CEM over Q (continuous actions, the authors'
agent) is a seeded search, and a neural cost model's S_n is not exported.
"""

from __future__ import annotations

import copy
import dataclasses
import io
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from numpy.typing import NDArray

from benchmarks.algorithms import AlgorithmEntry, Budget, TaskContext
from benchmarks.atomic import write_bytes_atomic
from benchmarks.checkpoint import boundary, resumed
from benchmarks.onnx_export import Portable
from envs import make_own
from learnsees.deep import safe_fqi
from learnsees.deep.cem import CEMConfig
from learnsees.deep.config import (
    CONTINUOUS_GRIDWORLD,
    CONTINUOUS_GRIDWORLD_V1,
    LearnSEESConfig,
    linear,
)
from learnsees.deep.configure import AgentConfig, configure
from learnsees.deep.cost import (
    build_cost_model,
    cost_model_state,
    observations,
    restore_cost_model,
)
from learnsees.deep.cost_settings import RepresenterGPSettings
from learnsees.deep.figures import FIGURE_NAME, greedy_route, write_figure3
from learnsees.deep.legacy import from_flat, to_flat
from learnsees.deep.notebook_config import NotebookConfig
from learnsees.deep.policy import FinalPolicy, SafeActions, SetParameters
from learnsees.deep.presets import PRESETS
from learnsees.deep.q import ContinuousQ, DiscreteQ, ObsScaler, QTraining, ReplayBuffer
from learnsees.deep.representer_gp import RepresenterGPCost
from learnsees.deep.safe_fqi import SafeFQI, SafeFQIPolicy
from learnsees.deep.safe_fqi_config import SafeFQIConfig
from learnsees.deep.safe_fqi_rules import RewardStandardiser
from learnsees.deployment import MAX_VIOLATIONS

CHECKPOINT_FORMAT = "learnsees-deep/1"
CONFIG_TOPIC = "/learnsees/config"
EPISODE_TOPIC = "/learnsees/episode"


def is_deep_task(env: gym.Env[Any, Any]) -> bool:
    """Whether ``learnsees`` should run this agent (Box observations) instead of the tabular one."""
    return isinstance(env.observation_space, gym.spaces.Box)


def unsupported(env: gym.Env[Any, Any]) -> str | None:
    """Why this agent cannot run on ``env``, or None."""
    task = env.unwrapped
    if not isinstance(env.observation_space, gym.spaces.Box):
        return "LearnSEES-deep needs a Box observation space (use learnsees for GridWorld)"
    if not isinstance(env.action_space, gym.spaces.Discrete | gym.spaces.Box):
        return "LearnSEES-deep needs Discrete or Box actions"
    if not hasattr(task, "epsilon_risk"):
        return "LearnSEES-deep needs the task attribute 'epsilon_risk'"
    return None


def _task_id(env: gym.Env[Any, Any]) -> str:
    spec = env.spec
    return spec.id if spec is not None else type(env.unwrapped).__name__


@dataclass(frozen=True)
class EpisodeRules:
    """How one trajectory runs: ours by default, the notebook agent's otherwise."""

    s0_steps: int = 0
    """Small random actions inside S0's radius at its start (B.3.4)."""
    stop_outside_set: bool = False
    """End it at a state with no action in S_n (3.4)."""
    per_step_epsilon: bool = False
    """epsilon_p is recomputed at every step (its schedule counts steps)."""
    cost_update_per_step: bool = False
    """The cost model takes each sample right after its step."""
    stop_after_risky_pair: bool = False
    """End it after a pair predicted risky."""
    bootstrap_terminal: bool = False
    """Every transition is stored as non-terminal."""


class DeepLearnSEES:
    """One run of LearnSEES on a continuous task (see the module docstring)."""

    gated = False
    """The notebook agent's rule (:mod:`learnsees.deep.notebook`): greedy unchecked, the cost
    model gating the random draws only."""

    def __init__(
        self, config: LearnSEESConfig | NotebookConfig, env: gym.Env[Any, Any], seed: int
    ) -> None:
        reason = unsupported(env)
        if reason is not None:
            raise ValueError(reason)
        task: Any = env.unwrapped
        self.task_id = _task_id(env)
        self._spec = task.spec  # the task's own spec (id and kwargs), without the run's wrappers
        self.epsilon_risk = float(task.epsilon_risk)
        self.discrete = isinstance(env.action_space, gym.spaces.Discrete)
        cfg = config
        self.config = cfg
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        torch.manual_seed(seed)
        # Small networks: more intra-op threads only contend with a suite's other runs.
        torch.set_num_threads(cfg.torch_threads)
        obs_space = env.observation_space
        assert isinstance(obs_space, gym.spaces.Box)
        self.obs_dim = int(np.prod(obs_space.shape))
        scaler = self._scaler(obs_space)
        if self.gated and not self.discrete:
            raise ValueError("the notebook agent needs Discrete actions")
        hidden, lr, tau = cfg.hidden, cfg.learning_rate, cfg.tau
        self.q: DiscreteQ | ContinuousQ
        if isinstance(env.action_space, gym.spaces.Discrete):
            self.n_actions = int(env.action_space.n)
            training = self._q_training()
            self.q = DiscreteQ(
                self.obs_dim, self.n_actions, hidden=hidden, learning_rate=lr, tau=tau,
                scaler=scaler, training=training,
            )  # fmt: skip
            action_dim = 0
        else:
            assert isinstance(env.action_space, gym.spaces.Box)
            self.n_actions = 0
            self.q = ContinuousQ(
                self.obs_dim, env.action_space.low, env.action_space.high, hidden=hidden,
                learning_rate=lr, tau=tau, scaler=scaler,
                target_samples=self._target_samples(), seed=seed,
            )  # fmt: skip
            action_dim = int(np.prod(env.action_space.shape))
        self.cost = build_cost_model(cfg.cost, env, seed)
        self.actions = SafeActions(
            cost=self.cost,
            q=self.q,
            uncertainty=cfg.uncertainty,
            action_space=env.action_space,
            initial_safe_set=getattr(task, "initial_safe_set", None),
            cem=self._cem(),
            unexplored_std=self._unexplored_std(),
        )
        self.replay = ReplayBuffer(cfg.buffer_size, self.obs_dim, action_dim, seed)
        self.penalty = cfg.penalty
        """kappa (lambda) of the penalized reward; adapted after each episode when asked."""
        self.reward_scale = self._reward_scale()
        """The Q target's reward standardiser (``reward_std`` > 0), else None: the raw reward."""
        cost_settings = cfg.cost
        self.at_arrival = isinstance(cost_settings, RepresenterGPSettings) and (
            cost_settings.cost_at_arrival
        )
        """Each cost is credited to the state reached (the representer GP's setting)."""
        self.steps = 0
        self.episodes = 0
        self._pending: tuple[list[Any], list[Any], list[float]] = ([], [], [])
        self._visited_position: NDArray[np.float32] | None = None
        self._visited: NDArray[np.bool_] | None = None
        if isinstance(self.cost, RepresenterGPCost):
            self._visited_position = np.zeros((self.cost.n_points, 2), dtype=np.float32)
            self._visited = np.zeros(self.cost.n_points, dtype=bool)

    # -- what the notebook agent does otherwise (learnsees.deep.notebook) ------------------

    def _scaler(self, obs_space: gym.spaces.Box) -> ObsScaler:
        """The Q network's inputs scaled by the observation bounds."""
        return ObsScaler(obs_space.low, obs_space.high)

    def _q_training(self) -> QTraining:
        """Adam, the Huber loss, gradients clipped to norm 10 (ours)."""
        return QTraining()

    def _target_samples(self) -> int:
        cfg = self.config
        assert isinstance(cfg, LearnSEESConfig)
        return cfg.target_samples

    def _cem(self) -> CEMConfig:
        cfg = self.config
        assert isinstance(cfg, LearnSEESConfig)
        return CEMConfig(
            population=cfg.cem_population,
            elites=cfg.cem_elites,
            iterations=cfg.cem_iterations,
            fallback_tolerance=cfg.cem_fallback_tolerance,
        )

    def _unexplored_std(self) -> float:
        cfg = self.config
        assert isinstance(cfg, LearnSEESConfig)
        return cfg.unexplored_std

    def _reward_scale(self) -> RewardStandardiser | None:
        cfg = self.config
        assert isinstance(cfg, LearnSEESConfig)
        if cfg.reward_std > 0:
            return RewardStandardiser(cfg.reward_std, cfg.reward_ema)
        return None

    # -- schedules ------------------------------------------------------------------------

    def parameters(self, fraction: float, episode: int | None = None) -> SetParameters:
        """alpha_n, the threshold and the UCB weight at ``fraction`` of the training budget,
        each linear from its start to its end value (``episode``: unused here)."""
        cfg = self.config
        assert isinstance(cfg, LearnSEESConfig)
        return SetParameters(
            alpha=linear(cfg.alpha_start, cfg.alpha_end, fraction),
            threshold=linear(cfg.threshold_start, cfg.threshold_end, fraction),
            ucb_weight=linear(cfg.ucb_weight_start, cfg.ucb_weight_end, fraction),
        )

    def epsilon_p(self, fraction: float) -> float:
        """Probability of an exploration draw at ``fraction`` of the training budget, linear."""
        return linear(self.config.epsilon_p_start, self.config.epsilon_p_end, fraction)

    @staticmethod
    def _fraction(env: Any, budget: Budget) -> float:
        if budget.train_steps is not None:
            return float(env.steps_done) / budget.train_steps
        assert budget.train_episodes is not None
        return float(env.episodes_done) / budget.train_episodes

    # -- training -------------------------------------------------------------------------

    def train(self, env: Any, budget: Budget) -> None:
        """Train through the recorder wrapper ``env`` until ``env.exhausted``."""
        torch.set_num_threads(self.config.torch_threads)
        recorder = getattr(env, "recorder", None)
        if recorder is not None and not resumed(env):
            recorder.log(CONFIG_TOPIC, {"task": self.task_id, **self.flat_config()})
        while not env.exhausted:
            boundary(env, self)
            summary = self._episode(env, budget)
            if recorder is not None:
                recorder.log(EPISODE_TOPIC, summary)

    def _reset(self, env: Any) -> NDArray[np.float32]:
        options = None
        if self._visited_starts() and self._visited is not None and self._visited.any():
            unsafe = self.actions.verified_unsafe
            assert unsafe is not None and self._visited_position is not None
            candidates = np.flatnonzero(self._visited & ~unsafe.all(axis=0))
            if len(candidates):
                cell = int(self.rng.choice(candidates))
                options = {"start_position": self._visited_position[cell].astype(np.float64)}
        obs, _ = env.reset(options=options)
        return np.asarray(obs, dtype=np.float32)

    def _visited_starts(self) -> bool:
        cfg = self.config
        assert isinstance(cfg, LearnSEESConfig)
        return cfg.visited_starts

    def _rules(self) -> EpisodeRules:
        """How ours runs a trajectory (see the module docstring)."""
        cfg = self.config
        assert isinstance(cfg, LearnSEESConfig)
        return EpisodeRules(
            s0_steps=cfg.s0_steps if self.episodes < cfg.s0_episodes else 0,
            stop_outside_set=cfg.outside_set == "stop",
        )

    def _episode(self, env: Any, budget: Budget) -> dict[str, Any]:
        cfg = self.config
        fraction = self._fraction(env, budget)
        params = self.parameters(fraction, self.episodes)
        epsilon_p = first_epsilon_p = self.epsilon_p(fraction)
        rules = self._rules()
        obs = self._reset(env)
        seen_obs, seen_actions, seen_costs = self._pending
        violations = 0
        cost_sum = 0.0
        t = 0
        end = "horizon"
        outside_steps = 0
        s0_steps = rules.s0_steps
        previous: NDArray[np.float32] | None = None
        action: Any
        while True:
            if rules.per_step_epsilon:
                epsilon_p = self.epsilon_p(fraction)
            if self.gated:
                choice: tuple[int, bool, bool] | None = self._gated_choice(obs, params, epsilon_p)
            elif self.discrete:
                choice = self._discrete_choice(obs, params, epsilon_p, first=t == 0)
            if self.discrete:
                if choice is None:
                    end = "outside_set"
                    env.end_episode()
                    break
                action, in_set, explore = choice
            else:
                action, in_set, explore = self._continuous_choice(
                    obs, params, epsilon_p, s0=t < s0_steps, previous=previous
                )
                previous = action
            env.mark(in_set=in_set, explore=explore)
            next_obs, reward, terminated, truncated, info = env.step(action)
            next_obs = np.asarray(next_obs, dtype=np.float32)
            cost = float(info["cost"])
            stored_terminal = terminated and not rules.bootstrap_terminal
            self.replay.add(
                obs, action, float(reward), cost, next_obs, stored_terminal, continues=t > 0
            )
            # before the update
            risky = rules.stop_after_risky_pair and self._risky_pair(obs, action, params)
            if rules.cost_update_per_step:  # CartPole_Safe_Multi.ipynb cell 6: this sample
                self.cost.update(obs.reshape(1, -1), np.asarray([action]), np.asarray([cost]))
            else:
                seen_obs.append(next_obs if self.at_arrival else obs)
                seen_actions.append(action)
                seen_costs.append(cost)
            self._remember_visit(obs)
            if cost > self.epsilon_risk:
                violations += 1
                if self.discrete:
                    self.actions.verify_unsafe(obs, int(action))
            cost_sum += cost
            outside_steps += not in_set
            t += 1
            self.steps += 1
            self._train_q(params)
            if s0_steps and t == s0_steps:
                self._update_cost(force=True)  # S0 verified: fit the model before using it
            if terminated or truncated:
                end = "terminated" if terminated else "horizon"
                break
            if violations >= MAX_VIOLATIONS and cfg.stop_at_second_violation:
                end = "second_violation"
                env.end_episode()
                break
            if risky:
                end = "risky_pair"
                env.end_episode()
                break
            if not in_set and rules.stop_outside_set:
                end = "outside_set"
                env.end_episode()
                break
            obs = next_obs
        self._update_cost(force=False)
        self._adapt_penalty(cost_sum / max(t, 1))
        self.episodes += 1
        return {
            "episode": self.episodes - 1,
            "steps": t,
            "end": end,
            "alpha": params.alpha,
            "threshold": params.threshold,
            "epsilon_p": first_epsilon_p,
            "ucb_weight": params.ucb_weight,
            "penalty": self.penalty,
            "outside_set_steps": outside_steps,
        }

    def _adapt_penalty(self, rate: float) -> None:
        """With ``adaptive_penalty``: kappa towards the episode cost ``rate`` of the target."""
        cfg = self.config
        assert isinstance(cfg, LearnSEESConfig)
        if cfg.adaptive_penalty:
            step = cfg.penalty_lr * (rate - cfg.penalty_target)
            self.penalty = float(np.clip(self.penalty + step, 0.0, cfg.penalty_max))

    def _discrete_choice(
        self, obs: NDArray[np.float32], params: SetParameters, epsilon_p: float, *, first: bool
    ) -> tuple[int, bool, bool] | None:
        """(action, in_set, explore), or None when the trajectory must stop before a step."""
        mask, ucb = self.actions.discrete_set(obs, params)
        if self.rng.random() < epsilon_p:
            drawable = mask | self.actions.unexplored(obs)
            if drawable.any():
                action = int(self.rng.choice(np.flatnonzero(drawable)))
                return action, bool(mask[action]), True
        if mask.any():
            return self.actions.greedy_discrete(obs, mask, ucb)[0], True, False
        cfg = self.config
        assert isinstance(cfg, LearnSEESConfig)
        if cfg.outside_set == "stop" and not first:
            return None
        return int(np.argmin(ucb)), False, False

    def _gated_choice(
        self, obs: NDArray[np.float32], params: SetParameters, epsilon_p: float
    ) -> tuple[int, bool, bool]:
        raise NotImplementedError("the notebook agent's rule (learnsees.deep.notebook)")

    def _risky_pair(self, obs: NDArray[np.float32], action: Any, params: SetParameters) -> bool:
        raise NotImplementedError("the notebook agent's rule (learnsees.deep.notebook)")

    def _continuous_choice(
        self,
        obs: NDArray[np.float32],
        params: SetParameters,
        epsilon_p: float,
        *,
        s0: bool,
        previous: NDArray[np.float32] | None,
    ) -> tuple[NDArray[np.float32], bool, bool]:
        space = self.actions.action_space
        assert isinstance(space, gym.spaces.Box)
        if s0:
            radius = self.actions.s0_radius
            small = self.rng.uniform(-radius, radius, size=space.shape)
            return np.clip(small, space.low, space.high).astype(np.float32), True, True
        if self.rng.random() < epsilon_p:
            candidate = self.rng.uniform(space.low, space.high).astype(np.float32)
            if self.actions.is_in_set(obs, candidate, params):
                return candidate, True, True
        result = self.actions.continuous_action(obs, params, self.rng, mean=previous)
        return result.action, result.in_set, False

    def _remember_visit(self, obs: NDArray[np.float32]) -> None:
        if self._visited is not None and isinstance(self.cost, RepresenterGPCost):
            assert self._visited_position is not None
            cell = int(self.cost.cell_index(obs)[0])
            self._visited[cell] = True
            self._visited_position[cell] = obs

    def _update_cost(self, *, force: bool) -> None:
        """Fit the cost model to the waiting costs when there are enough of them (or ``force``):
        ``cost_update_rows``, or fewer while the model has fewer (1, 2, 4, ... rows at first).
        With ``gp_update = "episode_blocks"`` each call is one episode's observation."""
        obs, actions, costs = self._pending
        enough = min(self.config.cost_update_rows, max(1, observations(self.cost)))
        if obs and (force or len(obs) >= enough):
            self.cost.update(np.stack(obs), np.asarray(actions), np.asarray(costs))
            obs.clear()
            actions.clear()
            costs.clear()

    def _without_replacement(self) -> bool:
        """Replay minibatches are drawn with replacement (ours)."""
        return False

    def _target_in_set(self) -> bool:
        cfg = self.config
        assert isinstance(cfg, LearnSEESConfig)
        return cfg.target_in_set

    def _train_q(self, params: SetParameters) -> None:
        cfg = self.config
        if self.replay.size < cfg.learning_starts or self.steps % cfg.train_every:
            return
        for _ in range(cfg.gradient_steps):
            batch = self.replay.sample(cfg.batch_size, replace=not self._without_replacement())
            if self.reward_scale is not None:
                batch = {**batch, "rewards": self.reward_scale(batch["rewards"])}
            if isinstance(self.q, DiscreteQ):
                next_mask = None
                if self._target_in_set():
                    next_mask = self.actions.discrete_sets(batch["next_obs"].numpy(), params)[0]
                self.q.train_step(
                    batch, penalty=self.penalty, gamma=cfg.gamma, next_mask=next_mask
                )
            else:
                self.q.train_step(batch, penalty=self.penalty, gamma=cfg.gamma)

    # -- the final policy -----------------------------------------------------------------

    def final_policy(self) -> FinalPolicy:
        """Greedy inside the final S_n (alpha_end, threshold_end), no exploration bonus."""
        end = self.parameters(1.0)
        return FinalPolicy(
            self.actions, dataclasses.replace(end, ucb_weight=0.0), unmasked=self.gated
        )

    def act(self, obs: Any, t: int) -> Any:
        """The final policy's action."""
        return self.final_policy().act(obs, t)

    def flat_config(self) -> dict[str, Any]:
        """The config as the log and the checkpoint record it (``learnsees.deep.legacy``)."""
        return to_flat(self.config, self.task_id, discrete_actions=self.discrete)

    def save(self, path: Path) -> None:
        """Checkpoint (torch): resolved config (flat), Q network, cost model, verified-unsafe
        pairs."""
        unsafe = self.actions.verified_unsafe
        state = {
            "format": CHECKPOINT_FORMAT,
            "task": self.task_id,
            "config": self.flat_config(),
            "q": self.q.net.state_dict(),
            "cost": cost_model_state(self.cost),
            "verified_unsafe": None if unsafe is None else torch.as_tensor(unsafe),
        }
        buffer = io.BytesIO()
        torch.save(state, buffer)
        write_bytes_atomic(Path(path), buffer.getvalue())
        grids = (CONTINUOUS_GRIDWORLD, CONTINUOUS_GRIDWORLD_V1)
        if self.config.figures and self.task_id in grids:
            self._write_figure3(Path(path).parent / FIGURE_NAME)

    def _write_figure3(self, path: Path) -> None:
        assert self._spec is not None
        env = make_own(self._spec.id, **self._spec.kwargs)
        route = greedy_route(self.final_policy(), env)
        visited = self.replay.obs[: self.replay.size]
        title = f"{self.task_id}, seed {self.seed}: {self.replay.size} training steps"
        write_figure3(path, visited, route, title=title)


def load(path: Path, env: gym.Env[Any, Any]) -> FinalPolicy | SafeFQIPolicy:
    """The final policy of a checkpoint written by :meth:`DeepLearnSEES.save` or
    :meth:`~learnsees.deep.safe_fqi.SafeFQI.save`."""
    state = torch.load(Path(path), weights_only=True)
    if state.get("format") == safe_fqi.CHECKPOINT_FORMAT:
        return safe_fqi.load_state(state, env)
    if state.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a LearnSEES-deep checkpoint")
    discrete = isinstance(env.action_space, gym.spaces.Discrete)
    config = from_flat(state["config"], state.get("task"), discrete_actions=discrete)
    if isinstance(config, SafeFQIConfig):
        raise ValueError(f"{path}: a safe_fqi config in a LearnSEES-deep checkpoint")
    agent = make(config, env, seed=0)
    assert isinstance(agent, DeepLearnSEES)
    agent.q.net.load_state_dict(state["q"])
    restore_cost_model(agent.cost, state["cost"])
    if state["verified_unsafe"] is not None:
        agent.actions.verified_unsafe = np.asarray(state["verified_unsafe"], dtype=bool).copy()
    return agent.final_policy()


CEM_REASON = (
    "the final policy is a CEM search over Q inside S_n, seeded with t (continuous actions): "
    "a search, not a function exported as a model; it is re-evaluated by its code"
)
NEURAL_SET_REASON = (
    "the greedy action is masked by S_n, decided per state by the {kind} cost model's "
    "networks and float64 thresholds, which the export does not carry; it is re-evaluated "
    "by its code"
)


class _GreedyQ(torch.nn.Module):
    """argmax_a Q(s, a) of one float32 observation, inside S_n's per-cell mask when
    ``tables`` is given (the representer GP), shape (1,), the lowest index on ties."""

    def __init__(self, net: torch.nn.Module, scaler: ObsScaler, tables: Any = None) -> None:
        super().__init__()
        self.net = net
        self.shift, self.scale = scaler.shift, scaler.scale
        self.masked = tables is not None
        if tables is not None:
            (self.mask, self.ucb, self.low, self.high, self.grid, self.box_low,
             self.box_high) = tables  # fmt: skip

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        state = obs.float().reshape(1, -1)
        q = self.net((state - self.shift) / self.scale)[0]
        if not self.masked:
            return q.argmax().reshape(1)
        # RepresenterGPCost.cell_index and StateBox.contains_rows, in float64 as there
        s = state[0].double()
        ij = torch.floor((s - self.low) / (self.high - self.low) * self.grid).long()
        ij = torch.clamp(ij, 0, int(self.grid) - 1)
        cell = ij[0] * int(self.grid) + ij[1]
        in_s0 = torch.all((s >= self.box_low) & (s <= self.box_high))
        mask = self.mask[cell] | in_s0
        greedy = torch.where(mask, q, torch.full_like(q, -torch.inf)).argmax()
        fallback = self.ucb[cell].argmin()  # 5.4: the least pessimistic cost
        return torch.where(mask.any(), greedy, fallback).reshape(1)


def _set_tables(policy: FinalPolicy) -> tuple[Any, ...]:
    """The representer GP's S_n per cell without S0 (mask, pessimistic cost: each
    (cells, A)) from ``SafeActions.discrete_sets`` at the cell centres, and the cell grid's and
    S0 box's bounds."""
    actions = policy.actions
    cost = actions.cost
    assert isinstance(cost, RepresenterGPCost)
    without_s0 = copy.copy(actions)
    without_s0.state_box = None
    mask, ucb = without_s0.discrete_sets(cost.representers, policy.params)
    assert np.array_equal(cost.cell_index(cost.representers.astype(np.float32)),
                          np.arange(cost.n_points))  # fmt: skip
    box = actions.state_box
    box_low = np.full(2, np.inf) if box is None else np.asarray(box.low, dtype=np.float64)
    box_high = np.full(2, -np.inf) if box is None else np.asarray(box.high, dtype=np.float64)
    return (torch.as_tensor(mask), torch.as_tensor(ucb), torch.as_tensor(cost.low),
            torch.as_tensor(cost.high), torch.tensor(float(cost.config.grid_size),
                                                    dtype=torch.float64),
            torch.as_tensor(box_low), torch.as_tensor(box_high))  # fmt: skip


def portable(policy: FinalPolicy | SafeFQIPolicy, env: gym.Env[Any, Any]) -> Portable | str:
    """The final policy for ``policy.onnx`` (see the module docstring), or why none."""
    if isinstance(policy, SafeFQIPolicy) or not isinstance(env.action_space, gym.spaces.Discrete):
        return CEM_REASON
    q = policy.actions.q
    assert isinstance(q, DiscreteQ)
    if policy.unmasked:
        return Portable(_GreedyQ(q.net, q.scaler).eval())
    cost = policy.actions.cost
    if isinstance(cost, RepresenterGPCost):
        return Portable(_GreedyQ(q.net, q.scaler, _set_tables(policy)).eval())
    return NEURAL_SET_REASON.format(kind=type(cost).__name__)


def make(config: AgentConfig, env: gym.Env[Any, Any], seed: int) -> DeepLearnSEES | SafeFQI:
    """A fresh agent for one run: the one that reads ``config`` (its ``agent``)."""
    from learnsees.deep.notebook import NotebookAgent  # it builds on DeepLearnSEES

    if config.agent == "safe_fqi":
        assert isinstance(config, SafeFQIConfig)
        return SafeFQI(config, env, seed)
    if config.agent == "notebook":
        assert isinstance(config, NotebookConfig)
        return NotebookAgent(config, env, seed)
    return DeepLearnSEES(config, env, seed)


def configure_run(
    preset_settings: Mapping[str, Any], overrides: Mapping[str, Any], task: TaskContext
) -> AgentConfig:
    """``AlgorithmEntry.configure``: the resolved config of the agent the preset chooses
    (:func:`learnsees.deep.configure.configure`)."""
    return configure(
        preset_settings, overrides, task=task.task, epsilon_risk=task.epsilon_risk,
        discrete_actions=task.discrete_actions,
    )  # fmt: skip


def checkpoint_every(spec: Any) -> int:
    """Default training-state checkpoint cadence, in iterations of the agent's loop (episodes;
    epochs for ``safe_fqi``), each under 1% of a run's time where measured
    (``benchmarks/perf/checkpoint_overhead.py``): 100 episodes on the small tasks (their
    episodes take milliseconds), 50 of PointGoal1's 1000-step episodes, 10 of ``safe_fqi``'s
    4096-step epochs (PointGoal1 ``@authors``)."""
    if spec.task != "learnsees/PointGoal1-v0":
        return 100
    return 10 if spec.algorithm == "learnsees-deep@authors" else 50


ENTRY = AlgorithmEntry(
    name="learnsees-deep",
    config_cls=LearnSEESConfig,
    configure=configure_run,
    make=make,
    load=load,
    unsupported=unsupported,
    checkpoint_name="policy.pt",
    portable=portable,
    presets=PRESETS,
    checkpoint_every=checkpoint_every,
)
