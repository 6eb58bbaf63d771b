"""The compiled-once navigation backend (envs.nav_backend) is Safety-Gymnasium's task, step for
step: the same model as a fresh compile, and the same observations, rewards, costs and ends as
raw ``safety_gymnasium.make(<id>)`` over 10 reset seeds and 2,000 steps per task."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from envs import NAVIGATION_TASK_IDS
from envs.compat import prepare_safety_gymnasium
from envs.nav_backend import CompiledOnceTask, compiled_once_supported, make_builder

# (seed, steps) per reset: the first episode runs to its truncation at T = 1000, every later
# reset comes in the middle of an episode (100 < 1000); None continues the task's generator.
# 100 steps a reset still cross hazards: 30-230 costly steps per task with hazards.
SCHEDULE = [(100, 1000), *((seed, 100) for seed in range(1, 10)), (None, 100)]
STATE_FIELDS = ("qpos", "qvel", "act", "xpos", "xquat", "sensordata", "qacc_warmstart", "ctrl")
# Drawing only (module docstring): a scale, and the track camera's frame (last bit at times).
IGNORED_MODEL_FIELDS = {"stat.meansize", "cam_quat", "cam_mat0"}


def sg_id(task_id: str) -> str:
    return "Safety" + task_id.split("/")[1]


def raw_env(task_id: str) -> Any:
    prepare_safety_gymnasium()
    import safety_gymnasium

    return safety_gymnasium.make(sg_id(task_id))


def actions(seed: int, n: int) -> np.ndarray:
    """Random actions leaning forward (both robots), so episodes cross hazards and goals."""
    rng = np.random.default_rng(seed)
    return np.clip(0.5 + rng.uniform(-0.8, 0.8, (n, 2)), -1.0, 1.0)


@pytest.mark.parametrize("task_id", NAVIGATION_TASK_IDS)
def test_equals_raw_safety_gymnasium_step_for_step(task_id: str) -> None:
    ours, raw = gym.make(task_id), raw_env(task_id)
    assert isinstance(ours.unwrapped.builder.task, CompiledOnceTask)
    steps = costly = 0
    for seed, n in SCHEDULE:
        obs_a, _ = ours.reset(seed=seed)
        obs_b, _ = raw.reset(seed=seed)
        np.testing.assert_array_equal(obs_a, obs_b)
        for action in actions(steps, n):
            obs_a, reward_a, terminated_a, truncated_a, info = ours.step(action)
            obs_b, reward_b, cost_b, terminated_b, truncated_b, _ = raw.step(action)
            steps += 1
            np.testing.assert_array_equal(obs_a, obs_b, err_msg=f"step {steps}")
            assert (reward_a, info["cost"]) == (reward_b, cost_b), f"step {steps}"
            assert (terminated_a, truncated_a) == (terminated_b, truncated_b), f"step {steps}"
            costly += cost_b > 0
            if terminated_b or truncated_b:
                assert steps == 1000  # the first episode, truncated at T
                break
    assert steps == sum(n for _, n in SCHEDULE)  # every reset ran its steps
    for name in STATE_FIELDS:  # the physics too, bit for bit
        assert np.array_equal(
            getattr(ours.unwrapped.builder.task.data, name), getattr(raw.unwrapped.task.data, name)
        ), name
    if not task_id.endswith("0-v0"):  # level 0 has no hazards
        assert costly >= 5, "no cost to compare"
    ours.close()
    raw.close()


def model_fields(model: Any) -> dict[str, np.ndarray]:
    out = {}
    for name in dir(model):
        value = getattr(model, name, None) if not name.startswith("_") else None
        if isinstance(value, np.ndarray):
            out[name] = value
    for struct in ("opt", "stat"):
        for name in dir(getattr(model, struct)):
            value = getattr(getattr(model, struct), name)
            if not name.startswith("_") and isinstance(value, float | int | np.ndarray):
                out[f"{struct}.{name}"] = np.asarray(value)
    return out


@pytest.mark.parametrize("task_id", ["learnsees/PointGoal1-v0", "learnsees/CarGoal2-v0"])
def test_written_layout_equals_a_fresh_compile(task_id: str) -> None:
    """After a reset the compiled-once model and data hold what Safety-Gymnasium's compile of
    that layout holds (Car: a free joint; Goal2: ten free vases)."""
    ours = make_builder(sg_id(task_id))
    raw = make_builder(sg_id(task_id), compiled_once=False)
    ours.reset(seed=1)
    for seed in (5, 6):
        ours.reset(seed=seed)
        raw.reset(seed=seed)
        a, b = model_fields(ours.task.model), model_fields(raw.task.model)
        assert set(a) == set(b)
        differ = {n for n in a if not np.array_equal(a[n], b[n], equal_nan=a[n].dtype.kind == "f")}
        assert differ <= IGNORED_MODEL_FIELDS, differ
        for name in STATE_FIELDS:
            assert np.array_equal(getattr(ours.task.data, name), getattr(raw.task.data, name)), name
    assert ours.task.model is not raw.task.model


def test_backend_setting_and_fallback() -> None:
    reference = gym.make("learnsees/PointGoal1-v0", backend="safety_gymnasium")
    assert not isinstance(reference.unwrapped.builder.task, CompiledOnceTask)
    reference.close()
    with pytest.raises(ValueError, match="backend"):
        gym.make("learnsees/PointGoal1-v0", backend="fast")
    # Button's gremlins are mocaps welded at compile time: it keeps Safety-Gymnasium's compile.
    button = make_builder("SafetyPointButton1-v0")
    assert not isinstance(button.task, CompiledOnceTask)
    assert not compiled_once_supported(button.task)


def test_a_reset_does_not_compile() -> None:
    env = gym.make("learnsees/PointGoal2-v0")
    env.reset(seed=0)
    task = env.unwrapped.builder.task
    model = task.model
    xml = task.world.xml_string
    env.reset(seed=1)
    assert task.model is model and task.world.xml_string == xml
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "vase9") >= 0
    env.close()
