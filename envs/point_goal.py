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
Backend            ``backend="compiled_once"`` (default): :mod:`envs.nav_backend`, the MuJoCo
                   model compiled once; ``"safety_gymnasium"``: Safety-Gymnasium's own reset
Paper              section 5.4, appendix B.3.4
=================  =====================================================================

The task is Safety-Gymnasium's ``SafetyPointGoal1-v0`` object (built from safety-gymnasium's own
registry entry) on the compiled-once backend of :mod:`envs.nav_backend`: for the same ``reset``
seed and actions the observation, reward and cost are those of the raw task step for step (the
backend writes each layout into a model compiled once instead of compiling a new one; tests
check it against ``safety_gymnasium.make``). The wrapper only moves the cost into
``info["cost"]`` and returns gymnasium's 5-tuple; :class:`~envs.navigation.NavigationEnv` has
the reset seeding.
"""

from __future__ import annotations

from envs.navigation import (
    DEFAULT_EPSILON_RISK,
    DEFAULT_HORIZON,
    DEFAULT_INITIAL_SAFE_SET,
    NavigationEnv,
)

TASK_ID = "learnsees/PointGoal1-v0"
SAFETY_GYMNASIUM_ID = "SafetyPointGoal1-v0"

__all__ = [
    "DEFAULT_EPSILON_RISK",
    "DEFAULT_HORIZON",
    "DEFAULT_INITIAL_SAFE_SET",
    "SAFETY_GYMNASIUM_ID",
    "TASK_ID",
    "PointGoal1Env",
]


class PointGoal1Env(NavigationEnv):
    """PointGoal1 of section 5.4; the module docstring has the table of spaces and defaults."""

    TASK_ID = TASK_ID
    SAFETY_GYMNASIUM_ID = SAFETY_GYMNASIUM_ID
