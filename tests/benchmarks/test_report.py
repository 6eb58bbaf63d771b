"""``learnsees-bench report``: tables that agree with ``aggregate``, plots read from the MCAPs."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from benchmarks.cli import app
from benchmarks.metrics import aggregate
from benchmarks.plots import curve, read_episodes
from benchmarks.run import execute_run
from benchmarks.suite import expand, parse_suite

VARIANTS = ("learnsees__CostCartPole-v0", "learnsees__GridWorld-v0+epsilon_risk=1.25")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``random`` on GridWorld (a kwarg, so a task folder with +) and CostCartPole, 2 seeds."""
    suite = parse_suite({
        "name": "report-test", "seeds": [0, 1], "eval_episodes": 4,
        "runs": [
            {"task": "learnsees/GridWorld-v0", "task_kwargs": {"epsilon_risk": 1.25},
             "algorithms": ["random"], "train_steps": 500},
            {"task": "learnsees/CostCartPole-v0", "algorithms": ["random"], "train_steps": 600},
        ],
    })
    out = tmp_path_factory.mktemp("report") / "runs"
    for spec in expand(suite):
        execute_run(spec, out)
    result = CliRunner().invoke(app, ["report", str(out)])
    assert result.exit_code == 0, result.stderr
    return out


def summaries(run_dir: Path, variant: str) -> list[dict]:
    paths = sorted(run_dir.glob(f"{variant}/*/seed-*/summary.json"))
    return [json.loads(p.read_text()) for p in paths]


def test_report_writes_a_table_and_plots_per_task(run_dir):
    folder = run_dir / "report"
    names = {p.name for p in folder.iterdir()}
    expected = {"README.md"}
    for variant in VARIANTS:
        expected |= {f"{variant}.md", f"{variant}.csv", f"{variant}.curves.png",
                     f"{variant}.cost_hist.png"}
    assert names == expected  # nothing else, no temporary files left behind
    for variant in VARIANTS:
        for kind in ("curves", "cost_hist"):
            assert (folder / f"{variant}.{kind}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    page = (folder / "learnsees__GridWorld-v0+epsilon_risk=1.25.md").read_text()
    assert page.startswith("## learnsees/GridWorld-v0 (epsilon_risk=1.25)")
    assert "| random | 2 | 500 |" in page


def test_csv_numbers_are_the_aggregates_of_the_summaries(run_dir):
    for variant in VARIANTS:
        with (run_dir / "report" / f"{variant}.csv").open() as handle:
            (row,) = list(csv.DictReader(handle))
        stats = aggregate(summaries(run_dir, variant))
        assert row["algorithm"] == "random" and row["seeds"] == "2"
        assert row["task_folder"] == variant
        assert float(row["train_steps"]) == stats["train/steps"]["mean"]
        for metric, prefix in (("train/violation_rate", "train_violation_rate"),
                               ("eval/return_mean", "eval_return"),
                               ("eval/violation_rate", "eval_violation_rate")):
            assert float(row[f"{prefix}_mean"]) == stats[metric]["mean"]
            assert float(row[f"{prefix}_se"]) == stats[metric]["se"]
            assert [float(row[f"{prefix}_ci95_low"]), float(row[f"{prefix}_ci95_high"])] == (
                stats[metric]["ci95"]
            )
        assert float(row["wall_seconds_mean"]) == stats["wall_seconds"]["mean"]


def test_plotted_episodes_add_up_to_the_step_metrics(run_dir):
    """The plots read /train/episode; their sums must equal the metrics of /train/step."""
    for variant in VARIANTS:
        logs, rates = [], []
        for summary_path in sorted(run_dir.glob(f"{variant}/*/seed-*/summary.json")):
            summary = json.loads(summary_path.read_text())
            log = read_episodes(summary_path.parent / "steps.mcap", "train")
            assert log.end_step[-1] == summary["train/steps"]
            assert len(log.end_step) == summary["train/episodes"]
            assert log.violations.sum() == summary["train/violations"]
            assert log.cost_sum.sum() == pytest.approx(summary["train/cost_sum"])
            assert log.episode_return.mean() == pytest.approx(summary["train/return_mean"])
            logs.append(log)
            rates.append(summary["train/violation_rate"])
        rate = curve(logs, "violation_rate")
        # the running violation rate ends at the runs' violation rate, mean ± se over seeds
        assert rate.mean[-1] == pytest.approx(np.mean(rates))
        assert rate.se[-1] == pytest.approx(np.std(rates, ddof=1) / np.sqrt(2))
        assert np.all(np.diff(rate.steps) > 0) and rate.steps[-1] == max(
            log.end_step[-1] for log in logs
        )


def test_report_is_deterministic(run_dir, tmp_path):
    before = {p.name: p.read_bytes() for p in (run_dir / "report").iterdir()}
    result = CliRunner().invoke(app, ["report", str(run_dir)])
    assert result.exit_code == 0
    assert "learnsees/CostCartPole-v0" in result.stdout
    after = {p.name: p.read_bytes() for p in (run_dir / "report").iterdir()}
    assert after == before


@pytest.mark.parametrize("make", ["missing", "empty"])
def test_report_of_a_folder_without_runs_is_one_line_exit_2(tmp_path, make):
    folder = tmp_path / "runs"
    if make == "empty":
        folder.mkdir()
    result = CliRunner().invoke(app, ["report", str(folder)])
    assert result.exit_code == 2
    assert len(result.stderr.splitlines()) == 1 and result.stderr.startswith("error: ")
    assert not (folder / "report").exists()
