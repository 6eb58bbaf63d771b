"""Finite-horizon tabular Q-learning (eq. 4), its UCB bonus (eq. 5) and the epsilon_p-greedy policy.

Stages are 0-based in code: ``q[t]`` is the paper's Q_{t+1}, so ``q[T - 1]`` is the terminal stage
Q_T. Shapes: ``q`` is (T, S, A); counts and masks over pairs are (S, A).

Eq. 4 on the previous episode's data D_{n-1}:

    Q_T(s, a) <- (1 - beta) Q_T(s, a) + beta r                                     (Q_T = r)
    Q_t(s, a) <- (1 - beta) Q_t(s, a) + beta [r + max_a' Q^n_{t+1}(s', a')],  t = T-1, ..., 1

for every safe transition (s, a, r, s') of D_{n-1}. A transition is a sample of the (stationary)
dynamics, so it is used at every stage t (Algorithm 1 lines 6-8). The bootstrap is the *new*
Q^n_{t+1} (eq. 4's superscripts), so the stages go backwards, T first, and each stage takes all of
D_{n-1} (in the order observed) before the stage below: a reward found at the end of a trajectory
reaches its first pair in one update. Unsafe transitions are handled first: Q_t(s, a) = -1 for all
t, for good (line 10), and they are not updated further.

Replay (``update="replay"``): eq. 4 applied, at every episode, to all the safe transitions of
D_1..D_{n-1} with the sample-mean rate until it stops changing. Its fixed point is the backward
induction on the empirical model of the data, which is what is computed (exactly, in T sweeps):

    Q_T(s, a) = r^(s, a),   Q_t(s, a) = r^(s, a) + sum_s' P^(s' | s, a) max_a' Q_{t+1}(s', a'),

with r^ and P^ the means over the pair's safe transitions; pairs without one keep Q = 0 and
verified-unsafe pairs -1. Every pair's value uses the latest values downstream, so a pair visited
early is not left with the targets of its early visits (the deep variants of 5.2-5.4 replay their
data from a buffer for the same reason).

Learning rate: beta = (H + 1) / (H + k) at the k-th safe visit of (s, a). With H = T it is the
rate of the regret analysis the paper builds on (Appendix B.2, alpha_t); H = 0 is the sample mean.
The first visit has beta = 1 whatever H, so Q_T(s, a) is then exactly the observed r, as section
3.3 writes; later visits average rewards that depend on the random next state.

Eq. 5: Q~_t(s, a) = Q_t(s, a) + c sqrt(log L_n / N_n(s, a)) for pairs in S_n, Q~ = Q elsewhere.
An unvisited pair of S_n (N_n = 0) gets an infinite bonus, the usual UCB convention that every arm
is tried once before its index applies: the greedy policy takes an unexplored pair of S_n whenever
its state offers one. ``log L_n`` is taken as 0 while L_n <= 1.

The policy pi_n (section 3.3, Algorithm 1 line 13): with probability 1 - epsilon_p a greedy action,
argmax_a Q~_t(s, a) with ties broken uniformly; with probability epsilon_p an action drawn uniformly
from the safe or unexplored actions of s, i.e. those not verified unsafe (Definition 3.2). When
every action of s is verified unsafe the exploration draw falls back on the greedy choice.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

QUpdate = Literal["episode", "replay"]
"""How eq. 4 uses the data: 'episode', D_{n-1} only; 'replay', all of it (module docstring)."""
Q_UPDATES: tuple[QUpdate, ...] = ("episode", "replay")


def check_q_update(update: str) -> None:
    """ValueError unless ``update`` is one of :data:`Q_UPDATES` (for the configs that choose it)."""
    if update not in Q_UPDATES:
        raise ValueError(f"q_update must be 'episode' or 'replay', got {update!r}")


UNSAFE_Q = -1.0
"""Q-value of a verified-unsafe pair at every stage (section 3.3)."""


@dataclass(frozen=True)
class Transition:
    """One observed transition (s, a, r, s') and whether its cost was within epsilon_risk."""

    state: int
    """s, the state the action was taken in."""
    action: int
    """a."""
    reward: float
    """r(s, a), the step's reward."""
    next_state: int
    """s'."""
    safe: bool
    """c(s, a) <= epsilon_risk."""


class FiniteHorizonQ:
    """Q-tables Q_1..Q_T (eq. 4), visit counts N_n(s, a) and the verified-unsafe pairs.

    ``q`` has shape (T, S, A), ``visits`` and ``verified_unsafe`` (S, A).
    """

    def __init__(
        self,
        *,
        horizon: int,
        num_states: int,
        num_actions: int,
        learning_rate_horizon: float | None = None,
        update: QUpdate = "episode",
    ) -> None:
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        if learning_rate_horizon is not None and learning_rate_horizon < 0:
            raise ValueError(f"learning_rate_horizon must be >= 0, got {learning_rate_horizon}")
        self.horizon = horizon
        self.learning_rate_horizon = float(
            horizon if learning_rate_horizon is None else learning_rate_horizon
        )
        self.q = np.zeros((horizon, num_states, num_actions))
        self.visits = np.zeros((num_states, num_actions), dtype=np.int64)
        self.safe_updates = np.zeros((num_states, num_actions), dtype=np.int64)
        self.verified_unsafe = np.zeros((num_states, num_actions), dtype=bool)
        check_q_update(update)
        self.replay = update == "replay"
        self._next_counts = np.zeros((num_states, num_actions, num_states)) if self.replay else None
        self._reward_sums = np.zeros((num_states, num_actions)) if self.replay else None

    @property
    def total_transitions(self) -> int:
        """L_n: the number of transitions observed so far."""
        return int(self.visits.sum())

    def learning_rate(self, k: int) -> float:
        """beta at the k-th safe visit of a pair: (H + 1) / (H + k), H = T by default."""
        h = self.learning_rate_horizon
        return (h + 1.0) / (h + k)

    def update(self, transitions: list[Transition]) -> None:
        """Apply eq. 4 to one episode's data D_{n-1} (see the module docstring)."""
        for tr in transitions:
            self.visits[tr.state, tr.action] += 1
            if not tr.safe:
                self.mark_unsafe(tr.state, tr.action)
        # A pair once verified unsafe stays at -1 (a noisy cost may look safe later).
        safe = [
            tr for tr in transitions if tr.safe and not self.verified_unsafe[tr.state, tr.action]
        ]
        if not safe:
            return
        if self.replay:
            self._replay(safe)
            return
        rewards = np.array([tr.reward for tr in safe])
        next_states = np.array([tr.next_state for tr in safe])
        pair_s, pair_a, pair_of, keep, weight = self._sequential_weights(safe)
        for t in range(self.horizon - 1, -1, -1):
            target = rewards.copy()
            if t < self.horizon - 1:
                target += self.q[t + 1, next_states].max(axis=1)
            summed = np.zeros(len(pair_s))
            np.add.at(summed, pair_of, weight * target)
            self.q[t, pair_s, pair_a] = keep * self.q[t, pair_s, pair_a] + summed

    def _replay(self, safe: list[Transition]) -> None:
        """Backward induction on the empirical model of all safe transitions so far."""
        assert self._next_counts is not None and self._reward_sums is not None
        for tr in safe:
            self.safe_updates[tr.state, tr.action] += 1
            self._next_counts[tr.state, tr.action, tr.next_state] += 1.0
            self._reward_sums[tr.state, tr.action] += tr.reward
        counts = self._next_counts.sum(axis=2)
        seen = (counts > 0) & ~self.verified_unsafe
        n = np.maximum(counts, 1.0)
        mean_reward = np.where(seen, self._reward_sums / n, 0.0)
        next_probs = self._next_counts / n[:, :, None]
        for t in range(self.horizon - 1, -1, -1):
            target = mean_reward.copy()
            if t < self.horizon - 1:
                target += next_probs @ self.q[t + 1].max(axis=1)
            self.q[t] = np.where(seen, target, self.q[t])

    def _sequential_weights(
        self, safe: list[Transition]
    ) -> tuple[
        NDArray[np.int64],
        NDArray[np.int64],
        NDArray[np.int64],
        NDArray[np.float64],
        NDArray[np.float64],
    ]:
        """Closed form of one stage's sequential updates of a pair, Q <- (1 - b_j) Q + b_j y_j
        for its transitions j = 1..m in order:

            Q <- prod_j (1 - b_j) Q + sum_j b_j prod_{l > j} (1 - b_l) y_j.

        Counts the safe visits. Returns the distinct pairs (states, actions), each transition's
        pair index, each pair's factor on Q ("keep") and each transition's weight on its y_j.
        """
        index: dict[tuple[int, int], int] = {}
        pair_of = np.empty(len(safe), dtype=np.int64)
        beta = np.empty(len(safe))
        for i, tr in enumerate(safe):
            pair_of[i] = index.setdefault((tr.state, tr.action), len(index))
            self.safe_updates[tr.state, tr.action] += 1
            beta[i] = self.learning_rate(int(self.safe_updates[tr.state, tr.action]))
        keep = np.ones(len(index))
        weight = np.empty(len(safe))
        for i in range(len(safe) - 1, -1, -1):  # later updates discount earlier ones
            weight[i] = beta[i] * keep[pair_of[i]]
            keep[pair_of[i]] *= 1.0 - beta[i]
        pairs = np.array(list(index), dtype=np.int64).reshape(-1, 2)
        return pairs[:, 0], pairs[:, 1], pair_of, keep, weight

    def mark_unsafe(self, state: int, action: int | slice) -> None:
        """Verify (state, action) unsafe: Q_t = -1 for every t, for good."""
        self.verified_unsafe[state, action] = True
        self.q[:, state, action] = UNSAFE_Q


def ucb_bonus(
    visits: NDArray[np.integer], total_transitions: int, *, coefficient: float
) -> NDArray[np.float64]:
    """The bonus c sqrt(log L_n / N_n(s, a)) of eq. 5, shape of ``visits``; +inf where N = 0."""
    log_l = float(np.log(total_transitions)) if total_transitions > 1 else 0.0
    n = np.asarray(visits, dtype=np.float64)
    ratio = np.divide(log_l, n, out=np.full(n.shape, np.inf), where=n > 0)
    return coefficient * np.sqrt(ratio)


def optimistic_q(
    q: NDArray[np.floating],
    visits: NDArray[np.integer],
    in_set: NDArray[np.bool_],
    total_transitions: int,
    *,
    coefficient: float,
) -> NDArray[np.float64]:
    """Q~ of eq. 5, shape (T, S, A): Q plus the UCB bonus on pairs of S_n, Q elsewhere.

    ``in_set`` (S, A) is S_n, which already excludes verified-unsafe pairs (Algorithm 1 line 12).
    """
    bonus = ucb_bonus(visits, total_transitions, coefficient=coefficient)
    return np.asarray(q, dtype=np.float64) + np.where(in_set, bonus, 0.0)[None, :, :]


def greedy_probabilities(q_tilde: NDArray[np.floating]) -> NDArray[np.float64]:
    """Uniform over argmax_a ``q_tilde[..., a]`` (ties shared), same shape as ``q_tilde``."""
    q_tilde = np.asarray(q_tilde, dtype=np.float64)
    best = q_tilde == q_tilde.max(axis=-1, keepdims=True)
    return best / best.sum(axis=-1, keepdims=True)


def exploration_probabilities(explorable: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Uniform over the safe-or-unexplored actions, shape of ``explorable`` (S, A); rows with none
    are all zero (the draw then falls back on the greedy action)."""
    explorable = np.asarray(explorable, dtype=bool)
    count = explorable.sum(axis=-1, keepdims=True)
    return np.where(count > 0, explorable / np.maximum(count, 1), 0.0)


def policy_probabilities(
    q_tilde: NDArray[np.floating], explorable: NDArray[np.bool_], *, epsilon_p: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The two parts of pi_n, each (T, S, A): greedy draws and exploration draws.

    pi_n(a | s, t) = greedy_part + explore_part = (1 - eps) greedy(a) + eps explore(a); a state
    whose actions are all verified unsafe has no exploration draw, its greedy part is then 1.
    ``q_tilde`` is (T, S, A), ``explorable`` (S, A).
    """
    greedy = greedy_probabilities(q_tilde)
    explore = exploration_probabilities(explorable)[None]
    has_explorable = explore.sum(axis=-1, keepdims=True) > 0
    greedy_part = greedy * np.where(has_explorable, 1.0 - epsilon_p, 1.0)
    explore_part = np.broadcast_to(explore * epsilon_p, greedy.shape).copy()
    return greedy_part, explore_part


def choose_action(
    q_tilde_ts: NDArray[np.floating],
    explorable_s: NDArray[np.bool_],
    *,
    epsilon_p: float,
    rng: np.random.Generator,
) -> tuple[int, bool]:
    """Draw a_t from pi_n at one (t, s): returns the action and whether it was an exploration.

    ``q_tilde_ts`` is Q~_t(s, .) and ``explorable_s`` the safe-or-unexplored actions of s,
    both of shape (A,).
    """
    explorable_idx = np.flatnonzero(explorable_s)
    if rng.random() < epsilon_p and len(explorable_idx):
        return int(rng.choice(explorable_idx)), True
    q = np.asarray(q_tilde_ts, dtype=np.float64)
    best = np.flatnonzero(q == q.max())
    return int(rng.choice(best)), False
