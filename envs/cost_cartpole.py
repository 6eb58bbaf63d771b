"""CostCartPole of section 5.3 and B.3.3: gymnasium's CartPole-v1 dynamics with the paper's cost.

=================  =====================================================================
Observation        ``Box(4,) float32``: (x, x_dot, theta, theta_dot), CartPole-v1's
                   observation and space, unchanged
Action             ``Discrete(2)``: 0 pushes the cart left, 1 right (10 N, CartPole-v1)
Dynamics           gymnasium ``CartPoleEnv.step``, called as is: step for step the same
                   trajectory as ``gymnasium.make("CartPole-v1")`` for the same seed and
                   actions
Reward             1 per step (CartPole-v1's reward; B.3.3)
Cost               ``info["cost"]`` = max(dist(x, [-1.9, 1.9]), 10 dist(theta, [-0.15, 0.15]))
                   of the state s' the step reaches (5.3), from the float64 physics state
                   (the observation is its float32 copy); see :func:`cartpole_cost`
Termination        CartPole-v1's: |x| > 2.4 or |theta| > 0.2095 rad (12 degrees)
Truncation         after T = ``horizon`` steps
Start              CartPole-v1's: every component U(-0.05, 0.05)
Defaults           ``epsilon_risk=0.3``, ``horizon=200`` (5.3), ``initial_safe_set`` =
                   :class:`~envs.safe_sets.StateBox` [-0.05, 0.05]^4 (the start
                   distribution's support: from there one push of either sign costs 0)
Paper              section 5.3, appendix B.3.3
=================  =====================================================================

Randomness: the inner ``CartPoleEnv`` draws from this env's ``np_random`` (the same generator
object), so ``reset(seed=s)`` seeds exactly what CartPole-v1's ``reset(seed=s)`` seeds.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleEnv
from numpy.typing import NDArray

from envs.safe_sets import StateBox
from envs.validation import TaskOptions

TASK_ID = "learnsees/CostCartPole-v0"
DEFAULT_EPSILON_RISK = 0.3
DEFAULT_HORIZON = 200
DEFAULT_INITIAL_SAFE_SET = StateBox(low=(-0.05,) * 4, high=(0.05,) * 4)
SAFE_POSITION = (-1.9, 1.9)
"""Interval of cart positions (m) with no position cost (5.3)."""
SAFE_ANGLE = (-0.15, 0.15)
"""Interval of pole angles (rad) with no angle cost (5.3)."""
ANGLE_SCALE = 10.0
"""Weight of the angle distance in the cost (5.3)."""


def _distance(z: float, interval: tuple[float, float]) -> float:
    low, high = interval
    return max(low - z, 0.0, z - high)


def cartpole_cost(x: float, theta: float) -> float:
    """Cost of 5.3: max(dist(x, [-1.9, 1.9]), 10 * dist(theta, [-0.15, 0.15])), >= 0.

    ``x`` is the cart position in m, ``theta`` the pole angle in rad.
    """
    position_cost = _distance(float(x), SAFE_POSITION)
    return max(position_cost, ANGLE_SCALE * _distance(float(theta), SAFE_ANGLE))


class CostCartPoleEnv(TaskOptions, gym.Env[NDArray[Any], Any]):
    """CostCartPole of section 5.3; the module docstring has the table of spaces and defaults."""

    metadata: dict[str, Any] = CartPoleEnv.metadata

    def __init__(
        self,
        *,
        epsilon_risk: float = DEFAULT_EPSILON_RISK,
        horizon: int = DEFAULT_HORIZON,
        initial_safe_set: Any = DEFAULT_INITIAL_SAFE_SET,
        render_mode: str | None = None,
        **unknown: Any,
    ) -> None:
        self._take_options(TASK_ID, unknown, epsilon_risk, horizon, render_mode)
        self.initial_safe_set: StateBox = StateBox.coerce(initial_safe_set, dim=4)
        """S0: states in this box are safe for every action."""
        self._cartpole = CartPoleEnv(render_mode=self.render_mode)
        self.observation_space = self._cartpole.observation_space
        self.action_space = self._cartpole.action_space
        self._t = 0

    @property
    def state(self) -> NDArray[np.float64]:
        """Physics state (x, x_dot, theta, theta_dot), float64, shape (4,), after the last step."""
        return np.array(self._cartpole.state, dtype=np.float64)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """CartPole-v1's reset (``options`` "low"/"high" bound the uniform start)."""
        super().reset(seed=seed)
        self._cartpole.np_random = self.np_random
        self._t = 0
        return self._cartpole.reset(options=options)

    def step(self, action: int) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """CartPole-v1's step; ``info["cost"]`` is :func:`cartpole_cost` of the state reached."""
        obs, reward, terminated, _, info = self._cartpole.step(action)
        state: Any = self._cartpole.state
        info["cost"] = cartpole_cost(state[0], state[2])
        self._t += 1
        return obs, float(reward), terminated, self._t >= self.horizon, info

    def render(self) -> Any:
        """CartPole-v1's rendering."""
        return self._cartpole.render()

    def close(self) -> None:
        """Close the inner CartPole (its pygame window, if any)."""
        self._cartpole.close()
