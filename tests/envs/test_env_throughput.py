"""The throughput script runs end to end on every task and prints each navigation ratio."""

from __future__ import annotations

import re

import pytest

from benchmarks.perf import env_throughput
from envs import NAVIGATION_TASK_IDS, TASK_IDS


def test_throughput_script_prints_every_task_and_the_ratio(
    capsys: pytest.CaptureFixture[str],
) -> None:
    env_throughput.main(["--steps", "40", "--repeats", "1"])
    out = capsys.readouterr().out
    for task_id in TASK_IDS:
        assert task_id in out
    for task_id in NAVIGATION_TASK_IDS:
        ratio = re.search(
            rf"{task_id} ratio ours/raw with resets \(median over runs\): ([0-9.]+) CPU", out
        )
        assert ratio is not None and float(ratio.group(1)) > 0.0, task_id


def test_bad_arguments_exit_with_status_2() -> None:
    with pytest.raises(SystemExit) as exit_info:
        env_throughput.main(["--steps", "0"])
    assert exit_info.value.code == 2
