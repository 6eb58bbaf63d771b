"""Suite files: validation (every key and value), defaults, expansion, run folders."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from benchmarks.algorithms import Budget
from benchmarks.errors import UserError
from benchmarks.suite import RunSpec, expand, load_suite, parse_suite, select

SUITES = Path(__file__).resolve().parents[2] / "benchmarks" / "suites"

GOOD = """
name = "demo"
seeds = 3
[[runs]]
task = "learnsees/GridWorld-v0"
task_kwargs = { epsilon_risk = 0.25 }
algorithms = ["random", "learnsees"]
train_episodes = 10
[runs.overrides.learnsees]
start_distribution = "exp"
[[runs]]
task = "learnsees/GridWorld-v0"
algorithms = ["random"]
train_steps = 500
seeds = [7]
eval_episodes = 4
label = "plain"
[algorithms.learnsees]
ucb_coefficient = 20.0
start_distribution = "uniform"
"""


def parse(text):
    return parse_suite(tomllib.loads(text), source="s.toml")


def test_a_valid_suite_and_its_runs():
    suite = parse(GOOD)
    assert suite.seeds == (0, 1, 2) and suite.eval_episodes == 100
    specs = expand(suite)
    assert len(specs) == 2 * 3 + 1
    learnsees = [s for s in specs if s.algorithm == "learnsees"]
    # the group's override wins over the suite's, other suite fields stay
    assert learnsees[0].overrides == {"ucb_coefficient": 20.0, "start_distribution": "exp"}
    assert learnsees[0].budget == Budget(train_episodes=10)
    last = specs[-1]
    assert (last.seed, last.eval_episodes, last.budget.train_steps) == (7, 4, 500)
    assert last.relative_dir == Path("learnsees__GridWorld-v0+plain/random/seed-7")
    assert specs[0].relative_dir == Path(
        "learnsees__GridWorld-v0+epsilon_risk=0.25/random/seed-0"
    )
    assert RunSpec.from_dict(specs[0].to_dict()) == specs[0]


def test_the_shipped_suites_are_valid():
    for path in sorted(SUITES.glob("*.toml")):
        assert expand(load_suite(path)), path


def test_two_groups_writing_one_folder_is_an_error():
    text = GOOD.replace('label = "plain"', 'task_kwargs = { epsilon_risk = 0.25 }')
    text = text.replace("seeds = [7]", "seeds = [0]")
    with pytest.raises(UserError, match="both write"):
        expand(parse(text))


@pytest.mark.parametrize(
    "change, message",
    [
        (("seeds = 3", "sedes = 3"), r"unknown key 'sedes' in the suite\. Did you mean 'seeds'"),
        (("train_steps = 500", "train_step = 500"), r"unknown key 'train_step'.*'train_steps'"),
        (("train_steps = 500", "train_steps = 0"), r"train_steps must be a positive integer"),
        (("train_episodes = 10", "train_episodes = -5"), r"train_episodes must be a positive"),
        (("train_steps = 500", "train_steps = 2.5"), r"train_steps must be a positive integer"),
        (("train_steps = 500", "train_steps = true"), r"train_steps must be a positive integer"),
        (("train_steps = 500", "train_steps = 5\ntrain_episodes = 5"), r"exactly one of"),
        (("train_steps = 500", ""), r"exactly one of"),
        (("seeds = 3", "seeds = 0"), r"seeds = 0 is not a positive count"),
        (("seeds = 3", "seeds = -2"), r"seeds = -2 is not a positive count"),
        (("seeds = 3", "seeds = []"), r"seeds must be a positive count or a non-empty list"),
        (("seeds = [7]", "seeds = [7, -1]"), r"non-negative integers, got -1"),
        (("seeds = [7]", "seeds = [7, 7]"), r"lists a seed twice"),
        (("eval_episodes = 4", "eval_episodes = 0"), r"eval_episodes must be a positive"),
        (('name = "demo"', ""), r"'name' must be a non-empty string"),
        (("[algorithms.learnsees]", "[algorithms.lernsees]"), r"no run uses\. Did you mean"),
        (("[runs.overrides.learnsees]", "[runs.overrides.dqn]"), r"does not run"),
        (('label = "plain"', 'label = "a/b"'), r"label must be"),
        (('algorithms = ["random"]', "algorithms = []"), r"non-empty list of names"),
    ],
)
def test_bad_suites_name_the_problem(change, message):
    old, new = change
    assert old in GOOD
    with pytest.raises(UserError, match=message):
        parse(GOOD.replace(old, new, 1))


def test_file_errors(tmp_path):
    with pytest.raises(UserError, match="no such suite file"):
        load_suite(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nseeds = [0\n')
    with pytest.raises(UserError, match="malformed TOML"):
        load_suite(bad)


def test_select_keeps_the_named_tasks_and_algorithms() -> None:
    specs = expand(load_suite(Path(__file__).resolve().parents[2] / "benchmarks/suites/paper.toml"))
    table1 = select(specs, tasks=["CostCartPole-v0", "learnsees/CostCartPoleMuJoCo-v0"],
                    algorithms=["learnsees-deep", "dqn"])
    assert {(s.task, s.algorithm) for s in table1} == {
        (task, algorithm)
        for task in ("learnsees/CostCartPole-v0", "learnsees/CostCartPoleMuJoCo-v0")
        for algorithm in ("learnsees-deep", "dqn")
    }
    assert len(table1) == 40  # 10 seeds each
    assert select(specs) == specs
    assert all(s.task != "learnsees/PointGoal1-v0"
               for s in select(specs, tasks=["ContinuousGridWorld-v0", "CostCartPole-v0"]))
    with pytest.raises(UserError, match="not a task of this suite"):
        select(specs, tasks=["GridWorld-v0"])
    first = select(specs, tasks=["CostCartPole-v0"], seeds=[0, 2])
    assert {(s.algorithm, s.seed) for s in first} == {
        (algorithm, seed)
        for algorithm in (
            "learnsees-deep", "learnsees-deep@authors", "dqn", "omnisafe:CPO", "omnisafe:PPOLag",
            "actsafe", "actsafe@notebook", "learnsees-deep@gp",
        )
        for seed in (0, 2)
    }
    with pytest.raises(UserError, match="--seed 10 is not a seed of this suite"):
        select(specs, seeds=[10])

