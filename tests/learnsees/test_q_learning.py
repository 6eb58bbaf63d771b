"""Eq. 4 (finite-horizon Q-learning), eq. 5 (UCB bonus) and pi_n against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from learnsees.tabular.q import (
    UNSAFE_Q,
    FiniteHorizonQ,
    Transition,
    choose_action,
    optimistic_q,
    policy_probabilities,
    ucb_bonus,
)


def test_eq4_backward_update_by_hand() -> None:
    """T = 3, two states, two actions, learning-rate horizon H = T: beta_k = 4 / (3 + k).

    D = (0, 0, r=1, s'=1), (1, 1, r=0, s'=0), (0, 0, r=0, s'=0), and (1, 0) unsafe.
    (0, 0) is visited twice: beta 1 then 4/5; (1, 1) once: beta 1. Q starts at 0, Q(1, 0) = -1.

    stage 3 (Q_T = r):  Q3(0,0) = 1/5 * 1 + 4/5 * 0 = 0.2          Q3(1,1) = 0
    stage 2: targets 1 + max Q3(1,.) = 1, 0 + max Q3(0,.) = 0.2 (both for (1,1) and 2nd (0,0))
             Q2(0,0) = 1/5 * 1 + 4/5 * 0.2 = 0.36                  Q2(1,1) = 0.2
    stage 1: targets 1 + max Q2(1,.) = 1.2, then 0.36
             Q1(0,0) = 1/5 * 1.2 + 4/5 * 0.36 = 0.528              Q1(1,1) = 0.36
    """
    q = FiniteHorizonQ(horizon=3, num_states=2, num_actions=2)
    q.update(
        [
            Transition(0, 0, 1.0, 1, True),
            Transition(1, 1, 0.0, 0, True),
            Transition(0, 0, 0.0, 0, True),
            Transition(1, 0, 0.0, 1, False),
        ]
    )
    np.testing.assert_allclose(q.q[:, 0, 0], [0.528, 0.36, 0.2])
    np.testing.assert_allclose(q.q[:, 1, 1], [0.36, 0.2, 0.0])
    np.testing.assert_allclose(q.q[:, 1, 0], UNSAFE_Q)
    np.testing.assert_allclose(q.q[:, 0, 1], 0.0)
    np.testing.assert_array_equal(q.visits, [[2, 0], [1, 1]])
    assert q.total_transitions == 4
    assert q.verified_unsafe.tolist() == [[False, False], [True, False]]


def test_learning_rate_and_first_visit_sets_q_t_to_r() -> None:
    q = FiniteHorizonQ(horizon=80, num_states=1, num_actions=1)
    assert q.learning_rate(1) == 1.0
    assert q.learning_rate(81) == pytest.approx(81 / 161)
    q.update([Transition(0, 0, 7.0, 0, True)])
    assert q.q[-1, 0, 0] == 7.0  # Q_T = r after the first visit (section 3.3)
    h = FiniteHorizonQ(horizon=80, num_states=1, num_actions=1, learning_rate_horizon=0)
    assert h.learning_rate(4) == pytest.approx(1 / 4)  # H = 0: the sample mean


def test_unsafe_pair_stays_at_minus_one() -> None:
    q = FiniteHorizonQ(horizon=4, num_states=2, num_actions=1)
    q.update([Transition(0, 0, 5.0, 1, False)])
    q.update([Transition(0, 0, 5.0, 1, True)])  # a later, safe-looking cost does not undo it
    np.testing.assert_allclose(q.q[:, 0, 0], UNSAFE_Q)


def test_eq5_bonus_by_hand() -> None:
    """c sqrt(log L / N) with c = 2, L = 100: N = 1 -> 4.2919, N = 4 -> 2.1460, N = 9 -> 1.4306."""
    visits = np.array([[0, 4], [1, 9]])
    bonus = ucb_bonus(visits, 100, coefficient=2.0)
    log_l = math.log(100)
    assert bonus[0, 0] == math.inf  # unvisited: tried before any index applies
    assert bonus[0, 1] == pytest.approx(2 * math.sqrt(log_l / 4))
    assert bonus[1, 0] == pytest.approx(2 * math.sqrt(log_l))
    assert bonus[1, 1] == pytest.approx(2 * math.sqrt(log_l / 9))
    assert bonus[1, 1] == pytest.approx(1.43064, abs=1e-5)
    np.testing.assert_allclose(ucb_bonus(np.array([[3]]), 1, coefficient=2.0), 0.0)  # log 1 = 0


def test_eq5_bonus_only_inside_the_exploration_set() -> None:
    q = np.zeros((2, 1, 2)) + np.array([1.0, 3.0])
    in_set = np.array([[True, False]])
    visits = np.array([[4, 4]])
    q_tilde = optimistic_q(q, visits, in_set, 100, coefficient=2.0)
    np.testing.assert_allclose(q_tilde[:, 0, 0], 1.0 + 2 * math.sqrt(math.log(100) / 4))
    np.testing.assert_allclose(q_tilde[:, 0, 1], 3.0)  # outside S_n: Q~ = Q


def test_policy_probabilities_by_hand() -> None:
    """Q~ = (1, 3, 3, 0), explorable = (yes, no, yes, yes), eps = 0.2:
    greedy ties a1, a2 -> 0.4 each; exploration 0.2 / 3 on a0, a2, a3."""
    q_tilde = np.array([[[1.0, 3.0, 3.0, 0.0]]])
    explorable = np.array([[True, False, True, True]])
    greedy, explore = policy_probabilities(q_tilde, explorable, epsilon_p=0.2)
    np.testing.assert_allclose(greedy[0, 0], [0.0, 0.4, 0.4, 0.0])
    np.testing.assert_allclose(explore[0, 0], [0.2 / 3, 0.0, 0.2 / 3, 0.2 / 3])
    # Every action verified unsafe: no exploration draw, the greedy part is 1.
    greedy, explore = policy_probabilities(q_tilde, np.zeros((1, 4), bool), epsilon_p=0.2)
    np.testing.assert_allclose(greedy[0, 0], [0.0, 0.5, 0.5, 0.0])
    np.testing.assert_allclose(explore, 0.0)


def test_choose_action_draws_from_pi_n() -> None:
    """The per-step draw has the distribution ``policy_probabilities`` evaluates."""
    rng = np.random.default_rng(0)
    q_tilde = np.array([1.0, 3.0, 3.0, 0.0])
    explorable = np.array([True, False, True, True])
    draws = [choose_action(q_tilde, explorable, epsilon_p=0.2, rng=rng) for _ in range(20_000)]
    actions = np.array([a for a, _ in draws])
    explored = np.array([e for _, e in draws])
    freq = np.bincount(actions, minlength=4) / len(actions)
    np.testing.assert_allclose(freq, [0.2 / 3, 0.4, 0.4 + 0.2 / 3, 0.2 / 3], atol=0.01)
    assert explored.mean() == pytest.approx(0.2, abs=0.01)
    assert set(actions[explored].tolist()) <= {0, 2, 3}  # explorations: safe or unexplored only


def test_replay_is_backward_induction_on_the_empirical_model_by_hand() -> None:
    """T = 2, same data as above plus a second episode (0, 0, r=1, s'=1).

    (0, 0): three safe visits, s' = 1, 0, 1 with r = 1, 0, 1: r^ = 2/3, P^(1) = 2/3, P^(0) = 1/3.
    (1, 1): one visit, s' = 0, r = 0.   (1, 0) verified unsafe: -1.   (0, 1) unseen: 0.

    stage 2 (Q_T = r^):  Q2(0,0) = 2/3     Q2(1,1) = 0
    stage 1:  Q1(0,0) = 2/3 + 2/3 max(-1, 0) + 1/3 max(2/3, 0) = 2/3 + 2/9 = 8/9
              Q1(1,1) = 0 + max Q2(0,.) = 2/3
    The replayed values do not depend on how the data is split into episodes.
    """
    first = [
        Transition(0, 0, 1.0, 1, True),
        Transition(1, 1, 0.0, 0, True),
        Transition(0, 0, 0.0, 0, True),
        Transition(1, 0, 0.0, 1, False),
    ]
    second = [Transition(0, 0, 1.0, 1, True)]
    q = FiniteHorizonQ(horizon=2, num_states=2, num_actions=2, update="replay")
    q.update(first)
    q.update(second)
    np.testing.assert_allclose(q.q[:, 0, 0], [8 / 9, 2 / 3])
    np.testing.assert_allclose(q.q[:, 1, 1], [2 / 3, 0.0])
    np.testing.assert_allclose(q.q[:, 1, 0], UNSAFE_Q)
    np.testing.assert_allclose(q.q[:, 0, 1], 0.0)
    at_once = FiniteHorizonQ(horizon=2, num_states=2, num_actions=2, update="replay")
    at_once.update(first + second)
    np.testing.assert_allclose(at_once.q, q.q)
    np.testing.assert_array_equal(at_once.visits, q.visits)


def test_replay_converges_to_the_optimal_values_of_the_sampled_mdp() -> None:
    """With many samples of a two-state chain the replayed Q equals exact backward induction."""
    rng = np.random.default_rng(0)
    p_stay = np.array([[0.3, 0.8], [0.6, 0.1]])  # P(s' = s | s, a)
    reward = np.array([[1.0, 0.0], [0.0, 2.0]])
    data = []
    for _ in range(20_000):
        s, a = int(rng.integers(2)), int(rng.integers(2))
        s_next = s if rng.random() < p_stay[s, a] else 1 - s
        data.append(Transition(s, a, float(reward[s, a]), s_next, True))
    q = FiniteHorizonQ(horizon=3, num_states=2, num_actions=2, update="replay")
    q.update(data)
    exact = np.zeros((3, 2, 2))
    exact[2] = reward
    for t in (1, 0):
        v = exact[t + 1].max(axis=1)
        exact[t] = reward + p_stay * v[:, None] + (1 - p_stay) * v[::-1, None]
    np.testing.assert_allclose(q.q, exact, atol=0.05)
