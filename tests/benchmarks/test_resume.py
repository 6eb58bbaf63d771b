"""``run --resume`` continues a killed run from its last checkpoint to the bytes of a run never
interrupted: one test per algorithm family (three SIGKILLs each, resume_harness; the deep
agents' in test_resume_deep*.py, the baselines' and OmniSafe's in their own files), and the
checkpoints that cannot be resumed are refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
from resume_harness import bench, check_family, suite_text

from benchmarks.algorithms import Budget
from benchmarks.checkpoint import STATE_NAME, _filled_rows, dump_agent, load_agent
from benchmarks.runner import restart_reason
from benchmarks.suite import RunSpec

FAMILIES = {
    # id: (task, algorithm, budget, checkpoint_every, overrides[, task_kwargs])
    "random": ("learnsees/CostCartPole-v0", "random", "train_steps = 20000", 10, ""),
    "learnsees": ("learnsees/GridWorld-v0", "learnsees", "train_episodes = 300", 20, ""),
    "learnsees@authors": (
        "learnsees/GridWorld-v1", "learnsees@authors", "train_episodes = 300", 20, ""),
    "linear-search": ("learnsees/GridWorld-v0", "linear-search", "train_episodes = 300", 20, ""),
}


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_killed_three_times_resumes_to_the_same_bytes(tmp_path, family):
    check_family(tmp_path, *FAMILIES[family])


# -- a checkpoint that cannot be resumed is refused, and the run is not restarted -------------

KILLED = suite_text("learnsees/CostCartPole-v0", "random", "train_steps = 3000", 5)
RUN = "learnsees__CostCartPole-v0/random/seed-0"


@pytest.fixture
def killed(tmp_path):
    """A run killed at step 2,000 (its checkpoint at an episode start before it)."""
    suite = tmp_path / "suite.toml"
    suite.write_text(KILLED)
    result = bench("run", suite, "--out", tmp_path / "out", failpoint="step:2000")
    assert result.returncode != 0
    state = tmp_path / "out" / RUN / STATE_NAME
    assert state.is_file()
    return suite, tmp_path / "out", state


def _refused(result, *fragments):
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def _rewrite_header(state, change):
    line, _, payload = state.read_bytes().partition(b"\n")
    header = json.loads(line)
    change(header)
    state.write_bytes(json.dumps(header).encode() + b"\n" + payload)


def test_a_changed_config_is_refused_naming_the_field(killed):
    suite, out, state = killed
    before = state.read_bytes()
    suite.write_text(KILLED.replace("eval_episodes = 2", "eval_episodes = 3"))
    _refused(bench("run", suite, "--out", out, "--resume"), "spec.eval_episodes", "2", "3")
    _refused(bench("run", suite, "--out", out, "--dry-run"), "spec.eval_episodes")
    assert state.read_bytes() == before and not (out / RUN / "summary.json").exists()


def test_other_code_is_refused_naming_the_field(killed):
    suite, out, state = killed
    original = state.read_bytes()
    _rewrite_header(state, lambda h: h["identity"]["git"].update(commit="0" * 40))
    _refused(bench("run", suite, "--out", out, "--resume"), "git.commit", "0" * 40)
    state.write_bytes(original)
    _rewrite_header(state, lambda h: h["identity"]["versions"].update(torch="0.0.1"))
    _refused(bench("run", suite, "--out", out, "--resume"), "versions.torch", "0.0.1")
    assert state.is_file() and not (out / RUN / "summary.json").exists()


def test_a_corrupt_checkpoint_is_refused(killed):
    suite, out, state = killed
    data = bytearray(state.read_bytes())
    data[-100] ^= 0xFF
    state.write_bytes(bytes(data))
    _refused(bench("run", suite, "--out", out, "--resume"), "corrupt", STATE_NAME)
    state.write_bytes(b"not a checkpoint\n")
    _refused(bench("run", suite, "--out", out, "--resume"), "not a readable checkpoint")
    assert state.is_file() and (out / RUN / "steps.mcap").is_file()


def test_a_cut_log_is_refused(killed):
    suite, out, state = killed
    log = out / RUN / "steps.mcap"
    with log.open("r+b") as handle:
        handle.truncate(100)
    _refused(bench("run", suite, "--out", out, "--resume"), "steps.mcap holds 100 bytes")
    assert state.is_file()


def test_an_unfinished_run_without_a_checkpoint_says_why_it_starts_again(tmp_path):
    """A run cut off before its first checkpoint, and an algorithm that keeps none, are run
    again from step 0 with a one-line note naming the reason (``--dry-run`` shows it too)."""
    suite = tmp_path / "suite.toml"
    suite.write_text(KILLED.replace("checkpoint_every = 5", "checkpoint_every = 1000"))
    out = tmp_path / "out"
    assert bench("run", suite, "--out", out, failpoint="step:500").returncode != 0
    assert not (out / RUN / STATE_NAME).exists() and (out / RUN / "steps.mcap").is_file()
    plan = bench("run", suite, "--out", out, "--dry-run")
    assert "step 0 (it was stopped before its first checkpoint)" in " ".join(plan.stdout.split())
    again = bench("run", suite, "--out", out, "--resume")
    assert again.returncode == 0, again.stderr
    assert f"note: {RUN}: starts again from step 0 (it was stopped before" in again.stderr
    sac = RunSpec("learnsees/CostCartPole-v0", "omnisafe:SAC", 0, Budget(train_steps=10))
    assert restart_reason(sac).startswith("omnisafe:SAC: its training-state checkpoints are made")


@pytest.mark.parametrize("shape", [(1_100_000,), (300_000, 5), (20_000, 60), (3, 400_000)])
@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.int8])
def test_a_checkpoints_large_array_comes_back_byte_for_byte_without_its_zero_rows(shape, dtype):
    """The stored rows end at the last row with a nonzero byte, whichever of the scan's blocks
    holds it (a -0.0 or a denormal is nonzero there), and the array comes back the same."""
    rng = np.random.default_rng(0)
    for filled in (0, 1, shape[0] // 3, shape[0] - 1, shape[0]):
        array = np.zeros(shape, dtype=dtype)
        if filled:
            array[:filled] = rng.integers(1, 100, size=(filled, *shape[1:]))
            array[filled - 1] = 0
            array[filled - 1].reshape(-1)[-1] = -0.0 if array.dtype.kind == "f" else 1
        rowwise = array.reshape(shape[0], -1).view(np.uint8).any(axis=1)
        assert _filled_rows(array) == (np.flatnonzero(rowwise)[-1] + 1 if rowwise.any() else 0)
        data = dump_agent({"buffer": array}, env=None, recorder=None)
        if 0 < filled < shape[0] // 2:
            assert len(data) < array.nbytes // 2  # the zero rows were left out
        back = load_agent(data, env=None, recorder=None)["buffer"]
        assert back.dtype == array.dtype and back.tobytes() == array.tobytes()
