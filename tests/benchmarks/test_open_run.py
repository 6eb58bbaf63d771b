"""``benchmarks.open_run``: a training loop of one's own writes a suite's run folder, which
``submit`` takes and ``verify`` checks, its torch policy re-evaluated from TorchScript."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from bench_cli import bench
from mcap.reader import make_reader

from benchmarks import open_run
from benchmarks.algorithms import Budget
from benchmarks.errors import UserError
from benchmarks.metrics import summarize
from benchmarks.run import eval_seeds, execute_run
from benchmarks.submission import sha256_file
from benchmarks.suite import RunSpec

TASK = "learnsees/CostCartPole-v0"


class Argmax(torch.nn.Module):
    """A fixed linear policy: the action with the larger score."""

    def __init__(self) -> None:
        super().__init__()
        self.scores = torch.nn.Linear(4, 2)
        with torch.no_grad():
            self.scores.weight.copy_(torch.tensor([[0.0, 0.0, -1.0, -1.0], [0.0, 0.0, 1.0, 1.0]]))
            self.scores.bias.zero_()

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.scores(obs).argmax()


def random_loop(run, *, episodes_only: bool = False) -> None:
    """The own loop: uniform actions from the run's seeded action space until the budget."""
    while not run.env.exhausted:
        run.env.reset()
        done = False
        while not done:
            _, _, terminated, truncated, _ = run.env.step(run.env.action_space.sample())
            done = terminated or truncated


def messages(path: Path, topic: str) -> list[dict]:
    with path.open("rb") as stream:
        return [json.loads(m.data) for _, _, m in make_reader(stream).iter_messages([topic])]


def test_an_own_loop_writes_a_suite_run_folder_that_submits_and_verifies(tmp_path):
    out = tmp_path / "mine"
    with open_run(TASK, seed=4, out=out, algorithm="my-loop", train_steps=300, eval_episodes=3,
                  config={"lr": 0.01}, code_url="https://example.org/mine.git",
                  code_commit="abc123") as run:
        assert run.budget == Budget(train_steps=300)
        random_loop(run)
        summary = run.finish(Argmax())
    folder = out / "learnsees__CostCartPole-v0" / "my-loop" / "seed-4"
    assert run.run_dir == folder
    assert sorted(p.name for p in folder.iterdir()) == [
        "policy.onnx", "policy.pt", "run.json", "steps.mcap", "summary.json"]
    config = json.loads((folder / "run.json").read_text())
    assert config["algorithm_source"] == {
        "kind": "own loop", "code_url": "https://example.org/mine.git", "code_commit": "abc123",
        "policy": "torchscript (policy.pt)"}
    assert config["algorithm_config"] == {"lr": 0.01} and config["checkpoint"] == "policy.pt"
    assert config["seeding"]["eval_seeds"] == eval_seeds(4, 3)

    # the suite's random algorithm with the same seed: the same run.json fields, seeding and
    # training steps (its agent draws from a copy of the action space seeded alike)
    spec = RunSpec(task=TASK, algorithm="random", seed=4, budget=Budget(train_steps=300),
                   eval_episodes=3)
    execute_run(spec, tmp_path / "suite")
    suite_folder = spec.run_dir(tmp_path / "suite")
    suite_config = json.loads((suite_folder / "run.json").read_text())
    assert list(config) == [*suite_config, "algorithm_source"]
    assert {**config["spec"], "algorithm": "random"} == suite_config["spec"]
    for key in ("task", "seeding", "log_format", "versions", "numeric_regime"):
        assert config[key] == suite_config[key], key
    assert (messages(folder / "steps.mcap", "/train/step")
            == messages(suite_folder / "steps.mcap", "/train/step"))

    # evaluated through the saved file: the recorded actions are the module's
    evaluation = messages(folder / "steps.mcap", "/eval/step")
    assert evaluation and all(m["action"] == [int(m["obs"][2] + m["obs"][3] > 0)]
                              for m in evaluation)
    recomputed = summarize(folder / "steps.mcap", epsilon_risk=0.3)
    assert {k: summary[k] for k in recomputed} == recomputed
    assert summary["algorithm"] == "my-loop" and summary["eval/episodes"] == 3

    board = tmp_path / "board"
    submitted = bench("submit", out, "--name", "My loop", "--board", board)
    assert submitted.returncode == 0, submitted.stderr
    verified = bench("verify", "--board", board, "--strict")
    assert verified.returncode == 0, verified.stderr
    assert "1 of 1 seeds: hashes, metrics from the MCAP, re-evaluated policy" in verified.stdout
    rerun = bench("verify", "--board", board, "--rerun")
    assert rerun.returncode == 2
    (line,) = rerun.stderr.strip().splitlines()
    assert "an own training loop's run cannot be re-run here" in line
    assert "https://example.org/mine.git@abc123" in line
    # the board's --rerun verifies it without re-executing: verified, its source on the page
    board_rerun = bench("leaderboard", "--board", board, "--rerun")
    assert board_rerun.returncode == 0, board_rerun.stderr
    (trust,) = json.loads((board / "trust.json").read_text()).values()
    assert trust["level"] == "verified"
    assert "own loop https://example.org/mine.git@abc123" in (board / "index.html").read_text()

    # the policy file with its weights changed and its hash updated in the submission: the
    # re-evaluation of the file itself refuses it
    tampered = torch.jit.load(str(folder / "policy.pt"))
    with torch.no_grad():
        tampered.scores.weight.neg_()
    torch.jit.save(tampered, str(folder / "policy.pt"))
    (path,) = (board / "submissions").glob("*.json")
    data = json.loads(path.read_text())
    record = data["entries"][0]["seeds"][0]["files"]["checkpoint"]
    record.update(sha256=sha256_file(folder / "policy.pt"),
                  bytes=(folder / "policy.pt").stat().st_size)
    path.write_text(json.dumps(data))
    changed = bench("verify", path, "--strict")
    assert changed.returncode == 2
    assert "re-evaluating the saved policy gives eval/" in changed.stderr


def test_a_policy_that_is_not_a_torch_module_is_evaluated_but_not_saved(tmp_path):
    with open_run(TASK, seed=0, out=tmp_path, algorithm="plain", train_episodes=2,
                  eval_episodes=2) as run:
        random_loop(run)
        summary = run.finish(lambda obs: int(obs[2] > 0))
    folder = run.run_dir
    assert sorted(p.name for p in folder.iterdir()) == ["run.json", "steps.mcap", "summary.json"]
    config = json.loads((folder / "run.json").read_text())
    assert config["checkpoint"] is None
    assert config["algorithm_source"]["policy"].startswith("absent: the final policy was not")
    assert summary["train/episodes"] == 2 and summary["eval/episodes"] == 2
    refused = bench("submit", tmp_path, "--name", "Plain", "--board", tmp_path / "board")
    assert refused.returncode == 2
    (line,) = refused.stderr.strip().splitlines()
    assert "has no saved policy" in line and not (tmp_path / "board").exists()


def test_finishing_before_the_budget_is_spent_leaves_the_run_unfinished(tmp_path):
    with pytest.raises(UserError, match="before the budget was spent"), open_run(
        TASK, seed=0, out=tmp_path, algorithm="early", train_steps=300, eval_episodes=1
    ) as run:
        run.env.reset()
        run.env.step(0)
        run.finish(Argmax())
    assert not (run.run_dir / "summary.json").exists()
    assert messages(run.run_dir / "steps.mcap", "/train/step")[0]["step"] == 0  # readable


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"task": "learnsees/CostCartPol-v0"}, "unknown task"),
        ({"algorithm": "dqn"}, "registered algorithm's name"),
        ({"algorithm": "a/b"}, "algorithm must be"),
        ({"train_episodes": 3}, "exactly one of"),
        ({"train_steps": 0}, "positive integer"),
        ({"seed": -1}, "seed must be"),
        ({"eval_episodes": 0}, "eval_episodes must be"),
        ({"task_kwargs": {"epsilon_risk": -1.0}}, "epsilon_risk"),
        ({"config": {"f": object()}}, "JSON values"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, change, message):
    arguments = {"task": TASK, "seed": 0, "out": tmp_path / "out", "algorithm": "mine",
                 "train_steps": 100, **change}
    task = arguments.pop("task")
    with pytest.raises(UserError, match=message) as error:
        open_run(task, **arguments)
    assert "\n" not in str(error.value)
    assert not (tmp_path / "out").exists()
