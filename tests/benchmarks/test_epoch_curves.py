"""``python -m benchmarks.epoch_curves``: per-epoch means of full episodes, from the logs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from benchmarks.epoch_curves import epoch_curve, epoch_means, first_above, main, read_reference
from benchmarks.errors import UserError
from benchmarks.plots import EpisodeLog, read_episodes
from benchmarks.run import execute_run
from benchmarks.run_folders import find_runs
from benchmarks.suite import expand, parse_suite


def test_epoch_means_average_only_the_full_episodes_ending_in_each_epoch():
    # horizon 10, epochs of 25 steps: episodes end at 10, 20, 25 (a 5-step fragment), 35, 45,
    # 50 (fragment), 75 (25 steps: not full, so epoch 2 has none), 85 (full, epoch 3)
    log = EpisodeLog(
        end_step=np.array([10, 20, 25, 35, 45, 50, 75, 85]),
        episode_return=np.array([1.0, 3.0, 100.0, 5.0, 7.0, 100.0, 100.0, 9.0]),
        cost_sum=np.array([2.0, 4.0, 100.0, 0.0, 1.0, 100.0, 100.0, 6.0]),
        violations=np.zeros(8, dtype=np.int64),
    )
    returns, costs = epoch_means(log, epoch_steps=25, horizon=10, epochs=4)
    np.testing.assert_array_equal(returns, [2.0, 6.0, np.nan, 9.0])
    np.testing.assert_array_equal(costs, [3.0, 0.5, np.nan, 6.0])


def test_first_above_is_the_first_trailing_window_mean_over_the_level():
    means = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    assert first_above(means, 2.0, window=3) == 5  # mean(1, 2, 3) = 2 is not above 2
    assert first_above(means, 10.0, window=3) is None
    assert first_above(np.array([np.nan, 3.0]), 2.0, window=2) == 2


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``random`` on PointGoal1 (T = 1000), seeds 0 and 1, 3000 steps."""
    suite = parse_suite({
        "name": "epoch-curves-test", "seeds": [0, 1], "eval_episodes": 1,
        "runs": [{"task": "learnsees/PointGoal1-v0", "algorithms": ["random"],
                  "train_steps": 3000}],
    })  # fmt: skip
    out = tmp_path_factory.mktemp("epochs") / "runs"
    for spec in expand(suite):
        execute_run(spec, out)
    return out


def test_epoch_curve_is_the_mean_over_seeds_of_each_logs_epochs(run_dir):
    runs = [r for r in find_runs(run_dir) if r.algorithm == "random"]
    c = epoch_curve(runs, epoch_steps=1024)
    per_seed = [
        epoch_means(read_episodes(r.mcap), epoch_steps=1024, horizon=1000, epochs=3) for r in runs
    ]
    np.testing.assert_allclose(c.return_mean, np.mean([p[0] for p in per_seed], axis=0))
    np.testing.assert_allclose(c.cost_mean, np.mean([p[1] for p in per_seed], axis=0))
    assert c.seeds == 2 and list(c.epochs) == [1, 2, 3]


def test_main_writes_a_png_and_refuses_a_bad_reference(run_dir, tmp_path, capsys):
    reference = tmp_path / "ref.csv"
    reference.write_text("epoch,ep_cost_mean,ep_reward_mean\n1,3.0,-1.0\n2,2.0,0.5\n")
    np.testing.assert_array_equal(read_reference(reference)["ep_reward_mean"], [-1.0, 0.5])
    out = tmp_path / "epochs.png"
    args = [str(run_dir), "--task", "learnsees/PointGoal1-v0", "--algorithm", "random",
            "--epoch-steps", "1024", "--out", str(out)]  # fmt: skip
    assert main([*args, "--reference", str(reference)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "random: 3 epochs, 2 seed(s)" in capsys.readouterr().out
    out.unlink()
    reference.write_text("epoch,cost\n1,3.0\n")
    with pytest.raises(UserError, match="needs numeric columns"):
        read_reference(reference)
    assert main([*args, "--reference", str(reference)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "needs numeric columns" in err
    assert not out.exists()
