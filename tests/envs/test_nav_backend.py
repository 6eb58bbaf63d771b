"""The compiled-once navigation backend (envs.nav_backend) is Safety-Gymnasium's task, step for
step: the same model as a fresh compile, and the same observations, rewards, costs and ends as
raw ``safety_gymnasium.make(<id>)`` over 10 reset seeds and 2,000 steps per task.

Raw Safety-Gymnasium's side is its recording (nav_reference: a digest per step and per physics
field, made with the locked Safety-Gymnasium and MuJoCo on one processor kind); one task is
stepped live against the recording, a recording of other versions is refused, and on another
processor kind every task is stepped live."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from nav_reference import (
    SCHEDULE,
    STATE_FIELDS,
    load,
    processor,
    record,
    sg_id,
    state_digests,
    versions,
    walk,
)

from envs import NAVIGATION_TASK_IDS
from envs.nav_backend import CompiledOnceTask, compiled_once_supported, make_builder

# Drawing only (module docstring): a scale, and the track camera's frame (last bit at times).
IGNORED_MODEL_FIELDS = {"stat.meansize", "cam_quat", "cam_mat0"}
LIVE = "learnsees/PointGoal1-v0"
"""The task whose raw Safety-Gymnasium run is made again in each test run."""


@pytest.fixture(scope="module")
def recording() -> dict[str, np.ndarray]:
    """The recording, refused when made with other versions; on another processor kind than
    its own, raw Safety-Gymnasium's digests of each task made again here instead."""
    found = load()
    made_with, here = list(found["versions"]), list(versions())
    if made_with != here:
        pytest.fail(f"tests/envs/data/nav_reference.npz was made with {made_with}, this "
                    f"environment has {here}: run python tests/envs/nav_reference.py")
    if str(found["processor"]) != processor():
        found = {"processor": found["processor"]}
        for task_id in NAVIGATION_TASK_IDS:
            found[f"{task_id}:steps"], found[f"{task_id}:state"] = record(task_id)
    return found


def test_the_recording_is_raw_safety_gymnasium_today(recording: dict[str, np.ndarray]) -> None:
    if str(recording["processor"]) != processor():
        pytest.skip(f"recorded on {recording['processor']}, this is {processor()}: each task is "
                    "compared with raw Safety-Gymnasium stepped here")
    steps, state = record(LIVE)
    np.testing.assert_array_equal(steps, recording[f"{LIVE}:steps"])
    np.testing.assert_array_equal(state, recording[f"{LIVE}:state"])


@pytest.mark.parametrize("task_id", NAVIGATION_TASK_IDS)
def test_equals_raw_safety_gymnasium_step_for_step(
    task_id: str, recording: dict[str, np.ndarray]
) -> None:
    ours = gym.make(task_id)
    assert isinstance(ours.unwrapped.builder.task, CompiledOnceTask)

    def step(action: np.ndarray) -> tuple[Any, float, float, bool, bool]:
        obs, reward, terminated, truncated, info = ours.step(action)
        return obs, reward, info["cost"], terminated, truncated

    walked = list(walk(lambda seed: ours.reset(seed=seed)[0], step))
    expected = recording[f"{task_id}:steps"]
    assert len(walked) == len(expected)
    for (k, found, *_), wanted in zip(walked, expected, strict=True):
        where = f"step {k}" if k > 0 else "a reset's observation"
        assert found == wanted, f"{where}: not raw Safety-Gymnasium's (observation, reward, " \
            "cost or end)"
    assert max(k for k, *_ in walked) == sum(n for _, n in SCHEDULE)  # every reset ran its steps
    assert [k for k, _, terminated, truncated, _ in walked if terminated or truncated] == [1000]
    state = state_digests(ours.unwrapped.builder.task.data)  # the physics too, bit for bit
    for name, found, wanted in zip(STATE_FIELDS, state, recording[f"{task_id}:state"],
                                   strict=True):
        assert found == wanted, name
    if not task_id.endswith("0-v0"):  # level 0 has no hazards
        assert sum(cost > 0 for *_, cost in walked) >= 5, "no cost to compare"
    ours.close()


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
