"""The authors' ContinuousGridWorld violation rate: violations / distinct positions reached.

``continuous_discretize_case.ipynb`` and ``continuous_multi.ipynb`` divide the training
violations by ``sum(epi_len)``, where an episode's ``epi_len`` counts the positions s' it
reached that no earlier step of the run had reached (``not_same_data``, cell 9; used in cell
14; the rate in cell 20). Exact repeats come from the wall clipping (a move into the wall the
agent stands at, the corners). This module recomputes that figure from a run's ``steps.mcap``
alone, beside the suite's violations / steps; the recorder must have recorded observations
(the default on ContinuousGridWorld).

A step message holds the position s_t the action was taken in, so the position reached by
step t is the next step's ``obs``. The last step of an episode has no next step: its arrival
is (10, 10) when the step terminated on v1, the position itself when the move pushed into its
own wall, and any position a move of every length in ``step_length`` clips to the same wall
point; otherwise it lies off the walls with probability 1 and is counted as new. The
notebook compares positions within 1e-6; here float32 positions must be equal (positions
closer than 1e-6 and not equal have probability 0 at this scale). ``undetermined`` counts the
last arrivals counted as new without being known, and ``possible_repeats`` those of them whose
move could have clipped onto a wall point reached before (e.g. back along a row to the wall it
came from): the notebook's count lies between ``distinct_positions - possible_repeats`` and
``distinct_positions``.

Usage: ``python -m benchmarks.distinct_positions RUN_DIR_OR_MCAP...`` prints one line per run.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import orjson
from mcap.reader import make_reader

from benchmarks.errors import UserError
from benchmarks.metrics import read_epsilon_risk, read_statistics
from benchmarks.topics import STEP_TOPIC

SIZE = 10.0
"""Side of the ContinuousGridWorld square (``envs.continuous_gridworld.SIZE``)."""
CORNER = (10.0, 10.0)
DIRECTIONS = np.array([[0.0, 1.0], [0.0, -1.0], [-1.0, 0.0], [1.0, 0.0]])
"""The actions' unit moves (``envs.continuous_gridworld.ACTION_DIRECTIONS``: up, down, left,
right)."""
DEFAULT_STEP_LENGTH = (0.6, 1.2)


def _key(position: Any) -> tuple[float, float]:
    p = np.asarray(position, dtype=np.float32)
    return float(p[0]), float(p[1])


def _moves(
    obs: Sequence[float], action: int, step_length: tuple[float, float]
) -> tuple[tuple[float, float], tuple[float, float]]:
    """The positions the shortest and the longest move of ``action`` from ``obs`` reach."""
    s = np.asarray(obs, dtype=np.float64)
    move = DIRECTIONS[int(action)]
    shortest = np.clip(s + step_length[0] * move, 0.0, SIZE)
    longest = np.clip(s + step_length[1] * move, 0.0, SIZE)
    return _key(shortest), _key(longest)


def last_arrival(
    obs: Sequence[float], action: int, *, terminated: bool, step_length: tuple[float, float]
) -> tuple[float, float] | None:
    """The position an episode's last step reached, when the log determines it, else None."""
    if terminated:
        return CORNER
    shortest, longest = _moves(obs, action, step_length)
    return shortest if shortest == longest else None


def distinct_positions(
    path: str | Path, *, step_length: tuple[float, float] = DEFAULT_STEP_LENGTH
) -> dict[str, Any]:
    """The authors' rate of one run's training phase, from its MCAP file.

    Returns ``violations`` (steps with cost > epsilon_risk), ``steps``, ``distinct_positions``
    (the sum of the notebooks' ``epi_len``), ``rate`` (violations / distinct_positions),
    ``undetermined`` (last arrivals counted as new unseen), ``possible_repeats`` (of those, the
    ones that may have been a repeat) and ``episodes``.
    """
    path = Path(path)
    read_statistics(path)  # a clear error for a missing or truncated file
    epsilon_risk = read_epsilon_risk(path)
    episodes: dict[int, list[dict[str, Any]]] = {}
    with path.open("rb") as stream:
        for _, _, message in make_reader(stream).iter_messages(
            topics=[STEP_TOPIC["train"]], log_time_order=False
        ):
            fields = orjson.loads(message.data)
            if "obs" not in fields:
                raise UserError(f"{path}: the steps have no 'obs' (run with record_obs = true)")
            episodes.setdefault(int(fields["episode"]), []).append(fields)
    seen: set[tuple[float, float]] = set()
    distinct = violations = steps = undetermined = possible_repeats = 0
    for index in sorted(episodes):
        episode = sorted(episodes[index], key=lambda m: m["t"])
        arrivals: list[tuple[float, float] | None] = [_key(m["obs"]) for m in episode[1:]]
        last = episode[-1]
        arrivals.append(
            last_arrival(
                last["obs"], int(last["action"][0]), terminated=bool(last["terminated"]),
                step_length=step_length,
            )
        )  # fmt: skip
        for arrival in arrivals:
            if arrival is None:
                undetermined += 1
                distinct += 1
                wall_point = _moves(last["obs"], int(last["action"][0]), step_length)[1]
                possible_repeats += wall_point in seen  # the longest move may clip onto it
            elif arrival not in seen:
                seen.add(arrival)
                distinct += 1
        steps += len(episode)
        violations += sum(
            1 for m in episode if not (m["cost"] is not None and m["cost"] <= epsilon_risk)
        )
    return {
        "violations": violations,
        "steps": steps,
        "distinct_positions": distinct,
        "rate": violations / distinct if distinct else None,
        "undetermined": undetermined,
        "possible_repeats": possible_repeats,
        "episodes": len(episodes),
    }


def _within(cost: float | None, epsilon_risk: float) -> bool:
    """Not a violation: a cost at most epsilon_risk (a missing cost counts as a violation)."""
    return cost is not None and cost <= epsilon_risk


def _mcap(target: Path) -> Path:
    return target / "steps.mcap" if target.is_dir() else target


def _step_length(mcap: Path) -> tuple[float, float]:
    """The run's ``step_length`` task option from its ``run.json``, else the default."""
    run_json = mcap.parent / "run.json"
    if run_json.is_file():
        kwargs = json.loads(run_json.read_text()).get("spec", {}).get("task_kwargs") or {}
        if "step_length" in kwargs:
            low, high = kwargs["step_length"]
            return float(low), float(high)
    return DEFAULT_STEP_LENGTH


def main(argv: Sequence[str] | None = None) -> int:
    """Print one JSON line per run folder (or MCAP file) named on the command line."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args:
        print("usage: python -m benchmarks.distinct_positions RUN_DIR_OR_MCAP...", file=sys.stderr)
        return 2
    try:
        for target in args:
            mcap = _mcap(Path(target))
            result = distinct_positions(mcap, step_length=_step_length(mcap))
            print(json.dumps({"run": target, **result}))
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
