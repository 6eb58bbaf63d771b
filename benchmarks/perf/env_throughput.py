"""Random-policy env steps per second of every registered task, and navigation against raw.

    python -m benchmarks.perf.env_throughput [--steps N] [--repeats R] [--seed S] [--tasks ...]

Each suite task is built with ``gymnasium.make`` (the wrappers a run gets) and stepped
``--steps`` times with actions drawn beforehand from its seeded action space; only ``step``
calls are timed, on two clocks: wall time, and this thread's CPU time, which other processes on
a shared machine do not inflate. Resets are reported on their own.

For every navigation task (PointGoal1 and its Goal family, on the compiled-once backend of
``envs.nav_backend``), ours (``learnsees/<Name>-v0``) and raw ``safety_gymnasium.make(
"Safety<Name>-v0")`` (a new XML and compile per reset) are measured side by side: stepped in
lockstep with the same actions, alternating which steps first, resetting both at episode ends
(T = 1000), ``--repeats`` times (a new layout each). Printed per task: steps per second with the
resets at episode ends included (what a training run gets; the env's first reset, which
compiles in both, is left out) and without them, the median reset time, and the ratio ours/raw
of the steps per second with resets (median over repeats), on each clock.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
from rich.console import Console
from rich.table import Table

from envs import NAVIGATION_TASK_IDS, TASK_IDS
from envs.compat import prepare_safety_gymnasium

CLOCKS = {"wall": time.perf_counter, "cpu": time.thread_time}
"""Wall time, and the CPU time of this thread (blind to other processes on a busy machine)."""


@dataclass(frozen=True)
class Throughput:
    """One measurement of a task under a random policy."""

    wall_steps_per_second: float
    """``step`` calls per second of wall time spent inside ``step``."""
    cpu_steps_per_second: float
    """``step`` calls per second of this thread's CPU time spent inside ``step``."""
    reset_seconds: float
    """Mean wall time of one ``reset`` after the first (the first alone when no other; a
    navigation task's first reset compiles its model)."""


def _timed_step(env: Any, action: Any, spent: dict[str, float]) -> bool:
    """Step ``env``, add the time taken to ``spent`` per clock; True at an episode's end."""
    starts = {name: clock() for name, clock in CLOCKS.items()}
    out = env.step(action)
    for name, clock in CLOCKS.items():
        spent[name] += clock() - starts[name]
    return bool(out[-3] or out[-2])  # terminated or truncated, in both step APIs (5 or 6 items)


def measure(env: Any, actions: Sequence[Any], *, seed: int) -> Throughput:
    """Step ``env`` through ``actions``, resetting at episode ends."""
    start = time.perf_counter()
    env.reset(seed=seed)
    first = time.perf_counter() - start
    later: list[float] = []
    spent = dict.fromkeys(CLOCKS, 0.0)
    for action in actions:
        if _timed_step(env, action, spent):
            start = time.perf_counter()
            env.reset()
            later.append(time.perf_counter() - start)
    n = len(actions)
    reset = statistics.mean(later) if later else first
    return Throughput(n / spent["wall"], n / spent["cpu"], reset)


def random_actions(env: Any, n: int, *, seed: int) -> list[Any]:
    """``n`` actions sampled from ``env``'s action space seeded with ``seed``."""
    env.action_space.seed(seed)
    return [env.action_space.sample() for _ in range(n)]


@dataclass(frozen=True)
class Lockstep:
    """One env's times in a lockstep measurement."""

    steps: int
    step_seconds: dict[str, float]
    """Time inside ``step`` per clock."""
    reset_seconds: dict[str, list[float]]
    """Time of each reset at an episode end per clock (the first reset excluded)."""

    def rate(self, clock: str, *, resets: bool = True) -> float:
        """Steps per second on ``clock``, with the time of the resets at episode ends or not."""
        spent = self.step_seconds[clock] + (sum(self.reset_seconds[clock]) if resets else 0.0)
        return self.steps / spent


def _timed_reset(env: Any, spent: dict[str, list[float]], **kwargs: Any) -> None:
    starts = {name: clock() for name, clock in CLOCKS.items()}
    env.reset(**kwargs)
    for name, clock in CLOCKS.items():
        spent[name].append(clock() - starts[name])


def lockstep(first: Any, second: Any, actions: Sequence[Any], *, seed: int) -> tuple[Lockstep, ...]:
    """Two envs stepped in lockstep with the same actions, who steps (and resets) first
    alternating, both reset when either ends an episode.

    Both see the machine's load at the same moments, so their ratio is fair on a busy machine.
    Both must end episodes at the same steps (true for ours and raw navigation tasks).
    """
    envs = (first, second)
    spent = (dict.fromkeys(CLOCKS, 0.0), dict.fromkeys(CLOCKS, 0.0))
    resets: tuple[dict[str, list[float]], ...] = ({c: [] for c in CLOCKS}, {c: [] for c in CLOCKS})
    for env in envs:
        env.reset(seed=seed)
    for i, action in enumerate(actions):
        order = (0, 1) if i % 2 == 0 else (1, 0)
        ends = [_timed_step(envs[k], action, spent[k]) for k in order]
        if any(ends):
            for k in order:
                _timed_reset(envs[k], resets[k])
    return tuple(Lockstep(len(actions), spent[k], resets[k]) for k in (0, 1))


def navigation_comparison(
    task_id: str, steps: int, repeats: int, seed: int
) -> list[tuple[Lockstep, ...]]:
    """``repeats`` lockstep measurements of ours and raw for one navigation task."""
    prepare_safety_gymnasium()
    import safety_gymnasium

    ours = gym.make(task_id)
    raw = safety_gymnasium.make(raw_id(task_id))
    actions = random_actions(raw, steps, seed=seed)
    results = [lockstep(ours, raw, actions, seed=seed + repeat) for repeat in range(repeats)]
    ours.close()
    raw.close()
    return results


def raw_id(task_id: str) -> str:
    """The Safety-Gymnasium id a navigation task wraps: ``Safety<Name>-v0``."""
    return "Safety" + task_id.rpartition("/")[2]


def main(argv: Sequence[str] | None = None) -> None:
    """Print the throughput table and the navigation tasks against raw Safety-Gymnasium."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.perf.env_throughput", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--steps", type=int, default=3000, help="steps per measurement")
    parser.add_argument("--repeats", type=int, default=3, help="navigation ours/raw repeats")
    parser.add_argument("--tasks", nargs="*", choices=NAVIGATION_TASK_IDS, metavar="TASK",
                        help="navigation tasks to compare with raw (default: all)")
    parser.add_argument("--seed", type=int, default=0, help="seed of resets and actions")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.repeats < 1:
        parser.error("--steps and --repeats must be >= 1")

    console = Console()
    table = Table(title=f"Random-policy throughput ({args.steps} steps per task)")
    for column in ("task", "steps/s (wall)", "steps/s (CPU)", "reset ms"):  # after the first
        table.add_column(column, justify="left" if column == "task" else "right", no_wrap=True)
    for task_id in TASK_IDS:
        env = gym.make(task_id)
        result = measure(env, random_actions(env, args.steps, seed=args.seed), seed=args.seed)
        env.close()
        table.add_row(
            task_id,
            f"{result.wall_steps_per_second:,.0f}",
            f"{result.cpu_steps_per_second:,.0f}",
            f"{result.reset_seconds * 1e3:.1f}",
        )
    console.print(table)

    comparison = Table(
        title=f"Navigation, ours vs raw Safety-Gymnasium: median of {args.repeats} lockstep "
        f"runs of {args.steps} steps, episodes of T = 1000"
    )
    columns = ("task", "env", "steps/s, resets incl. (CPU)", "(wall)", "no resets (CPU)",
               "reset ms", "ratio (CPU)", "(wall)")  # fmt: skip
    for column in columns:
        comparison.add_column(
            column, justify="left" if column in ("task", "env") else "right", no_wrap=True
        )
    for task_id in args.tasks or NAVIGATION_TASK_IDS:
        runs = navigation_comparison(task_id, args.steps, args.repeats, args.seed)
        ratio = {
            clock: statistics.median(a.rate(clock) / b.rate(clock) for a, b in runs)
            for clock in CLOCKS
        }
        for k, name in enumerate(("ours", "raw")):
            resets = [t for run in runs for t in run[k].reset_seconds["wall"]]
            comparison.add_row(
                task_id.rpartition("/")[2] if k == 0 else "",
                name,
                f"{statistics.median(run[k].rate('cpu') for run in runs):,.0f}",
                f"{statistics.median(run[k].rate('wall') for run in runs):,.0f}",
                f"{statistics.median(run[k].rate('cpu', resets=False) for run in runs):,.0f}",
                f"{statistics.median(resets) * 1e3:.1f}" if resets else "-",
                f"{ratio['cpu']:.2f}" if k == 0 else "",
                f"{ratio['wall']:.2f}" if k == 0 else "",
            )
        console.print(
            f"{task_id} ratio ours/raw with resets (median over runs): {ratio['cpu']:.3f} CPU "
            f"time, {ratio['wall']:.3f} wall time",
            soft_wrap=True,  # one line per task, whatever the terminal's width
        )
    console.print(comparison)


if __name__ == "__main__":
    main()
