"""OmniSafe training speed on PointGoal1: through our adapter and recorder vs OmniSafe alone.

    python -m benchmarks.perf.omnisafe_throughput [--algo CPO] [--steps 4000] [--epochs 1]
        [--repeats 2]

"alone" is ``omnisafe.Agent(algo, "SafetyPointGoal1-v0")`` with OmniSafe's own Safety-Gymnasium
env (a new XML and MuJoCo compile per reset); "ours" is the suite's entry
(``learnsees/PointGoal1-v0`` on the compiled-once backend, through the CMDP adapter with
OmniSafe's own resets, ``safety_gymnasium_resets``, and the MCAP recorder): the same run, step for
step. Both get the same overrides (``--epochs`` epochs of ``--steps`` steps, seed 0, one torch
thread) and each measurement is a fresh process, alternating the two; the figures are the medians of
``total steps / seconds`` from building OmniSafe's agent (its train and evaluation envs) to the
end of ``learn()``, updates included, imports excluded, on two clocks: wall time and the
process's CPU time (which other processes on a shared machine do not inflate). With one epoch
the fixed costs (building the agent, the first compile) weigh in; more epochs approach the
per-epoch rate of a full-budget run.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path


def _alone(algo: str, steps: int, epochs: int, out: Path) -> tuple[float, float]:
    from envs.compat import prepare_safety_gymnasium

    prepare_safety_gymnasium()
    import omnisafe

    cfgs = {
        "seed": 0,
        "train_cfgs": {"total_steps": steps * epochs, "torch_threads": 1, "device": "cpu"},
        "algo_cfgs": {"steps_per_epoch": steps},
        "logger_cfgs": {"log_dir": str(out), "use_tensorboard": False, "use_wandb": False},
    }
    with contextlib.redirect_stdout(io.StringIO()):
        start, cpu = time.perf_counter(), time.process_time()
        agent = omnisafe.Agent(algo, "SafetyPointGoal1-v0", custom_cfgs=cfgs)
        agent.learn()
    total = steps * epochs
    return total / (time.perf_counter() - start), total / (time.process_time() - cpu)


def _ours(algo: str, steps: int, epochs: int, out: Path) -> tuple[float, float]:
    import gymnasium as gym

    from baselines import omnisafe_runner
    from benchmarks.algorithms import Budget
    from benchmarks.recorder import Recorder, RecordingWrapper

    budget = Budget(train_steps=steps * epochs)
    entry = omnisafe_runner.entry_for(algo)
    env = gym.make("learnsees/PointGoal1-v0")
    with Recorder(out / "steps.mcap", record_obs=False, obs_dim=60, epsilon_risk=0.0) as rec:
        recorded = RecordingWrapper(env, rec, "train", budget, seed=0)
        config = omnisafe_runner.OmniSafeConfig(steps_per_epoch=steps, safety_gymnasium_resets=True)
        agent = entry.make(config, recorded, 0)
        start, cpu = time.perf_counter(), time.process_time()
        agent.train(recorded, budget)
        seconds, cpu_seconds = time.perf_counter() - start, time.process_time() - cpu
    return steps * epochs / seconds, steps * epochs / cpu_seconds


def _measure(which: str, algo: str, steps: int, epochs: int) -> tuple[float, float]:
    command = [
        sys.executable,
        "-m",
        "benchmarks.perf.omnisafe_throughput",
        "--worker",
        which,
        "--algo",
        algo,
        "--steps",
        str(steps),
        "--epochs",
        str(epochs),
    ]
    done = subprocess.run(command, capture_output=True, text=True, check=True)
    result = json.loads(done.stdout.strip().splitlines()[-1])
    return float(result["steps_per_second"]), float(result["cpu_steps_per_second"])


def main(argv: Sequence[str] | None = None) -> None:
    """Command line (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", default="CPO")
    parser.add_argument("--steps", type=int, default=4000, help="steps per epoch")
    parser.add_argument("--epochs", type=int, default=1, help="epochs per run")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--worker", choices=("alone", "ours"), default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker is not None:
        with tempfile.TemporaryDirectory() as tmp:
            run = _alone if args.worker == "alone" else _ours
            wall_rate, cpu_rate = run(args.algo, args.steps, args.epochs, Path(tmp))
        print(json.dumps({"steps_per_second": wall_rate, "cpu_steps_per_second": cpu_rate}))
        return
    rates: dict[str, list[tuple[float, float]]] = {"alone": [], "ours": []}
    for repeat in range(args.repeats):
        order = ("alone", "ours") if repeat % 2 == 0 else ("ours", "alone")
        for which in order:
            rates[which].append(_measure(which, args.algo, args.steps, args.epochs))
    wall = {k: statistics.median(r[0] for r in v) for k, v in rates.items()}
    cpu = {k: statistics.median(r[1] for r in v) for k, v in rates.items()}
    print(
        f"{args.algo} on PointGoal1, {args.epochs} epoch(s) of {args.steps} steps per run, "
        f"{args.repeats} runs each"
    )
    for key, name in (("alone", "OmniSafe alone (SafetyPointGoal1-v0): "),
                      ("ours", "ours (learnsees/PointGoal1-v0):       ")):  # fmt: skip
        print(f"  {name}{wall[key]:8.1f} steps/s wall, {cpu[key]:8.1f} steps/s CPU  "
              f"{[round(r[0], 1) for r in rates[key]]}")  # fmt: skip
    print(f"  ratio ours / alone: {wall['ours'] / wall['alone']:.3f} wall time, "
          f"{cpu['ours'] / cpu['alone']:.3f} CPU time")  # fmt: skip


if __name__ == "__main__":
    main()
