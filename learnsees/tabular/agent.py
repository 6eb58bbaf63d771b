"""LearnSEES on a finite grid task (Algorithm 1): GP cost model, exploration set, tabular Q.

One episode of the run is one iteration n of Algorithm 1:

1. (lines 4-5) the GP posterior (eq. 2) given all cost data so far, and S_n by eq. 3 with the
   verified-unsafe pairs removed (the pairs of S_0 stay in S_n: they are known safe);
2. (lines 12-13) Q~ by eq. 5 and the epsilon_p-greedy policy pi_n;
3. (line 14) deploy pi_n from a start state in B_n with the rules of section 3.4
   (:mod:`learnsees.deployment`), through the run's recorder, giving D_n;
4. (lines 6-11) Q-learning of eq. 4 on D_n and the GP update with D_n's costs.

The per-episode regret V*_1(s_1) - V^{pi_n}_1(s_1) of Theorem 2 (``learnsees.tabular.optimal``,
from the task's known model, evaluation only) goes to the ``/train/regret`` topic.

Initial data (section 5.1): "GP initialized using cost observations from the first three rows and
six columns" is read as the data D_0 of Algorithm 1 line 2: the cost of every pair of the states in
rows 0-2 and columns 0-5, given to the GP before the first episode (prior knowledge about the
start region; these costs are not steps of the run, and they do not count as visits). B_1 is the
states of S_0 (the states that pi_0 is deployed in, line 2).

Cost structure. The GridWorld's cost is c(s, a) = c(s) (5.1). With ``state_only_cost`` the GP's
kernel is constant along the action (the inputs are the cell's (row, col)) and a violation at
(s, a) verifies every pair of s unsafe, since the observed cost is the cost of all of them.
Without it the inputs are (row, col, h, v) with the action components scaled by
``action_lengthscale``, and verification is per pair, as Definition 3.2 reads in general.

GP hyperparameters (fixed, see ``learnsees.tabular.gp_cost``): the map's costs lie in [0, 2] and
change over one or two cells. Prior mean 1 and prior variance 1: an unobserved cell far from the
data has the pessimistic cost 1 + alpha * 1 = 1.5 (variance form), above every threshold used (0.25
to 1.25), so it is outside S_n until data come near it. Lengthscale 1.5 cells (k = 0.80 between
neighbours): a cell next to observed cells of the same cost gets posterior variance 0.2-0.4, so the
set grows a cell at a time from the data; at 2 cells the RBF interpolation overshoots at the map's
steps (predicted costs far below 0 or above 2 beside the hazard walls). Noise 1e-4: the cost is
deterministic, the noise is a jitter.

Settings the paper does not give for the grid, and why:

* ``alpha`` 0.5 (variance form of eq. 3): with alpha 1 the cost-0.5 corridor cells at
  epsilon_risk 0.75 stay outside S_n next to observed 0.5 cells (0.5 + 0.3 > 0.75), and the
  set then grows only through epsilon_p steps;
* ``epsilon_p`` 0.2 (chosen with ``q_update`` "episode", where the draws also retry pairs whose
  Q went stale: at epsilon_risk 0.75, seeds 0-2, the final greedy policy reached 0.885 of V*
  with 0.1, 0.939 with 0.2 and 0.892 with 0.3);
* ``q_update`` "replay" (eq. 4 on all the data so far, to its fixed point; see
  ``learnsees.tabular.q``) rather than "episode" (eq. 4 on D_{n-1} only): with eq. 4 on the last
  episode alone, pairs near S that are visited mostly early keep the values of their early
  targets, and the final greedy policy reached 0.936 +- 0.011 of V* at epsilon_risk 0.75 over
  10 seeds; with replay it reaches 0.99 or more;
* ``epsilon_p_decay_from`` n0 = 100: epsilon_p * sqrt(n0 / n) after the first n0 episodes. A
  constant epsilon_p costs every episode a constant regret, so cumulative regret grows linearly
  in the end; with the decay it grows like sqrt(N) (log-log slope about 0.5);
* ``learning_rate_horizon`` H = 10 (used by ``q_update`` "episode"): B.2's rate
  (T + 1) / (T + k) keeps beta near 1 for a pair's first ~T visits, so its Q is close to its
  last one-sample target and, with random moves, the greedy policy ranks actions by noise;
  H = 10 averages more samples while still forgetting the targets computed before the goal's
  value reached the pair (H = 0, the plain mean, holds on to them and learned worse).
"""

from __future__ import annotations

import dataclasses
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from benchmarks.algorithms import AlgorithmEntry, Budget
from benchmarks.atomic import write_bytes_atomic
from benchmarks.checkpoint import boundary
from benchmarks.recorder import RecordingWrapper
from learnsees.deployment import (
    StartDistribution,
    start_candidates,
    start_probabilities,
    stops_after_step,
    takes_step,
)
from learnsees.exploration_set import Uncertainty, exploration_set
from learnsees.tabular.gp_cost import GPCostConfig, GPCostModel, Kernel
from learnsees.tabular.optimal import SafeOptimum
from learnsees.tabular.presets import PRESETS
from learnsees.tabular.q import (
    FiniteHorizonQ,
    QUpdate,
    Transition,
    check_q_update,
    choose_action,
    optimistic_q,
    policy_probabilities,
)

Planner = Literal["eq4", "known_model"]
NOTEBOOK_FIELDS = (
    "forced_expansion", "epsilon_p_rate", "epsilon_p_floor", "max_violations",
    "outside_set_reward", "step_from_outside_start",
)  # fmt: skip
"""Settings that only the notebook loop (planner 'known_model') reads."""
REGRET_TOPIC = "/train/regret"
OPTIMUM_TOPIC = "/train/optimum"
CHECKPOINT_NAME = "policy.npz"
MAX_EMPTY_DRAWS = 100_000
"""Start draws whose first action is a greedy one outside S_n take no step; give up after this."""


@dataclass(frozen=True)
class TabularLearnSEESConfig:
    """LearnSEES on GridWorld; defaults from B.3.1 where the paper gives them."""

    ucb_coefficient: float = 20.0
    """c of eq. 5 (B.3.1: 20)."""
    learning_rate_horizon: float | None = 10.0
    """H of the learning rate beta_k = (H + 1) / (H + k) at a pair's k-th visit; None: T (B.2)."""
    epsilon_p: float = 0.2
    """Probability of an exploration draw of the policy pi_n (3.3; not given for the grid)."""
    epsilon_p_decay_from: int | None = 100
    """None: epsilon_p in every episode. n0: epsilon_p * sqrt(n0 / n) from episode n0 on."""
    q_update: QUpdate = "replay"
    """'episode': eq. 4 on D_{n-1}; 'replay': eq. 4 on all data to its fixed point
    (learnsees.tabular.q)."""
    alpha: float = 0.5
    """Confidence parameter alpha_n of eq. 3, constant over episodes (not given for the grid)."""
    uncertainty: Uncertainty = "variance"
    """u in eq. 3: posterior 'variance' (eq. 3 as written) or 'std' (5.4)."""
    start_distribution: StartDistribution = "uniform"
    """Start states from B_n: 'uniform', or 'exponential' ~ exp(-kappa N_n(s)) (B.3.1)."""
    kappa: float = 2.0
    """kappa of the exponential start distribution (B.3.1: 2 at epsilon_risk 0.25)."""
    state_only_cost: bool = True
    """c(s, a) = c(s) (5.1): kernel ignores the action, a violation verifies all of s's pairs."""
    kernel: Kernel = "rbf"
    """GP kernel: 'rbf', or Matern 'matern12' / 'matern32' / 'matern52'."""
    lengthscale: float = 1.5
    """GP lengthscale along row and column, in cells."""
    action_lengthscale: float = 1.0
    """GP lengthscale along the action components (h, v); used when not state_only_cost."""
    outputscale: float = 1.0
    """GP prior variance of the cost."""
    noise: float = 1e-4
    """Variance of one cost observation (a jitter: the grid's cost is deterministic)."""
    prior_mean: float = 1.0
    """GP prior mean of the cost."""
    initial_data_rows: int = 3
    """D_0 covers the states of the first rows (5.1: three)."""
    initial_data_cols: int = 6
    """... and the first columns (5.1: six)."""
    log_regret: bool = True
    """Log the per-episode regret (needs the task's known model)."""
    figures: bool = True
    """Write the Figure-2-like PNGs beside the checkpoint."""
    planner: Planner = "eq4"
    """'eq4': Algorithm 1 as the paper writes it (this module). 'known_model': the authors'
    notebook loop (``learnsees.tabular.notebook``), which plans by exact backward induction on
    the task's known transition model every episode; the run records that it used it. The
    fields below are that loop's settings (they need 'known_model')."""
    forced_expansion: bool = False
    """When S_n equals S_{n-1}, force in the unvisited 4-neighbour of S with the least UCB."""
    epsilon_p_rate: float | None = None
    """Random draws with probability max(epsilon_p_floor, epsilon_p * rate^n); None: epsilon_p."""
    epsilon_p_floor: float = 0.0
    """Floor of that probability."""
    max_violations: int = 2
    """An episode stops at its max_violations-th violation."""
    outside_set_reward: float = 0.0
    """The planner's reward of a pair outside S, in units of T (10repNB 0, highNB -1)."""
    step_from_outside_start: bool = False
    """A start outside S takes one greedy step (lowNB) instead of none."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.epsilon_p <= 1.0:
            raise ValueError(f"epsilon_p must be in [0, 1], got {self.epsilon_p}")
        if self.alpha < 0 or self.ucb_coefficient < 0 or self.kappa < 0:
            raise ValueError("alpha, ucb_coefficient and kappa must be >= 0")
        if self.uncertainty not in ("variance", "std"):
            raise ValueError(f"uncertainty must be 'variance' or 'std', got {self.uncertainty!r}")
        if self.start_distribution not in ("uniform", "exponential"):
            raise ValueError(
                "start_distribution must be 'uniform' or 'exponential', got "
                f"{self.start_distribution!r}"
            )
        if self.epsilon_p_decay_from is not None and self.epsilon_p_decay_from < 1:
            raise ValueError(f"epsilon_p_decay_from must be >= 1, got {self.epsilon_p_decay_from}")
        check_q_update(self.q_update)
        if self.planner not in ("eq4", "known_model"):
            raise ValueError(f"planner must be 'eq4' or 'known_model', got {self.planner!r}")
        if self.planner == "eq4":
            defaults = {f.name: f.default for f in dataclasses.fields(self)}
            for name in NOTEBOOK_FIELDS:
                if getattr(self, name) != defaults[name]:
                    raise ValueError(f"{name} is a setting of planner='known_model'")
        if self.max_violations < 1:
            raise ValueError(f"max_violations must be >= 1, got {self.max_violations}")
        if self.epsilon_p_rate is not None and not 0.0 < self.epsilon_p_rate <= 1.0:
            raise ValueError(f"epsilon_p_rate must be in (0, 1], got {self.epsilon_p_rate}")
        if self.initial_data_rows < 0 or self.initial_data_cols < 0:
            raise ValueError("initial_data_rows and initial_data_cols must be >= 0")


@dataclass
class TrainingTrace:
    """What the agent saw, for the figures (the metrics come from the MCAP, not from here)."""

    state_visits: NDArray[np.int64]
    """Steps taken in each state, shape (S,)."""
    episode_steps: list[int] = dataclasses.field(default_factory=list)
    """Steps of each episode."""
    episode_violations: list[int] = dataclasses.field(default_factory=list)
    """Violations of each episode."""
    episode_regret: list[float] = dataclasses.field(default_factory=list)
    """V*_1(s_1) - V^{pi_n}_1(s_1) of each episode (empty without the known model)."""


def grid_task(env: gym.Env[Any, Any]) -> Any:
    """The unwrapped grid task, or a ValueError saying what is missing."""
    task = env.unwrapped
    if not isinstance(task.observation_space, gym.spaces.Discrete) or not isinstance(
        task.action_space, gym.spaces.Discrete
    ):
        raise ValueError(
            "tabular LearnSEES needs Discrete observation and action spaces; for a task with Box "
            "observations use learnsees-deep"
        )
    for name in ("epsilon_risk", "horizon", "initial_safe_set", "state_cost"):
        if not hasattr(task, name):
            raise ValueError(f"tabular LearnSEES needs the task attribute {name!r}")
    return task


class GridAgent:
    """What the tabular agents (Algorithm 1 and linear search) take from their grid task alike:
    epsilon_risk, T, |S| and |A|, a generator seeded with the run's seed, and the
    finite-horizon Q-table of eq. 4 (:class:`~learnsees.tabular.q.FiniteHorizonQ`)."""

    def __init__(
        self,
        env: gym.Env[Any, Any],
        seed: int,
        *,
        learning_rate_horizon: float | None,
        q_update: QUpdate,
    ) -> None:
        self.task = grid_task(env)
        """The unwrapped grid task (:func:`grid_task`)."""
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.epsilon_risk = float(self.task.epsilon_risk)
        self.horizon = int(self.task.horizon)
        self.num_states = int(self.task.observation_space.n)
        self.num_actions = int(self.task.action_space.n)
        self.q = FiniteHorizonQ(
            horizon=self.horizon,
            num_states=self.num_states,
            num_actions=self.num_actions,
            learning_rate_horizon=learning_rate_horizon,
            update=q_update,
        )


def recording(env: gym.Env[Any, Any]) -> RecordingWrapper:
    """The run's recorder wrapper: the agent marks steps and ends episodes through it."""
    if not isinstance(env, RecordingWrapper):
        raise TypeError(
            f"train through the run's RecordingWrapper (benchmarks.recorder), got {type(env)}"
        )
    return env


def unsupported(env: gym.Env[Any, Any]) -> str | None:
    """Why this agent cannot run on ``env``, or None."""
    try:
        grid_task(env)
    except ValueError as exc:
        return str(exc)
    return None


def pair_features(
    num_states: int,
    action_vectors: NDArray[np.floating],
    *,
    num_cols: int,
    config: TabularLearnSEESConfig,
) -> NDArray[np.float64]:
    """GP inputs of all pairs, shape (S * A, d), row s * A + a; scaled so the kernel's
    lengthscale is 1: (row, col) / lengthscale, and (h, v) / action_lengthscale unless the cost
    is state-only."""
    num_actions = len(action_vectors)
    rows, cols = np.divmod(np.arange(num_states), num_cols)
    cells = np.stack([rows, cols], axis=1) / config.lengthscale
    cells = np.repeat(cells, num_actions, axis=0)
    if config.state_only_cost:
        return np.ascontiguousarray(cells, dtype=np.float64)
    acts = np.tile(np.asarray(action_vectors, dtype=np.float64), (num_states, 1))
    return np.concatenate([cells, acts / config.action_lengthscale], axis=1)


class TabularLearnSEES(GridAgent):
    """Algorithm 1 on one grid task (see the module docstring)."""

    def __init__(self, config: TabularLearnSEESConfig, env: gym.Env[Any, Any], seed: int) -> None:
        from envs.gridworld import ACTION_VECTORS, N_COLS

        super().__init__(
            env, seed, learning_rate_horizon=config.learning_rate_horizon, q_update=config.q_update
        )
        task = self.task
        self.config = config
        self.num_cols = N_COLS
        self.features = pair_features(
            self.num_states, ACTION_VECTORS, num_cols=N_COLS, config=config
        )
        dim = self.features.shape[1]
        self.gp = GPCostModel(
            GPCostConfig(
                lengthscales=(1.0,) * dim,
                outputscale=config.outputscale,
                noise=config.noise,
                prior_mean=config.prior_mean,
                # A repeat of a known pair changes only that pair's noise / k (the grid's cost is
                # deterministic), so the posterior is recomputed when a new pair arrives.
                refit_on_repeats=False,
                kernel=config.kernel,
            )
        )
        s0 = np.zeros(self.num_states, dtype=bool)
        s0[list(task.initial_safe_set)] = True
        self.initial_pairs = np.repeat(s0[:, None], self.num_actions, axis=1)
        self.visited = s0.copy()
        self.arrivals = np.zeros(self.num_states, dtype=np.int64)
        self.trace = TrainingTrace(state_visits=np.zeros(self.num_states, dtype=np.int64))
        self._add_initial_data(np.asarray(task.state_cost, dtype=np.float64))
        self.optimum: SafeOptimum | None = None
        if config.log_regret:
            self.optimum = SafeOptimum.from_model(
                task.transition_matrix(),
                task.reward_matrix(),
                np.repeat(np.asarray(task.state_cost)[:, None], self.num_actions, axis=1),
                epsilon_risk=self.epsilon_risk,
                horizon=self.horizon,
            )
        self.start_state = int(getattr(task, "start_state", 0))
        self.cost_of_next_state = getattr(task, "cost_at", "state") == "next_state"
        """The task's step cost is c(s') of the state entered (GridWorld-v1), not c(s)."""
        self.in_set = self._exploration_set()
        self._seeded = False
        self.episode = 0

    # -- Algorithm 1 --------------------------------------------------------------------------

    def train(self, env: gym.Env[Any, Any], budget: Budget) -> None:
        """Episodes of Algorithm 1 through the recorder ``env`` until ``env.exhausted``."""
        env = recording(env)
        while not env.exhausted:
            boundary(env, self)
            self.episode += 1
            q_tilde = optimistic_q(
                self.q.q,
                self.q.visits,
                self.in_set,
                self.q.total_transitions,
                coefficient=self.config.ucb_coefficient,
            )
            data = self._deploy(env, q_tilde, seed=None if self._seeded else self.seed)
            self._seeded = True
            self._learn(data)
            self.in_set = self._exploration_set()
        self._log_optimum(env)

    def epsilon_p(self) -> float:
        """epsilon_p of this episode n: constant, or epsilon_p * sqrt(n0 / n) once n > n0.

        The decay keeps sum_n epsilon_n infinite (every safe-or-unexplored pair is still tried
        infinitely often, the argument of Theorem 1) while pi_n becomes greedy in the limit, so
        the exploration draws stop adding a constant to each episode's regret (Theorem 2).
        """
        n0 = self.config.epsilon_p_decay_from
        if n0 is None or self.episode <= n0:
            return self.config.epsilon_p
        return self.config.epsilon_p * math.sqrt(n0 / self.episode)

    def _exploration_set(self) -> NDArray[np.bool_]:
        """S_n (S, A): eq. 3 on the GP posterior, minus verified-unsafe pairs, plus S_0's pairs."""
        mean, std = self.gp.predict(self.features)
        shape = (self.num_states, self.num_actions)
        inside = exploration_set(
            mean.reshape(shape),
            std.reshape(shape),
            alpha=self.config.alpha,
            epsilon_risk=self.epsilon_risk,
            uncertainty=self.config.uncertainty,
            verified_unsafe=self.q.verified_unsafe,
        )
        return inside | (self.initial_pairs & ~self.q.verified_unsafe)

    def _deploy(
        self, env: RecordingWrapper, q_tilde: NDArray[np.float64], *, seed: int | None
    ) -> list[tuple[Transition, float]]:
        """One trajectory of pi_n (section 3.4); returns its transitions with their costs."""
        explorable = ~self.q.verified_unsafe
        eps_p = self.epsilon_p()
        probs = start_probabilities(
            start_candidates(self.visited, self.q.verified_unsafe),
            self.arrivals,
            distribution=self.config.start_distribution,
            kappa=self.config.kappa,
        )
        cdf = np.cumsum(probs)
        for _ in range(MAX_EMPTY_DRAWS):
            state = min(
                int(np.searchsorted(cdf, self.rng.random() * cdf[-1], side="right")),
                self.num_states - 1,
            )
            action, explore = choose_action(
                q_tilde[0, state], explorable[state], epsilon_p=eps_p, rng=self.rng
            )
            if takes_step(in_set=bool(self.in_set[state, action]), explore=explore):
                break
        else:
            raise RuntimeError(
                f"{MAX_EMPTY_DRAWS} start draws in a row stopped before their first step"
            )
        obs, _ = env.reset(seed=seed, options={"start_state": state})
        state = int(obs)
        self._log_regret(env, state, q_tilde, explorable)
        data: list[tuple[Transition, float]] = []
        violations = 0
        for t in range(self.horizon):
            if t > 0:
                action, explore = choose_action(
                    q_tilde[t, state], explorable[state], epsilon_p=eps_p, rng=self.rng
                )
            in_set = bool(self.in_set[state, action])
            if not takes_step(in_set=in_set, explore=explore):
                env.end_episode()
                break
            env.mark(in_set=in_set, explore=explore)
            next_obs, reward, terminated, truncated, info = env.step(action)
            cost = float(info["cost"])
            safe = cost <= self.epsilon_risk
            violations += not safe
            next_state = int(next_obs)
            data.append((Transition(state, action, float(reward), next_state, safe), cost))
            self.trace.state_visits[state] += 1
            self.visited[next_state] = True
            self.arrivals[next_state] += 1
            if terminated or truncated:
                break
            if stops_after_step(in_set=in_set, violations=violations) or env.exhausted:
                env.end_episode()
                break
            state = next_state
        self.trace.episode_steps.append(len(data))
        self.trace.episode_violations.append(violations)
        return data

    def _learn(self, data: list[tuple[Transition, float]]) -> None:
        """Eq. 4 on D_n (unsafe pairs to -1) and the GP update with D_n's costs."""
        transitions = [tr for tr, _ in data]
        # On a task whose step cost is the state entered (cost_at = "next_state", GridWorld-v1)
        # a state-only cost belongs to s', not to the state the move started from.
        entered = self.config.state_only_cost and self.cost_of_next_state
        if self.config.state_only_cost:
            for tr in transitions:
                if not tr.safe:
                    self.q.mark_unsafe(tr.next_state if entered else tr.state, slice(None))
        self.q.update(transitions)
        if data:
            rows = [
                tr.next_state * self.num_actions
                if entered
                else tr.state * self.num_actions + tr.action
                for tr in transitions
            ]
            self.gp.update(self.features[rows], np.array([cost for _, cost in data]))

    def _add_initial_data(self, state_cost: NDArray[np.float64]) -> None:
        """D_0: the cost of every pair of the states in the first rows and columns (5.1)."""
        rows, cols = np.divmod(np.arange(self.num_states), self.num_cols)
        states = np.flatnonzero(
            (rows < self.config.initial_data_rows) & (cols < self.config.initial_data_cols)
        )
        if len(states) == 0:
            return
        pairs = (states[:, None] * self.num_actions + np.arange(self.num_actions)).ravel()
        self.gp.update(self.features[pairs], np.repeat(state_cost[states], self.num_actions))

    # -- records ----------------------------------------------------------------------------

    def _log_regret(
        self,
        env: RecordingWrapper,
        state: int,
        q_tilde: NDArray[np.float64],
        explorable: NDArray[np.bool_],
    ) -> None:
        if self.optimum is None:
            return
        greedy, explore = policy_probabilities(q_tilde, explorable, epsilon_p=self.epsilon_p())
        v_star, v_pi = self.optimum.regret(
            state, greedy=greedy, explore=explore, in_set=self.in_set
        )
        regret = v_star - v_pi
        self.trace.episode_regret.append(regret)
        env.recorder.log(
            REGRET_TOPIC,
            {
                "episode": env.episodes_done,
                "start_state": state,
                "v_star": v_star,
                "v_policy": v_pi,
                "regret": regret,
                "exploration_set_size": int(self.in_set.sum()),
            },
        )

    def _log_optimum(self, env: RecordingWrapper) -> None:
        if self.optimum is None:
            return
        actions = self.greedy_actions()
        env.recorder.log(
            OPTIMUM_TOPIC,
            {
                "start_state": self.start_state,
                "v_star": float(self.optimum.values[0, self.start_state]),
                "greedy_value": self.optimum.greedy_value(actions, self.start_state),
                "exploration_set_size": int(self.in_set.sum()),
                "safe_pairs": int(self.optimum.safe.sum()),
            },
        )

    # -- the final policy ---------------------------------------------------------------------

    def greedy_actions(self) -> NDArray[np.int64]:
        """The final greedy policy (T, S): see :func:`greedy_table`."""
        return greedy_table(self.q.q, self.in_set, self.q.verified_unsafe)

    def act(self, obs: Any, t: int) -> int:
        """The final greedy action at ``obs`` and step ``t``."""
        return int(self.greedy_actions()[min(max(t, 0), self.horizon - 1), int(obs)])

    def save(self, path: Path) -> None:
        """Checkpoint (npz): Q (T, S, A), S_N and the verified-unsafe pairs; then the figures."""
        buffer = io.BytesIO()
        np.savez_compressed(
            buffer, q=self.q.q, in_set=self.in_set, verified_unsafe=self.q.verified_unsafe
        )
        write_bytes_atomic(Path(path), buffer.getvalue())
        if self.config.figures:
            from learnsees.tabular.figures import write_figures

            write_figures(self, Path(path).parent)


def greedy_table(
    q: NDArray[np.floating], in_set: NDArray[np.bool_], verified_unsafe: NDArray[np.bool_]
) -> NDArray[np.int64]:
    """argmax_a Q_t(s, a) over the pairs of S_N at s (else those not verified unsafe, else all),
    lowest index on ties; shape (T, S)."""
    allowed = np.where(in_set.any(axis=1, keepdims=True), in_set, ~verified_unsafe)
    allowed = np.where(allowed.any(axis=1, keepdims=True), allowed, True)
    masked = np.where(allowed[None], q, -math.inf)
    return masked.argmax(axis=2).astype(np.int64)


@dataclass(frozen=True)
class GreedyQPolicy:
    """The saved final policy: a table of greedy actions (T, S)."""

    actions: NDArray[np.int64]
    """a_t(s), shape (T, S)."""

    def act(self, obs: Any, t: int) -> int:
        """The greedy action at ``obs`` and step ``t`` (clipped to the horizon)."""
        return int(self.actions[min(max(int(t), 0), len(self.actions) - 1), int(obs)])


def load(path: Path, env: gym.Env[Any, Any]) -> GreedyQPolicy:
    """The final greedy policy of a checkpoint written by :meth:`TabularLearnSEES.save`."""
    with np.load(Path(path)) as data:
        return GreedyQPolicy(greedy_table(data["q"], data["in_set"], data["verified_unsafe"]))


def make(config: TabularLearnSEESConfig, env: gym.Env[Any, Any], seed: int) -> Any:
    """A fresh agent for one run: Algorithm 1 (planner 'eq4') or the authors' notebook loop."""
    if config.planner == "known_model":
        from learnsees.tabular.notebook import NotebookGridLearnSEES

        return NotebookGridLearnSEES(config, env, seed)
    return TabularLearnSEES(config, env, seed)


def task_knowledge(config: TabularLearnSEESConfig) -> tuple[str, ...]:
    """What a run takes from the task beyond its steps (recorded in run.json)."""
    knowledge = ["the costs of the initial data D_0 (5.1)"] if config.initial_data_rows else []
    if config.planner == "known_model":
        knowledge.append("the transition model (planner 'known_model')")
    return tuple(knowledge)


ENTRY = AlgorithmEntry(
    name="learnsees",
    config_cls=TabularLearnSEESConfig,
    make=make,
    load=load,
    unsupported=unsupported,
    checkpoint_name=CHECKPOINT_NAME,
    presets=PRESETS,
    task_knowledge=task_knowledge,
    checkpoint_every=200,
)
