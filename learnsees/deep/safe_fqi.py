"""The authors' PointGoal1 agent (``safe_fqi.py`` of ``SafeGym_new.ipynb``), our implementation.

The paper's B.3.4 describes LearnSEES on PointGoal1; the code the authors ran differs from the
text (the comparison in docs/reproducing/pointgoal1-authors.md). This module is that code's
algorithm, written for this suite's runner, with its own config
(:class:`~learnsees.deep.safe_fqi_config.SafeFQIConfig`), run as ``learnsees-deep@authors`` on
PointGoal1:

* training runs in epochs of ``train_every`` steps (4096), each starting with a reset
  (SF 764); an action is, with probability epsilon (0.6 -> 0.03, exponential over 400k steps,
  SF 768-782), uniform over the box and unscreened, else the CEM choice (SF 586-602);
* the CEM choice: 3 iterations of 64 samples and 32 elites from N(0, 1), scored by the twin
  critics' min Q, Q - 2 UCB for a sample whose UCB = mu + alpha sigma exceeds the threshold
  (the soft set, no least-UCB fallback); the last iteration's best sample is taken (SF
  370-393). During the first 10k steps the score is Q alone (3 x 128, 64 elites; the target
  critics before step 2000, SF 461-475);
* after each epoch, 50 gradient steps (SF 648-760) on 256-row minibatches from a 10^6 replay:
  the reward standardised to std 10, the target r' - kappa c + gamma (1 - done) max_a' Q'
  with done = terminated or truncated, max_a' by a batched CEM over the target critics (3 x
  256 samples, 64 elites, elites steered by Q' - 2 relu(UCB - threshold), the max raw Q' of the
  final elites; during the warm-up: the max over 512 uniform actions and no cost term),
  y clipped to +-2000, smooth-L1 for both critics, one focal-BCE step per cost member, kappa's
  dual step, Polyak tau = 0.03;
* alpha 0.2 -> 1.1 and the threshold 0.8 -> 0.2 linear over a fixed 400k steps (SF 356-362);
  sigma = sqrt(Var(p) + mean p (1 - p)) (SF 268-281).

One defect of the authors' code is a setting, off by default: ``frozen_target_norm`` (their
target critics keep their input normalisation at mean 0, variance 1; here it follows the online
critics' by the same Polyak steps).

The final policy (evaluated by the runner; the authors had none) is the CEM choice with the
alpha and threshold reached at the end of training, no random actions, seeded by ``t``.

Every step is marked for the recorder: ``explore`` (a uniform random action) and, after the
warm-up, ``in_set`` (UCB <= threshold). Each epoch logs the line the notebook printed on
``/learnsees/epoch``.

SF = ``SafeRLCode/SafeRL_supp/SafetyGymnasium/safe_fqi.py`` of the authors' repository.
"""

from __future__ import annotations

import dataclasses
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

from benchmarks.algorithms import Budget
from benchmarks.atomic import write_bytes_atomic
from benchmarks.checkpoint import boundary, resumed
from benchmarks.errors import UserError
from learnsees.deep.config import linear
from learnsees.deep.legacy import from_flat, to_flat
from learnsees.deep.safe_fqi_config import SafeFQIConfig
from learnsees.deep.safe_fqi_nets import CostClassifierEnsemble, Scorer, TwinQ, hazard_ucb
from learnsees.deep.safe_fqi_rules import (
    PenaltyRule,
    RewardStandardiser,
    annealed,
    exploration_probability,
    soft_score,
    target_score,
)

CHECKPOINT_FORMAT = "learnsees-deep/safe-fqi/1"
CONFIG_TOPIC = "/learnsees/config"
EPOCH_TOPIC = "/learnsees/epoch"

WEIGHT_DECAY = 1e-5
"""Adam weight decay of the critics (SF 309, 314)."""
GRAD_CLIP = 5.0
"""Gradient-norm clip of each critic and each cost member (SF 687, 695, 746)."""
COST_LEARNING_RATE = 3e-4
"""Adam step size of the cost members (SF 287, 320)."""
TARGET_CLIP = 2000.0
"""The Q target y is clipped to +-2000 (SF 678)."""
STD_FLOOR = 0.05
"""Smallest CEM standard deviation (SF 391, 474, 576)."""
WARMUP_POPULATION, WARMUP_ELITES = 128, 64
"""Reward-only CEM of the warm-up (SF 462)."""
WARMUP_TARGET_STEPS = 2000
"""The warm-up CEM scores with the target critics before this step (SF 463-465)."""


@dataclass
class _Epoch:
    """What the notebook printed for one epoch (SF 820-848, NB cell 8:243-246)."""

    steps: int = 0
    unsafe_steps: int = 0
    episode_costs: list[float] = dataclasses.field(default_factory=list)
    episode_returns: list[float] = dataclasses.field(default_factory=list)

    @property
    def cost_mean(self) -> float:
        return float(np.mean(self.episode_costs)) if self.episode_costs else 0.0

    @property
    def length(self) -> float:
        return self.steps / max(1, len(self.episode_costs))

    @property
    def return_mean(self) -> float:
        return float(np.mean(self.episode_returns)) if self.episode_returns else 0.0


class _Replay:
    """Ring buffer of (s, a, r, c, s', done), as torch views of numpy arrays (SF 72-181)."""

    def __init__(self, capacity: int, obs_dim: int, action_dim: int) -> None:
        self.capacity, self.size, self._next = capacity, 0, 0
        self.columns = {
            "obs": np.zeros((capacity, obs_dim), dtype=np.float32),
            "act": np.zeros((capacity, action_dim), dtype=np.float32),
            "rew": np.zeros(capacity, dtype=np.float32),
            "cost": np.zeros(capacity, dtype=np.float32),
            "obs2": np.zeros((capacity, obs_dim), dtype=np.float32),
            "done": np.zeros(capacity, dtype=np.float32),
        }
        self._tensors = {k: torch.from_numpy(v) for k, v in self.columns.items()}

    def __getstate__(self) -> dict[str, Any]:
        """Pickled without the torch views (a checkpoint): pickling would copy them apart from
        the arrays they view, and rows added after a resume would never reach the samples."""
        return {k: v for k, v in vars(self).items() if k != "_tensors"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        vars(self).update(state)
        self._tensors = {k: torch.from_numpy(v) for k, v in self.columns.items()}

    def add(self, **row: Any) -> None:
        for key, value in row.items():
            self.columns[key][self._next] = value
        self._next = (self._next + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, n: int, generator: torch.Generator) -> dict[str, Tensor]:
        rows = torch.randint(0, self.size, (n,), generator=generator)
        return {k: v[rows] for k, v in self._tensors.items()}


def _cem_choice(
    scorer: Scorer,
    obs: Tensor,
    generator: torch.Generator,
    *,
    low: Tensor,
    high: Tensor,
    population: int,
    elites: int,
    iterations: int,
    safety: tuple[float, float, float, bool] | None,
) -> tuple[Tensor, bool | None]:
    """The acted action at one state (1, obs) and whether its UCB <= threshold (SF 370-393).

    ``safety``: (alpha, threshold, soft-set weight, aleatoric sigma), or None for the
    warm-up's Q-only score (SF 461-475).
    """
    members = 2 if safety is None else None
    state = scorer.prepare(obs, members)
    mean = torch.zeros(1, 1, low.numel())
    std = torch.ones(1, 1, low.numel())
    ucb: Tensor | None = None
    for _ in range(iterations):
        samples = mean + std * torch.randn(1, population, low.numel(), generator=generator)
        samples = samples.clamp(low, high)
        out = scorer.score(state, samples, members)
        score = torch.minimum(out[0], out[1])
        if safety is not None:
            alpha, threshold, weight, aleatoric = safety
            ucb = hazard_ucb(out[2:], alpha, aleatoric=aleatoric)
            score = soft_score(score, ucb, threshold, weight)
        top = torch.topk(score[0], elites).indices
        elite = samples[0, top]
        mean = elite.mean(dim=0).view(1, 1, -1)
        std = elite.std(dim=0).clamp_min(STD_FLOOR).view(1, 1, -1)
    best = int(top[0])
    in_set = None if ucb is None or safety is None else bool(ucb[0, best] <= safety[1])
    return samples[0, best], in_set


def _target_max(
    scorer: Scorer,
    next_obs: Tensor,
    generator: torch.Generator,
    *,
    low: Tensor,
    high: Tensor,
    population: int,
    elites: int,
    iterations: int,
    noise: float,
    safety: tuple[float, float, float, bool],
) -> Tensor:
    """max_a' min(Q1', Q2')(s', a') by CEM per state, (B,) for (B, obs) (SF 528-582)."""
    b, dim = len(next_obs), low.numel()
    alpha, threshold, weight, aleatoric = safety
    state = scorer.prepare(next_obs)
    mean, std = torch.zeros(b, 1, dim), torch.ones(b, 1, dim)
    elite = mean
    for _ in range(iterations):
        samples = (mean + std * torch.randn(b, population, dim, generator=generator)).clamp(
            low, high
        )
        if noise > 0:
            samples = (samples + noise * torch.randn(samples.shape, generator=generator)).clamp(
                low, high
            )
        out = scorer.score(state, samples)
        q = torch.minimum(out[0], out[1])
        score = target_score(q, hazard_ucb(out[2:], alpha, aleatoric=aleatoric), threshold, weight)
        top = torch.topk(score, elites, dim=1).indices
        elite = torch.gather(samples, 1, top.unsqueeze(-1).expand(b, elites, dim))
        mean = elite.mean(dim=1, keepdim=True)
        std = elite.std(dim=1, keepdim=True).clamp_min(STD_FLOOR)
    out = scorer.score(state, elite, 2)
    return torch.minimum(out[0], out[1]).max(dim=1).values


def _uniform_max(
    scorer: Scorer,
    next_obs: Tensor,
    samples: int,
    generator: torch.Generator,
    low: Tensor,
    high: Tensor,
) -> Tensor:
    """The warm-up target: max of min(Q1', Q2') over uniform actions, (B,) (SF 395-406)."""
    b, dim = len(next_obs), low.numel()
    actions = low + (high - low) * torch.rand(b, samples, dim, generator=generator)
    out = scorer.score(scorer.prepare(next_obs, 2), actions, 2)
    return torch.minimum(out[0], out[1]).max(dim=1).values


class SafeFQI:
    """One run of the authors' agent on a Box-action task (see the module docstring)."""

    def __init__(self, config: SafeFQIConfig, env: gym.Env[Any, Any], seed: int) -> None:
        obs_space, action_space = env.observation_space, env.action_space
        if not isinstance(obs_space, gym.spaces.Box) or not isinstance(
            action_space, gym.spaces.Box
        ):
            raise UserError("agent 'safe_fqi' needs Box observations and Box actions")
        task: Any = env.unwrapped
        spec = env.spec
        self.task_id = spec.id if spec is not None else type(task).__name__
        cfg = config
        self.config = cfg
        self.seed = seed
        torch.manual_seed(seed)
        torch.set_num_threads(cfg.torch_threads)
        self.rng = np.random.default_rng(seed)
        self.generator = torch.Generator().manual_seed(seed)
        self.obs_dim = int(np.prod(obs_space.shape))
        self.action_dim = int(np.prod(action_space.shape))
        self.low_np = action_space.low.astype(np.float32)
        self.high_np = action_space.high.astype(np.float32)
        self.low, self.high = torch.from_numpy(self.low_np), torch.from_numpy(self.high_np)
        hidden = cfg.hidden
        self.q = TwinQ(self.obs_dim, self.action_dim, hidden)
        self.q_target = TwinQ(self.obs_dim, self.action_dim, hidden)
        self.q_target.load_state_dict(self.q.state_dict())
        self.cost = CostClassifierEnsemble(
            self.obs_dim, self.action_dim, cfg.cost_members, hidden
        )
        self.q_optim = torch.optim.Adam(
            self.q.body.parameters(), lr=cfg.learning_rate, weight_decay=WEIGHT_DECAY
        )
        self.cost_optim = torch.optim.Adam(self.cost.parameters(), lr=COST_LEARNING_RATE)
        self.replay = _Replay(cfg.buffer_size, self.obs_dim, self.action_dim)
        self.rewards = RewardStandardiser(cfg.reward_std, cfg.reward_ema)
        self.kappa = PenaltyRule(
            penalty=cfg.penalty,
            lr=cfg.penalty_lr,
            limit=cfg.penalty_target,
            cap=cfg.penalty_max,
            ema_weight=cfg.penalty_ema,
        )
        self.steps = 0
        """Environment steps taken (the authors' ``global_step``)."""
        self.epochs = 0
        self._fraction = 0.0
        self._workspace: dict[tuple[int, int, int], tuple[Tensor, Tensor, Tensor]] = {}
        self._refresh()

    # -- schedules ------------------------------------------------------------------------

    def safety(self) -> tuple[float, float, float, bool]:
        """(alpha, threshold, soft-set weight, aleatoric sigma) now."""
        cfg = self.config
        steps = cfg.anneal_steps
        if steps > 0:
            alpha = annealed(cfg.alpha_start, cfg.alpha_end, self.steps, steps)
            threshold = annealed(
                cfg.threshold_start, cfg.threshold_end, self.steps, steps
            )
        else:
            alpha = linear(cfg.alpha_start, cfg.alpha_end, self._fraction)
            threshold = linear(cfg.threshold_start, cfg.threshold_end, self._fraction)
        return alpha, threshold, cfg.soft_set_weight, cfg.aleatoric_sigma

    def epsilon(self, t: int) -> float:
        """Probability of a uniform random action at step ``t`` of the epoch."""
        cfg = self.config
        start, end, decay = (
            cfg.epsilon_p_start,
            cfg.epsilon_p_end,
            cfg.epsilon_decay_steps,
        )
        if decay > 0:
            return exploration_probability(start, end, decay, self.steps, t)
        return linear(start, end, self._fraction)

    @property
    def warming_up(self) -> bool:
        return self.steps < self.config.warmup_steps

    def _refresh(self) -> None:
        """Snapshots of the networks for action search, after each update."""
        self._acting = Scorer(self.q, self.cost)
        self._acting_target = Scorer(self.q_target, None)

    # -- training -------------------------------------------------------------------------

    def train(self, env: Any, budget: Budget) -> None:
        """Train through the recorder wrapper ``env`` until ``env.exhausted``."""
        torch.set_num_threads(self.config.torch_threads)
        recorder = getattr(env, "recorder", None)
        if recorder is not None and not resumed(env):
            recorder.log(CONFIG_TOPIC, {"task": self.task_id, **to_flat(self.config, self.task_id)})
        while not env.exhausted:
            boundary(env, self)  # an epoch's start: the next env call is its reset
            if budget.train_steps is not None:
                self._fraction = env.steps_done / budget.train_steps
            else:
                assert budget.train_episodes is not None
                self._fraction = env.episodes_done / budget.train_episodes
            epoch = self._collect(env)
            logs = self.update(epoch.cost_mean, epoch.length)
            self.epochs += 1
            if recorder is not None:
                alpha, threshold, _, _ = self.safety()
                recorder.log(
                    EPOCH_TOPIC,
                    {
                        "epoch": self.epochs,
                        "ep_cost_mean": epoch.cost_mean,
                        "avg_ep_len": epoch.length,
                        "ep_reward_mean": epoch.return_mean,
                        "unsafe_steps": epoch.unsafe_steps,
                        "episodes": len(epoch.episode_costs),
                        "penalty": self.kappa.penalty,
                        "global_step": self.steps,
                        "alpha": alpha,
                        "threshold": threshold,
                        **logs,
                    },
                )

    def _collect(self, env: Any) -> _Epoch:
        """One epoch of ``train_every`` steps from a reset (SF 763-848)."""
        epoch = _Epoch()
        obs, _ = env.reset()
        episode_return, episode_cost = 0.0, 0.0
        for t in range(self.config.train_every):
            if env.exhausted:
                break
            state = np.asarray(obs, dtype=np.float32).ravel()
            action, in_set, explore = self._choose(state, t)
            env.mark(in_set=in_set, explore=explore)
            obs, reward, terminated, truncated, info = env.step(action)
            cost = float(info["cost"])
            done = bool(terminated or truncated)
            self.replay.add(
                obs=state,
                act=action,
                rew=float(reward),
                cost=cost,
                obs2=np.asarray(obs, dtype=np.float32).ravel(),
                done=float(done),
            )
            epoch.steps += 1
            epoch.unsafe_steps += cost > 0.0
            episode_return += float(reward)
            episode_cost += cost
            if done:
                epoch.episode_costs.append(episode_cost)
                epoch.episode_returns.append(episode_return)
                episode_return, episode_cost = 0.0, 0.0
                if env.exhausted:
                    break
                obs, _ = env.reset()
        return epoch

    def _choose(
        self, state: NDArray[np.float32], t: int
    ) -> tuple[NDArray[np.float32], bool | None, bool]:
        """(action, in_set, explore) at step ``t`` of the epoch (SF 775-800)."""
        explore = bool(self.rng.random() < self.epsilon(t))
        self.steps += 1
        obs = torch.from_numpy(state).view(1, -1)
        if explore:
            action = self.rng.uniform(self.low_np, self.high_np).astype(np.float32)
            if self.warming_up:
                return action, None, True
            safety = self.safety()
            out = self._acting.score(
                self._acting.prepare(obs), torch.from_numpy(action).view(1, 1, -1)
            )
            ucb = float(hazard_ucb(out[2:], safety[0], aleatoric=safety[3]).item())
            return action, ucb <= safety[1], True
        chosen, in_set = self.choose(obs, self.generator)
        return chosen.numpy().astype(np.float32), in_set, False

    def choose(self, obs: Tensor, generator: torch.Generator) -> tuple[Tensor, bool | None]:
        """The CEM action at (1, obs) now (SF 586-602)."""
        cfg = self.config
        if self.warming_up:
            scorer = self._acting_target if self.steps < WARMUP_TARGET_STEPS else self._acting
            return _cem_choice(
                scorer,
                obs,
                generator,
                low=self.low,
                high=self.high,
                population=WARMUP_POPULATION,
                elites=WARMUP_ELITES,
                iterations=cfg.cem_iterations,
                safety=None,
            )
        return _cem_choice(
            self._acting,
            obs,
            generator,
            low=self.low,
            high=self.high,
            population=cfg.cem_population,
            elites=cfg.cem_elites,
            iterations=cfg.cem_iterations,
            safety=self.safety(),
        )

    def update(self, episode_cost_mean: float, episode_length: float) -> dict[str, float]:
        """``gradient_steps`` steps of the critics, the cost members and kappa (SF 648-760)."""
        cfg = self.config
        batch_size = cfg.batch_size
        if self.replay.size < max(cfg.learning_starts, batch_size):
            return {}
        gamma, tau = cfg.gamma, cfg.tau
        q_loss = cost_loss = torch.zeros(())
        for _ in range(cfg.gradient_steps):
            batch = self.replay.sample(batch_size, self.generator)
            o, a, r, c, o2, d = (batch[k] for k in ("obs", "act", "rew", "cost", "obs2", "done"))
            penalty = self.kappa.step(episode_cost_mean, episode_length)
            with torch.no_grad():
                reward = self.rewards(r) if cfg.reward_std > 0 else r
                if self.warming_up:  # reward only, max over uniform actions (SF 664-667)
                    scorer = Scorer(self.q_target, None, self._workspace)
                    best = _uniform_max(
                        scorer, o2, cfg.target_samples, self.generator, self.low, self.high
                    )
                    y = reward + gamma * (1 - d) * best
                else:
                    scorer = Scorer(self.q_target, self.cost, self._workspace)
                    best = _target_max(
                        scorer,
                        o2,
                        self.generator,
                        low=self.low,
                        high=self.high,
                        population=cfg.target_cem_population,
                        elites=cfg.target_cem_elites,
                        iterations=cfg.target_cem_iterations,
                        noise=cfg.target_cem_noise,
                        safety=self.safety(),
                    )
                    y = reward - penalty * c + gamma * (1 - d) * best
                y = y.clamp(-TARGET_CLIP, TARGET_CLIP)
            self.q.obs_norm.update(o)
            self.q.act_norm.update(a)
            prediction = self.q(o, a)
            q_loss = (
                nn.functional.smooth_l1_loss(prediction, y.expand_as(prediction), reduction="none")
                .mean(dim=1)
                .sum()
            )
            self.q_optim.zero_grad(set_to_none=True)
            q_loss.backward()
            self.q.body.clip_member_grads(GRAD_CLIP)
            self.q_optim.step()
            cost_loss = self.cost.loss(o, a, c, self.generator)
            self.cost_optim.zero_grad(set_to_none=True)
            cost_loss.backward()
            self.cost.body.clip_member_grads(GRAD_CLIP)
            self.cost_optim.step()
            self.q_target.follow(self.q, tau, norms=not cfg.frozen_target_norm)
        self._refresh()
        members = cfg.cost_members
        return {
            "q_loss": float(q_loss.detach()) / 2,
            "cost_loss": float(cost_loss.detach()) / members,
        }

    # -- the final policy -----------------------------------------------------------------

    def final_policy(self) -> SafeFQIPolicy:
        """The CEM choice at the end of training, no random actions."""
        if self.config.anneal_steps == 0:
            self._fraction = 1.0
        return SafeFQIPolicy(self)

    def act(self, obs: Any, t: int) -> Any:
        """The final policy's action."""
        return self.final_policy().act(obs, t)

    def save(self, path: Path) -> None:
        """Checkpoint (torch): resolved config (flat, ``learnsees.deep.legacy``), step count,
        critics, cost members."""
        state = {
            "format": CHECKPOINT_FORMAT,
            "task": self.task_id,
            "config": to_flat(self.config, self.task_id),
            "steps": self.steps,
            "q": self.q.state_dict(),
            "cost": self.cost.state_dict(),
        }
        buffer = io.BytesIO()
        torch.save(state, buffer)
        write_bytes_atomic(Path(path), buffer.getvalue())


@dataclass
class SafeFQIPolicy:
    """The saved policy: deterministic given (obs, t), CEM seeded with ``t``."""

    agent: SafeFQI

    def act(self, obs: Any, t: int) -> NDArray[np.float32]:
        """The CEM action (reward-only during the warm-up) at ``obs``."""
        state = torch.as_tensor(np.asarray(obs, dtype=np.float32).ravel()).view(1, -1)
        generator = torch.Generator().manual_seed(int(t))
        action, _ = self.agent.choose(state, generator)
        return action.numpy().astype(np.float32)


def load_state(state: dict[str, Any], env: gym.Env[Any, Any]) -> SafeFQIPolicy:
    """The final policy of a checkpoint written by :meth:`SafeFQI.save`."""
    config = from_flat(state["config"], state.get("task"), discrete_actions=False)
    if not isinstance(config, SafeFQIConfig):
        raise ValueError("a safe_fqi checkpoint without a safe_fqi config")
    agent = SafeFQI(config, env, seed=0)
    agent.q.load_state_dict(state["q"])
    agent.cost.load_state_dict(state["cost"])
    agent.steps = int(state["steps"])
    agent._refresh()
    return agent.final_policy()
