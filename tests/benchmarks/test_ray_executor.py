"""The Ray executor: a two-seed suite on a local Ray instance gives the local executor's runs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import ray
from typer.testing import CliRunner

from benchmarks.algorithms import Budget
from benchmarks.checkpoint import STATE_NAME, Header, write_checkpoint
from benchmarks.cli import app
from benchmarks.cli_reports import make_executor
from benchmarks.executors import LocalExecutor
from benchmarks.ray_executor import (
    CheckpointStore,
    PackedRun,
    RayExecutor,
    execute_packed,
    unpack,
)
from benchmarks.runner import run_suite
from benchmarks.suite import RunSpec

SUITE = """
name = "ray-test"
seeds = [0, 1]
eval_episodes = 4

[[runs]]
task = "learnsees/GridWorld-v0"
algorithms = ["random"]
train_steps = 300

[[runs]]
task = "learnsees/CostCartPole-v0"
algorithms = ["random"]
train_episodes = 5
"""


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray instance for the module (starting Ray takes seconds)."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def run_folders(out: Path) -> dict[str, dict[str, bytes]]:
    """Every run folder: file name -> bytes (summary without its wall time)."""
    folders: dict[str, dict[str, bytes]] = {}
    for summary_path in sorted(out.glob("*/*/seed-*/summary.json")):
        folder = summary_path.parent
        files = {p.name: p.read_bytes() for p in folder.iterdir()}
        summary = json.loads(files.pop("summary.json"))
        summary.pop("wall_seconds")
        files["summary"] = json.dumps(summary, sort_keys=True).encode()
        folders[folder.relative_to(out).as_posix()] = files
    return folders


def test_ray_runs_equal_local_runs(local_ray, tmp_path):
    suite = tmp_path / "suite.toml"
    suite.write_text(SUITE)
    on_ray = run_suite(suite, tmp_path / "ray", executor=RayExecutor())
    local = run_suite(suite, tmp_path / "local", executor=LocalExecutor(2))
    assert not on_ray.failed and not local.failed
    assert len(on_ray.outcomes) == 4
    assert ray.is_initialized()  # an instance the executor did not start is left running

    ray_folders, local_folders = run_folders(tmp_path / "ray"), run_folders(tmp_path / "local")
    assert sorted(ray_folders) == sorted(local_folders) == [
        "learnsees__CostCartPole-v0/random/seed-0", "learnsees__CostCartPole-v0/random/seed-1",
        "learnsees__GridWorld-v0/random/seed-0", "learnsees__GridWorld-v0/random/seed-1",
    ]
    for name, files in ray_folders.items():
        other = local_folders[name]
        assert files.keys() == other.keys() == {"run.json", "steps.mcap", "policy.json",
                                                "summary"}
        assert files["summary"] == other["summary"], name
        assert files["policy.json"] == other["policy.json"], name
        # each Ray worker started under the numeric regime, as each local process does
        for recorded in (files["run.json"], other["run.json"]):
            assert json.loads(recorded)["numeric_regime"]["regime"] == 1, name
    summaries = {json.loads(f["summary"])["seed"] for f in ray_folders.values()}
    assert summaries == {0, 1}
    for outcome in on_ray.outcomes:
        recorded = json.loads((outcome.spec.run_dir(tmp_path / "ray") / "summary.json").read_text())
        assert outcome.summary == recorded


class Events(list):
    """A stand-in for the Ray queue: the events a run puts, in order."""

    def put(self, item):
        self.append(item)


def test_a_failed_run_comes_back_as_a_one_line_error(tmp_path):
    """What a Ray task returns for a run that raises, unpacked like a local run's folder."""
    spec = RunSpec(task="learnsees/GridWorld-v0", algorithm="random", seed=0,
                   budget=Budget(train_steps=50), task_kwargs={"epsilon_risk": -1.0})
    events = Events()
    packed = execute_packed(spec, events)
    assert packed.summary is None
    assert packed.error is not None and "\n" not in packed.error and "epsilon_risk" in packed.error
    assert [e[0] for e in events] == ["start", "end"]
    unpack(packed, spec, tmp_path)
    assert not (spec.run_dir(tmp_path) / "summary.json").exists()


def test_executor_choice_on_the_command_line(tmp_path):
    assert isinstance(make_executor("ray", None, "auto"), RayExecutor)
    assert isinstance(make_executor("local", 1, None), LocalExecutor)
    suite = tmp_path / "suite.toml"
    suite.write_text(SUITE)
    for args in (["--executor", "spark"], ["--address", "auto"],
                 ["--executor", "ray", "--address", "auto", "--workers", "2"]):
        result = CliRunner().invoke(app, ["run", str(suite), "--out", str(tmp_path / "o"), *args])
        assert result.exit_code == 2, (args, result.stderr)
        assert len(result.stderr.splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_unpack_writes_subfolders_and_the_summary_last(tmp_path):
    spec = RunSpec(task="learnsees/GridWorld-v0", algorithm="omnisafe:CPO", seed=3,
                   budget=Budget(train_steps=50))
    files = {"summary.json": b"{}", "omnisafe/progress.csv": b"a,b\n", "run.json": b"{}"}
    packed = PackedRun(files=files, summary={}, error=None)
    unpack(packed, spec, tmp_path)
    folder = spec.run_dir(tmp_path)
    assert (folder / "omnisafe" / "progress.csv").read_bytes() == b"a,b\n"
    written = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())
    assert written == ["omnisafe/progress.csv", "run.json", "summary.json"]
    # summary.json is written last: a newer mtime than every other file
    mtimes = {p.name: p.stat().st_mtime_ns for p in folder.rglob("*") if p.is_file()}
    assert mtimes["summary.json"] >= max(mtimes.values())
    escape = PackedRun(files={"../outside": b"x"}, summary=None, error="boom")
    with pytest.raises(RuntimeError, match="outside its run folder"):
        unpack(escape, spec, tmp_path)
    assert not (folder.parent / "outside").exists()


def a_checkpoint(tmp_path: Path, mcap_bytes: int) -> bytes:
    """A checkpoint file's bytes whose header says the log is ``mcap_bytes`` long."""
    path = tmp_path / f"state-{mcap_bytes}"
    header = Header(identity={}, boundaries=1, train_steps=mcap_bytes, train_episodes=1,
                    wall_seconds=0.0, mcap_bytes=mcap_bytes, payload_bytes=1,
                    payload_sha256="")
    write_checkpoint(path, header, b"x")
    return path.read_bytes()


def test_the_store_takes_the_latest_attempts_checkpoints(tmp_path):
    """What each attempt of a run is given, and a superseded attempt's shipment refused."""
    store, key = CheckpointStore(str(tmp_path / "out")), "t/random/seed-0"
    folder = tmp_path / "out" / key
    assert store.begin(key) == (1, None)
    four, six = a_checkpoint(tmp_path, 4), a_checkpoint(tmp_path, 6)
    assert store.save(key, 1, 0, b"abcd", four, b"{}")
    assert store.begin(key) == (2, {"run.json": b"{}", "steps.mcap": b"abcd", STATE_NAME: four})
    assert not store.save(key, 1, 4, b"zz", six, None)  # the first attempt lived on
    (folder / "steps.mcap").write_bytes(b"abcdXY")  # a driver killed mid-shipment
    assert store.save(key, 2, 4, b"ef", six, None)
    assert (folder / "steps.mcap").read_bytes() == b"abcdef"
    assert (folder / STATE_NAME).read_bytes() == six
    # the finished run's folder holds no checkpoint, as a finished local run's
    spec = RunSpec(task="t", algorithm="random", seed=0, budget=Budget(train_steps=6))
    assert spec.run_dir(tmp_path / "out") == folder
    unpack(PackedRun(files={"summary.json": b"{}", "steps.mcap": b"abcdefgh"}, summary={},
                     error=None), spec, tmp_path / "out")
    assert sorted(p.name for p in folder.iterdir()) == ["run.json", "steps.mcap", "summary.json"]
