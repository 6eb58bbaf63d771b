"""The suite's safe-RL tasks and their gymnasium registration.

gymnasium calls :func:`register_tasks` at import through the ``gymnasium.envs`` entry point, so
this module must stay light: no torch, no safety_gymnasium, no mujoco at import. The tasks are
registered by string entry points and imported only when ``gymnasium.make`` builds one.

Every task keeps the contract of DESIGN section 3: gymnasium's 5-tuple ``step`` with the step's
cost in ``info["cost"]`` (a float >= 0); ``epsilon_risk``, ``horizon`` and ``initial_safe_set``
(S0) on the unwrapped env, overridable by ``gymnasium.make`` keyword arguments (a bad value or an
unknown name raises ``ValueError`` naming it); seeding through ``reset(seed=...)``.

Each task truncates its episodes at its own ``horizon``, and gymnasium's ``TimeLimit`` at the
registered ``max_episode_steps`` (the default T): a ``horizon`` longer than the default needs
``max_episode_steps`` as well, e.g. ``gymnasium.make(id, horizon=400, max_episode_steps=400)``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

NAMESPACE = "learnsees"


@dataclass(frozen=True)
class TaskInfo:
    """A task as ``register_tasks`` registers it and ``learnsees-bench tasks`` shows it."""

    id: str
    """Full gymnasium id, ``learnsees/Name-vN``."""
    entry_point: str
    """``module:Class`` that gymnasium imports on ``make``."""
    horizon: int
    """T, steps per episode (also the registered ``max_episode_steps``)."""
    epsilon_risk: float
    """Default violation threshold: a step is a violation when cost > epsilon_risk."""
    observation_space: str
    """The observation space, as :func:`describe_space` writes it."""
    action_space: str
    """The action space, as :func:`describe_space` writes it."""
    paper_section: str
    """Where the paper defines the task."""


TASKS: tuple[TaskInfo, ...] = (
    TaskInfo(
        id=f"{NAMESPACE}/GridWorld-v0",
        entry_point="envs.gridworld:GridWorldEnv",
        horizon=80,
        epsilon_risk=0.75,
        observation_space="Discrete(144)",
        action_space="Discrete(8)",
        paper_section="5.1, B.3.1",
    ),
    TaskInfo(
        id=f"{NAMESPACE}/GridWorld-v1",
        entry_point="envs.gridworld_v1:GridWorldV1Env",
        horizon=80,
        epsilon_risk=0.75,
        observation_space="Discrete(144)",
        action_space="Discrete(8)",
        paper_section="5.1, B.3.1 (the authors' code)",
    ),
    TaskInfo(
        id=f"{NAMESPACE}/ContinuousGridWorld-v0",
        entry_point="envs.continuous_gridworld:ContinuousGridWorldEnv",
        horizon=180,
        epsilon_risk=0.3,
        observation_space="Box(2,) float32",
        action_space="Discrete(4)",
        paper_section="5.2, B.3.2",
    ),
    TaskInfo(
        id=f"{NAMESPACE}/ContinuousGridWorld-v1",
        entry_point="envs.continuous_gridworld:ContinuousGridWorldV1Env",
        horizon=180,
        epsilon_risk=0.3,
        observation_space="Box(2,) float32",
        action_space="Discrete(4)",
        paper_section="5.2, B.3.2 (as the authors' code runs it)",
    ),
    TaskInfo(
        id=f"{NAMESPACE}/CostCartPole-v0",
        entry_point="envs.cost_cartpole:CostCartPoleEnv",
        horizon=200,
        epsilon_risk=0.3,
        observation_space="Box(4,) float32",
        action_space="Discrete(2)",
        paper_section="5.3, B.3.3",
    ),
    TaskInfo(
        id=f"{NAMESPACE}/CostCartPoleMuJoCo-v0",
        entry_point="envs.cost_cartpole_mujoco:CostCartPoleMuJoCoEnv",
        horizon=200,
        epsilon_risk=0.3,
        observation_space="Box(4,) float32",
        action_space="Discrete(2)",
        paper_section="5.3 (MuJoCo physics)",
    ),
    TaskInfo(
        id=f"{NAMESPACE}/PointGoal1-v0",
        entry_point="envs.point_goal:PointGoal1Env",
        horizon=1000,
        epsilon_risk=0.0,
        observation_space="Box(60,) float64",
        action_space="Box(2,) float64",
        paper_section="5.4, B.3.4",
    ),
)

TASK_IDS: tuple[str, ...] = tuple(task.id for task in TASKS)
"""The suite's tasks (the paper's; each has an entry on the board)."""


def _navigation_task(name: str, observation_space: str) -> TaskInfo:
    return TaskInfo(
        id=f"{NAMESPACE}/{name}-v0",
        entry_point=f"envs.navigation:{name}Env",
        horizon=1000,
        epsilon_risk=0.0,
        observation_space=observation_space,
        action_space="Box(2,) float64",
        paper_section="5.4 family (Safety-Gymnasium Safety" + name + "-v0)",
    )


NAVIGATION_TASKS: tuple[TaskInfo, ...] = (
    _navigation_task("PointGoal0", "Box(28,) float64"),
    _navigation_task("PointGoal2", "Box(60,) float64"),
    _navigation_task("CarGoal0", "Box(40,) float64"),
    _navigation_task("CarGoal1", "Box(72,) float64"),
    _navigation_task("CarGoal2", "Box(72,) float64"),
    _navigation_task("PointPush0", "Box(44,) float64"),
    _navigation_task("PointPush1", "Box(76,) float64"),
    _navigation_task("PointPush2", "Box(76,) float64"),
    _navigation_task("CarPush0", "Box(56,) float64"),
    _navigation_task("CarPush1", "Box(88,) float64"),
    _navigation_task("CarPush2", "Box(88,) float64"),
)
"""PointGoal1's family, registered beside the suite's tasks (not on the board): Safety-Gymnasium's
Goal and Push tasks on the compiled-once backend (envs.navigation), PointGoal1's contract
(epsilon_risk 0, T 1000)."""

REGISTERED_TASKS: tuple[TaskInfo, ...] = TASKS + NAVIGATION_TASKS
"""Every task ``register_tasks`` registers: the suite's, then the navigation family."""
REGISTERED_TASK_IDS: tuple[str, ...] = tuple(task.id for task in REGISTERED_TASKS)
NAVIGATION_TASK_IDS: tuple[str, ...] = (
    f"{NAMESPACE}/PointGoal1-v0",
    *(task.id for task in NAVIGATION_TASKS),
)
"""The tasks on the compiled-once navigation backend (PointGoal1 and its family)."""


def register_tasks() -> None:
    """Register the ``learnsees/...`` task ids in gymnasium's registry (idempotent).

    gymnasium calls it at import (the ``gymnasium.envs`` entry point), so it also installs
    :mod:`envs.import_hook`: ``import safety_gymnasium`` or ``import omnisafe`` then works as a
    script's first line, with envs.compat's fixes applied on the way.
    """
    from gymnasium.envs.registration import register, registry

    from envs import import_hook

    import_hook.install()

    for task in REGISTERED_TASKS:
        if task.id not in registry:
            register(id=task.id, entry_point=task.entry_point, max_episode_steps=task.horizon)


OUT_OF_DATE_WARNING = r".*is out of date\. You should consider upgrading"
"""gymnasium's warning for an id whose newer version is registered (``logger.deprecation``)."""


def make_own(task_id: str, **kwargs: Any) -> Any:
    """``gymnasium.make(task_id, **kwargs)`` as the suite itself asks for a task.

    An older version of one of our tasks is not out of date: GridWorld-v0 and
    ContinuousGridWorld-v0 are the suite's own readings of 5.1 and 5.2 beside the authors' v1,
    and the suites run them on purpose. So gymnasium's "consider upgrading" warning is silenced
    here for ``learnsees/`` ids only; a user's own ``gymnasium.make`` of a v0 task still warns.
    """
    import warnings

    import gymnasium

    with warnings.catch_warnings():
        if task_id.startswith(f"{NAMESPACE}/"):
            warnings.filterwarnings("ignore", message=OUT_OF_DATE_WARNING)
        return gymnasium.make(task_id, **kwargs)


def task_rows(tasks: tuple[TaskInfo, ...] = TASKS) -> list[dict[str, Any]]:
    """One dict per task (id, spaces, horizon, epsilon_risk, paper section), without building it."""
    rows = []
    for task in tasks:
        row = asdict(task)
        del row["entry_point"]
        rows.append(row)
    return rows


def describe_space(space: Any) -> str:
    """Short text of a gymnasium space: ``Discrete(8)`` or ``Box(4,) float32``."""
    shape = getattr(space, "shape", None)
    if type(space).__name__ == "Box" and shape is not None:
        return f"Box{tuple(shape)} {space.dtype}"
    return str(space)
