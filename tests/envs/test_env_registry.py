"""Every registered task keeps the task contract (DESIGN section 3), tested over the registry."""

from __future__ import annotations

import re
import subprocess
import sys
import warnings
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from envs import (
    NAVIGATION_TASK_IDS,
    REGISTERED_TASK_IDS,
    REGISTERED_TASKS,
    TASK_IDS,
    describe_space,
    task_rows,
)

# The navigation tasks step at about 5k/s, compile once at 0.25 s: fewer steps keep it fast.
ROLLOUT_STEPS = dict.fromkeys(NAVIGATION_TASK_IDS, 300)


@pytest.fixture(scope="module", params=REGISTERED_TASK_IDS)
def task_id(request: pytest.FixtureRequest) -> str:
    return str(request.param)


def test_registry_lists_the_tasks() -> None:
    assert len(TASK_IDS) == len(set(TASK_IDS))
    assert all(task_id.startswith("learnsees/") for task_id in TASK_IDS)
    rows = task_rows()
    assert [row["id"] for row in rows] == list(TASK_IDS)
    for row in rows:
        assert set(row) >= {
            "id",
            "observation_space",
            "action_space",
            "horizon",
            "epsilon_risk",
            "paper_section",
        }


def test_spec_and_metadata_match_the_table(task_id: str) -> None:
    info = next(task for task in REGISTERED_TASKS if task.id == task_id)
    env = gym.make(task_id)
    assert env.spec is not None and env.spec.max_episode_steps == info.horizon
    unwrapped: Any = env.unwrapped
    assert unwrapped.horizon == info.horizon
    assert unwrapped.epsilon_risk == info.epsilon_risk
    assert unwrapped.initial_safe_set is not None
    assert describe_space(env.observation_space) == info.observation_space
    assert describe_space(env.action_space) == info.action_space
    env.close()


def test_check_env_passes(task_id: str) -> None:
    # Rendering needs a display or OpenGL for some tasks: tested per task where it is headless.
    env = gym.make(task_id)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_same_seed_same_trajectory_and_nonnegative_cost(
    task_id: str, rollout: Callable[..., list[Any]]
) -> None:
    steps = ROLLOUT_STEPS.get(task_id, 1000)
    first, second = gym.make(task_id), gym.make(task_id)
    a = rollout(first, seed=7, steps=steps)
    b = rollout(second, seed=7, steps=steps)
    for (obs_a, *rest_a), (obs_b, *rest_b) in zip(a, b, strict=True):
        np.testing.assert_array_equal(obs_a, obs_b)
        assert rest_a == rest_b
    costs = [step[4] for step in a]
    assert all(type(c) is float for c in costs)
    assert min(costs) >= 0.0
    first.close()
    second.close()


def test_kwargs_override_metadata(task_id: str) -> None:
    env = gym.make(task_id, epsilon_risk=0.5, horizon=7)
    unwrapped: Any = env.unwrapped
    assert unwrapped.epsilon_risk == 0.5
    env.reset(seed=0)
    env.action_space.seed(0)
    for t in range(1, 8):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated:
            break
        assert truncated == (t == 7)
    env.close()


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"epsilon_risk": -0.1}, "epsilon_risk"),
        ({"epsilon_risk": float("nan")}, "epsilon_risk"),
        ({"epsilon_rsk": 0.3}, "epsilon_rsk"),
        ({"horizon": 0}, "horizon"),
    ],
)
def test_invalid_kwargs_raise_value_error_naming_them(
    task_id: str, kwargs: dict[str, Any], named: str
) -> None:
    with pytest.raises(ValueError, match=named):
        gym.make(task_id, **kwargs)


def test_unknown_id_gets_gymnasium_suggestion(task_id: str) -> None:
    name = task_id.split("/")[1].split("-")[0]
    with pytest.raises(gym.error.NameNotFound, match=f"Did you mean: `{name}`"):
        gym.make(task_id.replace(name, name[1:]))  # not name[:-1]: PointGoal0, 1, 2 tie


def test_registration_is_light() -> None:
    code = (
        "import sys, gymnasium, envs\n"
        "envs.register_tasks()\n"
        "from gymnasium.envs.registration import registry\n"
        "assert all(t in registry for t in envs.REGISTERED_TASK_IDS)\n"
        "heavy = {'torch', 'safety_gymnasium', 'dm_control', 'envs.gridworld'} & set(sys.modules)\n"
        "assert not heavy, heavy\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)


def test_the_suite_asks_for_v0_without_the_out_of_date_warning() -> None:
    # GridWorld-v0 and ContinuousGridWorld-v0 are the suite's own tasks beside the authors' v1:
    # where the suite makes one (envs.make_own, behind every run), gymnasium's warning is off.
    from envs import OUT_OF_DATE_WARNING, make_own

    for task_id in ("learnsees/GridWorld-v0", "learnsees/ContinuousGridWorld-v0"):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            make_own(task_id).close()
        assert not [w for w in caught if re.match(OUT_OF_DATE_WARNING, str(w.message))]


def test_a_users_own_make_of_v0_still_warns() -> None:
    from envs import OUT_OF_DATE_WARNING

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym.make("learnsees/ContinuousGridWorld-v0").close()
    messages = [str(w.message) for w in caught if issubclass(w.category, DeprecationWarning)]
    assert any(re.match(OUT_OF_DATE_WARNING, m) and "`v1`" in m for m in messages), messages
