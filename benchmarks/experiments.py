"""One board row per experiment: the seeds of every submission that ran the same task,
algorithm, resolved config and budget, whichever submission each seed came in.

A group longer than a session is run and submitted in parts (seed 0, then seeds 1-2, ...).
Each part is a submission of its own, verified on its own; the board shows the experiment
once, aggregated over all its seeds (:func:`benchmarks.metrics.aggregate`), with the
submissions it came from. An experiment's identity (:func:`identity`) is read from each
seed's recorded ``run.json``: the task folder, task and kwargs, the algorithm and its whole
resolved config, the training budget, the evaluation
episodes and epsilon_risk; not the suite's name, the seed, the code version or the machine.
The seeds of one submission entry belong to one experiment, that of its lowest seed. Where
two experiments on a task share an algorithm name, :func:`differences` says what sets them
apart.

A seed that two submissions of one experiment both claim must carry the same numbers (then
it counts once); with different numbers the board is refused in one line.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from benchmarks.errors import UserError
from benchmarks.metrics import METRIC_NAMES, aggregate
from benchmarks.report import Row

_IGNORED_IN_SUMMARY = frozenset({"wall_seconds"})
"""What two records of one seed may differ in."""


def identity(entry: Mapping[str, Any], seed: Mapping[str, Any]) -> dict[str, Any]:
    """What makes a seed's run the experiment it is (see the module docstring). A setting
    recorded as None is not a setting left out: None often means "the task's preset", which a
    later version may resolve otherwise, so a config that lacks a field and one that records
    it as None are different experiments."""
    config = seed.get("config") or {}
    spec = config.get("spec") or {}
    return {
        "variant": entry["variant"],
        "task": entry["task"],
        "task_kwargs": entry["task_kwargs"],
        "algorithm": entry["algorithm"],
        "epsilon_risk": entry["epsilon_risk"],
        "train_steps": spec.get("train_steps"),
        "train_episodes": spec.get("train_episodes"),
        "eval_episodes": spec.get("eval_episodes"),
        "algorithm_config": config.get("algorithm_config"),
    }


@dataclass(frozen=True)
class Experiment:
    """The seeds of one experiment, from one or more submissions."""

    identity: Mapping[str, Any]
    """:func:`identity` of each of its entries (their lowest seed's: an entry's seeds are one
    experiment by construction)."""
    seeds: tuple[tuple[str, Mapping[str, Any]], ...]
    """``(submission id, seed record)`` per seed, by seed; a seed claimed twice, once."""
    submissions: tuple[Mapping[str, Any], ...]
    """The submissions its seeds come from, in board order."""

    @property
    def row(self) -> Row:
        """The aggregates over all its seeds."""
        return Row(
            variant=str(self.identity["variant"]),
            task=str(self.identity["task"]),
            algorithm=str(self.identity["algorithm"]),
            seeds=tuple(int(record["seed"]) for _, record in self.seeds),
            stats=aggregate([record["summary"] for _, record in self.seeds]),
        )

    @property
    def configs(self) -> list[Mapping[str, Any]]:
        """Every seed's recorded ``run.json``."""
        return [record["config"] for _, record in self.seeds]

    @property
    def commit(self) -> str:
        """The git commit that ran its first seed (``"unknown"`` when not recorded)."""
        git = self.configs[0].get("git") or {}
        return str(git.get("commit") or "unknown")

    @property
    def budget(self) -> str:
        """``"819.2k steps"``, ``"250 episodes"``: the training budget per seed."""
        return budget_text(self.identity)


def budget_text(identity: Mapping[str, Any]) -> str:
    """The training budget of an :func:`identity`, as the board shows it."""
    if identity.get("train_steps") is not None:
        return f"{count(int(identity['train_steps']))} steps"
    if identity.get("train_episodes") is not None:
        return f"{count(int(identity['train_episodes']))} episodes"
    return "budget not recorded"


def count(value: float) -> str:
    """A count as a results table gives it: ``950``, ``27.6k``, ``819.2k``, ``1.2M``."""
    for size, suffix in ((1e6, "M"), (1e3, "k")):
        if abs(value) >= size:
            text = f"{value / size:.1f}".removesuffix(".0")
            return f"{text}{suffix}"
    return f"{value:.0f}"


def _key(identity: Mapping[str, Any]) -> str:
    return json.dumps(identity, sort_keys=True, default=str)


def experiments(submissions: Sequence[Mapping[str, Any]]) -> list[Experiment]:
    """The experiments of ``submissions``, in the order they first appear; UserError (one
    line) when two submissions claim one seed of an experiment with different numbers."""
    groups: dict[str, dict[str, Any]] = {}
    for submission in submissions:
        for entry in submission["entries"]:
            # an entry is one experiment: its seeds were submitted together, from one folder
            found = identity(entry, min(entry["seeds"], key=lambda s: int(s["seed"])))
            for seed in entry["seeds"]:
                group = groups.setdefault(
                    _key(found), {"identity": found, "seeds": {}, "submissions": {}}
                )
                number = int(seed["seed"])
                earlier = group["seeds"].get(number)
                if earlier is not None:
                    _check_same_seed(found, number, earlier, (submission["id"], seed))
                    continue
                group["seeds"][number] = (submission["id"], seed)
                group["submissions"].setdefault(submission["id"], submission)
    return [
        Experiment(
            identity=group["identity"],
            seeds=tuple(group["seeds"][n] for n in sorted(group["seeds"])),
            submissions=tuple(group["submissions"].values()),
        )
        for group in groups.values()
    ]


def _check_same_seed(
    found: Mapping[str, Any],
    number: int,
    first: tuple[str, Mapping[str, Any]],
    second: tuple[str, Mapping[str, Any]],
) -> None:
    from benchmarks.verify import first_difference

    a, b = first[1]["summary"], second[1]["summary"]
    others = (set(a) | set(b)) - set(METRIC_NAMES) - _IGNORED_IN_SUMMARY
    keys = sorted(others)
    difference = first_difference(b, a, [*keys, *METRIC_NAMES])
    if difference is not None:
        raise UserError(
            f"seed {number} of {found['variant']}/{found['algorithm']} "
            f"({budget_text(found)}) is claimed by two submissions with different numbers: "
            f"{second[0]} says {difference} of {first[0]}; withdraw one of them"
        )


def differences(group: Sequence[Experiment]) -> list[str]:
    """For experiments that share a task folder and an algorithm name: per experiment, the
    settings whose values set it apart (``"train_steps=204800, kappa=6"``), in order; ``""``
    for one that stands alone. Where they differ only in settings that some did not record
    (an older version's config lacks a field added since), the code version that ran each
    is what sets them apart: ``"code 1a2b3c4d5e"``."""
    if len(group) < 2:
        return [""] * len(group)
    flat = [_flatten(experiment.identity) for experiment in group]
    names = sorted({name for settings in flat for name in settings})
    varying = [n for n in names
               if len({json.dumps(s.get(n, _UNRECORDED), default=str) for s in flat}) > 1]
    changed = [n for n in varying if all(n in settings for settings in flat)]
    shown, hidden = changed[:_SHOWN], len(changed) - _SHOWN
    more = f" and {hidden} more" if hidden > 0 else ""
    notes = [", ".join(f"{n.split('.')[-1]}={settings[n]}" for n in shown) + more
             for settings in flat]
    return [  # rows the shown settings do not tell apart: by the code that ran them
        ", ".join(filter(None, [note, f"code {experiment.commit[:10]}"]))
        if notes.count(note) > 1 else note
        for note, experiment in zip(notes, group, strict=True)
    ]


_UNRECORDED = "<not recorded>"
_SHOWN = 4
"""Settings named at most in one row's note."""


def _flatten(value: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"algorithm_config.cost.alpha": 2, ...}`` of a nested identity."""
    flat: dict[str, Any] = {}
    for name, item in value.items():
        path = f"{prefix}{name}"
        if isinstance(item, Mapping):
            flat.update(_flatten(item, f"{path}."))
        else:
            flat[path] = item
    return flat
