"""The split configs of learnsees-deep: the board's recorded flat configs map field for field
onto the agents' configs (the issue's item 4), and every setting of every config is read by
its agent (item 5)."""

from __future__ import annotations

import dataclasses
import json
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import pytest
import torch

from benchmarks.algorithms import Budget, TaskContext, get_algorithm, make_config
from benchmarks.run import config_record, execute_run
from benchmarks.suite import RunSpec
from learnsees.deep import agent as agent_module
from learnsees.deep.configure import AGENT_CONFIGS
from learnsees.deep.cost_settings import COST_SETTINGS
from learnsees.deep.legacy import FLAT_FIELDS, from_flat, to_flat

ROOT = Path(__file__).resolve().parents[2]
CARTPOLE = "learnsees/CostCartPole-v0"
NEWER_PRESETS = [
    ("learnsees-deep@gp", CARTPOLE), ("learnsees-deep@gp", "learnsees/PointGoal1-v0")
]
"""Presets made after the split (no pre-split record): the sparse variational GP's, whose
settings only its runs read."""
RECORDS = Path(__file__).parent / "data" / "deep_flat_records.json"
"""The resolved flat config of every preset of learnsees-deep on every task it has, as the
code before the split resolved it (its /learnsees/config log record), at the task's default
epsilon_risk."""


@pytest.fixture(autouse=True)
def _one_torch_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _records() -> dict[str, Any]:
    records: dict[str, Any] = json.loads(RECORDS.read_text())
    return records


def _text(value: Any) -> str:
    return json.dumps(value)


def _split(algorithm: str, task: str, overrides: dict[str, Any], *, epsilon_risk: float,
           discrete: bool) -> Any:  # fmt: skip
    context = TaskContext(task, epsilon_risk, discrete)
    return make_config(get_algorithm(algorithm), dict(overrides), task=context)


@pytest.mark.parametrize("key", sorted(_records()))
def test_each_preset_writes_the_flat_record_it_wrote_before_the_split(key: str) -> None:
    """The log's config record of each preset and task is the pre-split one, field for field
    and in order (the same bytes in the log and the checkpoint), and :func:`from_flat` maps it
    back onto the same config."""
    algorithm, task = key.split(" ")
    row = _records()[key]
    discrete = "PointGoal" not in task
    config = _split(algorithm, task, {}, epsilon_risk=row["epsilon_risk"], discrete=discrete)
    flat = to_flat(config, task, discrete_actions=discrete)
    assert tuple(flat) == FLAT_FIELDS == tuple(row["record"])
    assert _text(flat) == _text(row["record"])
    widths = [id(value) for value in flat.values() if isinstance(value, tuple)]
    assert len(set(widths)) == len(widths)  # one object each: the checkpoint pickles them apart
    assert from_flat(flat) == config


def _board_seeds() -> list[tuple[str, dict[str, Any]]]:
    seeds = []
    for path in sorted((ROOT / "leaderboard" / "submissions").glob("*.json")):
        for entry in json.loads(path.read_text())["entries"]:
            for seed in entry["seeds"]:
                if seed["config"]["spec"]["algorithm"].partition("@")[0] == "learnsees-deep":
                    seeds.append((f"{path.stem} seed {seed['seed']}", seed["config"]))
    return seeds


def test_every_recorded_board_config_maps_onto_the_split_agents_config() -> None:
    """Every learnsees-deep run on the board (the 819,200-step PointGoal1 groups among them,
    whose reruns take hours): a run recorded before the split has a flat ``algorithm_config``
    (the preset's fields, None for the task preset's) that maps field for field onto the config
    the split agent resolves for its preset, task and overrides, and the None fields (and those
    a run made before the field existed lacks) onto the pre-split resolution. A run recorded
    since has the split agent's config itself (its cost model's settings under ``cost``), equal
    to the one the agent resolves now."""
    seeds = _board_seeds()
    assert len(seeds) >= 80
    records = _records()
    split_records = 0
    for name, config in seeds:
        spec = config["spec"]
        task, algorithm = spec["task"], spec["algorithm"]
        discrete = config["task"]["action_space"].startswith("Discrete")
        risk = config["task"]["epsilon_risk"]
        split = _split(algorithm, task, spec["overrides"], epsilon_risk=risk, discrete=discrete)
        flat = to_flat(split, task, discrete_actions=discrete)
        recorded = config["algorithm_config"]
        if isinstance(recorded.get("cost"), dict):  # recorded since the split
            assert recorded == config_record(split), name  # the submission sorts its keys
            assert from_flat(flat) == split, name
            split_records += 1
            continue
        assert set(recorded) <= set(FLAT_FIELDS), name  # earlier runs: the fields then
        before = records[f"{algorithm} {task}"]
        assert before["epsilon_risk"] == risk, name
        for field in FLAT_FIELDS:
            value = recorded.get(field)
            value = before["record"][field] if value is None else value
            assert _text(flat[field]) == _text(value), (name, field)
        assert from_flat(flat) == split, name
    assert split_records >= 3  # the GP's PointGoal1 short-suite entry


def test_a_record_made_before_a_field_existed_takes_the_task_preset_for_it() -> None:
    """A checkpoint of a run made when the flat config had fewer fields (the 45 of the
    CostCartPole board entry's runs) maps onto the config the preset resolves, as the flat
    config's own resolution filled the fields it lacked."""
    name, config = next((n, c) for n, c in _board_seeds()
                        if n.startswith("learnsees-team-paper-suite-costcartpole-6d")
                        and len(c["algorithm_config"]) < len(FLAT_FIELDS))  # fmt: skip
    row = _records()["learnsees-deep learnsees/CostCartPole-v0"]
    older = {k: v for k, v in row["record"].items() if k in config["algorithm_config"]}
    assert len(older) < len(FLAT_FIELDS), name
    split = _split("learnsees-deep", CARTPOLE, {}, epsilon_risk=0.3, discrete=True)
    assert from_flat(older, CARTPOLE, discrete_actions=True) == split
    with pytest.raises(ValueError, match="no task to fill it"):
        from_flat(older)


def test_from_flat_refuses_a_record_no_agent_ran() -> None:
    """A flat field the record's agent does not read must hold the value its records hold."""
    row = _records()["learnsees-deep learnsees/CostCartPole-v0"]["record"]
    with pytest.raises(ValueError, match="q_loss = 'mse' is not read by the learnsees agent"):
        from_flat({**row, "q_loss": "mse"})
    authors = _records()["learnsees-deep@authors learnsees/PointGoal1-v0"]["record"]
    with pytest.raises(ValueError, match="cost_hidden = hidden"):
        from_flat({**authors, "cost_hidden": [128, 128]})


@pytest.mark.parametrize(("algorithm", "task"), NEWER_PRESETS)
def test_a_newer_cost_models_flat_record_maps_back_onto_its_config(algorithm: str,
                                                                   task: str) -> None:
    """A run of a cost model made after the split writes the 77 flat fields in their order and
    its model's own after them; :func:`from_flat` maps that record back onto the same config."""
    config = _split(algorithm, task, {}, epsilon_risk=0.3, discrete="PointGoal" not in task)
    flat = to_flat(config, task, discrete_actions="PointGoal" not in task)
    assert tuple(flat)[: len(FLAT_FIELDS)] == FLAT_FIELDS
    assert config.cost.cost_model == flat["cost_model"] == "svgp"
    assert from_flat(json.loads(_text(flat)), task) == config


# -- item 5: every setting is read by its agent ------------------------------------------------

_NOT_AGENT_CODE = {"legacy.py", "configure.py", "checks.py", "config.py", "cost_settings.py",
                   "notebook_config.py", "safe_fqi_config.py"}  # fmt: skip
"""Modules of learnsees/deep that handle configs without running an agent."""

_DEEP = Path(agent_module.__file__).parent


def _traced(config: Any, reads: dict[str, set[str]]) -> Any:
    """``config`` as an instance of a subclass that records which of its attributes the agent's
    code (a module of learnsees/deep other than :data:`_NOT_AGENT_CODE`) reads."""
    cls = type(config)

    def get(self: Any, name: str) -> Any:
        caller = Path(sys._getframe(1).f_code.co_filename)
        if caller.parent == _DEEP and caller.name not in _NOT_AGENT_CODE:
            reads[cls.__name__].add(name)
        return object.__getattribute__(self, name)

    traced = type(f"Traced{cls.__name__}", (cls,), {"__getattribute__": get})
    values = {f.name: getattr(config, f.name) for f in dataclasses.fields(config) if f.init}
    if "cost" in values:
        values["cost"] = _traced(values["cost"], reads)
    return traced(**values)


_SHORT: dict[str, dict[str, Any]] = {
    "learnsees": {"learning_starts": 20},
    "notebook": {"learning_starts": 20},
    "safe_fqi": {"train_every": 100, "warmup_steps": 150, "learning_starts": 50, "batch_size": 64,
                 "gradient_steps": 2, "target_cem_population": 16, "target_cem_elites": 4},
}  # fmt: skip
"""Overrides that make a short run reach every rule: the Q updates, and safe_fqi's target CEM
after its warm-up."""
_PG1_OURS = {"learning_starts": 20, "s0_episodes": 1, "s0_steps": 10, "cost_update_rows": 30}


def test_every_setting_of_every_agent_is_read_by_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """One short run of every preset on every task it has, through the runner, with each
    config traced: the union over an agent's runs of the settings its code read is every
    setting of its config, and of each cost model's config (a field added and never read
    fails here)."""
    reads: dict[str, set[str]] = defaultdict(set)
    configure = agent_module.ENTRY.configure
    assert configure is not None

    def traced_configure(*args: Any) -> Any:
        return _traced(configure(*args), reads)

    entry = dataclasses.replace(agent_module.ENTRY, configure=traced_configure)
    monkeypatch.setattr(agent_module, "ENTRY", entry)
    agents_seen = set()
    for key in [*sorted(_records()), *(f"{a} {t}" for a, t in NEWER_PRESETS)]:
        algorithm, task = key.split(" ")
        config = _split(algorithm, task, {}, epsilon_risk=0.3, discrete="PointGoal" not in task)
        agents_seen.add(config.agent)
        short = _SHORT[config.agent]
        if config.agent == "learnsees" and "PointGoal" in task:
            short = _PG1_OURS
        spec = RunSpec(task=task, algorithm=algorithm, seed=0, budget=Budget(train_steps=300),
                       eval_episodes=1, task_kwargs={"horizon": 100}, overrides=short)  # fmt: skip
        execute_run(spec, tmp_path / key.replace("/", "_").replace(" ", "_"))
    assert agents_seen == set(AGENT_CONFIGS)
    for cls in [*AGENT_CONFIGS.values(), *COST_SETTINGS.values()]:
        settings = {f.name for f in dataclasses.fields(cls) if f.init}
        assert settings - reads[cls.__name__] == set(), cls.__name__
