"""What starting a run's process costs: the wall time of a tiny run in a spawned process (a
fresh interpreter that imports torch, gymnasium and the agent again, as
:class:`benchmarks.executors.LocalExecutor` started every run before), beside one forked from a
``forkserver`` that imported them once (as it starts them now).

    python -m benchmarks.perf.process_start [--algorithm NAME] [--task ID] [--steps N] [--runs K]

Each way runs the same run (``benchmarks.run.execute_run``, ``--steps`` training steps and one
evaluation episode) ``--runs`` times, one process after the other, under the numeric regime
(:mod:`benchmarks.numeric_regime`), and prints each process's wall time, from its start to
its end. The forkserver's first process includes the server's own imports; the rows after it
are what each further run of a suite, or each kill and resume of the resume tests, pays.
The last line says whether the two ways wrote the same ``steps.mcap`` bytes.

A forkserver reads the numeric libraries' environment once, at its own start (the regime's
variables, the thread limits), so the executor keeps one server per such environment
(:func:`benchmarks.executors._process_context`); this script starts both ways in one.
"""

from __future__ import annotations

import argparse
import multiprocessing
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks import numeric_regime
from benchmarks.algorithms import Budget
from benchmarks.executors import _process_context
from benchmarks.suite import RunSpec


def _run(spec: RunSpec, out: str) -> None:
    from benchmarks.run import execute_run

    execute_run(spec, out)


def timed_runs(method: str, spec: RunSpec, out: Path, runs: int) -> list[float]:
    """Wall seconds of ``runs`` processes started with ``method``, one after the other."""
    # forkserver: the executor's own (its preload, started in this environment)
    context: Any = (_process_context() if method == "forkserver"
                    else multiprocessing.get_context(method))
    times = []
    for k in range(runs):
        start = time.perf_counter()
        process = context.Process(target=_run, args=(spec, str(out / f"{method}-{k}")))
        process.start()
        process.join()
        if process.exitcode != 0:
            raise SystemExit(f"error: the {method} run ended with exit code {process.exitcode}")
        times.append(time.perf_counter() - start)
    return times


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--algorithm", default="learnsees-deep", help="(default: learnsees-deep)")
    parser.add_argument("--task", default="learnsees/CostCartPole-v0",
                        help="(default: learnsees/CostCartPole-v0)")
    parser.add_argument("--steps", type=int, default=20, help="training steps (default: 20)")
    parser.add_argument("--runs", type=int, default=4, help="processes each way (default: 4)")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.runs < 2:
        parser.error("--steps must be at least 1 and --runs at least 2")
    spec = RunSpec(args.task, args.algorithm, 0, Budget(train_steps=args.steps), eval_episodes=1)
    with tempfile.TemporaryDirectory() as scratch, numeric_regime.applied(numeric_regime.CURRENT):
        out = Path(scratch)
        print(f"{args.algorithm} on {args.task}, {args.steps} training steps, "
              f"{args.runs} processes each way")
        rows = {method: timed_runs(method, spec, out, args.runs)
                for method in ("spawn", "forkserver")}
        for method, times in rows.items():
            cells = " ".join(f"{t:6.2f}" for t in times)
            print(f"{method:10} s per process: {cells}   median after the first: "
                  f"{statistics.median(times[1:]):.2f}")
        ratio = statistics.median(rows["spawn"][1:]) / statistics.median(rows["forkserver"][1:])
        print(f"spawn / forkserver (medians after the first): {ratio:.1f}x")
        logs = {method: (out / f"{method}-0" / spec.relative_dir / "steps.mcap").read_bytes()
                for method in rows}
        same = logs["spawn"] == logs["forkserver"]
        print(f"steps.mcap the same bytes both ways: {'yes' if same else 'NO'}")


if __name__ == "__main__":
    main()
