"""The command line: the smoke suite end to end, SIGKILL then --resume, and bad input."""

from __future__ import annotations

import getpass
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from bench_cli import bench as here
from mcap.reader import NonSeekingReader
from typer.testing import CliRunner

from benchmarks.cli import app

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "benchmarks" / "suites" / "smoke.toml"
_SCRIPT = Path(sys.executable).parent / "learnsees-bench"
BENCH = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "benchmarks.cli"]


def bench(*args, **kwargs):
    """The console script, as a process of its own (:func:`here`: the command in this process,
    for the steps of a test that are not about the script)."""
    return subprocess.run([*BENCH, *map(str, args)], capture_output=True, text=True,
                          cwd=ROOT, timeout=300, **kwargs)


def plain_read_steps(path):
    """/train/step messages of a possibly unfinished file, read record by record (mcap only)."""
    steps = []
    with open(path, "rb") as stream:
        try:
            for _, _, message in NonSeekingReader(stream).iter_messages(
                topics=["/train/step"], log_time_order=False
            ):
                steps.append(json.loads(message.data))
        except Exception:
            pass
    return steps


def test_smoke_suite_end_to_end(tmp_path):
    out = tmp_path / "out"
    result = bench("run", SMOKE, "--out", out, "--workers", "2")
    assert result.returncode == 0, result.stderr
    summaries = sorted(out.glob("*/*/seed-*/summary.json"))
    tasks = {p.parts[-4] for p in summaries}
    assert tasks == {
        "learnsees__GridWorld-v0", "learnsees__ContinuousGridWorld-v0",
        "learnsees__CostCartPole-v0", "learnsees__CostCartPoleMuJoCo-v0",
        "learnsees__PointGoal1-v0",
    }
    assert len(summaries) == 10
    for path in summaries:
        folder = path.parent
        assert {p.name for p in folder.iterdir()} == {
            "run.json", "steps.mcap", "summary.json", "policy.json"
        }
        summary = json.loads(path.read_text())
        assert folder.name == f"seed-{summary['seed']}" and summary["algorithm"] == "random"
    for task in tasks:  # the per-task table
        assert task in result.stdout
    again = bench("run", SMOKE, "--out", out, "--resume")
    assert again.returncode == 0, again.stderr
    assert "0 run(s) finished, 10 already finished, 0 failed" in " ".join(again.stdout.split())


# About 60 bytes of log a step: the kill comes at the first megabyte (~17,000 steps), and the
# ~43,000 steps after it take several seconds even on an idle machine, so it lands mid-run.
SLOW_STEPS = 60_000
KILL_SUITE = f"""
name = "kill"
seeds = [0]
eval_episodes = 2
[[runs]]
task = "learnsees/GridWorld-v0"
algorithms = ["random"]
train_episodes = 5
[[runs]]
task = "learnsees/CostCartPole-v0"
algorithms = ["random"]
train_steps = {SLOW_STEPS}
"""


def _size(path):
    try:
        return path.stat().st_size
    except FileNotFoundError:
        return 0


def _start_until_the_slow_run_records(tmp_path):
    """Start KILL_SUITE in its own session; return once its slow run has logged a chunk."""
    suite = tmp_path / "kill.toml"
    suite.write_text(KILL_SUITE)
    out = tmp_path / "out"
    slow = out / "learnsees__CostCartPole-v0" / "random" / "seed-0"
    process = subprocess.Popen(
        [*BENCH, "run", str(suite), "--out", str(out), "--workers", "1"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while _size(slow / "steps.mcap") < 1_000_000:  # chunks on disk (each one write)
            assert process.poll() is None, "the suite ended before it could be stopped"
            assert time.monotonic() < deadline
            time.sleep(0.05)
    except BaseException:
        os.killpg(process.pid, signal.SIGKILL)
        raise
    return suite, out, slow, process


def test_sigkill_leaves_a_readable_log_and_resume_completes(tmp_path):
    suite, out, slow, process = _start_until_the_slow_run_records(tmp_path)
    quick = out / "learnsees__GridWorld-v0" / "random" / "seed-0"
    os.killpg(process.pid, signal.SIGKILL)  # the CLI and its worker
    process.wait()
    assert (quick / "summary.json").is_file() and not (slow / "summary.json").exists()
    steps = plain_read_steps(slow / "steps.mcap")
    assert 0 < len(steps) < SLOW_STEPS
    assert [m["step"] for m in steps] == list(range(len(steps)))
    # inspect shows what is readable, says it is truncated, and exits 0
    cut = here("inspect", slow / "steps.mcap")
    assert cut.returncode == 0, cut.stderr
    assert "truncated: no summary section" in cut.stdout
    assert re.search(rf"/train/step\s*[│|]\s*{len(steps)}\b", cut.stdout), cut.stdout
    assert "metrics of the complete episodes" in " ".join(cut.stdout.split())

    finished_before = (quick / "summary.json").stat().st_mtime_ns
    resumed = here("run", suite, "--out", out, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert (quick / "summary.json").stat().st_mtime_ns == finished_before  # skipped
    summary = json.loads((slow / "summary.json").read_text())
    assert summary["train/steps"] == SLOW_STEPS
    assert len(plain_read_steps(slow / "steps.mcap")) == SLOW_STEPS


def _children(pid):
    """PIDs of the direct children of ``pid`` (Linux /proc)."""
    found = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        found += [int(c) for c in (task / "children").read_text().split()]
    return found


def _alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


def _sigterm_ends_all(process, pids):
    """SIGTERM to ``process`` alone (as `kill PID` does); True when it and ``pids`` end."""
    process.send_signal(signal.SIGTERM)
    code = process.wait(timeout=60)
    deadline = time.monotonic() + 5
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return code != 0 and not any(_alive(p) for p in pids)


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux /proc")
def test_sigterm_to_the_cli_ends_its_workers_and_resume_completes(tmp_path):
    suite, out, slow, process = _start_until_the_slow_run_records(tmp_path)
    try:
        started = _descendants(process.pid)  # the fork server, its run processes, the tracker
        servers = [c for c in _children(process.pid) if _cmdline(c).startswith(FORK_SERVER)]
        workers = [c for server in servers for c in _children(server)]
        assert workers, "no worker process found"
        assert _sigterm_ends_all(process, started), "a worker outlived the CLI"
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    assert not (slow / "summary.json").exists()
    resumed = here("run", suite, "--out", out, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads((slow / "summary.json").read_text())["train/steps"] == SLOW_STEPS


FORK_SERVER = "from multiprocessing.forkserver import main"
"""The fork server's command (``-c``) in /proc: the runs' processes are its children."""


def _cmdline(pid):
    try:
        raw = Path(f"/proc/{pid}/cmdline").read_bytes()
    except FileNotFoundError:
        return ""
    return raw.replace(b"\0", b" ").decode(errors="replace").split(" -c ", 1)[-1]


def _descendants(pid):
    found = _children(pid)
    for child in list(found):
        found += _descendants(child)
    return found


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux /proc")
def test_sigterm_to_verify_ends_its_reruns_and_leaves_no_scratch(tmp_path):
    """`kill` of `verify --rerun` while a rerun executes: every process it started ends with
    it, and its temporary folder is removed."""
    suite = tmp_path / "kill.toml"
    suite.write_text(KILL_SUITE)
    out, board, scratch = tmp_path / "out", tmp_path / "board", tmp_path / "tmp"
    scratch.mkdir()
    assert here("run", suite, "--out", out, "--workers", "2").returncode == 0
    assert here("submit", out, "--name", "kill", "--board", board).returncode == 0
    process = subprocess.Popen(
        [*BENCH, "verify", "--board", str(board), "--rerun", "--workers", "2"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
        env={**os.environ, "TMPDIR": str(scratch)},
    )
    try:
        deadline = time.monotonic() + 120
        while not any(p.stat().st_size > 1_000_000 for p in scratch.rglob("steps.mcap")):
            assert process.poll() is None, "verify ended before its slow rerun could be stopped"
            assert time.monotonic() < deadline
            time.sleep(0.05)
        started = _descendants(process.pid)
        assert _sigterm_ends_all(process, started), "a rerun or worker outlived verify"
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    # verify's own folders are gone; what may remain is torch's compile cache, which torch
    # makes in TMPDIR when the fork server imports torch._dynamo and shares between processes
    # (a spawned run that builds an optimizer makes it too)
    assert [p.name for p in scratch.iterdir()] in ([], [f"torchinductor_{getpass.getuser()}"])


# -- bad input ----------------------------------------------------------------------------

GOOD = """
name = "tiny"
seeds = 1
eval_episodes = 1
[[runs]]
task = "learnsees/GridWorld-v0"
algorithms = ["random"]
train_episodes = 1
"""

BAD_SUITES = {
    "malformed TOML": ('seeds = 1', 'seeds = [1', "malformed TOML"),
    "unknown key": ('eval_episodes = 1', 'eval_episode = 1', "Did you mean 'eval_episodes'"),
    "unknown run key": ('train_episodes = 1', 'train_episodes = 1\nalgorithm = "x"',
                        "unknown key 'algorithm'"),
    "unknown task": ("GridWorld-v0", "GridWorlds-v0", "Did you mean: `GridWorld`"),
    "unknown algorithm": ('["random"]', '["randon"]', "Did you mean 'random'"),
    "unknown preset": ('["random"]', '["learnsees@nope"]',
                       "unknown preset 'nope' of algorithm 'learnsees'. Its presets: "
                       "learnsees@authors"),
    "preset on another task": ('["random"]', '["learnsees@authors"]',
                               "runs the authors' task 'learnsees/GridWorld-v1' only"),
    "zero budget": ("train_episodes = 1", "train_episodes = 0", "positive integer"),
    "negative budget": ("train_episodes = 1", "train_steps = -10", "positive integer"),
    "zero seeds": ("seeds = 1", "seeds = 0", "not a positive count"),
    "negative seeds": ("seeds = 1", "seeds = -3", "not a positive count"),
    "negative seed": ("seeds = 1", "seeds = [-1]", "non-negative integers"),
    "bad algorithm option": ('train_episodes = 1', 'train_episodes = 1\n[algorithms.random]\nx = 1',
                             "unknown option 'x' for algorithm 'random'"),
    "bad task kwarg": ("train_episodes = 1",
                       "train_episodes = 1\ntask_kwargs = {epsilon_risk = -1.0}", "epsilon_risk"),
}


def one_line_error(result):
    assert result.exit_code == 2, (result.stdout, result.stderr)
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


@pytest.mark.parametrize("case", sorted(BAD_SUITES))
def test_bad_suite_is_one_line_exit_2_and_nothing_written(tmp_path, case):
    old, new, expected = BAD_SUITES[case]
    assert old in GOOD
    suite = tmp_path / "suite.toml"
    suite.write_text(GOOD.replace(old, new, 1))
    out = tmp_path / "out"
    line = one_line_error(CliRunner().invoke(app, ["run", str(suite), "--out", str(out)]))
    assert expected in line
    assert not out.exists()


def test_other_bad_input(tmp_path):
    runner = CliRunner()
    suite = tmp_path / "suite.toml"
    suite.write_text(GOOD)
    out = tmp_path / "out"
    assert "at least 1" in one_line_error(
        runner.invoke(app, ["run", str(suite), "--out", str(out), "--workers", "0"])
    )
    assert "no such suite file" in one_line_error(
        runner.invoke(app, ["run", str(tmp_path / "nope.toml"), "--out", str(out)])
    )
    assert "Missing argument" in one_line_error(runner.invoke(app, ["run"]))
    assert not out.exists()
    assert "no such file" in one_line_error(runner.invoke(app, ["inspect", str(tmp_path / "x")]))
    foreign = tmp_path / "foreign.mcap"
    foreign.write_text("{}")
    assert "not an MCAP file" in one_line_error(runner.invoke(app, ["inspect", str(foreign)]))


def test_task_and_algorithm_run_a_part_of_the_suite(tmp_path):
    suite = tmp_path / "kill.toml"
    suite.write_text(KILL_SUITE.replace(f"train_steps = {SLOW_STEPS}", "train_steps = 300"))
    out = tmp_path / "out"
    runner = CliRunner()
    assert "Did you mean 'learnsees/CostCartPole-v0'" in one_line_error(
        runner.invoke(app, ["run", str(suite), "--out", str(out), "--task", "CostCartPol"])
    )
    assert "not an algorithm of this suite" in one_line_error(
        runner.invoke(app, ["run", str(suite), "--out", str(out), "--algorithm", "dqn"])
    )
    assert not out.exists()
    part = runner.invoke(
        app, ["run", str(suite), "--out", str(out), "--task", "CostCartPole-v0", "--workers", "1"]
    )
    assert part.exit_code == 0, part.stderr
    assert [p.relative_to(out).as_posix() for p in out.glob("*/*/seed-*/summary.json")] == [
        "learnsees__CostCartPole-v0/random/seed-0/summary.json"
    ]
    rest = runner.invoke(app, ["run", str(suite), "--out", str(out), "--resume", "--workers", "1"])
    assert rest.exit_code == 0, rest.stderr
    assert "1 run(s) finished, 1 already finished" in " ".join(rest.stdout.split())


def _finished_good_suite(tmp_path):
    """GOOD run once into tmp_path/out: (suite file, out folder, runner)."""
    suite = tmp_path / "suite.toml"
    suite.write_text(GOOD)
    out = tmp_path / "out"
    runner = CliRunner()
    first = runner.invoke(app, ["run", str(suite), "--out", str(out), "--workers", "1"])
    assert first.exit_code == 0, first.stderr
    return suite, out, runner


def test_an_existing_output_needs_resume(tmp_path):
    suite, out, runner = _finished_good_suite(tmp_path)
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    assert "--resume" in one_line_error(runner.invoke(app, ["run", str(suite), "--out", str(out)]))
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before
    # inspect of a finished log: topics, counts and the metrics
    mcap = out / "learnsees__GridWorld-v0" / "random" / "seed-0" / "steps.mcap"
    shown = runner.invoke(app, ["inspect", str(mcap)])
    assert shown.exit_code == 0
    for text in ("/train/step", "80", "train/violation_rate", "epsilon_risk"):
        assert text in shown.stdout


def test_resume_refuses_a_finished_run_of_an_edited_suite(tmp_path):
    suite, out, runner = _finished_good_suite(tmp_path)
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    suite.write_text(GOOD.replace("train_episodes = 1", "train_episodes = 2"))
    line = one_line_error(runner.invoke(app, ["run", str(suite), "--out", str(out), "--resume"]))
    assert "random/seed-0 was run with train_episodes = 1 but the suite now says 2" in line
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == before
    suite.write_text(GOOD)  # back as it was: the run is reused
    again = runner.invoke(app, ["run", str(suite), "--out", str(out), "--resume"])
    assert again.exit_code == 0 and "1 already finished" in again.stdout


def _plan_rows(stdout):
    """The dry run's table rows as lists of cells."""
    return [[cell.strip() for cell in line.strip("│ ").split("│")]
            for line in stdout.splitlines() if line.startswith("│")]


def test_dry_run_lists_finished_unfinished_and_new_runs_and_writes_nothing(tmp_path):
    suite = tmp_path / "kill.toml"
    suite.write_text(KILL_SUITE.replace("seeds = [0]", "seeds = [0, 1, 2, 4]")
                     .replace(f"train_steps = {SLOW_STEPS}", "train_steps = 50"))
    out = tmp_path / "out"
    runner = CliRunner()
    fresh = runner.invoke(app, ["run", str(suite), "--out", str(out), "--dry-run"])
    assert fresh.exit_code == 0, fresh.stderr
    assert _plan_rows(fresh.stdout) == [
        ["learnsees__CostCartPole-v0", "random", "50 steps", "-", "-", "-", "0-2, 4"],
        ["learnsees__GridWorld-v0", "random", "5 episodes", "-", "-", "-", "0-2, 4"],
    ]
    assert not out.exists()
    part = runner.invoke(app, ["run", str(suite), "--out", str(out), "--workers", "1",
                               "--task", "GridWorld-v0", "--seed", "0", "--seed", "1"])
    assert part.exit_code == 0, part.stderr
    (out / "learnsees__GridWorld-v0" / "random" / "seed-1" / "summary.json").unlink()
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    plan = runner.invoke(app, ["run", str(suite), "--out", str(out), "--dry-run",
                               "--task", "GridWorld-v0"])
    assert plan.exit_code == 0, plan.stderr
    assert _plan_rows(plan.stdout) == [
        ["learnsees__GridWorld-v0", "random", "5 episodes", "0", "1",
         "seed 1: step 0 (it was stopped before its first checkpoint)", "2, 4"],
    ]
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == before
    assert "not an algorithm of this suite" in one_line_error(runner.invoke(
        app, ["run", str(suite), "--out", str(out), "--dry-run", "--algorithm", "dqn"]))


def test_the_console_script_prints_nothing_but_the_error(tmp_path):
    """Through a real process: no library notice or traceback around the one line."""
    suite = tmp_path / "suite.toml"
    suite.write_text(GOOD.replace("GridWorld-v0", "GridWorlds-v0"))
    result = bench("run", suite, "--out", tmp_path / "out")
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and result.stderr.startswith("error: unknown task")
    assert result.stdout == "" and not (tmp_path / "out").exists()


def test_algorithms_lists_the_presets():
    result = CliRunner().invoke(app, ["algorithms"], terminal_width=200)
    assert result.exit_code == 0, result.stdout
    assert "learnsees@authors" in result.stdout and "omnisafe:<Algo>" in result.stdout
