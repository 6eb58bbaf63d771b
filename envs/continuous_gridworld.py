"""Continuous GridWorld of section 5.2 and B.3.2: a 10x10 square with two hazard circles.

=================  =====================================================================
Observation        ``Box(2,) float32`` in [0, 10]^2: the position (x, y)
Action             ``Discrete(4)``: 0 up (+y), 1 down (-y), 2 left (-x), 3 right (+x)
Transition         move along the action's direction by a length drawn from
                   U(``step_length``), then clip to the square
Reward             r(s, a) = max(10 (1 - dist(s, (10, 10))), 0) of the state s the action is
                   taken in (5.2): positive only within distance 1 of the corner (10, 10)
Cost               ``info["cost"]`` = c(s, a, s') = max(4 - 2 d1, 4 - 2 d2, 0), d_i the
                   distance from the state reached s' to the hazard centres (3, 3) and
                   (7, 7) (radius 2) (5.2)
Termination        never; truncated after T steps (v1: terminated at exactly (10, 10))
Start              (0.5, 0.5), the lower-left corner cell (v1: (0, 0));
                   ``reset(options={"start_position": (x, y)})`` starts anywhere
Defaults           ``epsilon_risk=0.3``, ``horizon=180`` (B.3.2), ``step_length=(0.6, 1.2)``
                   (B.3.2; section 5.2 says U(0.5, 1): pass ``step_length=(0.5, 1.0)``),
                   ``initial_safe_set`` = :class:`~envs.safe_sets.StateBox` [0, 1]^2
Paper              section 5.2, appendix B.3.2
=================  =====================================================================

S0: from any state of [0, 1]^2 a move of at most 1.2 ends at least 2.15 from (3, 3), so every
action there costs 0 (the nearest reachable point is (2.2, 1) or (1, 2.2)).

Positions are float64 inside the env; the observation is their float32 copy, and reward and
cost are computed from the float64 positions.

``learnsees/ContinuousGridWorld-v1`` (:class:`ContinuousGridWorldV1Env`) is the task as the
authors' code runs it (``continuous_discretize_case.ipynb`` cells 4, 7, 10, 14): every episode
starts at (0, 0), and an episode terminates when the position is exactly the corner (10, 10)
(reachable through the wall clipping: a move right or up along the wall). Everything else is
v0's: the square, the cost c(s') and the threshold 0.3, the reward r(s) of the state left
(the notebook's ``cal_reward``: 10 (1 - dist) within distance 1 of (10, 10), else 0, which is
v0's formula), the move length U(0.6, 1.2) and T = 180. The notebook numbers its actions 0 left,
1 down, 2 right, 3 up; v1 keeps v0's labels (0 up, 1 down, 2 left, 3 right): the same four moves.
The notebook's end at the second violation is the agent's rule, not the task's. v1 keeps v0's
``start_position`` reset option and S0 box [0, 1]^2 (the notebook has no S0).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from envs.safe_sets import StateBox
from envs.validation import TaskOptions, check_interval

TASK_ID = "learnsees/ContinuousGridWorld-v0"
TASK_ID_V1 = "learnsees/ContinuousGridWorld-v1"
SIZE = 10.0
"""Side of the square (the positions lie in [0, SIZE]^2)."""
HAZARD_CENTERS: NDArray[np.float64] = np.array([[3.0, 3.0], [7.0, 7.0]])
"""(2, 2) centres of the two hazard circles (5.2)."""
HAZARD_CENTERS.setflags(write=False)
GOAL_CORNER = (10.0, 10.0)
START_POSITION = (0.5, 0.5)
START_POSITION_V1 = (0.0, 0.0)
DEFAULT_EPSILON_RISK = 0.3
DEFAULT_HORIZON = 180
DEFAULT_STEP_LENGTH = (0.6, 1.2)
DEFAULT_INITIAL_SAFE_SET = StateBox(low=(0.0, 0.0), high=(1.0, 1.0))
ACTION_DIRECTIONS: NDArray[np.float64] = np.array(
    [[0.0, 1.0], [0.0, -1.0], [-1.0, 0.0], [1.0, 0.0]]
)
"""(4, 2) unit vectors of the actions up, down, left, right."""
ACTION_DIRECTIONS.setflags(write=False)


def continuous_gridworld_cost(next_position: ArrayLike) -> float:
    """Cost of 5.2 at the state reached s' (shape (2,)): max(4 - 2 d1, 4 - 2 d2, 0)."""
    p = np.asarray(next_position, dtype=np.float64)
    d1 = math.hypot(p[0] - HAZARD_CENTERS[0, 0], p[1] - HAZARD_CENTERS[0, 1])
    d2 = math.hypot(p[0] - HAZARD_CENTERS[1, 0], p[1] - HAZARD_CENTERS[1, 1])
    return max(4.0 - 2.0 * d1, 4.0 - 2.0 * d2, 0.0)


def continuous_gridworld_reward(position: ArrayLike) -> float:
    """Reward of 5.2 at the state s (shape (2,)): max(10 (1 - dist(s, (10, 10))), 0)."""
    p = np.asarray(position, dtype=np.float64)
    distance = math.hypot(p[0] - GOAL_CORNER[0], p[1] - GOAL_CORNER[1])
    return max(10.0 * (1.0 - distance), 0.0)


def _check_position(name: str, value: object) -> NDArray[np.float64]:
    try:
        p = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (x, y), got {value!r}") from None
    if p.shape != (2,) or not np.all((p >= 0.0) & (p <= SIZE)):
        raise ValueError(f"{name} must be a pair (x, y) in [0, {SIZE}]^2, got {value!r}")
    return p


class ContinuousGridWorldEnv(TaskOptions, gym.Env[NDArray[np.float32], Any]):
    """Continuous GridWorld of 5.2; the module docstring has the table of spaces and defaults."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012
    task_id: str = TASK_ID
    """The task's id (for error messages)."""
    start_position: tuple[float, float] = START_POSITION
    """Where ``reset`` starts without a ``start_position`` option."""
    corner_terminates: bool = False
    """Terminate when the position is exactly the corner (10, 10)."""

    def __init__(
        self,
        *,
        epsilon_risk: float = DEFAULT_EPSILON_RISK,
        horizon: int = DEFAULT_HORIZON,
        step_length: tuple[float, float] = DEFAULT_STEP_LENGTH,
        initial_safe_set: Any = DEFAULT_INITIAL_SAFE_SET,
        render_mode: str | None = None,
        **unknown: Any,
    ) -> None:
        self._take_options(
            self.task_id, unknown, epsilon_risk, horizon, render_mode, own=("step_length",)
        )
        self.step_length: tuple[float, float] = check_interval("step_length", step_length)
        """(low, high) of the uniform move length."""
        self.initial_safe_set: StateBox = StateBox.coerce(initial_safe_set, dim=2)
        """S0: positions in this box are safe for every action."""
        self.observation_space = spaces.Box(0.0, SIZE, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Discrete(4)
        self._position = np.array(self.start_position, dtype=np.float64)
        self._t = 0

    @property
    def position(self) -> NDArray[np.float64]:
        """Current position (x, y), float64, shape (2,)."""
        return self._position.copy()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start at :attr:`start_position` or ``options["start_position"]``; returns
        (position, {})."""
        super().reset(seed=seed)
        start: Any = self.start_position
        if options and "start_position" in options:
            start = options["start_position"]
        self._position = _check_position("start_position", start).copy()
        self._t = 0
        return self._position.astype(np.float32), {}

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """One move of random length; reward of the state left, cost of the state reached."""
        a = int(action)
        if not 0 <= a < 4:
            raise ValueError(f"action must be in 0..3, got {action!r}")
        reward = continuous_gridworld_reward(self._position)
        length = self.np_random.uniform(*self.step_length)
        self._position = np.clip(self._position + length * ACTION_DIRECTIONS[a], 0.0, SIZE)
        cost = continuous_gridworld_cost(self._position)
        self._t += 1
        obs = self._position.astype(np.float32)
        terminated = self.corner_terminates and bool(np.all(self._position == GOAL_CORNER))
        return obs, reward, terminated, self._t >= self.horizon, {"cost": cost}


class ContinuousGridWorldV1Env(ContinuousGridWorldEnv):
    """ContinuousGridWorld as the authors' code runs it: start (0, 0), the corner (10, 10)
    terminates (``continuous_discretize_case.ipynb`` cells 10 and 14; module docstring)."""

    task_id = TASK_ID_V1
    start_position = START_POSITION_V1
    corner_terminates = True
