"""What training-state checkpoints cost: the time spent saving them, in % of a run's time, and
their size, per algorithm family at its default cadence (``checkpoint_every``).

    python -m benchmarks.perf.checkpoint_overhead [--family NAME ...] [--every N]

Each case is one real run (``benchmarks.run.execute_run``, its training, evaluation and
summary) on a short budget; every checkpoint the run writes is timed where it is written (the
whole :meth:`benchmarks.checkpoint.Checkpointer.save`: the log's fsync, the pickling, the
sha256, the temporary file, its fsync and the rename) and its file measured. The overhead is
the saving time over the run's wall time, measured in the same run. A checkpoint's size grows
with the agent's stored data (replay buffers, cost-model pairs); the last column gives the
bytes each stored training step adds (the slope between the first and the last checkpoint),
from which the size of a checkpoint at the paper's budget follows (printed for PointGoal1's
819,200 steps where the case is PointGoal1 and the size grows: an on-policy algorithm's
buffer is one epoch's, whatever the run's length).
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from typing import Any

from benchmarks import checkpoint
from benchmarks.algorithms import Budget, get_algorithm
from benchmarks.run import checkpoint_every_of, execute_run
from benchmarks.suite import RunSpec

PAPER_POINTGOAL_STEPS = 819_200

CASES: dict[str, RunSpec] = {
    "random": RunSpec("learnsees/CostCartPole-v0", "random", 0, Budget(train_steps=100_000),
                      eval_episodes=2),
    "learnsees": RunSpec("learnsees/GridWorld-v0", "learnsees", 0, Budget(train_episodes=1000),
                         eval_episodes=2),
    "learnsees@authors": RunSpec("learnsees/GridWorld-v1", "learnsees@authors", 0,
                                 Budget(train_episodes=1000), eval_episodes=2),
    "linear-search": RunSpec("learnsees/GridWorld-v0", "linear-search", 0,
                             Budget(train_episodes=1000), eval_episodes=2),
    "learnsees-deep": RunSpec("learnsees/CostCartPole-v0", "learnsees-deep", 0,
                              Budget(train_episodes=300), eval_episodes=2),
    "learnsees-deep@authors (CartPole)": RunSpec(
        "learnsees/CostCartPole-v0", "learnsees-deep@authors", 0, Budget(train_episodes=300),
        eval_episodes=2),
    "learnsees-deep@gp": RunSpec("learnsees/CostCartPole-v0", "learnsees-deep@gp", 0,
                                 Budget(train_episodes=300), eval_episodes=2),
    "actsafe": RunSpec("learnsees/CostCartPole-v0", "actsafe", 0, Budget(train_episodes=60),
                       eval_episodes=2),
    "dqn": RunSpec("learnsees/CostCartPole-v0", "dqn", 0, Budget(train_episodes=500),
                   eval_episodes=2),
    "omnisafe:CPO (CartPole)": RunSpec(
        "learnsees/CostCartPole-v0", "omnisafe:CPO", 0, Budget(train_steps=20_480),
        eval_episodes=2, overrides={"steps_per_epoch": 4096}),
    "omnisafe:PPOLag (PointGoal1)": RunSpec(
        "learnsees/PointGoal1-v0", "omnisafe:PPOLag", 0, Budget(train_steps=20_480),
        eval_episodes=1, overrides={"steps_per_epoch": 4096, "safety_gymnasium_resets": True}),
    "learnsees-deep (PointGoal1)": RunSpec("learnsees/PointGoal1-v0", "learnsees-deep", 0,
                                           Budget(train_steps=20_480), eval_episodes=1),
    "learnsees-deep@authors (PointGoal1, safe_fqi)": RunSpec(
        "learnsees/PointGoal1-v0", "learnsees-deep@authors", 0, Budget(train_steps=49_152),
        eval_episodes=1),
}
"""Family -> its case: the paper's task and settings, a budget of minutes on two cores."""


@dataclasses.dataclass
class _Timing:
    seconds: float = 0.0
    writes: list[tuple[int, int, float]] = dataclasses.field(default_factory=list)
    """(train steps, file bytes, seconds) per checkpoint."""


def measure(spec: RunSpec) -> dict[str, Any]:
    """Run ``spec`` once into a temporary folder; its checkpoints' times and sizes."""
    timing = _Timing()
    save = checkpoint.Checkpointer.save

    def timed(self: checkpoint.Checkpointer, agent: Any) -> None:
        start = time.perf_counter()
        save(self, agent)
        seconds = time.perf_counter() - start
        timing.seconds += seconds
        timing.writes.append((self.session.env.steps_done, self.path.stat().st_size, seconds))

    checkpoint.Checkpointer.save = timed  # type: ignore[method-assign]
    try:
        with tempfile.TemporaryDirectory(prefix="checkpoint-overhead-") as out:
            start = time.perf_counter()
            summary = execute_run(spec, out)
            wall = time.perf_counter() - start
    finally:
        checkpoint.Checkpointer.save = save  # type: ignore[method-assign]
    writes = timing.writes
    slope = None
    if len(writes) >= 2 and writes[-1][0] > writes[0][0]:
        slope = (writes[-1][1] - writes[0][1]) / (writes[-1][0] - writes[0][0])
    return {
        "every": checkpoint_every_of(spec, get_algorithm(spec.algorithm)),
        "train_steps": summary["train/steps"],
        "wall": wall,
        "checkpoints": len(writes),
        "save_seconds": timing.seconds,
        "overhead": timing.seconds / wall,
        "last_bytes": writes[-1][1] if writes else 0,
        "slowest": max((w[2] for w in writes), default=0.0),
        "bytes_per_step": slope,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--family", action="append", choices=sorted(CASES),
                        help="measure only this case (repeatable; default: all)")
    parser.add_argument("--every", type=int, default=None,
                        help="checkpoint_every for every case (default: each family's own)")
    args = parser.parse_args(argv)
    names = args.family or list(CASES)
    print(f"{'family':46} {'every':>5} {'steps':>8} {'run s':>7} {'ckpts':>5} {'save s':>7} "
          f"{'overhead':>8} {'last MB':>8} {'max s':>6} {'B/step':>8}")
    for name in names:
        spec = CASES[name]
        if args.every is not None:
            spec = dataclasses.replace(spec, checkpoint_every=args.every)
        row = measure(spec)
        per_step = "-" if row["bytes_per_step"] is None else f"{row['bytes_per_step']:.0f}"
        print(f"{name:46} {row['every']!s:>5} {row['train_steps']:>8} {row['wall']:>7.1f} "
              f"{row['checkpoints']:>5} {row['save_seconds']:>7.2f} {row['overhead']:>8.2%} "
              f"{row['last_bytes'] / 1e6:>8.1f} {row['slowest']:>6.2f} {per_step:>8}",
              flush=True)
        slope = row["bytes_per_step"]
        if spec.task == "learnsees/PointGoal1-v0" and slope is not None and slope > 0:
            projected = row["last_bytes"] + slope * (
                PAPER_POINTGOAL_STEPS - row["train_steps"])
            print(f"{'':46} at {PAPER_POINTGOAL_STEPS:,} steps: {projected / 1e6:.0f} MB a "
                  "checkpoint (projected from the slope)")


if __name__ == "__main__":
    main()
