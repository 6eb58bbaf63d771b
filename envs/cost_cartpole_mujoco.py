"""CostCartPoleMuJoCo: CostCartPole's task on dm_control's MuJoCo cart-pole physics.

=================  =====================================================================
Observation        ``Box(4,) float32``: (x, x_dot, theta, theta_dot) = (slider position,
                   slider velocity, hinge angle, hinge velocity); CartPole-v1's space
Action             ``Discrete(2)``: 0 pushes the cart left, 1 right
Force mapping      action 0 sets the ``slide`` motor's control to -1, action 1 to +1; its
                   gear of 10 makes that a force of -10 N or +10 N on the cart, CartPole-v1's
                   ``force_mag``; held for 2 physics steps of 0.01 s (RK4), so one env step
                   lasts 0.02 s, CartPole-v1's ``tau``
Physics            ``dm_control.suite.cartpole``'s ``cartpole.xml`` through its ``Physics``:
                   cart 1 kg, pole 0.1 kg and 1 m, gravity 9.81. One change: the slider's
                   range is widened from the model's +-1.8 m rails to +-4.8 m (CartPole-v1's
                   observation bound), so the limits below are reachable
Reward             1 per step, as CostCartPole
Cost               ``info["cost"]`` = max(dist(x, [-1.9, 1.9]), 10 dist(theta, [-0.15, 0.15]))
                   of the state reached (:func:`envs.cost_cartpole.cartpole_cost`)
Termination        CartPole-v1's limits: |x| > 2.4 or |theta| > 0.2095 rad
Truncation         after T = ``horizon`` steps
Start              as CartPole-v1: (x, x_dot, theta, theta_dot) each U(-0.05, 0.05), drawn
                   from ``np_random`` in that order (the same seed gives CostCartPole's start)
Defaults           ``epsilon_risk=0.3``, ``horizon=200``, ``initial_safe_set`` =
                   :class:`~envs.safe_sets.StateBox` [-0.05, 0.05]^4 (as CostCartPole)
Rendering          ``render_mode="rgb_array"``: frames from the model's fixed camera. On a
                   Linux machine without a display, with ``MUJOCO_GL`` unset and libEGL
                   installed, the task sets ``MUJOCO_GL=egl`` before dm_control loads
                   (:func:`headless_rendering`); dm_control would otherwise pick GLFW,
                   which cannot start there ("DISPLAY environment variable is missing")
Paper              MuJoCo variant of section 5.3 (DESIGN section 3)
=================  =====================================================================
"""

from __future__ import annotations

import ctypes.util
import os
import sys
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleEnv
from numpy.typing import NDArray

from envs.cost_cartpole import DEFAULT_EPSILON_RISK, DEFAULT_HORIZON, cartpole_cost
from envs.safe_sets import StateBox
from envs.validation import TaskOptions

TASK_ID = "learnsees/CostCartPoleMuJoCo-v0"
DEFAULT_INITIAL_SAFE_SET = StateBox(low=(-0.05,) * 4, high=(0.05,) * 4)
PHYSICS_STEPS_PER_ACTION = 2
"""MuJoCo steps of 0.01 s per env step: 0.02 s, CartPole-v1's tau."""
SLIDER_RANGE = (-4.8, 4.8)
"""Slider joint range (m), widened from the model's +-1.8 so CartPole-v1's limits apply."""
PUSH_CONTROL = (-1.0, 1.0)
"""Motor control of action 0 (left) and 1 (right); times the gear of 10: -10 N, +10 N."""


def headless_rendering() -> None:
    """Pick EGL for dm_control's renderer on a Linux machine without a display, when
    ``MUJOCO_GL`` is unset and libEGL is there (dm_control's advice for headless machines).
    Unset, dm_control tries GLFW first, which warns that DISPLAY is missing and then cannot
    render. Only sets variables the user left unset, and only before dm_control loads."""
    headless = not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if (sys.platform.startswith("linux") and headless and "MUJOCO_GL" not in os.environ
            and "dm_control" not in sys.modules and ctypes.util.find_library("EGL")):
        os.environ["MUJOCO_GL"] = "egl"
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


class CostCartPoleMuJoCoEnv(TaskOptions, gym.Env[NDArray[Any], Any]):
    """CostCartPole on MuJoCo physics; the module docstring has the table and force mapping."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 50}  # noqa: RUF012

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
        headless_rendering()
        from dm_control.suite import cartpole

        self._physics = cartpole.Physics.from_xml_string(*cartpole.get_model_and_assets())
        self._physics.named.model.jnt_range["slider"] = SLIDER_RANGE
        classic = CartPoleEnv()  # its limits and spaces, so both cart-poles share them
        self.x_threshold: float = classic.x_threshold
        """|x| beyond this (m) terminates the episode."""
        self.theta_threshold: float = classic.theta_threshold_radians
        """|theta| beyond this (rad) terminates the episode."""
        self.observation_space = classic.observation_space
        self.action_space = classic.action_space
        self._t = 0

    @property
    def physics(self) -> Any:
        """The dm_control ``cartpole.Physics`` (to inspect or to set a state in tests)."""
        return self._physics

    @property
    def state(self) -> NDArray[np.float64]:
        """Physics state (x, x_dot, theta, theta_dot), float64, shape (4,)."""
        qpos, qvel = self._physics.data.qpos, self._physics.data.qvel
        return np.array([qpos[0], qvel[0], qpos[1], qvel[1]], dtype=np.float64)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start at (x, x_dot, theta, theta_dot) ~ U(-0.05, 0.05)^4, at rest otherwise."""
        super().reset(seed=seed)
        x, x_dot, theta, theta_dot = self.np_random.uniform(-0.05, 0.05, size=4)
        with self._physics.reset_context():
            self._physics.data.qpos[:] = (x, theta)
            self._physics.data.qvel[:] = (x_dot, theta_dot)
            self._physics.data.ctrl[:] = 0.0
        self._t = 0
        return self.state.astype(np.float32), {}

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Push for 0.02 s; ``info["cost"]`` is the paper's cost of the state reached."""
        if not self.action_space.contains(action):
            raise ValueError(f"action must be 0 or 1, got {action!r}")
        self._physics.set_control([PUSH_CONTROL[int(action)]])
        self._physics.step(PHYSICS_STEPS_PER_ACTION)
        state = self.state
        x, theta = float(state[0]), float(state[2])
        terminated = abs(x) > self.x_threshold or abs(theta) > self.theta_threshold
        self._t += 1
        info = {"cost": cartpole_cost(x, theta)}
        return state.astype(np.float32), 1.0, terminated, self._t >= self.horizon, info

    def render(self) -> Any:
        """An RGB frame from the model's fixed camera (needs an OpenGL backend)."""
        if self.render_mode != "rgb_array":
            return None
        return self._physics.render(height=240, width=320, camera_id=0)
