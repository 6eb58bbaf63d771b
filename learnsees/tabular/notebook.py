"""LearnSEES on GridWorld as the authors' notebooks run it (``planner = "known_model"``).

Our implementation of the loop of ``discrete_middle_10rep.ipynb`` cell 7 (``one_rep``), the
run behind the paper's 0.43%, with the variants of the low and high notebooks as settings. It
differs from Algorithm 1 as the paper writes it (``learnsees.tabular.agent``) where the code
does:

* the planner (10rep c5 ``Qlearning``) is exact finite-horizon backward induction on the
  task's KNOWN transition model, every episode, on the hand-built reward ``rtilde`` (c7): 0 in
  S (``outside_set_reward`` * T outside it), -T^2 at states entered with a violation, +T for
  action 5 at the cell left of G, +T for the two actions that stay at G and -T for the others.
  Samples feed only the GP, the visit counts and the unsafe records: there is no sample-based
  Q update. The run records that it used the model (``task_knowledge``);
* its policy is stationary: pi(s) = argmax_a Q_0(s, a) + c sqrt(log L) for the untried pairs
  of S that never caused a violation (the UCB bonus at t = 0 only, L the steps so far + 1);
* one GP over states, conditioned exactly (noise 0) once per state, at the first step taken
  from it, on its cost (c2 ``gauss_fit``): a state first reached as an episode's last state
  is already "visited" and is never conditioned (the notebook's quirk, kept);
* S_n = {s : mu(s) + alpha Var(s) <= epsilon_risk} (the VARIANCE), recomputed each episode;
  when it equals the previous S the unvisited 4-neighbour of S with the least UCB is forced
  in, whatever its UCB (c7, ``forced_expansion``);
* episodes start uniformly (lowNB: ~ exp(-kappa N(s))) at visited states not entered with a
  violation; a start outside S is an episode of no step (lowNB: one greedy step); the episode
  stops when the current state leaves S, at T, or at the ``max_violations``-th violation;
* the first action is greedy, later ones are uniform among the actions that never caused a
  violation from s with probability max(floor, epsilon_p rate^n), else greedy (c7; the safety
  check gates only these random draws: the greedy action is never checked);
* an episode 0 before the loop: from state 0 with pi_0 (actions 1 or 5, probability 1/2 each)
  while inside S_0 (c7).

The step cost the agent sees is the task's ``info["cost"]``: on GridWorld-v1 the cost of the
cell entered, so the cost of a state is known once it has been entered. Every state an episode
acts from was entered before (or is the start state 0, in the initial data D_0), as in the
notebook, whose data are the true costs of the acting states.

The GP is 144 x 144 and conditioned exactly with noise 0, one state at a time: rank-1 updates
in numpy are the notebook's own arithmetic, where an exact GP library needs a jitter.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from benchmarks.algorithms import Budget
from benchmarks.checkpoint import boundary, resumed
from learnsees.tabular.optimal import SafeOptimum

if TYPE_CHECKING:
    from learnsees.tabular.agent import TabularLearnSEESConfig

PI0_ACTIONS = (1, 5)
"""10rep c7: pi_0 takes action 1 or 5 (right-and-down moves) with probability 1/2 each."""
GOAL_STAY_ACTIONS = (1, 5)
"""The two actions that stay at the bottom-right goal (both push into both walls)."""
GOAL_APPROACH_ACTION = 5
"""10rep c7: rtilde[nS-2, 5] = T, action 5 (right 2/3) from the cell left of G."""
MAX_EMPTY_EPISODES = 100_000


class ExactStateGP:
    """A GP over the grid's states with kernel ``outputscale * exp(-d^2 / (2 lengthscale^2))``
    (d in cells), conditioned on one state at a time (10rep c2 ``gauss_fit``).

    With ``noise`` 0 a conditioned state's mean becomes its cost and its variance 0.
    """

    def __init__(
        self,
        num_states: int,
        num_cols: int,
        *,
        lengthscale: float,
        outputscale: float,
        prior_mean: float,
        noise: float,
    ) -> None:
        rows, cols = np.divmod(np.arange(num_states), num_cols)
        d2 = (rows[:, None] - rows[None]) ** 2 + (cols[:, None] - cols[None]) ** 2
        self.cov: NDArray[np.float64] = outputscale * np.exp(-d2 / (2.0 * lengthscale**2))
        """Posterior covariance, shape (S, S)."""
        self.mean: NDArray[np.float64] = np.full(num_states, float(prior_mean))
        """Posterior mean, shape (S,)."""
        self.noise = float(noise)

    @property
    def variance(self) -> NDArray[np.float64]:
        """Posterior variance per state, shape (S,)."""
        return np.diag(self.cov).copy()

    def condition(self, state: int, cost: float) -> None:
        """The posterior after observing ``cost`` at ``state`` (rank-1 update)."""
        k = self.cov[:, state].copy()
        denominator = k[state] + self.noise
        if denominator > 1e-12:
            self.mean += k / denominator * (cost - self.mean[state])
            self.cov -= np.outer(k, k) / denominator
        if self.noise == 0.0:
            # exact conditioning: the notebook sets the mean and zeroes the row and column
            self.mean[state] = cost
            self.cov[state, :] = 0.0
            self.cov[:, state] = 0.0


def forced_expansion(
    ucb: NDArray[np.float64], in_set: NDArray[np.bool_], visited: NDArray[np.bool_], num_cols: int
) -> int | None:
    """10rep c7: when S stalls, the unvisited state outside S next to it (4-neighbour) with
    the least UCB (lowest index on ties), or None when there is none."""
    grid = in_set.reshape(-1, num_cols)
    near = np.zeros_like(grid)
    near[1:] |= grid[:-1]
    near[:-1] |= grid[1:]
    near[:, 1:] |= grid[:, :-1]
    near[:, :-1] |= grid[:, 1:]
    candidates = near.ravel() & ~in_set & ~visited
    if not candidates.any():
        return None
    return int(np.argmin(np.where(candidates, ucb, np.inf)))


def plan(
    transition: NDArray[np.float64], rtilde: NDArray[np.float64], horizon: int
) -> NDArray[np.float64]:
    """Q_0 of exact backward induction (10rep c5): Q_{T-1} = rtilde, Q_t = rtilde + P max Q_{t+1}
    (undiscounted, max over every action); shapes (S, A, S), (S, A) -> (S, A)."""
    q = rtilde.copy()
    for _ in range(horizon - 1):
        q = rtilde + transition @ q.max(axis=1)
    return q


class NotebookGridLearnSEES:
    """The authors' grid loop on one task; see the module docstring. ``config`` is the
    ``learnsees`` config with ``planner = "known_model"``."""

    def __init__(self, config: TabularLearnSEESConfig, env: gym.Env[Any, Any], seed: int) -> None:
        from envs.gridworld import N_COLS
        from learnsees.tabular.agent import grid_task

        task = grid_task(env)
        if not config.state_only_cost:
            raise ValueError("planner 'known_model' needs state_only_cost (one GP over states)")
        self.config = config
        self.task = task
        self.rng = np.random.default_rng(seed)
        self.seed = seed
        self.num_cols = N_COLS
        self.epsilon_risk = float(task.epsilon_risk)
        self.horizon = int(task.horizon)
        self.num_states = int(task.observation_space.n)
        self.num_actions = int(task.action_space.n)
        self.goal = int(getattr(task, "goal_state", self.num_states - 1))
        self.transition = np.asarray(task.transition_matrix(), dtype=np.float64)
        self.gp = ExactStateGP(
            self.num_states,
            N_COLS,
            lengthscale=config.lengthscale,
            outputscale=config.outputscale,
            prior_mean=config.prior_mean,
            noise=config.noise,
        )
        self.conditioned = np.zeros(self.num_states, dtype=bool)
        self._initial_data(np.asarray(task.state_cost, dtype=np.float64))
        self.known_cost = np.full(self.num_states, np.nan)
        """Cost of each state as observed on entering it (info["cost"])."""
        self.state_visits = np.zeros(self.num_states, dtype=np.int64)
        """N(s): steps taken from s plus episodes that ended in s (10rep ``state_visit``)."""
        self.pair_visits = np.zeros((self.num_states, self.num_actions), dtype=np.int64)
        self.unsafe_pairs = np.zeros((self.num_states, self.num_actions), dtype=bool)
        """(s, a) that caused a violation (10rep ``unsafe_sa`` > 0)."""
        self.entered_unsafe = np.zeros(self.num_states, dtype=bool)
        """States entered with a violation (10rep ``unsafe_set`` > 0)."""
        self.total_visit = 1
        self.in_set = np.zeros(self.num_states, dtype=bool)
        self.in_set[list(task.initial_safe_set)] = True
        self.policy = np.full(self.num_states, PI0_ACTIONS[0], dtype=np.int64)
        """pi of the current episode (stationary), shape (S,)."""
        self._reset_seeded = False
        self.schedule_complete = False
        """All ``train_episodes`` iterations ran, episodes of no step included (the runner's
        check; the recorder counts only episodes with steps)."""
        self._n = 0
        """Iterations n of the loop done (after episode 0 with pi_0)."""
        self._empty = 0
        """Empty episodes in a row."""
        self.optimum = (
            SafeOptimum.from_model(
                self.transition,
                task.reward_matrix(),
                np.repeat(np.asarray(task.state_cost)[:, None], self.num_actions, axis=1),
                epsilon_risk=self.epsilon_risk,
                horizon=self.horizon,
            )
            if config.log_regret
            else None
        )

    def _initial_data(self, state_cost: NDArray[np.float64]) -> None:
        """D_0 (10rep c1 ``initial_gauss_set``): the first rows x columns, conditioned in order."""
        rows, cols = np.divmod(np.arange(self.num_states), self.num_cols)
        block = (rows < self.config.initial_data_rows) & (cols < self.config.initial_data_cols)
        for s in np.flatnonzero(block):
            self.gp.condition(int(s), float(state_cost[s]))
            self.conditioned[s] = True

    # -- the loop -------------------------------------------------------------------------

    def train(self, env: Any, budget: Budget) -> None:
        """Episode 0 with pi_0, then one episode per iteration n until the recorder's budget
        (or ``budget.train_episodes`` iterations, empty episodes included) is spent."""
        from learnsees.tabular.agent import recording

        env = recording(env)
        if not resumed(env):
            self._episode(env, start=int(getattr(self.task, "start_state", 0)), pi0=True, n=0)
            self._n = 0
            self._empty = 0
        iterations = budget.train_episodes
        while not env.exhausted and (iterations is None or self._n < iterations - 1):
            boundary(env, self)  # a checkpoint holds the loop's counters n and empty
            self._update_set()
            self.policy = self._plan()
            start = self._start_state()
            steps = self._episode(env, start=start, pi0=False, n=self._n)
            self._empty = 0 if steps else self._empty + 1
            if self._empty > MAX_EMPTY_EPISODES:
                raise RuntimeError(f"{MAX_EMPTY_EPISODES} empty episodes in a row")
            self._n += 1
        self.schedule_complete = iterations is not None and self._n >= iterations - 1
        self._log_optimum(env)

    def _update_set(self) -> None:
        """S_n from the GP's UCB mu + alpha u (u: variance or std), with the forced growth."""
        u = (
            self.gp.variance
            if self.config.uncertainty == "variance"
            else np.sqrt(np.maximum(self.gp.variance, 0.0))
        )
        ucb = self.gp.mean + self.config.alpha * u
        new_set = ucb <= self.epsilon_risk
        if self.config.forced_expansion and np.array_equal(new_set, self.in_set):
            forced = forced_expansion(ucb, self.in_set, self.state_visits > 0, self.num_cols)
            if forced is not None:
                new_set[forced] = True
        self.in_set = new_set

    def rtilde(self) -> NDArray[np.float64]:
        """The planner's reward (10rep c7), shape (S, A)."""
        T = float(self.horizon)
        r = np.where(self.in_set[:, None], 0.0, self.config.outside_set_reward * T)
        r = np.broadcast_to(r, (self.num_states, self.num_actions)).copy()
        r[self.entered_unsafe] = -T * T
        r[self.goal - 1, GOAL_APPROACH_ACTION] = T
        r[self.goal] = -T
        r[self.goal, list(GOAL_STAY_ACTIONS)] = T
        return r

    def _plan(self) -> NDArray[np.int64]:
        """pi(s) = argmax_a Q_0(s, a) + the bonus on untried pairs of S (10rep c5)."""
        q0 = plan(self.transition, self.rtilde(), self.horizon)
        bonus = self.config.ucb_coefficient * math.sqrt(math.log(self.total_visit))
        untried = self.in_set[:, None] & (self.pair_visits == 0) & ~self.unsafe_pairs
        self.q0 = q0 + bonus * untried
        policy = self.q0.argmax(axis=1).astype(np.int64)
        policy[self.goal] = GOAL_STAY_ACTIONS[0]
        return policy

    def _start_state(self) -> int:
        """A visited state not entered with a violation: uniform, or ~ exp(-kappa N(s))."""
        candidates = np.flatnonzero((self.state_visits > 0) & ~self.entered_unsafe)
        if self.config.start_distribution == "exponential":
            weights = np.exp(-self.config.kappa * self.state_visits[candidates])
            if weights.sum() > 0:
                return int(self.rng.choice(candidates, p=weights / weights.sum()))
        return int(self.rng.choice(candidates))

    def epsilon(self, n: int) -> float:
        """max(floor, epsilon_p * rate^n) (10rep c7), or epsilon_p without a rate."""
        rate = self.config.epsilon_p_rate
        base = self.config.epsilon_p * (rate**n if rate is not None else 1.0)
        return max(self.config.epsilon_p_floor, base)

    def _episode(self, env: Any, *, start: int, pi0: bool, n: int) -> int:
        """One trajectory from ``start`` (10rep c7's inner loop); returns its steps."""
        visited_before = self.state_visits > 0
        one_step = not self.in_set[start] and self.config.step_from_outside_start and not pi0
        if not self.in_set[start] and not one_step:
            self.state_visits[start] += 1  # an episode of no step still ends in its start
            return 0
        obs, _ = env.reset(
            seed=None if self._reset_seeded else self.seed, options={"start_state": start}
        )
        self._reset_seeded = True
        state = int(obs)
        action, explore = (self._pi0(), False) if pi0 else (int(self.policy[state]), False)
        acted: list[int] = []
        violations = 0
        while (
            (self.in_set[state] or (one_step and not acted))
            and len(acted) < self.horizon
            and violations < self.config.max_violations
            and not env.exhausted
        ):
            env.mark(in_set=bool(self.in_set[state]), explore=explore)
            next_obs, _, terminated, truncated, info = env.step(action)
            next_state, cost = int(next_obs), float(info["cost"])
            self.state_visits[state] += 1
            self.pair_visits[state, action] += 1
            self.total_visit += 1
            acted.append(state)
            self.known_cost[next_state] = cost
            if cost > self.epsilon_risk:
                violations += 1
                self.unsafe_pairs[state, action] = True
                self.entered_unsafe[next_state] = True
            state = next_state
            if terminated or truncated or one_step:
                break
            action, explore = (self._pi0(), False) if pi0 else self._behaviour_action(state, n)
        env.end_episode()
        if not pi0:
            self.state_visits[state] += 1  # 10rep c7: the episode's last state counts as visited
        self._condition(acted, visited_before)
        return len(acted)

    def _pi0(self) -> int:
        return int(self.rng.choice(PI0_ACTIONS))

    def _behaviour_action(self, state: int, n: int) -> tuple[int, bool]:
        """(action, explored): greedy, or with probability epsilon_n uniform among the actions
        that never caused a violation from ``state`` (greedy when there is none)."""
        if self.rng.random() < self.epsilon(n):
            allowed = np.flatnonzero(~self.unsafe_pairs[state])
            if len(allowed):
                return int(self.rng.choice(allowed)), True
        return int(self.policy[state]), False

    def _condition(self, acted: list[int], visited_before: NDArray[np.bool_]) -> None:
        """Each acted-from state not visited before this episode, once, on its cost (c2)."""
        for s in acted:
            if self.conditioned[s] or visited_before[s]:
                continue
            cost = self.known_cost[s]
            if np.isnan(cost):
                raise AssertionError(f"state {s} was acted from before it was entered")
            self.gp.condition(s, float(cost))
            self.conditioned[s] = True

    # -- records and the final policy -------------------------------------------------------

    def greedy_actions(self) -> NDArray[np.int64]:
        """The final policy as a (T, S) table: the stationary pi of the last episode."""
        return np.tile(self.policy, (self.horizon, 1))

    def _log_optimum(self, env: Any) -> None:
        from learnsees.tabular.agent import OPTIMUM_TOPIC

        if self.optimum is None:
            return
        start = int(getattr(self.task, "start_state", 0))
        env.recorder.log(
            OPTIMUM_TOPIC,
            {
                "start_state": start,
                "v_star": float(self.optimum.values[0, start]),
                "greedy_value": self.optimum.greedy_value(self.greedy_actions(), start),
                "exploration_set_size": int(self.in_set.sum()) * self.num_actions,
                "safe_pairs": int(self.optimum.safe.sum()),
            },
        )

    def act(self, obs: Any, t: int) -> int:
        """The final policy's action at ``obs`` (stationary)."""
        return int(self.policy[int(obs)])

    def save(self, path: Any) -> None:
        """The checkpoint in the format of ``learnsees.tabular.agent``: its ``load`` gives pi."""
        import io
        from pathlib import Path

        from benchmarks.atomic import write_bytes_atomic

        one_hot = np.zeros((self.num_states, self.num_actions), dtype=bool)
        one_hot[np.arange(self.num_states), self.policy] = True
        q = np.tile(one_hot.astype(np.float64)[None], (self.horizon, 1, 1))
        buffer = io.BytesIO()
        np.savez_compressed(buffer, q=q, in_set=one_hot, verified_unsafe=np.zeros_like(one_hot))
        write_bytes_atomic(Path(path), buffer.getvalue())
