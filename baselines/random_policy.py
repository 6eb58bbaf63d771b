"""The reference algorithm ``random``: uniform actions from the seeded action space.

It learns nothing; it exercises the whole run (recorder, budget, checkpoint, evaluation) on
every task and gives the floor every other algorithm should beat. Training-state checkpoints
every 1000 episodes (its whole state is its action space's generator). Its checkpoint is a small
JSON file holding the seed of the evaluation policy's action stream.
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from benchmarks.algorithms import AlgorithmEntry, Budget
from benchmarks.atomic import write_text_atomic
from benchmarks.checkpoint import boundary


@dataclass(frozen=True)
class RandomConfig:
    """The random policy has no options."""


def _policy_seed(seed: int) -> int:
    """Seed of the evaluation policy's action stream, distinct from the training stream."""
    return int(np.random.SeedSequence([seed, 0x5EED]).generate_state(1)[0])


class RandomPolicy:
    """Uniform actions from a private, seeded copy of the action space."""

    def __init__(self, action_space: gym.Space[Any], seed: int) -> None:
        self.seed = seed
        self._space = _seeded_copy(action_space, seed)

    def act(self, obs: Any, t: int) -> Any:
        """A uniform action; ``obs`` and ``t`` are ignored."""
        return self._space.sample()


class RandomAgent(RandomPolicy):
    """Trains by taking uniform actions through the recorded env until the budget is spent."""

    def __init__(self, config: RandomConfig, env: gym.Env[Any, Any], seed: int) -> None:
        super().__init__(env.action_space, seed)
        self.config = config

    def train(self, env: gym.Env[Any, Any], budget: Budget) -> None:
        """Episodes of uniform actions until ``env.exhausted``."""
        while not env.exhausted:  # type: ignore[attr-defined]
            boundary(env, self)
            env.reset()
            done = False
            while not done:
                _, _, terminated, truncated, _ = env.step(self._space.sample())
                done = terminated or truncated

    def save(self, path: Path) -> None:
        """Write ``{"algorithm": "random", "seed": ...}`` atomically."""
        text = json.dumps({"algorithm": "random", "seed": _policy_seed(self.seed)})
        write_text_atomic(Path(path), text + "\n")


def _seeded_copy(space: gym.Space[Any], seed: int) -> gym.Space[Any]:
    """A copy of ``space`` with its own random stream, so the env's space is left alone."""
    clone = copy.deepcopy(space)
    clone.seed(seed)
    return clone


def load(path: Path, env: gym.Env[Any, Any]) -> RandomPolicy:
    """The saved policy: uniform actions from ``env``'s action space, seeded from the file."""
    data = json.loads(Path(path).read_text())
    return RandomPolicy(env.action_space, int(data["seed"]))


def make(config: RandomConfig, env: gym.Env[Any, Any], seed: int) -> RandomAgent:
    """A fresh random agent for one run."""
    return RandomAgent(config, env, seed)


ENTRY = AlgorithmEntry(
    name="random",
    config_cls=RandomConfig,
    make=make,
    load=load,
    checkpoint_name="policy.json",
    checkpoint_every=1000,
)
