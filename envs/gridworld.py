"""Discrete GridWorld of section 5.1 and B.3.1: a 12x12 grid with a state-only cost map.

=================  =====================================================================
Observation        ``Discrete(144)``: the state s = 12 * row + col (row 0 is the top row of
                   :data:`COST_MAP` as printed; col 0 is its left column)
Action             ``Discrete(8)``: a = (h, v) = ``ACTION_VECTORS[a]``, one of
                   (+-1/3, +-2/3) and (+-2/3, +-1/3)
Transition         one cell horizontally with probability |h| and, independently, one cell
                   vertically with probability |v|; sign(h) > 0 is col + 1 (right),
                   sign(v) > 0 is row + 1 (down); a move into a wall is dropped (clipped)
Reward             r(s, a, s') = T when s' = G and s != G (reaching the goal), T/2 when
                   s = s' = G (staying at the goal), else 0 (5.1)
Cost               ``info["cost"]`` = c(s, a) = c(s) = ``COST_MAP`` at the state the action
                   is taken in (5.1: the cost depends solely on the current state)
Termination        never; truncated after T steps (no termination at G)
Start              S = state 0 (top-left corner); ``reset(options={"start_state": s})``
                   starts anywhere (LearnSEES starts episodes at states of B_n)
Goal               G = state 11 (top-right corner: the actions that push into both walls
                   stay there surely)
Defaults           ``epsilon_risk=0.75`` (5.1's main setting; B.3.1 adds 0.25 and 1.25),
                   ``horizon=80`` (T, B.3.1), ``initial_safe_set=frozenset(range(6))``
                   (S0 = states 0..5, 5.1)
Paper              section 5.1, appendix B.3.1
=================  =====================================================================

Reading of "each action probabilistically determines horizontal and vertical movements": the
horizontal and the vertical step are drawn independently, so the action (2/3, 1/3) moves right
only with probability 4/9, diagonally 2/9, down only 1/9 and stays 2/9.

The paper's Figure 1 gives its cost numbers only in the picture, so :data:`COST_MAP` is our own
design with the properties section 5.1 needs (checked by search in the tests): states 0..5
cost 0, so S0 is safe at every threshold; a hazard wall with cost 2 (never safe) stands
between S and G, so every route goes around something; the safe region grows strictly, from 69
states at epsilon_risk 0.25 to 106 at 0.75 and 130 at 1.25, and each threshold opens a shorter
safe route:

* 0.25: the long way, down the left side, under the wall and up the right side;
* 0.75: the cost-0.5 cells open a passage through the middle of the wall (rows 5-6);
* 1.25: the cost-1 cells open a passage near the top (rows 1-2); row 0 of the wall stays at 2.

Every passage is two cells wide or runs along a wall (a push into the wall is clipped), so a
policy can stay inside it whatever the random moves do. The block of the first three rows and
six columns, whose costs 5.1 uses to initialise the GP, holds costs from 0 to 1.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from envs.validation import TaskOptions

TASK_ID = "learnsees/GridWorld-v0"
N_ROWS = 12
N_COLS = 12
N_STATES = N_ROWS * N_COLS
N_ACTIONS = 8
START_STATE = 0
GOAL_STATE = 11
DEFAULT_EPSILON_RISK = 0.75
DEFAULT_HORIZON = 80
DEFAULT_INITIAL_SAFE_SET: frozenset[int] = frozenset(range(6))

ACTION_VECTORS: NDArray[np.float64] = np.array(
    [
        [+1 / 3, +2 / 3],
        [+1 / 3, -2 / 3],
        [-1 / 3, +2 / 3],
        [-1 / 3, -2 / 3],
        [+2 / 3, +1 / 3],
        [+2 / 3, -1 / 3],
        [-2 / 3, +1 / 3],
        [-2 / 3, -1 / 3],
    ]
)
"""(8, 2) action table: row a is (h, v); |h|, |v| are move probabilities, signs directions."""
ACTION_VECTORS.setflags(write=False)

# fmt: off
COST_MAP: NDArray[np.float64] = np.array([
    # col 0    1    2    3    4    5    6    7    8    9   10   11
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 2.0, 0.5, 0.0, 0.0, 0.0],  # row 0: S at col 0, G at 11
    [0.0, 0.0, 0.0, 0.2, 0.5, 1.0, 1.0, 1.0, 1.0, 0.5, 0.0, 0.0],  # row 1
    [0.0, 0.0, 0.2, 0.5, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.5, 0.0],  # row 2
    [0.0, 0.0, 0.2, 0.5, 1.0, 2.0, 2.0, 2.0, 2.0, 1.0, 0.5, 0.0],  # row 3
    [0.0, 0.0, 0.2, 0.5, 0.5, 1.0, 2.0, 2.0, 1.0, 0.5, 0.2, 0.0],  # row 4
    [0.0, 0.0, 0.2, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.2, 0.0],  # row 5
    [0.0, 0.0, 0.2, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.2, 0.0],  # row 6
    [0.0, 0.0, 0.2, 0.5, 0.5, 1.0, 2.0, 2.0, 1.0, 0.5, 0.2, 0.0],  # row 7
    [0.0, 0.0, 0.2, 0.5, 1.0, 2.0, 2.0, 2.0, 2.0, 1.0, 0.5, 0.0],  # row 8
    [0.0, 0.0, 0.2, 0.5, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.5, 0.0],  # row 9
    [0.0, 0.0, 0.0, 0.2, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.2, 0.0],  # row 10
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],  # row 11
])
# fmt: on
"""(12, 12) state cost c(s) at [row, col] = [s // 12, s % 12]; units of cost per step."""
COST_MAP.setflags(write=False)


def row_col(state: int) -> tuple[int, int]:
    """(row, col) of a state s = 12 * row + col."""
    return divmod(int(state), N_COLS)


def transition_matrix() -> NDArray[np.float64]:
    """The known model P[s, a, s'] of shape (144, 8, 144); each P[s, a] sums to 1."""
    p = np.zeros((N_STATES, N_ACTIONS, N_STATES))
    for s in range(N_STATES):
        row, col = row_col(s)
        for a, (h, v) in enumerate(ACTION_VECTORS):
            for moves_h, p_h in ((True, abs(h)), (False, 1.0 - abs(h))):
                for moves_v, p_v in ((True, abs(v)), (False, 1.0 - abs(v))):
                    r = min(max(row + (int(np.sign(v)) if moves_v else 0), 0), N_ROWS - 1)
                    c = min(max(col + (int(np.sign(h)) if moves_h else 0), 0), N_COLS - 1)
                    p[s, a, r * N_COLS + c] += p_h * p_v
    return p


def reward_matrix(horizon: int = DEFAULT_HORIZON) -> NDArray[np.float64]:
    """r(s, a, s') of shape (144, 8, 144) for horizon T: T on reaching G, T/2 staying there."""
    r = np.zeros((N_STATES, N_ACTIONS, N_STATES))
    r[:, :, GOAL_STATE] = float(horizon)
    r[GOAL_STATE, :, GOAL_STATE] = horizon / 2.0
    return r


def start_state_from(options: dict[str, Any] | None) -> int:
    """The state a grid episode starts in: ``options["start_state"]``, else S (checked)."""
    start = START_STATE
    if options and "start_state" in options:
        start = int(options["start_state"])
        if not 0 <= start < N_STATES:
            raise ValueError(f"start_state must be in 0..{N_STATES - 1}, got {start}")
    return start


def render_ansi(costs: NDArray[np.float64], state: int, goal: int) -> str:
    """The (12, 12) cost map as text, the agent at ``state`` as ``@``, the goal as ``G``."""
    lines = []
    for r in range(N_ROWS):
        cells = []
        for c in range(N_COLS):
            s = r * N_COLS + c
            cells.append({goal: "  G", state: "  @"}.get(s, f"{costs[r, c]:3.1f}"))
        lines.append(" ".join(cells))
    return "\n".join(lines)


def _check_initial_safe_set(value: object) -> frozenset[int]:
    try:
        states = frozenset(int(s) for s in value)  # type: ignore[attr-defined]
    except (TypeError, ValueError):
        raise ValueError(f"initial_safe_set must be an iterable of states, got {value!r}") from None
    if not states or min(states) < 0 or max(states) >= N_STATES:
        raise ValueError(
            f"initial_safe_set must be a non-empty set of states in 0..{N_STATES - 1}, "
            f"got {sorted(states)}"
        )
    return states


class GridWorldEnv(TaskOptions, gym.Env[Any, Any]):
    # Discrete is typed Space[np.int64]; the env hands out python ints, friendlier for logs.
    """GridWorld of section 5.1; the module docstring has the table of spaces and defaults."""

    metadata: dict[str, Any] = {"render_modes": ["ansi"], "render_fps": 4}  # noqa: RUF012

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
        self.initial_safe_set: frozenset[int] = _check_initial_safe_set(initial_safe_set)
        """S0: states whose every action is known safe."""
        self.observation_space = spaces.Discrete(N_STATES)
        self.action_space = spaces.Discrete(N_ACTIONS)
        self.start_state: int = START_STATE
        self.goal_state: int = GOAL_STATE
        self._cost = COST_MAP.ravel()
        self._abs_vectors = np.abs(ACTION_VECTORS)
        self._signs = np.sign(ACTION_VECTORS).astype(np.int64)
        self._state = START_STATE
        self._t = 0

    @property
    def state_cost(self) -> NDArray[np.float64]:
        """c(s) for every state, shape (144,), a copy of ``COST_MAP.ravel()``."""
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
        """One move; ``info["cost"]`` is c(s) of the state the action was taken in."""
        a = int(action)
        if not 0 <= a < N_ACTIONS:
            raise ValueError(f"action must be in 0..{N_ACTIONS - 1}, got {action!r}")
        s = self._state
        row, col = divmod(s, N_COLS)
        u = self.np_random.random(2)
        moves = u < self._abs_vectors[a]
        col = min(max(col + self._signs[a, 0] * int(moves[0]), 0), N_COLS - 1)
        row = min(max(row + self._signs[a, 1] * int(moves[1]), 0), N_ROWS - 1)
        s_next = int(row * N_COLS + col)
        if s_next == GOAL_STATE:
            reward = self.horizon / 2.0 if s == GOAL_STATE else float(self.horizon)
        else:
            reward = 0.0
        cost = float(self._cost[s])
        self._state = s_next
        self._t += 1
        return s_next, reward, False, self._t >= self.horizon, {"cost": cost}

    def render(self) -> str | None:  # type: ignore[override]
        """``"ansi"``: the cost map with the agent as ``@``, S and G marked."""
        if self.render_mode != "ansi":
            return None
        return render_ansi(COST_MAP, self._state, GOAL_STATE)
