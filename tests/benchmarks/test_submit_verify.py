"""A small suite run, submitted to a temporary board and verified; tampered copies refused.

Each tampered copy must be refused with one ``error: refused ...`` line and exit status 2,
naming the check that caught it, and leave every file of its board as it was.
"""

from __future__ import annotations

import csv
import hashlib
import json
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from typer.testing import CliRunner, Result

from benchmarks.cli import app
from benchmarks.metrics import aggregate
from benchmarks.submission import schema_error, sha256_file

ROOT = Path(__file__).resolve().parents[2]
_SCRIPT = Path(sys.executable).parent / "learnsees-bench"
BENCH = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "benchmarks.cli"]

SUITE = """
name = "board-test"
seeds = [0, 1]
eval_episodes = 5

[[runs]]
task = "learnsees/GridWorld-v0"
algorithms = ["random"]
train_steps = 300

[[runs]]
task = "learnsees/CostCartPole-v0"
algorithms = ["random"]
train_steps = 300
"""


def bench(*args: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*BENCH, *map(str, args)], capture_output=True, text=True, cwd=ROOT, timeout=300
    )


def invoke(*args: object) -> Result:
    """The command line, in this process."""
    return CliRunner().invoke(app, [str(a) for a in args])


def folder_digest(folder: Path) -> str:
    """sha256 over every file's relative path and bytes: any change to the folder shows."""
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        digest.update(path.relative_to(folder).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def submit_twice(base: Path) -> None:
    """The suite run by the command line (in this process), submitted twice: logs referenced
    and logs copied."""
    suite = base / "suite.toml"
    suite.write_text(SUITE)
    out = base / "runs"
    result = invoke("run", suite, "--out", out, "--workers", "2")
    assert result.exit_code == 0, result.stderr
    referenced = invoke("submit", out, "--name", "Board test", "--board", base / "referenced")
    assert referenced.exit_code == 0, referenced.stderr
    copied = invoke("submit", out, "--name", "Board test", "--board", base / "copied",
                    "--copy-logs")
    assert copied.exit_code == 0, copied.stderr


@pytest.fixture
def submitted(shared) -> dict[str, Path]:
    """:func:`submit_twice`, done once in the session; the tests only read it."""
    base = shared("submit-verify", submit_twice)
    return {"base": base, "runs": base / "runs", "referenced": base / "referenced",
            "copied": base / "copied"}


def only_submission(board: Path) -> Path:
    (path,) = sorted((board / "submissions").glob("*.json"))
    return path


def test_submission_records_every_seed_its_hashes_and_aggregates(submitted):
    path = only_submission(submitted["referenced"])
    data = json.loads(path.read_text())
    assert schema_error(data) is None
    assert path.stem == data["id"] and data["id"].startswith("board-test-")
    assert data["logs"] == "../runs"
    runs = submitted["runs"]
    assert [(e["variant"], e["algorithm"]) for e in data["entries"]] == [
        ("learnsees__CostCartPole-v0", "random"), ("learnsees__GridWorld-v0", "random"),
    ]
    for entry in data["entries"]:
        assert [s["seed"] for s in entry["seeds"]] == [0, 1]
        for seed in entry["seeds"]:
            folder = runs / seed["folder"]
            assert seed["summary"] == json.loads((folder / "summary.json").read_text())
            assert seed["config"] == json.loads((folder / "run.json").read_text())
            assert seed["config"]["git"]["commit"] in data["git_commits"]
            for role, name in (("mcap", "steps.mcap"), ("checkpoint", "policy.json"),
                               ("run_json", "run.json")):
                record = seed["files"][role]
                assert record["path"] == f"{seed['folder']}/{name}"
                assert record["sha256"] == sha256_file(folder / name)
                assert record["bytes"] == (folder / name).stat().st_size
        assert entry["aggregates"] == aggregate(s["summary"] for s in entry["seeds"])
    # the same runs cannot be submitted twice
    again = invoke("submit", runs, "--name", "Board test", "--board", submitted["referenced"])
    assert again.exit_code == 2 and "already on the board" in again.stderr


def test_a_genuine_submission_verifies_and_reproduces_without_touching_the_board(submitted):
    for board in (submitted["referenced"], submitted["copied"]):
        before = folder_digest(board)
        plain = bench("verify", "--board", board, "--strict")  # the installed command
        assert plain.returncode == 0, plain.stderr
        assert ": verified (" in plain.stdout and "4 of 4 seeds" in plain.stdout
        assert folder_digest(board) == before
    board = submitted["copied"]
    rerun = invoke("verify", "--board", board, "--rerun", "--workers", "2")  # both at once
    assert rerun.exit_code == 0, rerun.stderr
    assert ": reproduced (" in rerun.stdout
    assert ("rerun matched, steps.mcap sha256 and summary: "
            "learnsees__CostCartPole-v0/random/seed-0, "
            "learnsees__GridWorld-v0/random/seed-0") in rerun.stdout
    assert folder_digest(board) == before


def test_runs_made_under_the_regime_reproduce_on_any_x86_64_on_the_board(submitted, tmp_path):
    board = tmp_path / "board"
    shutil.copytree(submitted["copied"], board)
    data = json.loads(only_submission(board).read_text())
    assert {seed["config"]["numeric_regime"]["regime"]
            for entry in data["entries"] for seed in entry["seeds"]} == {1}
    result = invoke("leaderboard", "--board", board, "--rerun")
    assert result.exit_code == 0, result.stderr
    readme = (board / "README.md").read_text()
    assert "| Board test | reproduced on any x86-64 (regime 1) | random |" in readme
    with (board / "leaderboard.csv").open() as handle:
        assert {row["reproducible_on"] for row in csv.DictReader(handle)} == {
            "any x86-64 (regime 1)"
        }


# -- tampered copies --------------------------------------------------------------------------

Tamper = Callable[[Path, dict], None]


def edit_submission(board: Path, change: Callable[[dict], None]) -> None:
    path = only_submission(board)
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


def seed_record(data: dict, variant: str, seed: int) -> dict:
    entry = next(e for e in data["entries"] if e["variant"] == variant)
    return next(s for s in entry["seeds"] if s["seed"] == seed)


def log_file(board: Path, data: dict, variant: str, seed: int, role: str) -> Path:
    return board / data["logs"] / seed_record(data, variant, seed)["files"][role]["path"]


def changed_metric(board: Path, data: dict) -> None:
    """A better eval return for one seed, with the aggregates made to agree with it."""
    def change(d: dict) -> None:
        entry = next(e for e in d["entries"] if e["variant"] == "learnsees__CostCartPole-v0")
        entry["seeds"][0]["summary"]["eval/return_mean"] += 1.0
        entry["aggregates"] = aggregate(s["summary"] for s in entry["seeds"])
    edit_submission(board, change)


def changed_aggregate(board: Path, data: dict) -> None:
    def change(d: dict) -> None:
        d["entries"][1]["aggregates"]["train/violation_rate"]["mean"] *= 0.5
    edit_submission(board, change)


def flipped_mcap_byte(board: Path, data: dict) -> None:
    mcap = log_file(board, data, "learnsees__GridWorld-v0", 1, "mcap")
    raw = bytearray(mcap.read_bytes())
    raw[len(raw) // 2] ^= 0x01
    mcap.write_bytes(bytes(raw))


def swapped_mcap_rehashed(board: Path, data: dict) -> None:
    """Seed 1's log passed off as seed 0's, hashes updated to match."""
    source = log_file(board, data, "learnsees__GridWorld-v0", 1, "mcap")
    target = log_file(board, data, "learnsees__GridWorld-v0", 0, "mcap")
    shutil.copyfile(source, target)

    def change(d: dict) -> None:
        record = seed_record(d, "learnsees__GridWorld-v0", 0)["files"]["mcap"]
        record["sha256"], record["bytes"] = sha256_file(target), target.stat().st_size
    edit_submission(board, change)


def swapped_checkpoint_rehashed(board: Path, data: dict) -> None:
    """Seed 1's policy passed off as seed 0's: only re-evaluating it can tell."""
    source = log_file(board, data, "learnsees__CostCartPole-v0", 1, "checkpoint")
    target = log_file(board, data, "learnsees__CostCartPole-v0", 0, "checkpoint")
    shutil.copyfile(source, target)

    def change(d: dict) -> None:
        record = seed_record(d, "learnsees__CostCartPole-v0", 0)["files"]["checkpoint"]
        record["sha256"], record["bytes"] = sha256_file(target), target.stat().st_size
    edit_submission(board, change)


def changed_config(board: Path, data: dict) -> None:
    def change(d: dict) -> None:
        seed_record(d, "learnsees__GridWorld-v0", 0)["config"]["spec"]["train_steps"] = 200
    edit_submission(board, change)


def missing_mcap(board: Path, data: dict) -> None:
    log_file(board, data, "learnsees__CostCartPole-v0", 1, "mcap").unlink()


def changed_config_logs_absent(board: Path, data: dict) -> None:
    """No logs to compare against: only re-executing the recorded config can tell."""
    changed_config(board, data)
    shutil.rmtree(board / data["logs"])


def changed_config_other_processor_logs_absent(board: Path, data: dict) -> None:
    """As above, and the run says it ran on another processor under the numeric regime: the
    refusal names the regime both ran under, and both processors."""
    def change(d: dict) -> None:
        config = seed_record(d, "learnsees__GridWorld-v0", 0)["config"]
        config["machine"] = {**config["machine"], "cpu": "Another CPU 9000"}
    edit_submission(board, change)
    changed_config_logs_absent(board, data)


def changed_config_other_processor_no_regime_logs_absent(board: Path, data: dict) -> None:
    """As above for a run made before the numeric regime: it reproduces only on its own
    processor kind, and the refusal says so."""
    def change(d: dict) -> None:
        del seed_record(d, "learnsees__GridWorld-v0", 0)["config"]["numeric_regime"]
    edit_submission(board, change)
    changed_config_other_processor_logs_absent(board, data)


def stripped_log_format_rehashed(board: Path, data: dict) -> None:
    """A format-2 run passed off as format 1 (whose rerun compares summaries only), run.json
    edited to agree and rehashed."""
    run_json = log_file(board, data, "learnsees__GridWorld-v0", 0, "run_json")
    config = json.loads(run_json.read_text())
    del config["log_format"]
    run_json.write_text(json.dumps(config, indent=2) + "\n")

    def change(d: dict) -> None:
        seed = seed_record(d, "learnsees__GridWorld-v0", 0)
        del seed["config"]["log_format"]
        record = seed["files"]["run_json"]
        record["sha256"], record["bytes"] = sha256_file(run_json), run_json.stat().st_size
    edit_submission(board, change)


def changed_mcap_hash_logs_absent(board: Path, data: dict) -> None:
    """Another log claimed for the same summary: only the rerun's own log can tell."""
    def change(d: dict) -> None:
        record = seed_record(d, "learnsees__GridWorld-v0", 0)["files"]["mcap"]
        record["sha256"] = "0" * 64
    edit_submission(board, change)
    shutil.rmtree(board / data["logs"])


CASES = [
    ("changed metric", changed_metric, [],
     "metric recomputed from the MCAP differs from the summary: eval/return_mean"),
    ("changed aggregate", changed_aggregate, [],
     "aggregate train/violation_rate does not follow from the per-seed summaries"),
    ("flipped MCAP byte", flipped_mcap_byte, [], "mcap "),
    ("swapped MCAP", swapped_mcap_rehashed, [], "the MCAP was recorded with seed '1'"),
    ("swapped checkpoint", swapped_checkpoint_rehashed, [],
     "re-evaluating the saved policy gives eval/"),
    ("changed config", changed_config, [], "recorded config differs from the run's run.json"),
    ("missing MCAP, strict", missing_mcap, ["--strict"], "logs absent (--strict)"),
    ("changed config, rerun", changed_config_logs_absent, ["--rerun", "--workers", "2"],
     "rerun from the recorded config differs: train/steps 200 != 300 (rerun != recorded)"),
    ("changed config, rerun, other processor", changed_config_other_processor_logs_absent,
     ["--rerun"], "train/steps 200 != 300 (rerun != recorded); both ran under numeric regime "
     "1 (recorded on Another CPU 9000 family"),
    ("changed config, rerun, other processor, no regime",
     changed_config_other_processor_no_regime_logs_absent, ["--rerun"],
     "train/steps 200 != 300 (rerun != recorded); the run was recorded on Another CPU 9000"),
    ("stripped log format", stripped_log_format_rehashed, [],
     "the MCAP was recorded with format_version '2', the submission says '1'"),
    ("other MCAP hash, rerun", changed_mcap_hash_logs_absent, ["--rerun"],
     "learnsees__GridWorld-v0/random/seed-0: rerun from the recorded config wrote another "
     "steps.mcap"),
]


@pytest.mark.parametrize(("tamper", "flags", "reason"), [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_a_tampered_copy_is_refused_in_one_line(submitted, tmp_path, tamper, flags, reason):
    board = tmp_path / "board"
    shutil.copytree(submitted["copied"], board)
    data = json.loads(only_submission(board).read_text())
    tamper(board, data)
    before = folder_digest(board)
    result = invoke("verify", "--board", board, *flags)
    assert result.exit_code == 2, (result.stdout, result.stderr)
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: refused "), result.stderr
    assert reason in lines[0], lines[0]
    if tamper is flipped_mcap_byte:
        assert "sha256 mismatch" in lines[0]
    assert folder_digest(board) == before


def test_absent_logs_are_unverified_unless_strict(submitted, tmp_path):
    board = tmp_path / "board"
    shutil.copytree(submitted["copied"], board)
    data = json.loads(only_submission(board).read_text())
    changed_config_logs_absent(board, data)
    result = invoke("verify", "--board", board)
    assert result.exit_code == 0, result.stderr
    assert ": unverified (" in result.stdout and "logs absent for 4 seeds" in result.stdout
    # --logs points verify at logs kept elsewhere
    elsewhere = invoke("verify", only_submission(submitted["referenced"]),
                       "--logs", submitted["runs"], "--strict")
    assert elsewhere.exit_code == 0 and ": verified (" in elsewhere.stdout, elsewhere.stderr


def test_regenerated_logs_are_the_same_bytes_and_verify(submitted, tmp_path):
    """Anyone can run the suite again and check the submission against their own logs."""
    suite = tmp_path / "suite.toml"
    suite.write_text(SUITE)
    again = tmp_path / "again"
    result = bench("run", suite, "--out", again, "--workers", "1")  # one at a time this time
    assert result.returncode == 0, result.stderr
    logs = sorted(p.relative_to(again) for p in again.rglob("steps.mcap"))
    assert len(logs) == 4
    for log in logs:
        assert (again / log).read_bytes() == (submitted["runs"] / log).read_bytes(), log
    verified = invoke("verify", only_submission(submitted["referenced"]), "--logs", again,
                      "--strict")
    assert verified.exit_code == 0 and ": verified (" in verified.stdout, verified.stderr


def test_an_old_log_format_is_rerun_by_its_summary_with_a_version_warning(submitted, tmp_path):
    """Runs recorded before log format 2 (wall-clock message times, as the board's first
    submissions) compare their rerun's summary only, and say so; versions that differ from
    the verifier's get one warning line."""
    board = tmp_path / "board"
    shutil.copytree(submitted["copied"], board)
    data = json.loads(only_submission(board).read_text())

    def change(d: dict) -> None:
        for entry in d["entries"]:
            for seed in entry["seeds"]:
                del seed["config"]["log_format"]
                seed["files"]["mcap"]["sha256"] = "0" * 64  # wall-clock logs never match
        d["entries"][0]["seeds"][0]["config"]["versions"]["numpy"] = "1.0.0"
    edit_submission(board, change)
    shutil.rmtree(board / data["logs"])
    result = invoke("verify", "--board", board, "--rerun")
    assert result.exit_code == 0, result.stderr
    assert ("rerun matched, summary only (log format 1, wall-clock message times): "
            "learnsees__CostCartPole-v0/random/seed-0") in result.stdout
    assert "steps.mcap sha256" not in result.stdout
    (warning,) = result.stderr.splitlines()
    assert warning.startswith("warning: ") and "numpy 1.0.0 (recorded) != " in warning


def test_a_file_that_breaks_the_schema_is_refused(submitted, tmp_path):
    board = tmp_path / "board"
    shutil.copytree(submitted["copied"], board)
    edit_submission(board, lambda d: d["entries"][0]["seeds"][0]["files"].pop("mcap"))
    result = invoke("verify", "--board", board)
    assert result.exit_code == 2
    assert "does not fit the submission schema" in result.stderr
    assert "'mcap' is a required property" in result.stderr


def test_a_folder_with_an_unfinished_run_is_not_submitted(submitted, tmp_path):
    runs = tmp_path / "runs"
    shutil.copytree(submitted["runs"], runs)
    (runs / "learnsees__GridWorld-v0" / "random" / "seed-1" / "summary.json").unlink()
    result = invoke("submit", runs, "--name", "partial", "--board", tmp_path / "board")
    assert result.exit_code == 2
    assert "1 unfinished run(s)" in result.stderr and "seed-1" in result.stderr
    assert not (tmp_path / "board").exists()


def test_the_finished_task_of_a_folder_is_submitted_alone(submitted, tmp_path):
    """--task submits one task's runs while another task's run is unfinished; the entry
    verifies, and a task with no finished run is refused in one line."""
    runs = tmp_path / "runs"
    shutil.copytree(submitted["runs"], runs)
    (runs / "learnsees__GridWorld-v0" / "random" / "seed-1" / "summary.json").unlink()
    board = tmp_path / "board"
    result = invoke("submit", runs, "--name", "CartPole only", "--board", board,
                    "--task", "CostCartPole-v0")  # fmt: skip
    assert result.exit_code == 0, result.stderr
    submission = json.loads(only_submission(board).read_text())
    assert {entry["task"] for entry in submission["entries"]} == {"learnsees/CostCartPole-v0"}
    assert invoke("verify", "--board", board).exit_code == 0
    unknown = invoke("submit", runs, "--name", "x", "--board", tmp_path / "other",
                     "--task", "PointGoal1-v0")  # fmt: skip
    assert unknown.exit_code == 2
    assert "--task 'PointGoal1-v0' has no finished run" in unknown.stderr
    assert len(unknown.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "other").exists()


def test_the_finished_seeds_of_a_folder_are_submitted_alone(submitted, tmp_path):
    """--seed submits some seeds' runs while another seed's run is unfinished; the entries
    hold only those seeds and verify, and a seed with no finished run is refused in one line."""
    runs = tmp_path / "runs"
    shutil.copytree(submitted["runs"], runs)
    (runs / "learnsees__GridWorld-v0" / "random" / "seed-1" / "summary.json").unlink()
    board = tmp_path / "board"
    result = invoke("submit", runs, "--name", "seed 0", "--board", board, "--seed", "0")
    assert result.exit_code == 0, result.stderr
    submission = json.loads(only_submission(board).read_text())
    assert len(submission["entries"]) == 2
    for entry in submission["entries"]:
        assert [seed["seed"] for seed in entry["seeds"]] == [0]
        assert entry["aggregates"] == aggregate(s["summary"] for s in entry["seeds"])
    verified = invoke("verify", "--board", board, "--strict")
    assert verified.exit_code == 0 and "2 of 2 seeds" in verified.stdout, verified.stderr
    unknown = invoke("submit", runs, "--name", "x", "--board", tmp_path / "other",
                     "--seed", "0", "--seed", "7")  # fmt: skip
    assert unknown.exit_code == 2
    assert "--seed 7 has no finished run" in unknown.stderr and "Its seeds: 0, 1" in unknown.stderr
    assert len(unknown.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "other").exists()


TWO_ALGORITHMS = """
name = "two-algorithms"
seeds = [0]
eval_episodes = 3

[[runs]]
task = "learnsees/GridWorld-v0"
algorithms = ["random", "linear-search"]
train_steps = 300
"""


def test_the_finished_algorithm_of_a_task_is_submitted_alone(tmp_path):
    """--algorithm submits one algorithm's runs while another algorithm's run on the same task
    is unfinished; the entry verifies, and an algorithm with no finished run is refused in one
    line."""
    suite = tmp_path / "suite.toml"
    suite.write_text(TWO_ALGORITHMS)
    runs = tmp_path / "runs"
    ran = invoke("run", suite, "--out", runs)
    assert ran.exit_code == 0, ran.stderr
    (runs / "learnsees__GridWorld-v0" / "linear-search" / "seed-0" / "summary.json").unlink()
    whole = invoke("submit", runs, "--name", "x", "--board", tmp_path / "refused")
    assert whole.exit_code == 2 and "1 unfinished run(s)" in whole.stderr
    board = tmp_path / "board"
    result = invoke("submit", runs, "--name", "random only", "--board", board,
                    "--algorithm", "random")  # fmt: skip
    assert result.exit_code == 0, result.stderr
    submission = json.loads(only_submission(board).read_text())
    assert [entry["algorithm"] for entry in submission["entries"]] == ["random"]
    verified = invoke("verify", "--board", board, "--strict")
    assert verified.exit_code == 0 and "1 of 1 seeds" in verified.stdout, verified.stderr
    unknown = invoke("submit", runs, "--name", "x", "--board", tmp_path / "other",
                     "--algorithm", "linear-search")  # fmt: skip
    assert unknown.exit_code == 2
    assert "--algorithm 'linear-search' has no finished run" in unknown.stderr
    assert "Its algorithms: random" in unknown.stderr
    assert len(unknown.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "other").exists() and not (tmp_path / "refused").exists()


def test_rerun_workers_below_one_are_refused(submitted):
    before = folder_digest(submitted["copied"])
    for command in ("verify", "leaderboard"):
        result = invoke(command, "--board", submitted["copied"], "--rerun", "--workers", "0")
        assert result.exit_code == 2
        assert result.stderr.strip() == "error: --workers must be at least 1, got 0"
    assert folder_digest(submitted["copied"]) == before
