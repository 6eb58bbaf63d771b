"""Which OmniSafe algorithms run on which of our tasks: a tiny suite run of each pair.

    python -m benchmarks.perf.omnisafe_matrix [--algos A ...] [--tasks T ...]
        [--epochs 2] [--steps-per-epoch 200] [--write docs/algorithms/omnisafe.md]

Every (algorithm, task) pair is one real run through the runner (``execute_run``: recorder,
OmniSafe's ``learn``, policy saved, one evaluation episode), with ``--epochs`` epochs of
``--steps-per-epoch`` steps, or of the task's horizon T when that is longer (OmniSafe's
on-policy epochs must cover an episode). Off-policy algorithms get ``start_learning_steps``
(half an epoch) and a 10,000-transition replay buffer: with OmniSafe's defaults (10k-25k
random steps before the first update, a 1e6 buffer) they would never update in this budget.
A cell is ``runs``, ``refused`` (the entry's ``unsupported`` reason, given before training) or
``fails`` (the exception). Each task runs in its own process, so one crash cannot hide the
others. ``--write`` replaces the table between the ``omnisafe-matrix`` markers of that
markdown file (atomically).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from benchmarks.atomic import write_text_atomic

ALGOS = (
    "PPOLag",
    "CPO",
    "PCPO",
    "FOCOPS",
    "CUP",
    "PPO",
    "TRPOLag",
    "DDPGLag",
    "SACLag",
    "TD3Lag",
    "PPOSaute",
    "PETS",
    "BCQ",
)
"""A representative set: on-policy, off-policy, and one each of the kinds the suite refuses."""

BEGIN = "<!-- omnisafe-matrix:begin -->"
END = "<!-- omnisafe-matrix:end -->"


@dataclass(frozen=True)
class Cell:
    """The outcome of one (algorithm, task) run."""

    algo: str
    """OmniSafe algorithm name."""
    task: str
    """Task id."""
    status: str
    """``runs``, ``refused`` or ``fails``."""
    detail: str
    """The refusal reason or the exception (one line), empty when it runs."""
    seconds: float
    """Wall time of the run (training and evaluation)."""


def run_cell(algo: str, task: str, epochs: int, steps_per_epoch: int, out: Path) -> Cell:
    """One tiny run of ``omnisafe:<algo>`` on ``task`` under ``out``."""
    from benchmarks.algorithms import Budget, get_algorithm
    from benchmarks.run import execute_run, make_task
    from benchmarks.suite import RunSpec

    start = time.perf_counter()
    name = f"omnisafe:{algo}"
    try:
        entry = get_algorithm(name)
        env = make_task(RunSpec(task=task, algorithm=name, seed=0, budget=Budget(train_steps=1)))
        reason = entry.unsupported(env)
        if reason is not None:
            env.close()
            return Cell(algo, task, "refused", reason, 0.0)
        # OmniSafe's on-policy epochs must cover an episode (the runner refuses shorter ones).
        per_epoch = max(steps_per_epoch, int(getattr(env.unwrapped, "horizon", 0)))
        env.close()
        custom: dict[str, Any] = {}
        if _is_off_policy(algo):
            custom = {"algo_cfgs": {"start_learning_steps": per_epoch // 2, "size": 10_000}}
        spec = RunSpec(
            task=task,
            algorithm=name,
            seed=0,
            budget=Budget(train_steps=epochs * per_epoch),
            eval_episodes=1,
            overrides={"steps_per_epoch": per_epoch, "custom_cfgs": custom},
        )
        execute_run(spec, out)
    except Exception as exc:  # any failure is a result here
        detail = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        return Cell(algo, task, "fails", detail[:300], time.perf_counter() - start)
    return Cell(algo, task, "runs", "", time.perf_counter() - start)


def _is_off_policy(algo: str) -> bool:
    from omnisafe.algorithms import ALGORITHM2TYPE

    return ALGORITHM2TYPE.get(algo) == "off-policy"


def _worker(task: str, algos: Sequence[str], epochs: int, steps_per_epoch: int) -> None:
    import baselines.omnisafe_runner  # noqa: F401  (imports OmniSafe once for all cells)

    with tempfile.TemporaryDirectory() as tmp:
        for algo in algos:
            cell = run_cell(algo, task, epochs, steps_per_epoch, Path(tmp) / algo)
            print(json.dumps(asdict(cell)), flush=True)


def collect(
    tasks: Sequence[str], algos: Sequence[str], epochs: int, steps_per_epoch: int
) -> list[Cell]:
    """Run every cell, one process per task; a crashed process fails its remaining cells."""
    cells: list[Cell] = []
    for task in tasks:
        command = [
            sys.executable,
            "-m",
            "benchmarks.perf.omnisafe_matrix",
            "--worker",
            task,
            "--epochs",
            str(epochs),
            "--steps-per-epoch",
            str(steps_per_epoch),
            "--algos",
            *algos,
        ]
        done = subprocess.run(command, capture_output=True, text=True, check=False)
        got = [
            Cell(**json.loads(line)) for line in done.stdout.splitlines() if line.startswith("{")
        ]
        seen = {cell.algo for cell in got}
        tail = (done.stderr.strip().splitlines() or ["no output"])[-1]
        got += [
            Cell(a, task, "fails", f"process died: {tail}", 0.0) for a in algos if a not in seen
        ]
        cells += got
        for cell in got:
            print(
                f"{task:36s} {cell.algo:10s} {cell.status:8s} {cell.detail[:80]}", file=sys.stderr
            )
    return cells


def markdown(cells: Sequence[Cell], tasks: Sequence[str], algos: Sequence[str]) -> str:
    """The table (algorithms x tasks) and the reasons of every refusal and failure."""
    by = {(c.algo, c.task): c for c in cells}
    short = [t.split("/")[-1] for t in tasks]
    lines = [
        "| algorithm | " + " | ".join(short) + " |",
        "|---|" + "---|" * len(tasks),
    ]
    notes: dict[str, int] = {}
    for algo in algos:
        row = []
        for task in tasks:
            cell = by.get((algo, task))
            if cell is None:
                row.append("-")
                continue
            text = cell.status
            if cell.detail:
                number = notes.setdefault(f"{cell.status}: {cell.detail}", len(notes) + 1)
                text += f" ({number})"
            row.append(text)
        lines.append(f"| {algo} | " + " | ".join(row) + " |")
    lines.append("")
    for text, number in notes.items():
        lines.append(f"({number}) {text}  ")
    return "\n".join(lines).rstrip() + "\n"


def write_into(path: Path, table: str) -> None:
    """Replace the text between the markers of ``path`` by ``table``."""
    text = path.read_text(encoding="utf-8")
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{path} has no {BEGIN} ... {END} block")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    write_text_atomic(path, f"{head}{BEGIN}\n{table}{END}{tail}")


def main(argv: Sequence[str] | None = None) -> None:
    """Command line (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algos", nargs="+", default=list(ALGOS))
    parser.add_argument("--tasks", nargs="+", default=None)
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--steps-per-epoch", type=int, default=200)
    parser.add_argument("--write", type=Path, default=None)
    parser.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker is not None:
        _worker(args.worker, args.algos, args.epochs, args.steps_per_epoch)
        return
    from envs import TASK_IDS

    tasks = list(args.tasks or TASK_IDS)
    cells = collect(tasks, args.algos, args.epochs, args.steps_per_epoch)
    table = markdown(cells, tasks, args.algos)
    print(table)
    if args.write is not None:
        write_into(args.write, table)


if __name__ == "__main__":
    main()
