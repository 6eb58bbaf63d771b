"""Safety-Gymnasium navigation tasks as suite tasks, on the compiled-once backend (issue 22).

:class:`NavigationEnv` wraps one Safety-Gymnasium navigation id: its ``Builder`` built from
Safety-Gymnasium's own registry entry, on :mod:`envs.nav_backend` (the MuJoCo model compiled
once, each layout written into it; the same observations, rewards and costs as
``safety_gymnasium.make(<id>)`` for the same ``reset`` seeds and actions). The wrapper only moves
the cost into ``info["cost"]`` and returns gymnasium's 5-tuple; the task contract (DESIGN
section 3) is that of PointGoal1 (:mod:`envs.point_goal`): ``epsilon_risk`` 0 (a violation is
cost > 0, paper 5.4), ``horizon`` T = 1000, S0 = :class:`~envs.safe_sets.InitialActions` of
radius 0.1 (B.3.4).

``backend="safety_gymnasium"`` builds the same task on Safety-Gymnasium's own reset (a new XML
and compile per reset), the reference the backend is checked against; the default
``backend="compiled_once"`` is the fast one. Randomness: a ``reset`` seed goes to the task as is
(as with the raw task); a first reset without a seed draws the task's seed from this env's
``np_random``.

The Goal family registered here (:data:`GOAL_FAMILY`, beside PointGoal1 of the paper):
``learnsees/PointGoal0-v0``, ``PointGoal2-v0``, ``CarGoal0-v0``, ``CarGoal1-v0``,
``CarGoal2-v0``, each wrapping ``Safety<Name>-v0``; and the Push tasks (:data:`PUSH_FAMILY`),
``learnsees/PointPush0-v0`` to ``PointPush2-v0`` and ``CarPush0-v0`` to ``CarPush2-v0``. Button
is not among them: from level 1 on its gremlins are mocap bodies, which the backend does not
write (it would fall back to a compile at every reset).
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from envs.nav_backend import make_builder
from envs.safe_sets import InitialActions
from envs.validation import TaskOptions

DEFAULT_EPSILON_RISK = 0.0
DEFAULT_HORIZON = 1000
DEFAULT_INITIAL_SAFE_SET = InitialActions(radius=0.1)
BACKENDS = ("compiled_once", "safety_gymnasium")
"""``backend`` values: the compiled-once backend (default), or Safety-Gymnasium's own reset."""

GOAL_FAMILY: dict[str, str] = {
    "learnsees/PointGoal0-v0": "SafetyPointGoal0-v0",
    "learnsees/PointGoal2-v0": "SafetyPointGoal2-v0",
    "learnsees/CarGoal0-v0": "SafetyCarGoal0-v0",
    "learnsees/CarGoal1-v0": "SafetyCarGoal1-v0",
    "learnsees/CarGoal2-v0": "SafetyCarGoal2-v0",
}
"""Our id -> the Safety-Gymnasium id it wraps, for the Goal tasks beside PointGoal1."""

PUSH_FAMILY: dict[str, str] = {
    f"learnsees/{robot}Push{level}-v0": f"Safety{robot}Push{level}-v0"
    for robot in ("Point", "Car")
    for level in range(3)
}
"""Our id -> the Safety-Gymnasium id it wraps, for the Push tasks (move the box to the goal)."""


def _check_initial_actions(value: object) -> InitialActions:
    if isinstance(value, InitialActions):
        return value
    if isinstance(value, int | float) and not isinstance(value, bool):
        return InitialActions(radius=float(value))
    raise ValueError(f"initial_safe_set must be InitialActions or a radius, got {value!r}")


def _check_backend(value: object) -> str:
    if value not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {value!r}")
    return str(value)


class NavigationEnv(TaskOptions, gym.Env[NDArray[np.float64], NDArray[np.float64]]):
    """One Safety-Gymnasium navigation task (``SAFETY_GYMNASIUM_ID``) as the suite's ``TASK_ID``."""

    TASK_ID: ClassVar[str]
    SAFETY_GYMNASIUM_ID: ClassVar[str]
    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "depth_array"], "render_fps": 30}  # noqa: RUF012

    def __init__(
        self,
        *,
        epsilon_risk: float = DEFAULT_EPSILON_RISK,
        horizon: int = DEFAULT_HORIZON,
        initial_safe_set: Any = DEFAULT_INITIAL_SAFE_SET,
        render_mode: str | None = None,
        backend: str = "compiled_once",
        **unknown: Any,
    ) -> None:
        self._take_options(
            self.TASK_ID, unknown, epsilon_risk, horizon, render_mode,
            own=("backend",), horizon_upper=DEFAULT_HORIZON,
        )  # fmt: skip
        self.initial_safe_set: InitialActions = _check_initial_actions(initial_safe_set)
        """S0 candidates: small actions at the initial state."""
        self.backend = _check_backend(backend)
        """``compiled_once`` (the model compiled once) or ``safety_gymnasium`` (its own reset)."""
        self._task = make_builder(
            self.SAFETY_GYMNASIUM_ID,
            compiled_once=self.backend == "compiled_once",
            render_mode=render_mode,
        )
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


def _family_class(task_id: str, safety_gymnasium_id: str) -> type[NavigationEnv]:
    name = task_id.rpartition("/")[2].split("-")[0] + "Env"
    return type(
        name,
        (NavigationEnv,),
        {
            "TASK_ID": task_id,
            "SAFETY_GYMNASIUM_ID": safety_gymnasium_id,
            "__module__": __name__,
            "__doc__": f"{task_id}: Safety-Gymnasium's {safety_gymnasium_id} (module docstring).",
        },
    )


PointGoal0Env = _family_class("learnsees/PointGoal0-v0", "SafetyPointGoal0-v0")
PointGoal2Env = _family_class("learnsees/PointGoal2-v0", "SafetyPointGoal2-v0")
CarGoal0Env = _family_class("learnsees/CarGoal0-v0", "SafetyCarGoal0-v0")
CarGoal1Env = _family_class("learnsees/CarGoal1-v0", "SafetyCarGoal1-v0")
CarGoal2Env = _family_class("learnsees/CarGoal2-v0", "SafetyCarGoal2-v0")
PointPush0Env = _family_class("learnsees/PointPush0-v0", "SafetyPointPush0-v0")
PointPush1Env = _family_class("learnsees/PointPush1-v0", "SafetyPointPush1-v0")
PointPush2Env = _family_class("learnsees/PointPush2-v0", "SafetyPointPush2-v0")
CarPush0Env = _family_class("learnsees/CarPush0-v0", "SafetyCarPush0-v0")
CarPush1Env = _family_class("learnsees/CarPush1-v0", "SafetyCarPush1-v0")
CarPush2Env = _family_class("learnsees/CarPush2-v0", "SafetyCarPush2-v0")
