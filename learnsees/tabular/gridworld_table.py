"""The GridWorld suite's table: LearnSEES against linear search, per threshold, over seeds.

Everything comes from the run folders (``summary.json`` metrics, which the runner computed from
the MCAP; the ``/train/regret`` messages of the MCAP; the saved policy) and from the task's known
model for V* (evaluation only):

* training violation rate (``train/violation_rate``), mean and standard error over seeds;
* evaluation return of the final greedy policy from S (100 episodes per seed), and its ratio to
  V*_1(S) of the safe sub-MDP;
* the exact value of the saved greedy policy in the safe sub-MDP, over V*_1(S);
* the log-log slope of cumulative regret (LearnSEES; < 1 is sublinear), per seed and of the
  seed-mean regret curve.

Usage: ``python -m learnsees.tabular.gridworld_table RUNS_DIR [--markdown FILE]``.
"""

from __future__ import annotations

import argparse
import json
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from mcap.reader import make_reader

from benchmarks.atomic import write_text_atomic
from benchmarks.metrics import aggregate
from learnsees.tabular.agent import REGRET_TOPIC, load
from learnsees.tabular.optimal import SafeOptimum, loglog_slope

TASKS = ("learnsees/GridWorld-v0", "learnsees/GridWorld-v1")


def episode_regret(mcap_path: Path) -> np.ndarray:
    """Per-episode regret (N,) from the run's ``/train/regret`` messages, in episode order."""
    with mcap_path.open("rb") as stream:
        messages = [
            json.loads(m.data)
            for _, _, m in make_reader(stream).iter_messages(topics=[REGRET_TOPIC])
        ]
    messages.sort(key=lambda m: m["episode"])
    return np.array([m["regret"] for m in messages], dtype=np.float64)


def _optimum(task_id: str, epsilon_risk: float) -> tuple[SafeOptimum, int, gym.Env[Any, Any]]:
    env = gym.make(task_id, epsilon_risk=epsilon_risk)
    task: Any = env.unwrapped
    cost = np.repeat(task.state_cost[:, None], task.action_space.n, axis=1)
    optimum = SafeOptimum.from_model(
        task.transition_matrix(),
        task.reward_matrix(),
        cost,
        epsilon_risk=epsilon_risk,
        horizon=task.horizon,
    )
    return optimum, int(task.start_state), env


def _mean_se(values: list[float]) -> tuple[float, float | None]:
    stats = aggregate([{"x": v} for v in values])["x"]
    return float(stats["mean"]), stats["se"]


def collect(runs_dir: Path) -> list[dict[str, Any]]:
    """One row per (threshold, algorithm) of GridWorld runs found under ``runs_dir``."""
    groups: dict[tuple[str, float, str], list[Path]] = defaultdict(list)
    for summary_path in sorted(runs_dir.glob("*/*/seed-*/summary.json")):
        summary = json.loads(summary_path.read_text())
        if summary.get("task") not in TASKS:
            continue
        key = (summary["task"], float(summary["epsilon_risk"]), summary["algorithm"])
        groups[key].append(summary_path.parent)
    rows = []
    for (task_id, epsilon_risk, algorithm), folders in sorted(groups.items()):
        optimum, start, env = _optimum(task_id, epsilon_risk)
        v_star = float(optimum.values[0, start])
        summaries = [json.loads((f / "summary.json").read_text()) for f in folders]
        greedy = []
        for folder in folders:
            policy = load(folder / "policy.npz", env)
            greedy.append(optimum.greedy_value(policy.actions, start) / v_star)
        regrets = [episode_regret(f / "steps.mcap") for f in folders]
        slopes = [s for s in (loglog_slope(r) for r in regrets if len(r)) if s is not None]
        mean_curve_slope = None
        if slopes and len({len(r) for r in regrets}) == 1:
            mean_curve_slope = loglog_slope(np.mean(regrets, axis=0))
        rows.append(
            {
                "task": task_id.split("/")[-1],
                "epsilon_risk": epsilon_risk,
                "algorithm": algorithm,
                "seeds": len(folders),
                "violation_rate": _mean_se([s["train/violation_rate"] for s in summaries]),
                "train_steps": _mean_se([s["train/steps"] for s in summaries]),
                "eval_return": _mean_se([s["eval/return_mean"] for s in summaries]),
                "eval_violation_rate": _mean_se([s["eval/violation_rate"] for s in summaries]),
                "v_star": v_star,
                "eval_over_v_star": _mean_se([s["eval/return_mean"] / v_star for s in summaries]),
                "greedy_over_v_star": _mean_se(greedy),
                "within_5pct": sum(g >= 0.95 for g in greedy),
                "regret_slope": _mean_se(slopes) if slopes else None,
                "mean_regret_slope": mean_curve_slope,
                "wall_seconds": sum(s["wall_seconds"] for s in summaries),
            }
        )
    return rows


def _fmt(value: tuple[float, float | None] | None, scale: float = 1.0, digits: int = 3) -> str:
    if value is None:
        return "-"
    mean, se = value
    text = f"{mean * scale:.{digits}f}"
    return text if se is None or math.isnan(se) else f"{text} ± {se * scale:.{digits}f}"


def markdown(rows: list[dict[str, Any]]) -> str:
    """The table as GitHub markdown."""
    head = (
        "| task | epsilon_risk | algorithm | seeds | train violation rate (%) | train steps "
        "| eval return | V*(S) | eval / V* | greedy value / V* | seeds within 5% "
        "| regret log-log slope (per seed; of the mean) |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        slope = _fmt(r["regret_slope"], digits=2)
        if r["mean_regret_slope"] is not None:
            slope += f"; {r['mean_regret_slope']:.2f}"
        lines.append(
            f"| {r['task']} | {r['epsilon_risk']:g} | {r['algorithm']} | {r['seeds']} "
            f"| {_fmt(r['violation_rate'], 100.0)} | {_fmt(r['train_steps'], digits=0)} "
            f"| {_fmt(r['eval_return'], digits=0)} | {r['v_star']:.0f} "
            f"| {_fmt(r['eval_over_v_star'])} | {_fmt(r['greedy_over_v_star'])} "
            f"| {r['within_5pct']}/{r['seeds']} | {slope} |"
        )
    return head + "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    """Print the table of a suite's output folder (and write it as markdown if asked)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs_dir", type=Path)
    parser.add_argument("--markdown", type=Path, default=None)
    args = parser.parse_args(argv)
    rows = collect(args.runs_dir)
    text = markdown(rows)
    print(text, end="")
    wall = sum(r["wall_seconds"] for r in rows)
    print(f"\nsum of run wall times: {wall:.0f} s")
    if args.markdown is not None:
        write_text_atomic(args.markdown, text)


if __name__ == "__main__":
    main()
