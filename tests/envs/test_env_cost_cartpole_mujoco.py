"""CostCartPoleMuJoCo: dm_control's cart-pole with CostCartPole's pushes, limits and cost."""

from __future__ import annotations

import ast
import ctypes.util
import os
import subprocess
import sys

import numpy as np
import pytest

from envs.cost_cartpole import CostCartPoleEnv, cartpole_cost
from envs.cost_cartpole_mujoco import CostCartPoleMuJoCoEnv


@pytest.fixture(scope="module")
def env() -> CostCartPoleMuJoCoEnv:
    return CostCartPoleMuJoCoEnv()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_same_start_and_close_physics_to_classic_cartpole(
    env: CostCartPoleMuJoCoEnv, seed: int
) -> None:
    # Same masses, pole length, 10 N pushes and 0.02 s steps: over 0.2 s the two simulators stay
    # within a few mm and mrad. A flipped push or angle sign would be off by about 0.4 m.
    classic = CostCartPoleEnv()
    obs_mujoco, _ = env.reset(seed=seed)
    obs_classic, _ = classic.reset(seed=seed)
    np.testing.assert_array_equal(obs_mujoco, obs_classic)
    for action in np.random.default_rng(seed).integers(0, 2, size=10):
        env.step(int(action))
        classic.step(int(action))
    np.testing.assert_allclose(env.state, classic.state, atol=0.03)


def test_push_directions_and_force(env: CostCartPoleMuJoCoEnv) -> None:
    for action, sign in ((0, -1.0), (1, 1.0)):
        env.reset(seed=4)
        before = env.state
        env.step(action)
        # 10 N on 1.1 kg for 0.02 s: about 0.18 m/s, less what the pole takes.
        gained = (env.state[1] - before[1]) * sign
        assert 0.14 < gained < 0.2


def test_cost_and_termination_along_a_fall(env: CostCartPoleMuJoCoEnv) -> None:
    env.reset(seed=5)
    terminated = False
    while not terminated:
        _, reward, terminated, _, info = env.step(1)
        x, _, theta, _ = env.state
        assert reward == 1.0
        assert info["cost"] == cartpole_cost(x, theta)
        assert terminated == (abs(x) > 2.4 or abs(theta) > 0.2095)
    assert abs(theta) > 0.2094 and info["cost"] > env.epsilon_risk


def test_cart_runs_past_the_models_rails_to_the_classic_limit(env: CostCartPoleMuJoCoEnv) -> None:
    env.reset(seed=0)
    physics = env.physics
    with physics.reset_context():  # at 2.3 m, moving right at 3 m/s, pole upright
        physics.data.qpos[:] = (2.3, 0.0)
        physics.data.qvel[:] = (3.0, 0.0)
    _, _, terminated, _, info = env.step(1)
    assert env.state[0] > 2.35 and not terminated
    assert info["cost"] == pytest.approx(env.state[0] - 1.9)
    _, _, terminated, _, _ = env.step(1)
    assert env.state[0] > 2.4 and terminated


@pytest.mark.skipif(not sys.platform.startswith("linux") or ctypes.util.find_library("EGL") is None,
                    reason="needs Linux with libEGL")
def test_a_headless_machine_gets_no_display_warning_and_a_frame() -> None:
    """Without a display, dm_control left to itself picks GLFW, which warns that DISPLAY is
    missing and cannot render: the task picks EGL there, so no warning and a frame."""
    script = (
        "import warnings; warnings.simplefilter('always')\n"
        "import gymnasium as gym, envs\n"
        "env = gym.make('learnsees/CostCartPoleMuJoCo-v0', render_mode='rgb_array')\n"
        "env.reset(seed=0)\n"
        "print(env.render().shape)\n"
    )
    environ = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "MUJOCO_GL")}
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env=environ, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert "DISPLAY" not in done.stderr
    height, width, channels = ast.literal_eval(done.stdout.strip().splitlines()[-1])
    assert channels == 3 and height > 0 and width > 0
