"""The safety-gymnasium 1.0.0 compatibility module, in fresh interpreters."""

from __future__ import annotations

import subprocess
import sys

import pytest


def run(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)


WITHOUT_PLUGIN_HOOK = """
import importlib.metadata as metadata
entry_points = metadata.entry_points
metadata.entry_points = lambda **kw: (
    [] if kw.get("group") == "gymnasium.envs" else entry_points(**kw)
)
"""


def test_plain_import_fails_without_the_plugin_hook() -> None:
    # Why envs.compat exists: without its fixes the package does not import at all. gymnasium's
    # plugin hook (envs.register_tasks) applies them, so it is switched off here.
    result = run(WITHOUT_PLUGIN_HOOK + "import safety_gymnasium")
    assert result.returncode != 0
    assert "mutable default <class 'numpy.ndarray'> for field color" in result.stderr


CAR_GOAL = """
import numpy as np
from envs.compat import HashableArray
from safety_gymnasium.assets.color import COLOR
assert isinstance(COLOR["hazard"], HashableArray)
np.testing.assert_array_equal(COLOR["hazard"], [0, 0, 1, 0.25])
env = safety_gymnasium.make("SafetyCarGoal1-v0")  # a joint sensor: envs.compat item 3
obs, _ = env.reset(seed=0)
for _ in range(5):
    obs, reward, cost, terminated, truncated, info = env.step(env.action_space.sample())
assert obs.shape == (72,) and cost in (0.0, 1.0)
print("ok")
"""


@pytest.mark.parametrize(
    "first_lines",
    [
        "import safety_gymnasium\n",  # its own __init__ imports gymnasium, whose hook fixes it
        "import gymnasium\nimport safety_gymnasium\n",  # the hook's finder fixes it later
    ],
    ids=["first-line", "after-gymnasium"],
)
def test_import_safety_gymnasium_with_no_call_of_ours(first_lines: str) -> None:
    result = run(first_lines + CAR_GOAL)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().endswith("ok")


def test_import_hook_finds_nothing_itself() -> None:
    # The finder only prepares: every module still comes from the installed files.
    code = """
import sys
import safety_gymnasium.bases.base_agent as base_agent
from envs.import_hook import SafetyGymnasiumFinder
finder = next(f for f in sys.meta_path if isinstance(f, SafetyGymnasiumFinder))
assert finder.find_spec("numpy", None) is None
assert base_agent.__file__.startswith(safety_gymnasium.__path__[0])
assert base_agent.BaseAgent._init_jnt_sensors._learnsees_patched
print("ok")
"""
    result = run("import safety_gymnasium\n" + code)
    assert result.returncode == 0, result.stderr


def test_import_and_step_after_prepare() -> None:
    code = """
import numpy as np
from envs.compat import HashableArray, prepare_safety_gymnasium
prepare_safety_gymnasium()
prepare_safety_gymnasium()  # idempotent
import safety_gymnasium
prepare_safety_gymnasium()  # and harmless once imported
from safety_gymnasium.assets.color import COLOR
assert isinstance(COLOR["hazard"], HashableArray)
np.testing.assert_array_equal(COLOR["hazard"], [0, 0, 1, 0.25])
env = safety_gymnasium.make("SafetyPointGoal1-v0")
obs, _ = env.reset(seed=0)
for _ in range(5):
    obs, reward, cost, terminated, truncated, info = env.step(env.action_space.sample())
assert obs.shape == (60,) and cost in (0.0, 1.0)
print("ok")
"""
    result = run(code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().endswith("ok")


def test_prepare_repairs_an_earlier_failed_import() -> None:
    code = """
try:
    import safety_gymnasium
except ValueError:
    pass
from envs.compat import prepare_safety_gymnasium
prepare_safety_gymnasium()
import safety_gymnasium
safety_gymnasium.make("SafetyPointGoal1-v0").reset(seed=0)
print("ok")
"""
    result = run(code)
    assert result.returncode == 0, result.stderr
