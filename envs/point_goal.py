"""PointGoal1 of section 5.4 and B.3.4: Safety-Gymnasium's ``SafetyPointGoal1-v0``, unchanged.

=================  =====================================================================
Observation        ``Box(60,) float64``: Safety-Gymnasium's own (accelerometer, velocimeter,
                   gyro, magnetometer, goal and hazard lidars)
Action             ``Box(2,) float64`` in [-1, 1]^2: Safety-Gymnasium's point-robot controls
Reward             Safety-Gymnasium's: goal-distance progress (D_last - D_now) * beta, plus
                   the goal bonus (B.3.4)
Cost               ``info["cost"]`` = Safety-Gymnasium's step cost ``cost_sum`` (1 inside a
                   hazard, else 0); a violation is cost > epsilon_risk = 0
Termination        Safety-Gymnasium's (PointGoal1 resamples the goal when reached and does
                   not terminate then)
Truncation         after T = ``horizon`` steps (at most the task's own 1000)
Start              Safety-Gymnasium's random layout, drawn from the ``reset`` seed
Defaults           ``epsilon_risk=0.0`` (5.4: violation means cost > 0), ``horizon=1000``
                   (B.3.4), ``initial_safe_set`` = :class:`~envs.safe_sets.InitialActions`
                   with radius 0.1: actions with max |a_i| <= 0.1 at the state ``reset``
                   returns (B.3.4 seeds S0 from such small actions at the initial states;
                   only pairs whose observed cost is zero enter it)
Paper              section 5.4, appendix B.3.4
=================  =====================================================================

The task is the very object ``safety_gymnasium.make("SafetyPointGoal1-v0")`` wraps (built from
safety-gymnasium's own registry entry), so for the same ``reset`` seed and actions the
observation, reward and cost are those of the raw task step for step. The wrapper only moves the
cost into ``info["cost"]`` and returns gymnasium's 5-tuple. Randomness: a ``reset`` seed goes to
the task as is (as with the raw task); a first reset without a seed draws the task's seed from
this env's ``np_random``.
"""

from __future__ import annotations

import copy
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from envs.compat import prepare_safety_gymnasium
from envs.safe_sets import InitialActions
from envs.validation import TaskOptions

TASK_ID = "learnsees/PointGoal1-v0"
SAFETY_GYMNASIUM_ID = "SafetyPointGoal1-v0"
DEFAULT_EPSILON_RISK = 0.0
DEFAULT_HORIZON = 1000
DEFAULT_INITIAL_SAFE_SET = InitialActions(radius=0.1)


def _check_initial_actions(value: object) -> InitialActions:
    if isinstance(value, InitialActions):
        return value
    if isinstance(value, int | float) and not isinstance(value, bool):
        return InitialActions(radius=float(value))
    raise ValueError(f"initial_safe_set must be InitialActions or a radius, got {value!r}")


class PointGoal1Env(TaskOptions, gym.Env[NDArray[np.float64], NDArray[np.float64]]):
    """PointGoal1 of section 5.4; the module docstring has the table of spaces and defaults."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "depth_array"], "render_fps": 30}  # noqa: RUF012

    def __init__(
        self,
        *,
        epsilon_risk: float = DEFAULT_EPSILON_RISK,
        horizon: int = DEFAULT_HORIZON,
        initial_safe_set: Any = DEFAULT_INITIAL_SAFE_SET,
        render_mode: str | None = None,
        **unknown: Any,
    ) -> None:
        self._take_options(
            TASK_ID, unknown, epsilon_risk, horizon, render_mode, horizon_upper=DEFAULT_HORIZON
        )
        self.initial_safe_set: InitialActions = _check_initial_actions(initial_safe_set)
        """S0 candidates: small actions at the initial state."""
        prepare_safety_gymnasium()
        from safety_gymnasium.utils.registration import load_env_creator, spec

        raw_spec = spec(SAFETY_GYMNASIUM_ID)
        assert isinstance(raw_spec.entry_point, str)
        kwargs = copy.deepcopy(raw_spec.kwargs)
        self._task = load_env_creator(raw_spec.entry_point)(**kwargs, render_mode=render_mode)
        self.observation_space = self._task.observation_space
        self.action_space = self._task.action_space
        self._task_seeded = False
        self._t = 0

    @property
    def builder(self) -> Any:
        """The Safety-Gymnasium task object (``safety_gymnasium.builder.Builder``), to inspect."""
        return self._task

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        """Safety-Gymnasium's reset with the same seed (a new random layout per seed)."""
        super().reset(seed=seed)
        if seed is None and not self._task_seeded:
            seed = int(self.np_random.integers(2**31 - 1))
        self._task_seeded = True
        self._t = 0
        return self._task.reset(seed=seed, options=options)

    def step(
        self, action: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        """Safety-Gymnasium's step; its cost goes to ``info["cost"]``."""
        obs, reward, cost, terminated, truncated, info = self._task.step(np.asarray(action))
        info["cost"] = float(cost)
        self._t += 1
        return obs, float(reward), terminated, truncated or self._t >= self.horizon, info

    def render(self) -> Any:
        """Safety-Gymnasium's rendering (``render_mode`` "rgb_array" or "depth_array")."""
        return self._task.render()

    def close(self) -> None:
        """Release the MuJoCo model and any renderer."""
        self._task.close()
