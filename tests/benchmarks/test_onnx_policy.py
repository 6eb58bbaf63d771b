"""``policy.onnx``: each torch-based algorithm's final policy as an ONNX model, its actions the
torch policy's, its re-evaluation the run's summary, and ``verify --onnx`` importing nothing
of the algorithm. Real runs with tiny budgets on the real tasks."""

from __future__ import annotations

import functools
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import onnx
import pytest
import torch
from bench_cli import bench as bench_here
from mcap.reader import make_reader
from onnx import numpy_helper

from benchmarks import onnx_policy, open_run
from benchmarks.algorithms import Budget, get_algorithm
from benchmarks.onnx_replay import replay
from benchmarks.run import execute_run, make_task
from benchmarks.suite import RunSpec
from benchmarks.topics import STEP_TOPIC
from benchmarks.verify import EVAL_METRICS, reevaluate

ROOT = Path(__file__).resolve().parents[2]
_SCRIPT = Path(sys.executable).parent / "learnsees-bench"
BENCH = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "benchmarks.cli"]
CARTPOLE = "learnsees/CostCartPole-v0"
OBSERVATIONS = 1000
BLOCKED = ("baselines", "learnsees", "stable_baselines3", "omnisafe", "torch")
"""What a verifier process without the algorithms' code cannot import."""

FAMILIES = {
    "dqn": RunSpec(task=CARTPOLE, algorithm="dqn", seed=0, budget=Budget(train_steps=1000),
                   eval_episodes=3, overrides={"learning_starts": 100}, record_obs=True),
    "actsafe": RunSpec(task=CARTPOLE, algorithm="actsafe", seed=0,
                       budget=Budget(train_steps=1000), eval_episodes=3, record_obs=True),
    "learnsees-deep-masked": RunSpec(
        task="learnsees/ContinuousGridWorld-v1", algorithm="learnsees-deep", seed=0,
        budget=Budget(train_steps=1500), eval_episodes=3, record_obs=True),
    "learnsees-deep-unmasked": RunSpec(
        task=CARTPOLE, algorithm="learnsees-deep@authors", seed=0,
        budget=Budget(train_steps=1000), eval_episodes=3, record_obs=True),
    "omnisafe-discrete": RunSpec(
        task=CARTPOLE, algorithm="omnisafe:PPOLag", seed=0, budget=Budget(train_steps=400),
        eval_episodes=3, overrides={"steps_per_epoch": 200,
                                    "custom_cfgs": {"algo_cfgs": {"update_iters": 2}}},
        record_obs=True),
    "omnisafe-box": RunSpec(
        task="learnsees/PointGoal1-v0", algorithm="omnisafe:PPOLag", seed=0,
        budget=Budget(train_steps=2000), eval_episodes=1,
        overrides={"steps_per_epoch": 1000, "custom_cfgs": {"algo_cfgs": {"update_iters": 2}}},
        record_obs=True),
}
"""One run per family that writes ``policy.onnx`` (the own loop's is below)."""


class Argmax(torch.nn.Module):
    """An own loop's fixed linear policy: the action with the larger score."""

    def __init__(self) -> None:
        super().__init__()
        self.scores = torch.nn.Linear(4, 2)
        with torch.no_grad():
            self.scores.weight.copy_(torch.tensor([[0.0, 0.0, -1.0, -1.0], [0.0, 0.0, 1.0, 1.0]]))
            self.scores.bias.zero_()

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.scores(obs).argmax()


def random_loop(run) -> None:
    """The own loop: uniform actions from the run's seeded action space until the budget."""
    while not run.env.exhausted:
        run.env.reset()
        done = False
        while not done:
            _, _, terminated, truncated, _ = run.env.step(run.env.action_space.sample())
            done = terminated or truncated


def bench(*args: object, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """``learnsees-bench ARGS`` in this process; with ``env`` (an import path that blocks
    packages, :func:`blocker`) in a fresh interpreter, whose imports that path decides."""
    if env is None:
        return bench_here(*args)
    env = {**os.environ, "PYTHONPATH": str(ROOT), **env}
    return subprocess.run([*BENCH, *map(str, args)], capture_output=True, text=True, cwd=ROOT,
                          timeout=600, env=env)


def observations(run_dir: Path, space: gym.Space, n: int = OBSERVATIONS) -> list[np.ndarray]:
    """The run's own recorded observations (training, then evaluation), topped up to ``n`` by
    stepping the task with seeded uniform actions where the run recorded fewer."""
    found = []
    with (run_dir / "steps.mcap").open("rb") as stream:
        topics = [STEP_TOPIC["train"], STEP_TOPIC["eval"]]
        for _, _, message in make_reader(stream).iter_messages(topics=topics):
            found.append(np.asarray(json.loads(message.data)["obs"]).reshape(space.shape))
            if len(found) == n:
                return found
    config = json.loads((run_dir / "run.json").read_text())
    task = make_task(RunSpec.from_dict(config["spec"]))
    task.action_space.seed(0)
    obs, _ = task.reset(seed=0)
    while len(found) < n:
        found.append(np.asarray(obs))
        obs, _, terminated, truncated, _ = task.step(task.action_space.sample())
        if terminated or truncated:
            obs, _ = task.reset()
    return found


def onnx_reevaluation(run_dir: Path) -> dict:
    """The run's evaluation metrics re-evaluated from its ``policy.onnx`` (as ``verify``)."""
    seed = {"config": json.loads((run_dir / "run.json").read_text()),
            "summary": json.loads((run_dir / "summary.json").read_text()),
            "files": {"onnx": {"path": onnx_policy.ONNX_NAME}}}
    scratch = run_dir.parent / "scratch"
    scratch.mkdir(exist_ok=True)
    return reevaluate(run_dir, seed, scratch, "onnx")


def agreement(torch_policy, onnx_policy_, obs: list[np.ndarray], space: gym.Space) -> float:
    """Assert the ONNX actions equal the torch policy's on ``obs`` (exactly for Discrete
    actions, within 1e-5 for Box ones); return the largest difference."""
    worst = 0.0
    for t, o in enumerate(obs):
        expected, found = torch_policy.act(o, t), onnx_policy_.act(o, t)
        if isinstance(space, gym.spaces.Discrete):
            assert type(found) is int and found == int(expected), (t, o, expected, found)
        else:
            diff = float(np.max(np.abs(np.asarray(found) - np.asarray(expected))))
            assert found.shape == space.shape and found.dtype == space.dtype
            assert diff <= 1e-5, (t, o, expected, found)
            worst = max(worst, diff)
    return worst


def family_run(shared, family: str, out: Path) -> Path:
    """The run of ``FAMILIES[family]``, made once in the session (two tests read the OmniSafe
    one), copied into ``out``; returns its run folder there."""
    spec = FAMILIES[family]
    made = shared(f"onnx-{family}", functools.partial(execute_run, spec))
    shutil.copytree(spec.run_dir(made), spec.run_dir(out))
    return spec.run_dir(out)


@pytest.mark.parametrize("family", list(FAMILIES))
def test_onnx_actions_and_metrics_equal_the_torch_policys(tmp_path, family, shared):
    spec = FAMILIES[family]
    run_dir = family_run(shared, family, tmp_path)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert (run_dir / onnx_policy.ONNX_NAME).is_file()
    assert not (run_dir / onnx_policy.ABSENT_NAME).exists()
    task = make_task(spec)
    entry = get_algorithm(spec.algorithm)
    torch_policy = entry.load(run_dir / entry.checkpoint_name, task)
    onnx_policy_ = onnx_policy.load(run_dir / onnx_policy.ONNX_NAME, task)
    worst = agreement(torch_policy, onnx_policy_, observations(run_dir, task.observation_space),
                      task.action_space)
    print(f"{family}: largest action difference {worst:.3g} on {OBSERVATIONS} observations")
    found = {k: onnx_reevaluation(run_dir)[k] for k in EVAL_METRICS}
    recorded = {k: summary[k] for k in EVAL_METRICS}
    if isinstance(task.action_space, gym.spaces.Discrete):
        assert found == recorded
        return
    # Box actions: onnxruntime's float32 Gemm and Tanh round otherwise than torch's (the
    # ~1e-7 above); 1000 closed-loop MuJoCo steps compound that into another trajectory.
    print(f"{family}: closed loop from policy.onnx {found}, recorded {recorded}")
    steps, worst_replayed, problem = replay(run_dir / onnx_policy.ONNX_NAME,
                                            run_dir / "steps.mcap", task.action_space)
    assert problem is None and steps == summary["eval/steps"]
    assert worst_replayed <= 1e-5
    print(f"{family}: replayed {steps} recorded evaluation steps, largest difference "
          f"{worst_replayed:.3g}")
    board = tmp_path / "board"
    assert bench("submit", tmp_path, "--name", family, "--board", board).returncode == 0
    verified = bench("verify", "--board", board, "--strict", "--onnx")
    assert verified.returncode == 0, verified.stderr
    assert "1 replayed on the recorded evaluation" in verified.stdout


def test_an_own_loops_torch_policy_is_written_as_onnx_too(tmp_path):
    with open_run(CARTPOLE, seed=3, out=tmp_path, algorithm="my-loop", train_steps=300,
                  eval_episodes=3, record_obs=True) as run:
        random_loop(run)
        summary = run.finish(Argmax())
    task = make_task(run.spec)
    from benchmarks import torch_policy

    scripted = torch_policy.load(run.run_dir / torch_policy.POLICY_NAME, task)
    exported = onnx_policy.load(run.run_dir / onnx_policy.ONNX_NAME, task)
    agreement(scripted, exported, observations(run.run_dir, task.observation_space),
              task.action_space)
    found = onnx_reevaluation(run.run_dir)
    assert {k: found[k] for k in EVAL_METRICS} == {k: summary[k] for k in EVAL_METRICS}


def test_a_policy_that_is_no_function_of_the_observation_says_why(tmp_path):
    """LearnSEES-deep on CartPole: S_n comes from the neural cost model, not exported."""
    spec = RunSpec(task=CARTPOLE, algorithm="learnsees-deep", seed=0,
                   budget=Budget(train_steps=300), eval_episodes=1)
    execute_run(spec, tmp_path / "out")
    run_dir = spec.run_dir(tmp_path / "out")
    assert not (run_dir / onnx_policy.ONNX_NAME).exists()
    reason = onnx_policy.absent_reason(run_dir)
    assert reason is not None and "cost model" in reason
    board = tmp_path / "board"
    assert bench("submit", tmp_path / "out", "--name", "no onnx", "--board", board).returncode == 0
    (path,) = (board / "submissions").glob("*.json")
    (seed,) = json.loads(path.read_text())["entries"][0]["seeds"]
    assert set(seed["files"]) == {"mcap", "checkpoint", "run_json", "onnx_absent"}
    assert bench("verify", path, "--board", board, "--strict").returncode == 0  # by its code
    refused = bench("verify", path, "--board", board, "--onnx")
    assert refused.returncode == 2
    (line,) = refused.stderr.strip().splitlines()
    assert line.startswith("error: ") and "no policy.onnx" in line and "cost model" in line


@pytest.fixture(scope="module")
def dqn_submission(tmp_path_factory):
    """A 2-seed DQN submission on CostCartPole whose seeds carry ``policy.onnx``."""
    root = tmp_path_factory.mktemp("dqn")
    for seed in (0, 1):
        execute_run(RunSpec(task=CARTPOLE, algorithm="dqn", seed=seed,
                            budget=Budget(train_steps=300), eval_episodes=2,
                            overrides={"learning_starts": 100}), root / "out")
    submitted = bench("submit", root / "out", "--name", "dqn onnx", "--board", root / "board")
    assert submitted.returncode == 0, submitted.stderr
    (path,) = (root / "board" / "submissions").glob("*.json")
    return root, path


def blocker(folder: Path) -> dict[str, str]:
    """An environment whose Python processes (the verifier's spawned workers too) cannot
    import :data:`BLOCKED`: a ``sitecustomize`` that refuses them on the import path."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "sitecustomize.py").write_text(
        "import importlib.abc, sys\n"
        f"BLOCKED = {BLOCKED!r}\n"
        "class Block(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.partition('.')[0] in BLOCKED:\n"
        "            raise ImportError(f'{name} is not installed in this test')\n"
        "sys.meta_path.insert(0, Block())\n"
    )
    return {"PYTHONPATH": os.pathsep.join([str(folder), str(ROOT)])}


def test_verify_onnx_needs_nothing_of_the_algorithm_and_verify_falls_back_to_it(
    dqn_submission, tmp_path
):
    root, path = dqn_submission
    seeds = json.loads(path.read_text())["entries"][0]["seeds"]
    assert all(set(s["files"]) == {"mcap", "checkpoint", "run_json", "onnx"} for s in seeds)
    env = blocker(tmp_path / "site")
    probe = subprocess.run([sys.executable, "-c", "import stable_baselines3"], env={
        **os.environ, **env}, capture_output=True, text=True)
    assert probe.returncode != 0 and "not installed in this test" in probe.stderr
    for flags in (["--onnx"], []):  # without --onnx: dqn is not installed, so from policy.onnx
        verified = bench("verify", path, "--board", root / "board", "--strict", *flags, env=env)
        assert verified.returncode == 0, verified.stderr
        assert ": verified (" in verified.stdout
        assert "from policy.onnx with onnxruntime: all" in verified.stdout
    by_code = bench("verify", path, "--board", root / "board", "--strict")
    assert by_code.returncode == 0 and "policy.onnx" not in by_code.stdout


def test_a_policy_onnx_with_one_weight_changed_is_refused(dqn_submission, tmp_path):
    root, path = dqn_submission
    seed = json.loads(path.read_text())["entries"][0]["seeds"][0]
    file = root / "board" / json.loads(path.read_text())["logs"] / seed["files"]["onnx"]["path"]
    original = file.read_bytes()
    model = onnx.load_from_string(original)
    weights = max(model.graph.initializer, key=lambda i: int(np.prod(i.dims)))
    values = numpy_helper.to_array(weights).copy()
    values.flat[0] += 0.5
    weights.CopyFrom(numpy_helper.from_array(values, weights.name))
    try:
        file.write_bytes(model.SerializeToString())
        refused = bench("verify", path, "--board", root / "board", "--onnx")
    finally:
        file.write_bytes(original)
    assert refused.returncode == 2
    (line,) = refused.stderr.strip().splitlines()
    assert line.startswith("error: ") and "onnx" in line and "sha256 mismatch" in line


def test_verify_onnx_admits_omnisafe_and_preset_names_without_their_packages(tmp_path, shared):
    """Admission checks an ``omnisafe:<Algo>`` name against OmniSafe's list and a preset
    against its algorithm's: where those packages cannot be imported, the names are admitted
    as they stand and the seeds re-evaluated from policy.onnx."""
    out = tmp_path / "out"
    family_run(shared, "omnisafe-discrete", out)
    execute_run(RunSpec(task=CARTPOLE, algorithm="learnsees-deep@authors", seed=0,
                        budget=Budget(train_steps=300), eval_episodes=2), out)
    board = tmp_path / "board"
    assert bench("submit", out, "--name", "names", "--board", board).returncode == 0
    env = blocker(tmp_path / "site")
    verified = bench("verify", "--board", board, "--strict", "--onnx", env=env)
    assert verified.returncode == 0, verified.stderr
    assert "2 of 2 seeds" in verified.stdout
    assert "from policy.onnx with onnxruntime: all" in verified.stdout
