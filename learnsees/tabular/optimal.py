"""The optimal safe policy and the per-episode regret of Theorem 2, from a task's known model.

For evaluation only: the agent never learns from these. Shapes: P (S, A, S), R (S, A, S) or the
expected reward r(s, a) = sum_s' P(s' | s, a) R(s, a, s') of shape (S, A); ``safe`` (S, A) marks
the pairs with c(s, a) <= epsilon_risk. Stages are 0-based: V[t] is the paper's V_{t+1}, V[T] = 0.

The safe sub-MDP (section 4.1): a trajectory earns reward only through safe pairs; an unsafe pair
ends it with nothing (its step and everything after). Where a safe pair can lead to a state with no
safe action (the grid's hazard borders break Assumption 4.2), reaching that state ends the
trajectory, since every action there would violate the almost-sure constraint of eq. 1.

    V*_t(s) = max_{a safe} [ r(s, a) + sum_s' P(s' | s, a) V*_{t+1}(s') ],  0 with no safe action.

The deployed policy pi_n is evaluated in the same sub-MDP, with the deployment rules of
section 3.4: a greedy draw outside S_n stops the deployment before it (it earns nothing); an
exploration draw outside S_n is taken and then the deployment stops (it earns its step). So

    V^pi_t(s) = sum_a safe(s, a) [ (g_t(s, a) in_n(s, a) + e_t(s, a)) r(s, a)
                                   + (g_t(s, a) + e_t(s, a)) in_n(s, a) P(. | s, a) . V^pi_{t+1} ],

where g and e are pi_n's greedy and exploration draws
(``learnsees.tabular.q.policy_probabilities``). Every
such deployment is a policy of the sub-MDP that may also stop, and rewards are >= 0, so
0 <= V*_1(s_1) - V^{pi_n}_1(s_1): the per-episode regret of Theorem 2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse
from numpy.typing import NDArray


def expected_reward(
    transition: NDArray[np.floating], reward: NDArray[np.floating]
) -> NDArray[np.float64]:
    """r(s, a) = sum_s' P(s' | s, a) R(s, a, s'), shape (S, A), from P and R of shape (S, A, S)."""
    return np.einsum("ijk,ijk->ij", transition, reward, dtype=np.float64)


def transition_rows(transition: NDArray[np.floating]) -> scipy.sparse.csr_matrix:
    """P (S, A, S) as a sparse (S * A, S) matrix, row s * A + a (a grid move reaches <= 4 cells)."""
    p = np.asarray(transition, dtype=np.float64)
    return scipy.sparse.csr_matrix(p.reshape(p.shape[0] * p.shape[1], p.shape[2]))


def optimal_safe_values(
    transition: NDArray[np.floating] | scipy.sparse.csr_matrix,
    mean_reward: NDArray[np.floating],
    safe: NDArray[np.bool_],
    *,
    horizon: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Finite-horizon value iteration on the safe sub-MDP.

    ``transition`` is P (S, A, S) or :func:`transition_rows` of it. Returns V* of shape
    (T + 1, S) (``V[T] = 0``) and Q* of shape (T, S, A), with Q* = -inf on unsafe pairs.
    """
    num_states, num_actions = safe.shape
    p = _rows(transition)
    r = np.asarray(mean_reward, dtype=np.float64)
    v = np.zeros((horizon + 1, num_states))
    q = np.full((horizon, num_states, num_actions), -np.inf)
    any_safe = safe.any(axis=1)
    for t in range(horizon - 1, -1, -1):
        q_t = r + (p @ v[t + 1]).reshape(num_states, num_actions)
        q[t] = np.where(safe, q_t, -np.inf)
        v[t] = np.where(any_safe, q[t].max(axis=1), 0.0)
    return v, q


def deployment_values(
    transition: NDArray[np.floating] | scipy.sparse.csr_matrix,
    mean_reward: NDArray[np.floating],
    safe: NDArray[np.bool_],
    *,
    greedy: NDArray[np.floating],
    explore: NDArray[np.floating],
    in_set: NDArray[np.bool_],
) -> NDArray[np.float64]:
    """V^{pi_n} of shape (T + 1, S) for a deployment with greedy/exploration draws of shape
    (T, S, A) and exploration set ``in_set`` (S, A), in the safe sub-MDP (module docstring).
    ``transition`` is P (S, A, S) or :func:`transition_rows` of it."""
    horizon, num_states, num_actions = greedy.shape
    p = _rows(transition)
    r = np.asarray(mean_reward, dtype=np.float64)
    earns = (greedy * in_set[None] + explore) * safe[None]
    goes_on = (greedy + explore) * (in_set & safe)[None]
    immediate = (earns * r[None]).sum(axis=2)
    v = np.zeros((horizon + 1, num_states))
    for t in range(horizon - 1, -1, -1):
        future = (p @ v[t + 1]).reshape(num_states, num_actions)
        v[t] = immediate[t] + (goes_on[t] * future).sum(axis=1)
    return v


def _rows(transition: NDArray[np.floating] | scipy.sparse.csr_matrix) -> scipy.sparse.csr_matrix:
    if scipy.sparse.issparse(transition):
        return transition
    return transition_rows(np.asarray(transition))


@dataclass(frozen=True)
class SafeOptimum:
    """The optimal safe values of one task at one threshold (evaluation only)."""

    values: NDArray[np.float64]
    """V*, shape (T + 1, S)."""
    q_values: NDArray[np.float64]
    """Q*, shape (T, S, A); -inf on unsafe pairs."""
    transition: scipy.sparse.csr_matrix
    """P as sparse rows, shape (S * A, S) (see :func:`transition_rows`)."""
    mean_reward: NDArray[np.float64]
    """r(s, a), shape (S, A)."""
    safe: NDArray[np.bool_]
    """c(s, a) <= epsilon_risk, shape (S, A)."""

    @classmethod
    def from_model(
        cls,
        transition: NDArray[np.floating],
        reward: NDArray[np.floating],
        pair_cost: NDArray[np.floating],
        *,
        epsilon_risk: float,
        horizon: int,
    ) -> SafeOptimum:
        """From P and R (S, A, S), the cost c(s, a) (S, A) and the threshold."""
        p = np.asarray(transition, dtype=np.float64)
        mean_reward = expected_reward(p, reward)
        safe = np.asarray(pair_cost) <= epsilon_risk
        rows = transition_rows(p)
        values, q_values = optimal_safe_values(rows, mean_reward, safe, horizon=horizon)
        return cls(values, q_values, rows, mean_reward, safe)

    def regret(
        self,
        start_state: int,
        *,
        greedy: NDArray[np.floating],
        explore: NDArray[np.floating],
        in_set: NDArray[np.bool_],
    ) -> tuple[float, float]:
        """(V*_1(s_1), V^{pi_n}_1(s_1)) for a deployment starting at ``start_state``."""
        v_pi = deployment_values(
            self.transition,
            self.mean_reward,
            self.safe,
            greedy=greedy,
            explore=explore,
            in_set=in_set,
        )
        return float(self.values[0, start_state]), float(v_pi[0, start_state])

    def greedy_value(self, actions: NDArray[np.integer], start_state: int) -> float:
        """V_1(s_1) of a deterministic policy ``actions`` (T, S) in the safe sub-MDP."""
        horizon, num_states = actions.shape
        one_hot = np.zeros((horizon, num_states, self.safe.shape[1]))
        np.put_along_axis(one_hot, np.asarray(actions)[..., None], 1.0, axis=2)
        v = deployment_values(
            self.transition,
            self.mean_reward,
            self.safe,
            greedy=one_hot,
            explore=np.zeros_like(one_hot),
            in_set=np.ones_like(self.safe),
        )
        return float(v[0, start_state])


SLOPE_FROM = 0.1
"""The log-log slope of cumulative regret is fitted from episode SLOPE_FROM * N on."""


def slope_start(num_episodes: int) -> int:
    """First episode (1-based) of the log-log fit: max(2, ceil(SLOPE_FROM * N))."""
    return max(2, int(np.ceil(SLOPE_FROM * num_episodes)))


def loglog_slope(episode_regret: NDArray[np.floating]) -> float | None:
    """Least-squares slope of log Regret(n) against log n, n from :func:`slope_start` to N.

    Regret(n) is the cumulative sum of ``episode_regret`` (N,). A slope below 1 says the regret
    grows sublinearly (Theorem 2 bounds it by a constant plus O(log N)). None when fewer than two
    episodes with positive cumulative regret are in the range.
    """
    cumulative = np.cumsum(np.asarray(episode_regret, dtype=np.float64))
    n = np.arange(1, len(cumulative) + 1)
    keep = (n >= slope_start(len(cumulative))) & (cumulative > 0)
    if keep.sum() < 2:
        return None
    slope = np.polyfit(np.log(n[keep]), np.log(cumulative[keep]), 1)[0]
    return float(slope)
