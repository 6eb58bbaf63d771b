"""The navigation backend against raw Safety-Gymnasium, long: 10 seeds x 1,000 steps per task.

    python -m benchmarks.perf.nav_equality [--seeds 10] [--steps 1000] [--tasks ...]

For every navigation task (``envs.NAVIGATION_TASK_IDS``: PointGoal1 and its Goal family), ours
(``gymnasium.make``, the compiled-once backend of ``envs.nav_backend``) and raw
``safety_gymnasium.make("Safety<Name>-v0")`` are reset with the same seeds and stepped with the
same random actions, full episodes of T = 1000, each seed's reset following the previous
episode's end; a seed's episode is cut in the middle once (a ``reset(seed=...)`` mid-episode,
then the rest of the steps). Printed per task: steps compared, the largest observation and
reward differences, cost and end mismatches, and whether the physics state (qpos, qvel) ended
bit for bit equal. Exit status 1 when any task differs by more than 1e-9 (the unit tests,
tests/envs/test_nav_backend.py, check 2,000 steps per task and demand bit equality).

``--quick-suite``: instead, every run of the quick suite's PointGoal1 group (each algorithm,
``benchmarks/suites/quick.toml``) executed twice, on the backend and with
``backend="safety_gymnasium"`` (Safety-Gymnasium's own reset), into a temporary folder; printed
per run: whether the two ``summary.json`` are equal field for field except the wall time (and
the task kwargs and folder, which name the backend).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from envs import NAVIGATION_TASK_IDS
from envs.compat import prepare_safety_gymnasium

TOLERANCE = 1e-9


@dataclass(frozen=True)
class Comparison:
    """What differed between ours and raw on one task."""

    steps: int
    max_obs_diff: float
    max_reward_diff: float
    cost_mismatches: int
    end_mismatches: int
    state_equal: bool
    seconds: float

    @property
    def equal(self) -> bool:
        """Within the tolerance on every step, the same ends, the same final physics state."""
        return (
            self.max_obs_diff <= TOLERANCE
            and self.max_reward_diff <= TOLERANCE
            and self.cost_mismatches == 0
            and self.end_mismatches == 0
            and self.state_equal
        )


def compare(task_id: str, seeds: int, steps: int) -> Comparison:
    """Ours against raw on ``task_id`` (see the module docstring)."""
    prepare_safety_gymnasium()
    import safety_gymnasium

    start = time.perf_counter()
    ours: Any = gym.make(task_id)
    raw: Any = safety_gymnasium.make("Safety" + task_id.rpartition("/")[2])
    rng = np.random.default_rng(0)
    obs_diff = reward_diff = 0.0
    cost_bad = end_bad = done = 0
    for seed in range(seeds):
        cut = int(rng.integers(1, steps))  # the mid-episode reset(seed=...) of this seed
        for phase_seed, n in ((seed, cut), (seed + 1000, steps - cut)):
            obs_a, _ = ours.reset(seed=phase_seed)
            obs_b, _ = raw.reset(seed=phase_seed)
            obs_diff = max(obs_diff, float(np.max(np.abs(obs_a - obs_b))))
            for action in np.clip(0.5 + rng.uniform(-0.8, 0.8, (n, 2)), -1.0, 1.0):
                obs_a, reward_a, term_a, trunc_a, info = ours.step(action)
                obs_b, reward_b, cost_b, term_b, trunc_b, _ = raw.step(action)
                done += 1
                obs_diff = max(obs_diff, float(np.max(np.abs(obs_a - obs_b))))
                reward_diff = max(reward_diff, abs(float(reward_a) - float(reward_b)))
                cost_bad += info["cost"] != float(cost_b)
                end_bad += (term_a, trunc_a) != (term_b, trunc_b)
                if term_b or trunc_b:
                    break
    data_a, data_b = ours.unwrapped.builder.task.data, raw.unwrapped.task.data
    state = all(np.array_equal(getattr(data_a, k), getattr(data_b, k)) for k in ("qpos", "qvel"))
    ours.close()
    raw.close()
    seconds = time.perf_counter() - start
    return Comparison(done, obs_diff, reward_diff, cost_bad, end_bad, state, seconds)


SUMMARY_FIELDS_SKIPPED = ("wall_seconds", "task_kwargs", "task_folder")


def quick_suite_runs(out: Path) -> list[tuple[str, dict[str, Any], dict[str, Any]]]:
    """(algorithm, summary on the backend, summary on Safety-Gymnasium's reset) per run."""
    from benchmarks.run import execute_run
    from benchmarks.suite import expand, load_suite

    suite = load_suite(Path(__file__).resolve().parents[1] / "suites" / "quick.toml")
    results = []
    for spec in expand(suite):
        if spec.task != "learnsees/PointGoal1-v0":
            continue
        kwargs = {**spec.task_kwargs, "backend": "safety_gymnasium"}
        raw = dataclasses.replace(spec, task_kwargs=kwargs)
        ours_summary = execute_run(spec, out / "backend")
        raw_summary = execute_run(raw, out / "safety_gymnasium")
        results.append((spec.algorithm, ours_summary, raw_summary))
    return results


def main(argv: Sequence[str] | None = None) -> int:
    """Print one line per task; 1 when any differs."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.perf.nav_equality", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--seeds", type=int, default=10, help="reset seeds per task")
    parser.add_argument("--steps", type=int, default=1000, help="steps per seed (T = 1000)")
    parser.add_argument("--tasks", nargs="*", choices=NAVIGATION_TASK_IDS, metavar="TASK",
                        help="navigation tasks (default: all)")  # fmt: skip
    parser.add_argument("--quick-suite", action="store_true",
                        help="compare the quick suite's PointGoal1 summaries instead")  # fmt: skip
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.steps < 2:
        parser.error("--seeds must be >= 1 and --steps >= 2")
    failed = False
    if args.quick_suite:
        with tempfile.TemporaryDirectory() as tmp:
            for algorithm, ours, raw in quick_suite_runs(Path(tmp)):
                keys = sorted((set(ours) | set(raw)) - set(SUMMARY_FIELDS_SKIPPED))
                differ = [k for k in keys if ours.get(k) != raw.get(k)]
                failed |= bool(differ)
                print(f"quick suite, PointGoal1, {algorithm}: "
                      f"{'EQUAL summaries' if not differ else 'DIFFERENT: ' + ', '.join(differ)} "
                      f"(wall {ours['wall_seconds']:.0f} s on the backend, "
                      f"{raw['wall_seconds']:.0f} s on Safety-Gymnasium's reset)")  # fmt: skip
        return 1 if failed else 0
    for task_id in args.tasks or NAVIGATION_TASK_IDS:
        c = compare(task_id, args.seeds, args.steps)
        failed |= not c.equal
        print(
            f"{task_id}: {c.steps} steps, max |obs diff| {c.max_obs_diff:.3g}, max |reward diff| "
            f"{c.max_reward_diff:.3g}, cost mismatches {c.cost_mismatches}, end mismatches "
            f"{c.end_mismatches}, final qpos/qvel bit-equal {c.state_equal}: "
            f"{'EQUAL' if c.equal else 'DIFFERENT'} ({c.seconds:.1f} s)"
        )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
