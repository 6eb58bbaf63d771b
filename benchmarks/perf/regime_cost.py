"""What the numeric regime costs: steps per CPU second of each algorithm family, with and
without regime 1 (:mod:`benchmarks.numeric_regime`), side by side in one run.

    python -m benchmarks.perf.regime_cost [--repeats R] [--family NAME ...]

Each measurement is one short run (:data:`FAMILIES`: the algorithm, its task and budget) in a
fresh process started under the regime or under the environment as it is, as the executors
start a run; the process times :func:`benchmarks.run.execute_run` alone (imports excluded) by
its CPU clock and counts every training and evaluation step of the run's summary. The two
settings alternate, ``--repeats`` times each, and the fastest of each is kept (the figure
least disturbed by other processes, as ``timeit`` advises). The last column compares the runs'
``steps.mcap``: ``same`` with and without the regime, or ``regime changes it`` where the regime
moves a run's code path on this processor (each setting's repeats must agree among themselves).

The table gives the processor it was measured on: the regime pins AVX2, so on an AVX2
processor (without AVX-512) it changes only what a library would not pick by itself there
(MKL's branch for a non-Intel processor, for one), and on an AVX-512 one it gives up the
wider kernels.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from benchmarks import numeric_regime


@dataclass(frozen=True)
class Family:
    """One algorithm family's measured run."""

    algorithm: str
    task: str
    budget: dict[str, int]
    """``train_steps`` or ``train_episodes``."""
    overrides: dict[str, Any]


FAMILIES = (
    Family("random", "learnsees/CostCartPole-v0", {"train_steps": 20000}, {}),
    Family("learnsees", "learnsees/GridWorld-v0", {"train_episodes": 30}, {}),
    Family("linear-search", "learnsees/GridWorld-v0", {"train_episodes": 60}, {}),
    Family("learnsees-deep", "learnsees/CostCartPole-v0", {"train_steps": 3000}, {}),
    Family("dqn", "learnsees/CostCartPole-v0", {"train_steps": 6000}, {}),
    Family("actsafe", "learnsees/CostCartPole-v0", {"train_episodes": 8}, {}),
    Family("omnisafe:CPO", "learnsees/CostCartPole-v0", {"train_steps": 8192},
           {"steps_per_epoch": 4096}),
    Family("omnisafe:PPOLag", "learnsees/CostCartPole-v0", {"train_steps": 8192},
           {"steps_per_epoch": 4096}),
    Family("learnsees-deep", "learnsees/PointGoal1-v0", {"train_steps": 2000}, {}),
)
"""The families, each on a task it runs on, for a few seconds to a minute of CPU."""


def _child(family: Family, out: Path) -> dict[str, Any]:
    """Run one family in this process (started under the regime or not); its figures."""
    from benchmarks.algorithms import Budget
    from benchmarks.run import MCAP_NAME, execute_run
    from benchmarks.suite import RunSpec

    spec = RunSpec(
        task=family.task, algorithm=family.algorithm, seed=0,
        budget=Budget(**family.budget), eval_episodes=2, overrides=dict(family.overrides),
    )
    start = time.process_time()
    summary = execute_run(spec, out)
    cpu = time.process_time() - start
    log = spec.run_dir(out) / MCAP_NAME
    steps = int(summary["train/steps"]) + int(summary["eval/steps"])
    return {
        "cpu_seconds": cpu,
        "steps": steps,
        "sha256": hashlib.sha256(log.read_bytes()).hexdigest(),
        "regime": numeric_regime.record()["regime"],
    }


def measure(family: Family, regime: int | None) -> dict[str, Any]:
    """One run of ``family`` in a fresh process under ``regime`` (None: as the environment
    is, with the regime's variables removed)."""
    env = {k: v for k, v in os.environ.items() if k not in numeric_regime.PINNED}
    env.update(numeric_regime.variables(regime))
    env.update({name: "1" for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS",
                                       "OPENBLAS_NUM_THREADS")})
    with tempfile.TemporaryDirectory(prefix="learnsees-regime-") as tmp:
        request = json.dumps({"family": family.__dict__, "out": tmp})
        result = subprocess.run(
            [sys.executable, "-m", "benchmarks.perf.regime_cost", "--child", request],
            capture_output=True, text=True, env=env, check=False,
        )
    if result.returncode != 0:
        raise RuntimeError(f"{family.algorithm} failed: {result.stderr.strip()[-2000:]}")
    found: dict[str, Any] = json.loads(result.stdout.strip().splitlines()[-1])
    return found


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=2,
                        help="runs per family and setting; the fastest is kept (default 2)")
    parser.add_argument("--family", action="append", default=None,
                        help="only this algorithm (repeatable; default: all)")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        request = json.loads(args.child)
        print(json.dumps(_child(Family(**request["family"]), Path(request["out"]))))
        return
    from benchmarks.provenance import describe_machine, machine

    families = [f for f in FAMILIES if args.family is None or f.algorithm in args.family]
    console = Console(width=120)
    console.print(f"processor: {describe_machine(machine())} (without the regime)")
    table = Table(title="steps per CPU second, without and with numeric regime 1",
                  title_justify="left")
    for column in ("algorithm", "task", "steps", "without", "regime 1", "change",
                   "steps.mcap"):
        table.add_column(column, justify="left" if column in ("algorithm", "task") else "right")
    for family in families:
        best: dict[int | None, dict[str, Any]] = {}
        hashes: dict[int | None, set[str]] = {None: set(), 1: set()}
        for _ in range(args.repeats):
            for regime in (None, 1):
                found = measure(family, regime)
                hashes[regime].add(found["sha256"])
                if regime not in best or found["cpu_seconds"] < best[regime]["cpu_seconds"]:
                    best[regime] = found
        rates = {r: best[r]["steps"] / best[r]["cpu_seconds"] for r in best}
        if len(hashes[None]) > 1 or len(hashes[1]) > 1:
            same = f"not repeatable ({len(hashes[None])}/{len(hashes[1])} hashes)"
        else:
            same = "same" if hashes[None] == hashes[1] else "regime changes it"
        table.add_row(
            family.algorithm, family.task.split("/")[-1], str(best[1]["steps"]),
            f"{rates[None]:,.0f}", f"{rates[1]:,.0f}", f"{rates[1] / rates[None] - 1:+.1%}", same,
        )
        print(f"{family.algorithm} on {family.task}: measured", file=sys.stderr)
    console.print(table)


if __name__ == "__main__":
    main()
