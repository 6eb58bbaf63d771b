"""Raw Safety-Gymnasium's navigation tasks on a fixed schedule of resets and actions, recorded
as one 64-bit digest per step (observation, reward, cost, ends) and one per physics field at
the end: what ``test_nav_backend`` compares the compiled-once backend with, step for step.

Raw ``safety_gymnasium.make(<id>)`` takes about 2.5 times as long a step as the backend, and
compiles its model at every reset, so stepping it beside the backend for every task made
that test the suite's slowest file. The recording holds the versions of Safety-Gymnasium and
MuJoCo it was made with (the lock pins both) and the processor kind it was made on; the test
re-records one task live, refuses a recording of other versions, and on another processor
kind compares every task live instead. Regenerate it, after a change of either, with::

    python tests/envs/nav_reference.py
"""

from __future__ import annotations

import hashlib
import struct
import sys
from collections.abc import Callable, Iterator
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np

RECORDING = Path(__file__).parent / "data" / "nav_reference.npz"
PACKAGES = ("safety-gymnasium", "mujoco")

# (seed, steps) per reset: the first episode runs to its truncation at T = 1000, every later
# reset comes in the middle of an episode (100 < 1000); None continues the task's generator.
# 100 steps a reset still cross hazards: 30-230 costly steps per task with hazards.
SCHEDULE = [(100, 1000), *((seed, 100) for seed in range(1, 10)), (None, 100)]
STATE_FIELDS = ("qpos", "qvel", "act", "xpos", "xquat", "sensordata", "qacc_warmstart", "ctrl")


def sg_id(task_id: str) -> str:
    return "Safety" + task_id.split("/")[1]


def raw_env(task_id: str) -> Any:
    from envs.compat import prepare_safety_gymnasium

    prepare_safety_gymnasium()
    import safety_gymnasium

    return safety_gymnasium.make(sg_id(task_id))


def actions(seed: int, n: int) -> np.ndarray:
    """Random actions leaning forward (both robots), so episodes cross hazards and goals."""
    rng = np.random.default_rng(seed)
    return np.clip(0.5 + rng.uniform(-0.8, 0.8, (n, 2)), -1.0, 1.0)


def digest(*parts: bytes) -> int:
    return int.from_bytes(hashlib.blake2b(b"".join(parts), digest_size=8).digest(), "little")


def step_digest(obs: np.ndarray, reward: float, cost: float, terminated: bool,
                truncated: bool) -> int:
    """One step's observation (its dtype, shape and bytes), reward, cost and ends."""
    obs = np.asarray(obs)
    return digest(obs.dtype.str.encode(), str(obs.shape).encode(), obs.tobytes(),
                  struct.pack("<dd??", float(reward), float(cost), terminated, truncated))


Reset = Callable[[int | None], np.ndarray]
Step = Callable[[np.ndarray], tuple[np.ndarray, float, float, bool, bool]]


def walk(reset: Reset, step: Step) -> Iterator[tuple[int, int, bool, bool, float]]:
    """The schedule on one task: after each reset ``(-1, reset digest, False, False, 0.0)``,
    after each step ``(step number from 1, digest, terminated, truncated, cost)``. The first
    episode ends at its truncation; no later one ends inside its 100 steps."""
    steps = 0
    for seed, n in SCHEDULE:
        yield -1, step_digest(reset(seed), 0.0, 0.0, False, False), False, False, 0.0
        for action in actions(steps, n):
            obs, reward, cost, terminated, truncated = step(action)
            steps += 1
            yield steps, step_digest(obs, reward, cost, terminated, truncated), terminated, \
                truncated, cost
            if terminated or truncated:
                break


def state_digests(data: Any) -> np.ndarray:
    return np.array([digest(np.asarray(getattr(data, name)).tobytes())
                     for name in STATE_FIELDS], dtype=np.uint64)


def record(task_id: str) -> tuple[np.ndarray, np.ndarray]:
    """Raw Safety-Gymnasium's digests on ``task_id``: per reset and step, and of the physics."""
    raw = raw_env(task_id)

    def step(action: np.ndarray) -> tuple[np.ndarray, float, float, bool, bool]:
        obs, reward, cost, terminated, truncated, _ = raw.step(action)
        return obs, reward, cost, terminated, truncated

    digests = [d for _, d, *_ in walk(lambda seed: raw.reset(seed=seed)[0], step)]
    state = state_digests(raw.unwrapped.task.data)
    raw.close()
    return np.array(digests, dtype=np.uint64), state


def versions() -> np.ndarray:
    return np.array([f"{name}=={version(name)}" for name in PACKAGES])


def processor() -> str:
    """This processor's kind: raw Safety-Gymnasium's last bits may follow it (numpy's and
    MuJoCo's code paths), so a recording stands for the kind it was made on."""
    from benchmarks.provenance import describe_machine, machine

    return describe_machine(machine())


def load() -> dict[str, np.ndarray]:
    with np.load(RECORDING) as recording:
        return dict(recording)


def main() -> None:
    from envs import NAVIGATION_TASK_IDS

    arrays: dict[str, np.ndarray] = {"versions": versions(), "processor": np.array(processor())}
    for task_id in NAVIGATION_TASK_IDS:
        arrays[f"{task_id}:steps"], arrays[f"{task_id}:state"] = record(task_id)
        print(task_id, len(arrays[f"{task_id}:steps"]), "digests", file=sys.stderr)
    RECORDING.parent.mkdir(exist_ok=True)
    temporary = RECORDING.with_suffix(".tmp.npz")
    np.savez_compressed(temporary, **arrays)
    temporary.replace(RECORDING)


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    main()
