"""The numeric regime decides the code path, not the environment a run is started from.

ActSafe's dynamics network on CostCartPole is the suite's most sensitive run: its
``steps.mcap`` changes with torch's ATen CPU capability and with MKL's CNR branch (the
control below shows it). Started from two shells that set those variables differently, the
suite's executor gives it the same bytes, because it starts each run under regime 1.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from bench_cli import bench

from benchmarks import numeric_regime
from benchmarks.errors import UserError
from benchmarks.executors import LocalExecutor, SuiteProgress
from benchmarks.provenance import reproducible_on
from benchmarks.suite import expand, load_suite

SUITE = """
name = "regime"
seeds = [0]
eval_episodes = 1

[[runs]]
task = "learnsees/CostCartPole-v0"
algorithms = ["actsafe"]
train_episodes = 4
"""

UNPINNED = {"ATEN_CPU_CAPABILITY": "default", "MKL_CBWR": "COMPATIBLE"}
"""What a user's shell may have set: the scalar ATen kernels and MKL's SSE2 branch."""

LOG = Path("learnsees__CostCartPole-v0", "actsafe", "seed-0")


def _shell(monkeypatch: pytest.MonkeyPatch, extra: dict[str, str]) -> None:
    """This process's environment as a shell that sets ``extra`` and none of the regime's
    other variables would have it. The executor starts its runs' fork server in that
    environment (and a new one when it changes), so each run's torch loads under it, as in a
    process started from that shell."""
    for name in numeric_regime.PINNED:
        monkeypatch.delenv(name, raising=False)
    for name, value in extra.items():
        monkeypatch.setenv(name, value)


@pytest.mark.slow
def test_the_regime_not_the_environment_decides_the_bytes(tmp_path, monkeypatch):
    suite = tmp_path / "regime.toml"
    suite.write_text(SUITE)
    specs = expand(load_suite(suite))

    # control: without the regime, the environment's settings change the log
    for name, extra in (("bare-unpinned", UNPINNED), ("bare-plain", {})):
        _shell(monkeypatch, extra)
        with SuiteProgress(specs) as display:
            outcomes = LocalExecutor(1, regime=None).run(specs, tmp_path / name, display)
        assert all(outcome.summary is not None for outcome in outcomes), outcomes
    unpinned = (tmp_path / "bare-unpinned" / LOG / "steps.mcap").read_bytes()
    plain = (tmp_path / "bare-plain" / LOG / "steps.mcap").read_bytes()
    assert unpinned != plain, "the control run did not depend on the variables"

    # the suite's command line: the same bytes from both environments, recorded as regime 1
    for name, extra in (("unpinned", UNPINNED), ("plain", {})):
        _shell(monkeypatch, extra)
        result = bench("run", suite, "--out", tmp_path / name)
        assert result.returncode == 0, result.stderr[-2000:]
    first = (tmp_path / "unpinned" / LOG / "steps.mcap").read_bytes()
    assert first == (tmp_path / "plain" / LOG / "steps.mcap").read_bytes()
    for name in ("unpinned", "plain"):
        recorded = json.loads((tmp_path / name / LOG / "run.json").read_text())
        assert recorded["numeric_regime"] == {
            "regime": 1, "variables": dict(sorted(numeric_regime.REGIMES[1].items()))
        }


def test_record_names_the_regime_only_when_every_variable_holds_it():
    pinned = dict(numeric_regime.REGIMES[1])
    assert numeric_regime.record(pinned)["regime"] == 1
    assert numeric_regime.record({**pinned, "MKL_CBWR": "AUTO"})["regime"] is None
    partial = {k: v for k, v in pinned.items() if k != "ONEDNN_MAX_CPU_ISA"}
    found = numeric_regime.record(partial)
    assert found["regime"] is None and found["variables"]["ONEDNN_MAX_CPU_ISA"] is None


def test_applied_replaces_the_users_value_and_restores_it(monkeypatch):
    monkeypatch.setenv("ATEN_CPU_CAPABILITY", "default")
    monkeypatch.delenv("MKL_CBWR", raising=False)
    with numeric_regime.applied(1):
        assert numeric_regime.record()["regime"] == 1
    assert os.environ["ATEN_CPU_CAPABILITY"] == "default" and "MKL_CBWR" not in os.environ
    with numeric_regime.applied(None):
        assert os.environ["ATEN_CPU_CAPABILITY"] == "default"


def test_an_unknown_regime_is_refused_in_one_line():
    with pytest.raises(UserError, match="numeric regime 7 is not known"):
        LocalExecutor(1, regime=7)
    assert numeric_regime.recorded_regime({"numeric_regime": {"regime": 1}}) == 1
    assert numeric_regime.recorded_regime({}) is None


def test_a_board_entry_reproduces_anywhere_only_when_every_run_had_the_regime():
    regime = {"numeric_regime": {"regime": 1}}
    old = {"machine": {"cpu": "AMD EPYC", "family": "26", "model": "2",
                       "torch_cpu_capability": "AVX512"}}
    assert reproducible_on([regime, regime]) == "any x86-64 (regime 1)"
    assert reproducible_on([{**regime, **old}, old]) == "AMD EPYC family 26 model 2 (AVX512)"
    assert reproducible_on([{}]) == "its own processor kind (not recorded)"


TINY = """
name = "tiny"
seeds = [0]
eval_episodes = 1

[[runs]]
task = "learnsees/GridWorld-v0"
algorithms = ["random"]
train_steps = 5
"""


def test_each_run_loads_torch_under_its_own_regime_in_one_process(tmp_path, monkeypatch):
    """Runs of three regimes in turn from one process (as `verify --rerun` re-runs old and new
    entries): each run's torch loads under its own regime, as a spawned process would, although
    the executor forks them from a server that imported torch once."""
    suite = tmp_path / "tiny.toml"
    suite.write_text(TINY)
    specs = expand(load_suite(suite))
    monkeypatch.setenv("ATEN_CPU_CAPABILITY", "default")  # what a user's shell may set
    seen = []
    for k, regime in enumerate((1, None, 1)):
        out = tmp_path / f"run-{k}"
        with SuiteProgress(specs) as display:
            outcomes = LocalExecutor(1, regime=regime).run(specs, out, display)
        assert outcomes[0].summary is not None, outcomes[0].error
        recorded = json.loads((out / specs[0].relative_dir / "run.json").read_text())
        seen.append((recorded["numeric_regime"]["regime"],
                     recorded["machine"]["torch_cpu_capability"]))
    assert seen == [(1, "AVX2"), (None, "DEFAULT"), (1, "AVX2")]
