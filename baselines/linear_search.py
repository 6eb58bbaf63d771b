"""Linear search (section 5.1): traverse every state-action pair, drop pairs with an unsafe history.

The paper's baseline for the GridWorld, with no cost model and no exploration set. It learns the
same Q-values as LearnSEES (eq. 4 on the same kind of data, through
:class:`learnsees.tabular.q.FiniteHorizonQ`, by default replayed over all the data as LearnSEES's
default ``q_update``) and differs in how it explores. Since every step must go through the run's
recorder, the traversal deploys in the task:

* an iteration walks through a list of pairs: every state visited so far (S_0's states first, then
  in the order first seen), and at each state every action not dropped, in index order;
* each pair gives one episode: reset at the pair's state, take the pair's action (a traversal step,
  recorded with ``explore=True``), then act greedily on Q_t over the actions not dropped (ties
  broken uniformly at random) until the horizon T;
* the episode stops early at its second violation (the budget of section 3.4, so both algorithms
  get the same one) or at a state whose actions are all dropped;
* a pair whose step cost more than epsilon_risk is dropped for good (its Q_t = -1), and it is
  skipped when the iteration's list reaches it; the states first seen during an iteration join the
  next iteration's list.

The final policy is the greedy policy of Q over the pairs not dropped (the checkpoint format of
:mod:`learnsees.tabular.agent`, so the same ``load`` reads it).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from benchmarks.algorithms import AlgorithmEntry, Budget
from benchmarks.atomic import write_bytes_atomic
from benchmarks.checkpoint import boundary
from benchmarks.recorder import RecordingWrapper
from learnsees.deployment import MAX_VIOLATIONS
from learnsees.tabular.agent import (
    CHECKPOINT_NAME,
    GridAgent,
    greedy_table,
    load,
    recording,
    unsupported,
)
from learnsees.tabular.q import QUpdate, Transition, check_q_update


@dataclass(frozen=True)
class LinearSearchConfig:
    """Linear search on a finite task; the Q-learning settings match LearnSEES's defaults."""

    q_update: QUpdate = "replay"
    """'episode': eq. 4 on the last episode; 'replay': on all data (as LearnSEES's default)."""
    learning_rate_horizon: float | None = 10.0
    """H of the learning rate beta_k = (H + 1) / (H + k) ('episode'), as for LearnSEES."""

    def __post_init__(self) -> None:
        check_q_update(self.q_update)


class LinearSearch(GridAgent):
    """The traversal of the module docstring, on one grid task."""

    def __init__(self, config: LinearSearchConfig, env: gym.Env[Any, Any], seed: int) -> None:
        super().__init__(env, seed, learning_rate_horizon=config.learning_rate_horizon,
                         q_update=config.q_update)
        self.config = config
        self.visit_order: list[int] = sorted(int(s) for s in self.task.initial_safe_set)
        self._seen = set(self.visit_order)
        self._seeded = False
        self._listed: list[int] | None = None
        """The states of the traversal's current iteration (None before the first)."""
        self._cursor = 0
        """Index of the next (state, action) pair of that iteration."""

    @property
    def dropped(self) -> np.ndarray:
        """Pairs with an unsafe history, (S, A)."""
        return self.q.verified_unsafe

    def _next_pair(self) -> tuple[int, int]:
        """The next pair in traversal order, iteration after iteration (module docstring): an
        iteration goes through the states visited when it began, each one's actions not yet
        dropped. A cursor on the agent (not a generator), so a checkpoint holds it."""
        per_state = self.num_actions
        while True:
            if self._listed is None or self._cursor >= len(self._listed) * per_state:
                listed = list(self.visit_order)
                if not any((~self.dropped[s]).any() for s in listed):
                    raise RuntimeError("every action of every visited state is dropped")
                self._listed, self._cursor = listed, 0
            state, action = divmod(self._cursor, per_state)
            self._cursor += 1
            state = self._listed[state]
            if not self.dropped[state, action]:
                return state, action

    def train(self, env: gym.Env[Any, Any], budget: Budget) -> None:
        """One episode per traversed pair until ``env.exhausted``."""
        env = recording(env)
        while not env.exhausted:
            boundary(env, self)
            state, action = self._next_pair()
            if self.dropped[state, action]:
                continue  # dropped earlier in this iteration
            self.q.update(self._episode(env, state, action))

    def _episode(self, env: RecordingWrapper, state: int, action: int) -> list[Transition]:
        obs, _ = env.reset(seed=None if self._seeded else self.seed, options={"start_state": state})
        self._seeded = True
        state = int(obs)
        data: list[Transition] = []
        violations = 0
        for t in range(self.horizon):
            if t > 0:
                allowed = np.flatnonzero(~self.dropped[state])
                if len(allowed) == 0:
                    env.end_episode()
                    break
                q = self.q.q[t, state, allowed]
                best = allowed[q == q.max()]
                action = int(best[self.rng.integers(len(best))])
            env.mark(explore=t == 0)
            next_obs, reward, terminated, truncated, info = env.step(action)
            safe = float(info["cost"]) <= self.epsilon_risk
            violations += not safe
            next_state = int(next_obs)
            data.append(Transition(state, action, float(reward), next_state, safe))
            if not safe:
                self.q.mark_unsafe(state, action)  # dropped at once: not chosen again this episode
            if next_state not in self._seen:
                self._seen.add(next_state)
                self.visit_order.append(next_state)
            if terminated or truncated:
                break
            if violations >= MAX_VIOLATIONS or env.exhausted:
                env.end_episode()
                break
            state = next_state
        return data

    def act(self, obs: Any, t: int) -> int:
        """The final greedy action at ``obs`` and step ``t``."""
        table = greedy_table(self.q.q, ~self.dropped, self.dropped)
        return int(table[min(max(int(t), 0), self.horizon - 1), int(obs)])

    def save(self, path: Path) -> None:
        """Checkpoint (npz) in LearnSEES's format: Q, the allowed pairs, the dropped pairs."""
        buffer = io.BytesIO()
        np.savez_compressed(buffer, q=self.q.q, in_set=~self.dropped, verified_unsafe=self.dropped)
        write_bytes_atomic(Path(path), buffer.getvalue())


def make(config: LinearSearchConfig, env: gym.Env[Any, Any], seed: int) -> LinearSearch:
    """A fresh linear search for one run."""
    return LinearSearch(config, env, seed)


ENTRY = AlgorithmEntry(
    name="linear-search",
    config_cls=LinearSearchConfig,
    make=make,
    load=load,
    unsupported=unsupported,
    checkpoint_name=CHECKPOINT_NAME,
    checkpoint_every=200,
)
