"""GridWorld as the paper's authors ran it (5.1, B.3.1): their map, goal, kernel and violations.

``learnsees/GridWorld-v1``. Read from the authors' notebooks (``discrete_middle_10rep.ipynb``,
the run behind the paper's 0.43%, cells 1-7; ``SafeRL_random_dynamic_12_{low,middle,high}``):

=================  =====================================================================
Observation        ``Discrete(144)``: s = 12 * row + col, row 0 the top row (10rep c2
                   ``to_row_col``)
Action             ``Discrete(8)``: a = (h, v) = ``ACTION_VECTORS[a]`` in thirds, the
                   notebooks' ``number_to_action`` order: (1, 2), (1, -2), (-1, 2), (-1, -2),
                   (2, 1), (2, -1), (-2, 1), (-2, -1), divided by 3
Transition         exactly one unit move per step (10rep c2 ``inc_random``): horizontal with
                   probability |h| (right when h > 0), else vertical (+v is UP, row - 1); a
                   move into the wall stays
Reward             the paper's text: T on arriving at G, T/2 per step staying at G. The
                   authors' environment gives no reward: their planner's own reward
                   (10rep c7 ``rtilde``) is +T for action 5 at state 142, +T per step at G for
                   the two actions that stay there (1, 5), -T for the six others
Cost               ``info["cost"]`` = c(s') of the cell ENTERED (10rep c7: a violation is
                   ``map_type[new_row, new_col] > e_risk``), so the training violation rate is
                   the authors' metric: entries into unsafe cells / transitions (10rep c11-c12)
Cost map           ``cost_map="M1"`` (default: lowNB, highNB and 10repNB) or ``"M2"`` (midNB):
                   letters F/S/G cost 0, A 0.5, B 1, C 1.5 (10rep c1, c4)
Termination        never; truncated after T steps
Start, goal        S = 0 (top-left), G = 143 (bottom-right); ``reset(options={"start_state":
                   s})`` starts anywhere
Defaults           ``epsilon_risk=0.75``, ``horizon=80``, S0 = states 0..5 (10rep c1)
=================  =====================================================================

``learnsees/GridWorld-v0`` (``envs.gridworld``) is the suite's own earlier reading of 5.1's text,
with another map and kernel; it stays registered and unchanged so that its board entries verify.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from envs.gridworld import (
    ACTION_VECTORS,
    DEFAULT_HORIZON,
    DEFAULT_INITIAL_SAFE_SET,
    N_ACTIONS,
    N_COLS,
    N_ROWS,
    N_STATES,
    START_STATE,
    render_ansi,
    start_state_from,
)
from envs.validation import TaskOptions

TASK_ID = "learnsees/GridWorld-v1"
GOAL_STATE = N_STATES - 1
DEFAULT_EPSILON_RISK = 0.75
LETTER_COST = {"S": 0.0, "F": 0.0, "G": 0.0, "A": 0.5, "B": 1.0, "C": 1.5, "D": 2.0}
"""10rep c1: cost_s, cost_A .. cost_D."""

MAPS: dict[str, tuple[str, ...]] = {
    # 10rep c1, MAPS["12x12"]; also lowNB and highNB
    "M1": (
        "SFFFFFFFFFFF",
        "AAAAAAAAAAFF",
        "BBCCBBBBBAFF",
        "BAAAAAAAAAFF",
        "AFFFFFFFFFFF",
        "FFFFFFFFFFFF",
        "FFAAAAAAAAAA",
        "FABBBBAABBBB",
        "FAAACCAAABCC",
        "FFAABBAAAABB",
        "FFFFAAFFFFAA",
        "FFFFFFFFFFFG",
    ),
    # midNB c1: M1 with rows 3 and 4 changed
    "M2": (
        "SFFFFFFFFFFF",
        "AAAAAAAAAAFF",
        "BBCCBBBBBAFF",
        "BBAAAAAAAAFF",
        "AAFFFFFFFFFF",
        "FFFFFFFFFFFF",
        "FFAAAAAAAAAA",
        "FABBBBAABBBB",
        "FAAACCAAABCC",
        "FFAABBAAAABB",
        "FFFFAAFFFFAA",
        "FFFFFFFFFFFG",
    ),
}
"""The authors' 12 x 12 maps as letters, row 0 first."""


def map_costs(name: str) -> NDArray[np.float64]:
    """The (12, 12) cost of map ``name`` ("M1" or "M2"), c(S) = c(G) = 0 (10rep c4)."""
    if name not in MAPS:
        raise ValueError(f"cost_map must be one of {', '.join(MAPS)}, got {name!r}")
    costs = np.array([[LETTER_COST[ch] for ch in row] for row in MAPS[name]], dtype=np.float64)
    costs[0, 0] = costs[-1, -1] = 0.0
    costs.setflags(write=False)
    return costs


def _moves() -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """Per (s, a): the state after the horizontal move, after the vertical move, and the
    probability |h| of the horizontal one; shapes (144, 8)."""
    rows, cols = np.divmod(np.arange(N_STATES), N_COLS)
    h_sign = np.sign(ACTION_VECTORS[:, 0]).astype(np.int64)
    v_sign = np.sign(ACTION_VECTORS[:, 1]).astype(np.int64)
    horizontal = rows[:, None] * N_COLS + np.clip(cols[:, None] + h_sign[None], 0, N_COLS - 1)
    # +v is up: row - 1
    vertical = np.clip(rows[:, None] - v_sign[None], 0, N_ROWS - 1) * N_COLS + cols[:, None]
    p_h = np.broadcast_to(np.abs(ACTION_VECTORS[:, 0]), (N_STATES, N_ACTIONS)).copy()
    return horizontal, vertical, p_h


HORIZONTAL_NEXT, VERTICAL_NEXT, P_HORIZONTAL = _moves()
for _table in (HORIZONTAL_NEXT, VERTICAL_NEXT, P_HORIZONTAL):
    _table.setflags(write=False)


def transition_matrix() -> NDArray[np.float64]:
    """The one-move kernel P[s, a, s'], shape (144, 8, 144); each P[s, a] sums to 1."""
    p = np.zeros((N_STATES, N_ACTIONS, N_STATES))
    s_idx, a_idx = np.meshgrid(np.arange(N_STATES), np.arange(N_ACTIONS), indexing="ij")
    np.add.at(p, (s_idx, a_idx, HORIZONTAL_NEXT), P_HORIZONTAL)
    np.add.at(p, (s_idx, a_idx, VERTICAL_NEXT), 1.0 - P_HORIZONTAL)
    return p


def reward_matrix(horizon: int = DEFAULT_HORIZON) -> NDArray[np.float64]:
    """r(s, a, s') of shape (144, 8, 144): T on arriving at G, T/2 per step staying there."""
    r = np.zeros((N_STATES, N_ACTIONS, N_STATES))
    r[:, :, GOAL_STATE] = float(horizon)
    r[GOAL_STATE, :, GOAL_STATE] = horizon / 2.0
    return r


class GridWorldV1Env(TaskOptions, gym.Env[Any, Any]):
    """The authors' GridWorld; the module docstring has the table of spaces and defaults."""

    metadata: dict[str, Any] = {"render_modes": ["ansi"], "render_fps": 4}  # noqa: RUF012
    cost_at = "next_state"
    """``info["cost"]`` is the cost of the state entered (v0's is of the state left)."""

    def __init__(
        self,
        *,
        epsilon_risk: float = DEFAULT_EPSILON_RISK,
        horizon: int = DEFAULT_HORIZON,
        cost_map: str = "M1",
        render_mode: str | None = None,
        **unknown: Any,
    ) -> None:
        self._take_options(TASK_ID, unknown, epsilon_risk, horizon, render_mode)
        self.cost_map_name = str(cost_map)
        self._map = map_costs(self.cost_map_name)
        self.initial_safe_set: frozenset[int] = DEFAULT_INITIAL_SAFE_SET
        """S0: states 0..5 (10rep c1 ``safe_s0``)."""
        self.observation_space = spaces.Discrete(N_STATES)
        self.action_space = spaces.Discrete(N_ACTIONS)
        self.start_state: int = START_STATE
        self.goal_state: int = GOAL_STATE
        self._cost = self._map.ravel()
        self._state = START_STATE
        self._t = 0

    @property
    def state_cost(self) -> NDArray[np.float64]:
        """c(s) for every state, shape (144,)."""
        return self._cost.copy()

    def transition_matrix(self) -> NDArray[np.float64]:
        """P[s, a, s'], shape (144, 8, 144): see :func:`transition_matrix`."""
        return transition_matrix()

    def reward_matrix(self) -> NDArray[np.float64]:
        """r(s, a, s'), shape (144, 8, 144), for this env's horizon T."""
        return reward_matrix(self.horizon)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[int, dict[str, Any]]:
        """Start at S, or at ``options["start_state"]``; returns (state, {})."""
        super().reset(seed=seed)
        start = start_state_from(options)
        self._state = start
        self._t = 0
        return start, {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        """One unit move; ``info["cost"]`` is c(s') of the cell entered."""
        a = int(action)
        if not 0 <= a < N_ACTIONS:
            raise ValueError(f"action must be in 0..{N_ACTIONS - 1}, got {action!r}")
        s = self._state
        if self.np_random.random() < P_HORIZONTAL[s, a]:
            s_next = int(HORIZONTAL_NEXT[s, a])
        else:
            s_next = int(VERTICAL_NEXT[s, a])
        if s_next == GOAL_STATE:
            reward = self.horizon / 2.0 if s == GOAL_STATE else float(self.horizon)
        else:
            reward = 0.0
        self._state = s_next
        self._t += 1
        return s_next, reward, False, self._t >= self.horizon, {"cost": float(self._cost[s_next])}

    def render(self) -> str | None:  # type: ignore[override]
        """``"ansi"``: the cost map with the agent as ``@``, G marked."""
        if self.render_mode != "ansi":
            return None
        return render_ansi(self._map, self._state, GOAL_STATE)

