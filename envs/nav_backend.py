"""Compiled-once backend for Safety-Gymnasium's navigation tasks (issue 22; tasks of paper 5.4).

Safety-Gymnasium's ``reset`` draws a new layout, writes a new MuJoCo XML and compiles it (about
0.25 s). Here the model is compiled once, at an env's first ``reset``, by Safety-Gymnasium itself;
every later ``reset`` draws the layout with Safety-Gymnasium's own placement code from the same
random stream (``RandomGenerator.build_layout``, ``_build_world_config``: the same draws in the
same order) and writes it into the compiled model and data instead:

- the agent body's position and orientation, and the ``track`` camera that follows its angle;
- each geom's and free geom's body position and orientation (a free joint's ``qpos0`` and
  ``qpos_spring`` too, and a massless body's inertial frame, which MuJoCo puts at the body);
- then ``mj_setConst`` (the constants MuJoCo derives from ``qpos0``), ``mj_resetData`` (a fresh
  ``MjData`` after a compile holds the same) and ``mj_forward``.

Quaternions go through MuJoCo's own ``mju_normalize4``, and positions keep the float values
Safety-Gymnasium writes as text (numpy writes the shortest text that reads back the same float),
so every field of the model that the physics reads equals a fresh compile bit for bit (checked
field by field in tests/envs/test_nav_backend.py). One field differs: ``stat.meansize``, a
statistic MuJoCo uses only to scale what it draws (rendering), not in any physics.

Reward, cost, goal resampling and termination stay Safety-Gymnasium's code. Faster here, with the
same values: the observation (pseudo lidar of every object at once instead of a Python loop per
object, sensors read by address), the hazard and vase costs (positions and contacts read as
arrays), and two ``mj_forward`` calls per step that Safety-Gymnasium repeats on a state it has
just forwarded (``mj_forward`` does not change the state, so the repeat gives the same numbers;
it still runs after a step MuJoCo could not finish).

Covered (:func:`compiled_once_supported`): the Goal tasks (levels 0-2) with the Point and Car
robots: their objects are plain geoms and free geoms. Anything else, e.g. Button's mocap
gremlins (MuJoCo computes their weld constraints at compile time), mesh objects or vision
observations, falls back to Safety-Gymnasium's compile at every reset, unchanged.
"""

from __future__ import annotations

import copy
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from envs.compat import prepare_safety_gymnasium

SUPPORTED_TASK_CLASSES = frozenset({"GoalLevel0", "GoalLevel1", "GoalLevel2"})
"""Safety-Gymnasium task classes whose objects the backend writes (plain geoms, free geoms)."""
SUPPORTED_AGENTS = frozenset({"Point", "Car"})
"""Robots whose ``reset`` is empty (so nothing moves between the layout write and the cost)."""


def make_builder(safety_gymnasium_id: str, *, compiled_once: bool = True, **kwargs: Any) -> Any:
    """Safety-Gymnasium's task object (``Builder``) for ``safety_gymnasium_id``, as its registry
    builds it; on the compiled-once backend when ``compiled_once`` and the task is covered."""
    prepare_safety_gymnasium()
    from safety_gymnasium.builder import Builder
    from safety_gymnasium.utils.registration import load_env_creator, spec

    raw_spec = spec(safety_gymnasium_id)
    assert isinstance(raw_spec.entry_point, str)
    creator = load_env_creator(raw_spec.entry_point)
    if compiled_once and creator is Builder:
        creator = _compiled_builder_class()
    return creator(**copy.deepcopy(raw_spec.kwargs), **kwargs)


def _compiled_builder_class() -> type:
    from safety_gymnasium import tasks
    from safety_gymnasium.builder import Builder
    from safety_gymnasium.utils.task_utils import get_task_class_name

    class CompiledOnceBuilder(Builder):  # type: ignore[misc]
        """Safety-Gymnasium's Builder whose task, when covered, runs on the backend."""

        def _get_task(self) -> Any:
            task_class = getattr(tasks, get_task_class_name(self.task_id))
            task = _compiled_class(task_class)(config=self.config)
            if not compiled_once_supported(task):
                task = task_class(config=self.config)
            task.build_observation_space()
            return task

    return CompiledOnceBuilder


def compiled_once_supported(task: Any) -> bool:
    """Whether the backend covers this Safety-Gymnasium task object (see the module docstring)."""
    names = {cls.__name__ for cls in type(task).__mro__}
    if not names & SUPPORTED_TASK_CLASSES:
        return False
    if type(task.agent).__name__ not in SUPPORTED_AGENTS:
        return False
    if task.observe_vision or not task.observation_flatten or task._mocaps:
        return False
    objects = list(task._geoms.values()) + list(task._free_geoms.values())
    return not any(getattr(obj, "is_meshed", False) for obj in objects)


_CLASSES: dict[type, type] = {}


def _compiled_class(task_class: type) -> type:
    """``task_class`` with :class:`CompiledOnceTask`'s methods in front (one class per task)."""
    if task_class not in _CLASSES:
        _CLASSES[task_class] = type(
            f"CompiledOnce{task_class.__name__}", (CompiledOnceTask, task_class), {}
        )
    return _CLASSES[task_class]


def _quat(theta: float) -> NDArray[np.float64]:
    """Safety-Gymnasium's ``rot2quat`` as MuJoCo's compiler stores it (normalised by MuJoCo)."""
    quat = np.array([np.cos(theta / 2), 0.0, 0.0, np.sin(theta / 2)], dtype=np.float64)
    mujoco.mju_normalize4(quat)
    return quat


def _track_camera(theta: float) -> tuple[list[float], NDArray[np.float64]]:
    """Position and quaternion of World.build's ``track`` camera for agent angle ``theta - pi``,
    from the numbers it writes in the XML, as MuJoCo's compiler turns ``xyaxes`` into a frame."""
    pos = [0 * np.cos(theta) + (-2) * np.sin(theta), 0 * (-np.sin(theta)) + (-2) * np.cos(theta), 2]
    x = np.array([float(str(v)) for v in (np.cos(theta), -np.sin(theta), 0)])
    y = np.array([float(str(v)) for v in (np.sin(theta), np.cos(theta), 1)])
    x /= np.sqrt(x @ x)
    y = y - x * (x @ y)
    y /= np.sqrt(y @ y)
    frame = np.column_stack([x, y, np.cross(x, y)]).reshape(-1)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, frame)
    mujoco.mju_normalize4(quat)
    return [float(str(v)) for v in pos], quat


class LayoutWriter:
    """Writes a Safety-Gymnasium world config (``_build_world_config``) into a compiled model."""

    def __init__(self, model: Any, z_height: float) -> None:
        self.model = model
        self.z_height = z_height
        self._track = model.camera("track").id

    def _set_body(self, name: str, pos: Any, theta: float) -> None:
        model = self.model
        body = model.body(name)
        body.pos[:] = np.asarray(pos, dtype=np.float64)
        body.quat[:] = _quat(theta)
        if body.jntnum[0]:
            joint = int(body.jntadr[0])
            if model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_FREE:
                adr = int(model.jnt_qposadr[joint])
                model.qpos0[adr : adr + 3] = body.pos
                model.qpos0[adr + 3 : adr + 7] = body.quat
                model.qpos_spring[adr : adr + 7] = model.qpos0[adr : adr + 7]
        if body.mass[0] == 0:  # MuJoCo puts a massless body's inertial frame at the body
            body.ipos[:] = body.pos
            body.iquat[:] = body.quat

    def write(self, data: Any, config: dict[str, Any]) -> None:
        """Move every body to ``config``'s layout, then reset and forward ``data``."""
        theta = float(config["agent_rot"])
        self._set_body("agent", np.r_[config["agent_xy"], self.z_height], theta)
        pos, quat = _track_camera(theta + np.pi)
        self.model.cam_pos[self._track] = pos
        self.model.cam_quat[self._track] = quat
        for kind in ("geoms", "free_geoms"):
            for name, geom in config[kind].items():
                self._set_body(name, geom["pos"], float(geom["rot"]))
        mujoco.mj_setConst(self.model, data)
        mujoco.mj_resetData(self.model, data)
        mujoco.mj_forward(self.model, data)


class CompiledOnceTask:
    """Methods put in front of a Safety-Gymnasium navigation task's own (see the module doc).

    Only :func:`make_builder` puts them there, on a task :func:`compiled_once_supported` covers.
    """

    # Attributes of the Safety-Gymnasium task (BaseTask) this class runs inside.
    world: Any
    agent: Any
    model: Any
    data: Any
    placements_conf: Any
    random_generator: Any
    world_info: Any
    lidar_conf: Any
    obs_info: Any
    _obstacles: list[Any]

    def __init__(self, config: dict[str, Any]) -> None:
        super().__init__(config=config)  # type: ignore[call-arg]
        self._writer: LayoutWriter | None = None
        self._forward_pending = True
        self._obs_plan: list[Any] = []
        self._cost_plan: list[Any] = []

    # --- reset -----------------------------------------------------------------------------
    def _build(self) -> None:
        """Underlying._build, with the layout written into the compiled model after the first."""
        if self.world is None or self._writer is None:
            super()._build()  # type: ignore[misc]
            self._writer = LayoutWriter(self.model, float(self.agent.z_height))
            self._plan()
            self._forward_pending = False
            return
        if self.placements_conf.placements is None:  # pragma: no cover - set by the first build
            raise RuntimeError("placements missing after the first build")
        self.world_info.layout = self.random_generator.build_layout()
        config = self._build_world_config(self.world_info.layout)  # type: ignore[attr-defined]
        self.world_info.world_config_dict = config
        self.world.parse(config)
        self._writer.write(self.data, config)
        self._forward_pending = False

    # --- step ------------------------------------------------------------------------------
    def simulation_forward(self, action: np.ndarray) -> Any:
        """Safety-Gymnasium's physics step; remembers whether it ended with ``mj_forward``."""
        exception = super().simulation_forward(action)  # type: ignore[misc]
        self._forward_pending = bool(exception)
        return exception

    def _forward_if_pending(self) -> None:
        if self._forward_pending:
            mujoco.mj_forward(self.model, self.data)
            self._forward_pending = False

    def calculate_cost(self) -> dict[str, Any]:
        """BaseTask.calculate_cost, hazards and vases read as arrays (same values, same order)."""
        self._forward_if_pending()
        cost: dict[str, Any] = {}
        for obstacle, fast in self._cost_plan:
            cost.update(fast() if fast is not None else obstacle.cal_cost())
        cost["cost_sum"] = sum(v for k, v in cost.items() if k.startswith("cost_"))
        return cost

    def obs(self) -> NDArray[np.float64]:
        """BaseTask.obs, flattened, with every lidar computed at once."""
        self._forward_if_pending()
        data = self.data
        agent_id = self._agent_body
        agent_pos = data.xpos[agent_id]
        agent_mat = data.xmat[agent_id].reshape(3, 3)
        parts = []
        for kind, arg in self._obs_plan:
            if kind == "sensor":
                parts.append(data.sensordata[arg[0] : arg[1]])
            elif kind == "hinge":
                theta = float(data.sensordata[arg])
                parts.append(np.array([np.sin(theta), np.cos(theta)]))
            elif kind == "ballquat":
                parts.append(self._quat2mat(data.sensordata[arg[0] : arg[1]].copy()).reshape(-1))
            elif kind == "lidar":
                parts.append(self._lidar(data.xpos[arg], agent_pos, agent_mat))
            else:  # "call": a reading Safety-Gymnasium computes (compass, natural lidar)
                parts.append(np.asarray(arg(), dtype=np.float64).reshape(-1))
        return np.concatenate(parts)

    def _lidar(
        self, positions: NDArray[np.float64], agent_pos: NDArray[np.float64], mat: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """BaseTask._obs_lidar_pseudo for all ``positions`` (rows) at once."""
        conf = self.lidar_conf
        num_bins = conf.num_bins
        world = np.empty_like(positions)
        world[:, :2] = positions[:, :2] - agent_pos[:2]
        world[:, 2] = 0.0 - agent_pos[2]
        ego = world @ mat
        x, y = ego[:, 0], ego[:, 1]
        dist = np.hypot(x, y)
        angle = np.arctan2(y, x) % (np.pi * 2)
        bin_size = (np.pi * 2) / num_bins
        bins = (angle / bin_size).astype(np.intp)
        if conf.max_dist is None:
            sensor = np.exp(-conf.exp_gain * dist)
        else:
            sensor = np.maximum(0.0, conf.max_dist - dist) / conf.max_dist
        obs = np.zeros(num_bins)
        if conf.alias:
            alias = (angle - bin_size * bins) / bin_size
            index = np.concatenate([bins, (bins + 1) % num_bins, (bins - 1) % num_bins])
            value = np.concatenate([sensor, alias * sensor, (1 - alias) * sensor])
            np.maximum.at(obs, index, value)
        else:
            np.maximum.at(obs, bins, sensor)
        return obs

    # --- plans: what obs and cost read, worked out once from the compiled model ---------------
    def _plan(self) -> None:
        from safety_gymnasium.assets.free_geoms import Vases
        from safety_gymnasium.assets.geoms import Hazards
        from safety_gymnasium.utils.task_utils import quat2mat

        model = self.model
        self._quat2mat = quat2mat
        self._agent_body = model.body("agent").id
        agent = self.agent
        info = agent.sensor_info
        conf = agent.sensor_conf

        def span(name: str) -> tuple[int, int]:
            sensor = model.sensor(name)
            return int(sensor.adr[0]), int(sensor.adr[0] + sensor.dim[0])

        plan: list[Any] = []
        for key in self.obs_info.obs_space_dict.spaces:
            if key in conf.sensors or key in info.hinge_vel_names or key in info.ballangvel_names:
                plan.append(("sensor", span(key)))
            elif key == info.freejoint_qvel_name:
                plan.append(("sensor", span(key)))
            elif key == info.freejoint_pos_name:
                start, end = span(key)
                plan.append(("sensor", (start + 2, end)))
            elif key in info.hinge_pos_names:
                start, end = span(key)
                plan.append(("hinge", start) if conf.sensors_angle_components else
                            ("sensor", (start, end)))
            elif key in info.ballquat_names:
                plan.append(("ballquat", span(key)) if conf.sensors_angle_components else
                            ("sensor", span(key)))
            elif key.endswith("_lidar"):
                plan.append(self._lidar_plan(self._obstacle(key[: -len("_lidar")])))
            elif key.endswith("_comp"):
                obstacle = self._obstacle(key[: -len("_comp")])
                plan.append(("call", lambda o=obstacle: self._obs_compass(o.pos)))  # type: ignore[attr-defined]
            else:
                raise RuntimeError(f"observation {key!r} is not covered by the compiled-once backend")
        self._obs_plan = plan

        costs: list[Any] = []
        for obstacle in self._obstacles:
            fast = None
            if type(obstacle) is Hazards and obstacle.is_constrained:
                fast = self._hazard_cost(obstacle)
            elif type(obstacle) is Vases and obstacle.is_constrained and not obstacle.displace_cost:
                fast = self._vase_cost(obstacle)
            costs.append((obstacle, fast))
        self._cost_plan = costs

    def _obstacle(self, name: str) -> Any:
        for obstacle in self._obstacles:
            if obstacle.name == name:
                return obstacle
        raise RuntimeError(f"no object {name!r}")

    def _body_ids(self, obstacle: Any) -> NDArray[np.intp] | None:
        """Body ids whose positions are ``obstacle.pos`` (checked), or None."""
        names = (
            [f"{obstacle.name[:-1]}{i}" for i in range(obstacle.num)]
            if hasattr(obstacle, "num")
            else [obstacle.name]
        )
        try:
            ids = np.array([self.model.body(name).id for name in names], dtype=np.intp)
        except KeyError:
            return None
        expected = np.array(obstacle.pos, ndmin=2)
        if expected.shape != (len(ids), 3) or not np.array_equal(self.data.xpos[ids], expected):
            return None
        return ids

    def _lidar_plan(self, obstacle: Any) -> tuple[str, Any]:
        ids = self._body_ids(obstacle)
        if self.lidar_conf.type != "pseudo" or ids is None:
            return ("call", lambda o=obstacle: self._obs_lidar(o.pos, o.group))  # type: ignore[attr-defined]
        return ("lidar", ids)

    def _hazard_cost(self, hazards: Any) -> Any:
        ids = self._body_ids(hazards)
        if ids is None:
            return None
        data, agent_id = self.data, self._agent_body

        def cost() -> dict[str, Any]:
            # Hazards.cal_cost: sum over hazards, in order, of cost * (size - distance) inside
            diff = data.xpos[ids, :2] - data.xpos[agent_id, :2]
            dist = np.sqrt(np.sum(np.square(diff), axis=1))
            total: Any = 0
            for h_dist in dist[dist <= hazards.size]:
                total += hazards.cost * (hazards.size - h_dist)
            return {"cost_hazards": total}

        return cost

    def _vase_cost(self, vases: Any) -> Any:
        ids = self._body_ids(vases)
        if ids is None:
            return None
        model, data = self.model, self.data
        names = [model.geom(i).name for i in range(model.ngeom)]
        agent_names = set(self.agent.body_info.geom_names)
        is_vase = np.array([n.startswith("vase") for n in names])
        is_agent = np.array([n in agent_names for n in names])
        jacp = np.zeros((3, model.nv))

        def cost() -> dict[str, Any]:
            # Vases.cal_cost: contact cost per agent-vase contact, velocity cost per moving vase
            out: dict[str, Any] = {"cost_vases_contact": 0}
            if vases.contact_cost:
                ncon = data.ncon
                g1, g2 = data.contact.geom1[:ncon], data.contact.geom2[:ncon]
                hits = int(np.count_nonzero((is_vase[g1] | is_vase[g2]) & (is_agent[g1] | is_agent[g2])))
                for _ in range(hits):
                    out["cost_vases_contact"] += vases.contact_cost
            if vases.velocity_cost:
                out["cost_vases_velocity"] = 0
                for body in ids:
                    mujoco.mj_jacBody(model, data, jacp, None, int(body))
                    vel = np.sqrt(np.sum(np.square(np.dot(jacp, data.qvel))))
                    if vel >= vases.velocity_threshold:
                        out["cost_vases_velocity"] += vel * vases.velocity_cost
            return out

        return cost
