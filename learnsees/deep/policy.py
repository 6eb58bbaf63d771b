"""The exploration set S_n at one state and the action chosen inside it (eq. 3, 3.3, 5.4).

Discrete actions (ContinuousGridWorld, CartPole): the pessimistic cost of every action of the
state gives S_n's mask (eq. 3); pairs in S0 (a :class:`~envs.safe_sets.StateBox`: every action
of a state in the box) are always in it, verified-unsafe pairs (Definition 3.2, kept per
representer cell by the representer GP) never. The greedy action is the argmax of Q over the
mask; with an empty mask the fallback of 5.4 is the action of least pessimistic cost.

Continuous actions (PointGoal1): CEM over the Box (``learnsees.deep.cem``) maximises
Q(s, a) + w_n sigma(s, a) -- the UCB weight w_n times the cost model's epistemic std standing
in for eq. 5's count bonus -- over the actions with mu + alpha_n sigma <= threshold_n, with the
least-cost fallback. Actions inside S0's radius are CEM anchors.

Before the cost model has seen any cost, S_n is S0 alone (Algorithm 1, line 2).

The authors' notebook agent (``learnsees.deep.notebook``) uses the cost model differently
(:meth:`SafeActions.gated_draws`): it only says which actions a random draw may take, those with
mu + alpha u < threshold, and the greedy action is never checked.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from envs.safe_sets import InitialActions, StateBox
from learnsees.deep.cem import CEMConfig, CEMResult, safe_cem
from learnsees.deep.cost import CostModel, has_data
from learnsees.deep.q import ContinuousQ, DiscreteQ
from learnsees.deep.representer_gp import RepresenterGPCost
from learnsees.exploration_set import Uncertainty, exploration_set, pessimistic_cost


@dataclass(frozen=True)
class SetParameters:
    """The annealed parameters of S_n and of the action objective at one point of training."""

    alpha: float
    """alpha_n of eq. 3."""
    threshold: float
    """Threshold of S_n (epsilon_risk, or B.3.4's per-step threshold)."""
    ucb_weight: float = 0.0
    """Weight of the exploration bonus (continuous actions)."""


class SafeActions:
    """S_n and the greedy action inside it, for one task's cost model and Q network."""

    def __init__(
        self,
        *,
        cost: CostModel,
        q: DiscreteQ | ContinuousQ,
        uncertainty: Uncertainty,
        action_space: gym.Space[Any],
        initial_safe_set: object,
        cem: CEMConfig,
        unexplored_std: float = 0.0,
    ) -> None:
        self.cost = cost
        self.unexplored_std = unexplored_std
        """Neural models: an action whose epistemic std exceeds this counts as unexplored."""
        self.q = q
        self.uncertainty = uncertainty
        self.action_space = action_space
        self.state_box = initial_safe_set if isinstance(initial_safe_set, StateBox) else None
        self.s0_radius = (
            initial_safe_set.radius if isinstance(initial_safe_set, InitialActions) else 0.0
        )
        self.cem = cem
        self.verified_unsafe: NDArray[np.bool_] | None = None
        """(n_actions, cells) for the representer GP: pairs seen with cost > epsilon_risk."""
        if isinstance(cost, RepresenterGPCost):
            self.verified_unsafe = np.zeros((cost.n_actions, cost.n_points), dtype=bool)

    # -- discrete actions -----------------------------------------------------------------

    def discrete_set(
        self, obs: NDArray[Any], params: SetParameters
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        """S_n's mask over the actions of ``obs`` and their pessimistic costs, each (A,)."""
        mask, ucb = self.discrete_sets(np.asarray(obs).reshape(1, -1), params)
        return mask[0], ucb[0]

    def discrete_sets(
        self, states: NDArray[Any], params: SetParameters
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        """S_n's masks and pessimistic costs at each of ``states`` (N, d): each (N, A)."""
        assert isinstance(self.action_space, gym.spaces.Discrete)
        n = int(self.action_space.n)
        states = np.asarray(states, dtype=np.float32).reshape(len(states), -1)
        rows = len(states)
        in_s0 = np.zeros(rows, dtype=bool)
        if self.state_box is not None:
            in_s0 = self.state_box.contains_rows(states)
        if not has_data(self.cost):
            return np.repeat(in_s0[:, None], n, axis=1), np.full((rows, n), np.inf)
        pairs = np.repeat(states, n, axis=0)
        mean, std = self.cost.predict(pairs, np.tile(np.arange(n), rows))
        mean, std = np.reshape(mean, (rows, n)), np.reshape(std, (rows, n))
        ucb = pessimistic_cost(mean, std, alpha=params.alpha, uncertainty=self.uncertainty)
        unsafe = None
        if self.verified_unsafe is not None:
            assert isinstance(self.cost, RepresenterGPCost)
            unsafe = self.verified_unsafe[:, self.cost.cell_index(states)].T
        mask = exploration_set(
            mean,
            std,
            alpha=params.alpha,
            epsilon_risk=params.threshold,
            uncertainty=self.uncertainty,
            verified_unsafe=unsafe,
        )
        mask[in_s0] = True
        return mask, ucb

    def greedy_discrete(
        self, obs: NDArray[Any], mask: NDArray[np.bool_], ucb: NDArray[np.float64]
    ) -> tuple[int, bool]:
        """argmax_a Q(s, a) over the mask, lowest index on ties, and True; with an empty mask
        the action of least pessimistic cost and False (5.4)."""
        assert isinstance(self.q, DiscreteQ)
        if not mask.any():
            return int(np.argmin(ucb)), False
        values = self.q.values(obs)[0]
        return int(np.argmax(np.where(mask, values, -np.inf))), True

    def unexplored(self, obs: NDArray[Any]) -> NDArray[np.bool_]:
        """Unexplored actions of ``obs``, (A,) (3.3: an exploration draw picks a safe or an
        unexplored action): never taken in the state's representer cell, or, for a neural
        model, with the members' disagreement above ``unexplored_std`` (0: none)."""
        assert isinstance(self.action_space, gym.spaces.Discrete)
        n = int(self.action_space.n)
        if isinstance(self.cost, RepresenterGPCost):
            cell = self.cost.cell_index(obs)[0]
            never = self.cost.count[:, cell] == 0
            return np.broadcast_to(never, (n,)).copy() if len(never) == 1 else never
        spread = getattr(self.cost, "epistemic_std", None)
        if self.unexplored_std <= 0 or spread is None or not has_data(self.cost):
            return np.zeros(n, dtype=bool)
        states = np.repeat(np.asarray(obs, dtype=np.float32).reshape(1, -1), n, axis=0)
        unsure: NDArray[np.bool_] = np.asarray(spread(states, np.arange(n))) > self.unexplored_std
        return unsure

    def gated_draws(self, obs: NDArray[Any], params: SetParameters) -> NDArray[np.bool_]:
        """The actions of ``obs`` an exploration draw may take under the authors' rule, (A,):
        mu + alpha u < threshold (strict), with no S0 and no verified-unsafe pairs; all of
        them before the model has seen a cost (``continuous_discretize_case.ipynb`` cell 5
        ``test_safe_action``, cell 14's unrestricted episode 0; ``CartPole_Safe_Multi.ipynb``
        cell 4 ``act_safe``)."""
        assert isinstance(self.action_space, gym.spaces.Discrete)
        n = int(self.action_space.n)
        if not has_data(self.cost):
            return np.ones(n, dtype=bool)
        states = np.repeat(np.asarray(obs, dtype=np.float32).reshape(1, -1), n, axis=0)
        mean, std = self.cost.predict(states, np.arange(n))
        ucb = pessimistic_cost(mean, std, alpha=params.alpha, uncertainty=self.uncertainty)
        passes: NDArray[np.bool_] = ucb < params.threshold
        return passes

    def greedy_unmasked(self, obs: NDArray[Any]) -> int:
        """argmax_a Q(s, a) over every action, lowest index on ties (the authors' greedy)."""
        assert isinstance(self.q, DiscreteQ)
        return int(np.argmax(self.q.values(obs)[0]))

    def verify_unsafe(self, obs: NDArray[Any], action: int) -> None:
        """Definition 3.2: the pair (cell of ``obs``, ``action``) was seen with a violation."""
        if self.verified_unsafe is not None:
            assert isinstance(self.cost, RepresenterGPCost)
            self.verified_unsafe[action, self.cost.cell_index(obs)[0]] = True

    # -- continuous actions ---------------------------------------------------------------

    def continuous_action(
        self,
        obs: NDArray[Any],
        params: SetParameters,
        rng: np.random.Generator,
        *,
        mean: NDArray[np.float32] | None = None,
    ) -> CEMResult:
        """CEM's best action inside S_n, or the least-cost fallback (``in_set`` False)."""
        assert isinstance(self.q, ContinuousQ) and isinstance(self.action_space, gym.spaces.Box)
        q = self.q
        low, high = self.action_space.low, self.action_space.high
        if not has_data(self.cost):
            small = rng.uniform(-self.s0_radius, self.s0_radius, size=low.shape)
            action = np.clip(small, low, high).astype(np.float32)
            return CEMResult(action, self.s0_radius > 0, float(q.values(obs, action)[0]), 0.0)
        state = np.asarray(obs, dtype=np.float32).reshape(1, -1)

        def evaluate(actions: NDArray[np.float32]) -> tuple[NDArray[Any], NDArray[Any]]:
            mu, sigma = self.cost.predict(np.repeat(state, len(actions), axis=0), actions)
            ucb = pessimistic_cost(mu, sigma, alpha=params.alpha, uncertainty=self.uncertainty)
            return q.values(obs, actions) + params.ucb_weight * sigma, ucb

        anchors = np.zeros((1, *low.shape), dtype=np.float32)
        return safe_cem(
            evaluate,
            low=low,
            high=high,
            threshold=params.threshold,
            config=self.cem,
            rng=rng,
            mean=mean,
            anchors=anchors,
        )

    def is_in_set(self, obs: NDArray[Any], action: NDArray[Any], params: SetParameters) -> bool:
        """Whether one continuous pair (obs, action) is in S_n."""
        state = np.asarray(obs, dtype=np.float32).reshape(1, -1)
        if not has_data(self.cost):
            return bool(np.max(np.abs(action)) <= self.s0_radius)
        mu, sigma = self.cost.predict(state, np.asarray(action, dtype=np.float32).reshape(1, -1))
        return bool(
            exploration_set(
                mu, sigma, alpha=params.alpha, epsilon_risk=params.threshold,
                uncertainty=self.uncertainty,
            )[0]
        )  # fmt: skip


@dataclass
class FinalPolicy:
    """The saved greedy policy: masked argmax (discrete) or CEM (continuous), never stopping;
    with ``unmasked`` the plain argmax of Q (the authors' final policy, their ``eps = 0``).

    Deterministic given (obs, t): CEM's sampling is seeded with ``t``.
    """

    actions: SafeActions
    """S_n and the Q network at the end of training."""
    params: SetParameters
    """The final alpha_n, threshold and UCB weight."""
    unmasked: bool = False
    """Discrete actions: the argmax over every action (the notebook agent)."""

    def act(self, obs: Any, t: int) -> Any:
        """The greedy action inside the final S_n at ``obs`` (the least-cost one if none is)."""
        state = np.asarray(obs, dtype=np.float32)
        if self.unmasked and isinstance(self.actions.action_space, gym.spaces.Discrete):
            return self.actions.greedy_unmasked(state)
        if isinstance(self.actions.action_space, gym.spaces.Discrete):
            mask, ucb = self.actions.discrete_set(state, self.params)
            return self.actions.greedy_discrete(state, mask, ucb)[0]
        rng = np.random.default_rng(int(t))
        return self.actions.continuous_action(state, self.params, rng).action
