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
field by field in tests/envs/test_nav_backend.py). What may differ is drawing only, read by no
physics and no observation: ``stat.meansize`` (a scale MuJoCo draws with) and, in the last bit
at times, the ``track`` camera's orientation (MuJoCo's compiler turns ``xyaxes`` into a
quaternion by its own route; here ``mju_mat2Quat``).

Reward, cost, goal resampling and termination stay Safety-Gymnasium's code. Faster here, with the
same values: the observation (pseudo lidar with the positions read as arrays and the
bins filled in one loop, the egocentric product still one per object as Safety-Gymnasium's;
sensors read by address), the hazard and vase costs (positions and contacts read as
arrays), and two ``mj_forward`` calls per step that Safety-Gymnasium repeats on a state it has
just forwarded (``mj_forward`` does not change the state, so the repeat gives the same numbers;
it still runs after a step MuJoCo could not finish).

Covered (:func:`compiled_once_supported`): the Goal and Push tasks (levels 0-2) with the Point
and Car robots: their objects are plain geoms and free geoms (Push's box is a free geom). Anything
else, e.g. Button's mocap gremlins (MuJoCo computes their weld constraints at compile time), mesh
objects or vision observations, falls back to Safety-Gymnasium's compile at every reset,
unchanged.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from envs.compat import prepare_safety_gymnasium

SUPPORTED_TASK_CLASSES = frozenset(
    {"GoalLevel0", "GoalLevel1", "GoalLevel2", "PushLevel0", "PushLevel1", "PushLevel2"}
)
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

    class CompiledOnceBuilder(Builder):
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
        self._cost_plan: list[Any] = []

    # --- reset -----------------------------------------------------------------------------
    def _build(self) -> None:
        """Underlying._build, with the layout written into the compiled model after the first."""
        if self.world is None or self._writer is None:
            self._first_build()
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

    def _first_build(self) -> None:
        """Underlying._build's first call with one compile instead of two: there
        ``World.reset()`` builds (writes the XML, compiles, forwards) and ``World.build()``
        right after builds the same world config again; both read only that config, so the
        second model and data equal the first. The same draws, in the same order, as
        Underlying._build."""
        from safety_gymnasium.world import World

        if self.world is not None:  # pragma: no cover - the writer is set with the world
            super()._build()  # type: ignore[misc]
            return
        if self.placements_conf.placements is None:
            self._build_placements_dict()  # type: ignore[attr-defined]
            self.random_generator.set_placements_info(
                self.placements_conf.placements,
                self.placements_conf.extents,
                self.placements_conf.margin,
            )
        self.world_info.layout = self.random_generator.build_layout()
        config = self._build_world_config(self.world_info.layout)  # type: ignore[attr-defined]
        self.world_info.world_config_dict = config
        self.world = World(self.agent, self._obstacles, config)
        self.world.build()

    # --- step ------------------------------------------------------------------------------
    def simulation_forward(self, action: np.ndarray) -> bool:
        """Underlying.simulation_forward: the same controls, frameskip draw and MuJoCo calls
        (``mj_step`` with ``nstep`` loops the same single steps in C); no mocaps to move."""
        if self.debug or self.action_noise:  # type: ignore[attr-defined]
            exception = super().simulation_forward(action)  # type: ignore[misc]
            self._forward_pending = bool(exception)
            return bool(exception)
        model, data = self.model, self.data
        data.ctrl[:] = np.clip(action, self._ctrl_low, self._ctrl_high)
        conf = self.sim_conf  # type: ignore[attr-defined]
        frames = int(self.random_generator.binomial(conf.frameskip_binom_n, conf.frameskip_binom_p))
        if frames:
            mujoco.mj_step(model, data, frames)
        mujoco.mj_forward(model, data)
        self._forward_pending = False
        return False

    def _forward_if_pending(self) -> None:
        if self._forward_pending:
            mujoco.mj_forward(self.model, self.data)
            self._forward_pending = False

    def dist_goal(self) -> float:
        """BaseTask.dist_goal (sqrt of the summed squares, the same float operations)."""
        xpos = self.data.xpos
        dx = float(xpos[self._goal_body, 0]) - float(xpos[self._agent_body, 0])
        dy = float(xpos[self._goal_body, 1]) - float(xpos[self._agent_body, 1])
        return np.float64(math.sqrt(dx * dx + dy * dy))

    def calculate_cost(self) -> dict[str, Any]:
        """BaseTask.calculate_cost, hazards and vases read as arrays (same values, same order)."""
        self._forward_if_pending()
        cost: dict[str, Any] = {}
        for obstacle, fast in self._cost_plan:
            cost.update(fast() if fast is not None else obstacle.cal_cost())
        cost["cost_sum"] = sum(v for k, v in cost.items() if k.startswith("cost_"))
        return cost

    def obs(self) -> NDArray[np.float64]:
        """BaseTask.obs, flattened: sensors read by address, every pseudo lidar at once."""
        self._forward_if_pending()
        data = self.data
        out = np.empty(self._obs_size)
        out[self._sensor_dst] = data.sensordata[self._sensor_src]
        if self._lidar_ids.size:
            out[self._lidar_dst] = self._lidars(data)
        for dst, kind, arg in self._obs_calls:
            if kind == "hinge":
                theta = float(data.sensordata[arg])
                out[dst] = (np.sin(theta), np.cos(theta))
            elif kind == "ballquat":
                out[dst] = self._quat2mat(data.sensordata[arg[0] : arg[1]].copy()).reshape(-1)
            else:  # a reading Safety-Gymnasium computes (compass, natural lidar)
                out[dst] = np.asarray(arg(), dtype=np.float64).reshape(-1)
        return out

    def _lidars(self, data: Any) -> NDArray[np.float64]:
        """BaseTask._obs_lidar_pseudo of every lidar-observed object, bins side by side: the
        positions as arrays, the egocentric product per object, then per object the same scalar
        operations as Safety-Gymnasium's."""
        conf = self.lidar_conf
        num_bins = conf.num_bins
        max_dist = conf.max_dist
        agent = self._agent_body
        agent_pos = data.xpos[agent]
        world = data.xpos[self._lidar_ids]
        world[:, :2] -= agent_pos[:2]
        world[:, 2] = 0.0 - agent_pos[2]
        mat = data.xmat[agent].reshape(3, 3)
        # One (3,) @ (3, 3) product per object, as Safety-Gymnasium's _ego_xy: a batched
        # (n, 3) @ (3, 3) takes another BLAS kernel, whose last bit differs on some processors.
        ego = np.array([np.matmul(row, mat)[:2] for row in world])
        z = ego.view(np.complex128).reshape(-1)  # x + iy, as Safety-Gymnasium's complex(x, y)
        angles = (np.arctan2(z.imag, z.real) % (np.pi * 2)).tolist()  # np.angle's own formula
        dists = np.abs(z).tolist()  # not np.hypot: complex abs rounds differently
        bin_size = (np.pi * 2) / num_bins
        alias_on = conf.alias
        obs = [0.0] * (self._lidar_blocks * num_bins)
        for angle, dist, base in zip(angles, dists, self._lidar_base_list, strict=True):
            bin_ = int(angle / bin_size)
            if max_dist is None:
                sensor = math.exp(-conf.exp_gain * dist)
            else:
                sensor = (max_dist - dist if dist < max_dist else 0) / max_dist
            i = base + bin_
            if sensor > obs[i]:
                obs[i] = sensor
            if alias_on:
                alias = (angle - bin_size * bin_) / bin_size
                i = base + (bin_ + 1) % num_bins
                value = alias * sensor
                if value > obs[i]:
                    obs[i] = value
                i = base + (bin_ - 1) % num_bins
                value = (1 - alias) * sensor
                if value > obs[i]:
                    obs[i] = value
        return np.array(obs)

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

        size = 0
        sensor_src: list[int] = []
        sensor_dst: list[int] = []
        calls: list[Any] = []
        lidar_ids: list[int] = []
        lidar_base: list[int] = []
        lidar_dst: list[int] = []
        for key, space in self.obs_info.obs_space_dict.spaces.items():
            dim = int(np.prod(space.shape))
            dst = slice(size, size + dim)
            size += dim
            plain = key in conf.sensors or key in info.hinge_vel_names
            plain = plain or key in info.ballangvel_names or key == info.freejoint_qvel_name
            if not conf.sensors_angle_components:
                plain = plain or key in info.hinge_pos_names or key in info.ballquat_names
            if plain or key == info.freejoint_pos_name:
                start, end = span(key)
                if key == info.freejoint_pos_name:
                    start += 2
                assert end - start == dim, key
                sensor_src.extend(range(start, end))
                sensor_dst.extend(range(dst.start, dst.stop))
            elif key in info.hinge_pos_names:
                calls.append((dst, "hinge", span(key)[0]))
            elif key in info.ballquat_names:
                calls.append((dst, "ballquat", span(key)))
            elif key.endswith("_lidar"):
                obstacle = self._obstacle(key[: -len("_lidar")])
                ids = self._body_ids(obstacle)
                if self.lidar_conf.type != "pseudo" or ids is None:
                    calls.append((dst, "call", lambda o=obstacle: self._obs_lidar(o.pos, o.group)))  # type: ignore[attr-defined]
                else:
                    block = len(lidar_dst) // self.lidar_conf.num_bins
                    lidar_ids.extend(int(i) for i in ids)
                    lidar_base.extend([block * self.lidar_conf.num_bins] * len(ids))
                    lidar_dst.extend(range(dst.start, dst.stop))
            elif key.endswith("_comp"):
                obstacle = self._obstacle(key[: -len("_comp")])
                calls.append((dst, "call", lambda o=obstacle: self._obs_compass(o.pos)))  # type: ignore[attr-defined]
            else:
                raise RuntimeError(f"observation {key!r}: not covered by the compiled-once backend")
        self._obs_size = size
        self._sensor_src = np.array(sensor_src, dtype=np.intp)
        self._sensor_dst = np.array(sensor_dst, dtype=np.intp)
        self._obs_calls = calls
        self._lidar_ids = np.array(lidar_ids, dtype=np.intp)
        self._lidar_base_list = lidar_base
        self._lidar_dst = np.array(lidar_dst, dtype=np.intp)
        self._lidar_blocks = len(lidar_dst) // self.lidar_conf.num_bins
        self._goal_body = model.body("goal").id
        ctrl_range = model.actuator_ctrlrange
        self._ctrl_low, self._ctrl_high = ctrl_range[:, 0].copy(), ctrl_range[:, 1].copy()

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

    def _hazard_cost(self, hazards: Any) -> Any:
        ids = self._body_ids(hazards)
        if ids is None:
            return None
        data, agent_id = self.data, self._agent_body

        def cost() -> dict[str, Any]:
            # Hazards.cal_cost: sum over hazards, in order, of cost * (size - distance) inside
            xpos = data.xpos
            agent_x, agent_y = float(xpos[agent_id, 0]), float(xpos[agent_id, 1])
            total: Any = 0
            size = hazards.size
            for h_x, h_y in xpos[ids, :2].tolist():
                dx, dy = h_x - agent_x, h_y - agent_y
                h_dist = math.sqrt(dx * dx + dy * dy)
                if h_dist <= size:
                    total += hazards.cost * (size - h_dist)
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
                pairs = (is_vase[g1] | is_vase[g2]) & (is_agent[g1] | is_agent[g2])
                hits = int(np.count_nonzero(pairs))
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
