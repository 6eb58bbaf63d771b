"""LearnSEES speed: PointGoal1 training steps/s beside OmniSafe PPOLag, and the cost-model update.

    python -m benchmarks.perf.learnsees_speed [--steps 4096] [--repeats 2] [--plain-cap-seconds 5]
        [--authors-code SAFE_FQI_PY [--authors-only] [--epochs 3]]
        [--scorer-threads 2 [--epochs 3]]

1. PointGoal1 (``learnsees/PointGoal1-v0``), both through the suite's recorder wrapper with the
   same step budget: ``learnsees-deep`` (Q network, classifier ensemble, CEM; B.3.4 preset) and
   ``omnisafe:PPOLag`` (one epoch of ``--steps`` steps, so its update is included). Each
   measurement is a fresh process (imports excluded, agent construction included), the two
   alternate, and the figure is the median of steps / seconds. Target: ratio >= 1.
2. ContinuousGridWorld's representer-grid GP (B.3.2): with 10^3, 10^4 and 10^5 observations
   already in the model, the time of one update with a trajectory's 180 new observations
   (median of 20), beside a plain exact gpytorch GP (one per action, on the raw observations)
   that recomputes its posterior at the same 400 x 4 representer pairs. The plain GP is O(N^3):
   it is run only where an N^2 extrapolation (a lower bound) from the last measured size stays
   under ``--plain-cap-seconds``; skipped sizes print that lower bound instead. Target: representer
   update <= 10 ms at 10^5.
3. With ``--authors-code``: the paper authors' own PointGoal1 agent, their ``safe_fqi.py``
   (``SafeRLCode/SafeRL_supp/SafetyGymnasium/`` of their repository) run unedited from a copy
   in a temporary folder and driven as their notebook drives it (``SafeGym_new.ipynb`` cell
   8's ``train`` with cell 15's arguments: ``safety_gymnasium.make("SafetyPointGoal1-v0")``,
   ``collect_epoch_safe_fqi`` then ``agent.update`` per epoch of 4096 steps, cost limit 0.01,
   seed 0) for ``--epochs`` epochs; then ``learnsees-deep@authors`` doing the same work (same
   epochs, steps, gradient steps and CEM sizes) through the suite's recorder wrapper; then
   OmniSafe CPO's steps/s on one epoch of ``--steps``. One torch thread, a fresh process each.
   Prints the wall (and CPU) seconds per epoch of both and the ratio. Target: ours >= 1.5x.
   ``safety_gymnasium`` is imported through ``envs.compat`` first (Python 3.11, numpy 2).
4. With ``--scorer-threads N``: ``learnsees-deep@authors`` on PointGoal1 for ``--epochs``
   epochs of 4096 steps, seed 0, with one torch thread, scored by one thread and by N
   (``LEARNSEES_SCORER_THREADS``, fresh processes, in turn): wall seconds per epoch, the
   ratio, and whether the two wrote the same ``steps.mcap`` (sha256). Only this section runs.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

POINT_GOAL = "learnsees/PointGoal1-v0"
SIZES = (1_000, 10_000, 100_000)
EPISODE = 180
"""New observations per update: one ContinuousGridWorld trajectory (T = 180)."""


# -- 1. PointGoal1 training speed -----------------------------------------------------------


def _train_rate(algorithm: str, steps: int, out: Path) -> float:
    return float(_train(algorithm, steps, out)["steps_per_second"])


def _train(algorithm: str, steps: int, out: Path) -> dict[str, Any]:
    """steps/s of one training run of ``steps``; with a preset, its seconds per epoch too."""
    import gymnasium as gym

    from benchmarks.algorithms import Budget, TaskContext, get_algorithm, make_config
    from benchmarks.recorder import Recorder, RecordingWrapper
    from benchmarks.submission import sha256_file

    budget = Budget(train_steps=steps)
    entry = get_algorithm(algorithm)
    overrides = {"steps_per_epoch": steps} if algorithm.startswith("omnisafe:") else {}
    config = make_config(entry, overrides, task=TaskContext(POINT_GOAL, 0.0))
    env = gym.make(POINT_GOAL)
    epochs: list[float] = []
    with Recorder(out / "steps.mcap", record_obs=False, obs_dim=60, epsilon_risk=0.0) as rec:
        recorded = RecordingWrapper(env, rec, "train", budget, seed=0)
        start, cpu = time.perf_counter(), time.process_time()
        agent = entry.make(config, recorded, 0)
        update = getattr(agent, "update", None)
        if entry.preset is not None and update is not None:

            def timed(*args: Any) -> Any:  # an epoch ends with its update
                logs = update(*args)
                epochs.append(time.perf_counter() - start - sum(epochs))
                return logs

            agent.update = timed  # type: ignore[attr-defined]
        agent.train(recorded, budget)
        seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
    rate = recorded.steps_done / seconds
    return {
        "steps_per_second": rate,
        "seconds": seconds,
        "cpu_seconds": cpu,
        "epochs": epochs,
        "sha256": sha256_file(out / "steps.mcap"),
    }


def _measure(algorithm: str, steps: int) -> float:
    return float(_worker(["--worker", algorithm, "--steps", str(steps)])["steps_per_second"])


def _worker(arguments: list[str], env: dict[str, str] | None = None) -> dict[str, Any]:
    """The last JSON line of a fresh ``--worker``/``--authors-worker`` process."""
    command = [sys.executable, "-m", "benchmarks.perf.learnsees_speed", *arguments]
    done = subprocess.run(command, capture_output=True, text=True, check=True, env=env)
    result: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def point_goal_speed(steps: int, repeats: int) -> dict[str, list[float]]:
    """Steps/s of each algorithm, ``repeats`` fresh processes each, alternating."""
    rates: dict[str, list[float]] = {"learnsees-deep": [], "omnisafe:PPOLag": []}
    names = list(rates)
    for repeat in range(repeats):
        for name in names if repeat % 2 == 0 else names[::-1]:
            rates[name].append(_measure(name, steps))
    return rates


# -- 3. The authors' agent against learnsees-deep@authors ------------------------------------

AUTHORS_ENV = "SafetyPointGoal1-v0"
"""NB cell 15:3 ``--env-id``."""
AUTHORS_EPOCH = 4096
"""NB cell 15:4 ``--steps-per-epoch``."""
AUTHORS_COST_LIMIT = 0.01
"""NB cell 15:8 ``--cost-limit``."""


def run_authors_code(code: Path, epochs: int) -> dict[str, Any]:
    """Seconds per epoch of the authors' ``safe_fqi.py`` (an unedited copy, imported from a
    temporary folder), driven as NB cell 8's ``train`` drives it with cell 15's arguments."""
    import importlib
    import shutil

    import torch

    from envs.compat import prepare_safety_gymnasium

    prepare_safety_gymnasium()
    import safety_gymnasium as sg

    with tempfile.TemporaryDirectory() as tmp:
        shutil.copyfile(code, Path(tmp) / "safe_fqi.py")
        sys.path.insert(0, tmp)
        try:
            module = importlib.import_module("safe_fqi")
        finally:
            sys.path.remove(tmp)
    start, cpu = time.perf_counter(), time.process_time()
    torch.manual_seed(0)  # NB cell 8:162-163
    np.random.seed(0)
    env = sg.make(AUTHORS_ENV)
    obs_dim = int(env.observation_space.shape[0])
    act_dim = int(env.action_space.shape[0])
    agent = module.SafeFQI(obs_dim=obs_dim, act_dim=act_dim, device="cpu")  # NB cell 8:205-209
    times: list[float] = []
    for _ in range(epochs):  # NB cell 8:228-239
        data, cost_mean, length, _ = module.collect_epoch_safe_fqi(env, agent, AUTHORS_EPOCH, "cpu")
        agent.update(data, ep_cost_mean=cost_mean, cost_limit=AUTHORS_COST_LIMIT, avg_ep_len=length)
        times.append(time.perf_counter() - start - sum(times))
    env.close()
    seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
    return {"seconds": seconds, "cpu_seconds": cpu, "epochs": times, "steps": agent.global_step}


def authors_speed(code: Path, epochs: int, steps: int) -> None:
    """Print the authors' code, learnsees-deep@authors and OmniSafe CPO (section 3)."""
    theirs = _worker(["--authors-worker", str(code), "--epochs", str(epochs)])
    ours = _worker(["--worker", "learnsees-deep@authors", "--steps", str(epochs * AUTHORS_EPOCH)])
    cpo = _worker(["--worker", "omnisafe:CPO", "--steps", str(steps)])
    print(
        f"PointGoal1, the authors' agent: {epochs} epochs x {AUTHORS_EPOCH} steps, 50 gradient "
        "steps each, one torch thread"
    )
    for name, result in (("authors' safe_fqi.py", theirs), ("learnsees-deep@authors", ours)):
        per_epoch = ", ".join(f"{t:.1f}" for t in result["epochs"])
        print(
            f"  {name + ':':<24} {result['seconds']:7.1f} s wall ({per_epoch} per epoch), "
            f"{result['cpu_seconds']:7.1f} s CPU"
        )
    print(
        f"  ratio authors / ours: {theirs['seconds'] / ours['seconds']:.2f}x wall, "
        f"{theirs['cpu_seconds'] / ours['cpu_seconds']:.2f}x CPU  (target >= 1.5)"
    )
    steps_ours = epochs * AUTHORS_EPOCH
    print(
        f"  learnsees-deep@authors: {steps_ours / ours['seconds']:8.1f} steps/s wall, "
        f"{steps_ours / ours['cpu_seconds']:8.1f} per CPU second"
    )
    print(
        f"  omnisafe:CPO:           {cpo['steps_per_second']:8.1f} steps/s wall, "
        f"{steps / cpo['cpu_seconds']:8.1f} per CPU second ({steps} steps, one epoch, its "
        "update included)"
    )


# -- 4. Scorer threads ----------------------------------------------------------------------


def scorer_threads_speed(threads: int, epochs: int) -> None:
    """Print learnsees-deep@authors scored by one thread and by ``threads`` (section 4)."""
    from learnsees.deep.safe_fqi_nets import THREADS_VARIABLE

    steps = epochs * AUTHORS_EPOCH
    results = {}
    for n in (1, threads):
        env = {**os.environ, THREADS_VARIABLE: str(n)}
        results[n] = _worker(["--worker", "learnsees-deep@authors", "--steps", str(steps)], env)
    print(
        f"PointGoal1, learnsees-deep@authors: {epochs} epochs x {AUTHORS_EPOCH} steps, one torch "
        f"thread, the CEM scored by 1 and by {threads} threads"
    )
    for n, result in results.items():
        per_epoch = ", ".join(f"{t:.1f}" for t in result["epochs"])
        print(
            f"  {n} scorer thread(s): {result['seconds']:7.1f} s wall ({per_epoch} per epoch), "
            f"{result['cpu_seconds']:7.1f} s CPU"
        )
    one, many = results[1], results[threads]
    print(f"  ratio 1 / {threads} threads: {one['seconds'] / many['seconds']:.2f}x wall")
    same = "the same" if one["sha256"] == many["sha256"] else "DIFFERENT"
    print(f"  steps.mcap: {same} (sha256 {one['sha256'][:16]}, {many['sha256'][:16]})")


# -- 2. Cost-model update time --------------------------------------------------------------


def _hazard_cost(states: np.ndarray) -> np.ndarray:
    from envs.continuous_gridworld import HAZARD_CENTERS

    d = np.linalg.norm(states[:, None, :] - HAZARD_CENTERS[None], axis=2)
    return np.maximum(4.0 - 2.0 * d, 0.0).max(axis=1)


def _trajectory(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    """A random walk of ContinuousGridWorld moves: n (state, action, cost) rows."""
    from envs.continuous_gridworld import ACTION_DIRECTIONS

    actions = rng.integers(0, 4, size=n)
    moves = ACTION_DIRECTIONS[actions] * rng.uniform(0.6, 1.2, size=(n, 1))
    states = np.clip(rng.uniform(0, 10, size=2) + np.cumsum(moves, axis=0), 0.0, 10.0)
    return states, actions, _hazard_cost(states)


def representer_update_ms(size: int, rng: np.random.Generator, repeats: int = 20) -> float:
    """Median ms of one 180-observation update with ``size`` observations already in."""
    from learnsees.deep.representer_gp import RepresenterGPConfig, RepresenterGPCost

    model = RepresenterGPCost(RepresenterGPConfig(), low=[0, 0], high=[10, 10], n_actions=4)
    states = rng.uniform(0, 10, size=(size, 2))
    model.update(states, rng.integers(0, 4, size=size), _hazard_cost(states))
    model.refit()
    times = []
    for _ in range(repeats):
        batch = _trajectory(rng, EPISODE)
        start = time.perf_counter()
        model.update(*batch)
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def plain_gp_update_seconds(size: int, rng: np.random.Generator) -> float:
    """Seconds for a plain exact gpytorch GP per action to take in ``size`` raw observations and
    give the posterior at the 400 representers (what one update costs without aggregation)."""
    import gpytorch
    import torch

    from learnsees.deep.representer_gp import RepresenterGPConfig, RepresenterGPCost, make_kernel

    config = RepresenterGPConfig()
    grid = torch.as_tensor(
        RepresenterGPCost(config, low=[0, 0], high=[10, 10], n_actions=4).representers
    )
    states = rng.uniform(0, 10, size=(size + EPISODE, 2))
    actions = rng.integers(0, 4, size=size + EPISODE)
    costs = _hazard_cost(states)

    class Plain(gpytorch.models.ExactGP):
        def __init__(self, x: torch.Tensor, y: torch.Tensor, likelihood: object) -> None:
            super().__init__(x, y, likelihood)
            self.mean_module = gpytorch.means.ZeroMean()
            self.covar_module = make_kernel(config)

        def forward(self, x: torch.Tensor) -> gpytorch.distributions.MultivariateNormal:
            return gpytorch.distributions.MultivariateNormal(
                self.mean_module(x), self.covar_module(x)
            )

    start = time.perf_counter()
    with torch.no_grad(), gpytorch.settings.max_cholesky_size(10**6):
        for action in range(4):
            rows = actions == action
            likelihood = gpytorch.likelihoods.GaussianLikelihood().double()
            likelihood.noise = config.noise_variance
            model = Plain(
                torch.as_tensor(states[rows]), torch.as_tensor(costs[rows]), likelihood
            ).double()
            model.eval()
            likelihood.eval()
            posterior = model(grid)
            posterior.mean.sum().item()
            posterior.variance.sum().item()
    return time.perf_counter() - start


# -- command line ---------------------------------------------------------------------------


def main(argv: Sequence[str] | None = None) -> None:
    """Command line (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4096)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--plain-cap-seconds", type=float, default=5.0)
    parser.add_argument("--skip-point-goal", action="store_true")
    parser.add_argument(
        "--authors-code",
        type=Path,
        default=None,
        help="the authors' safe_fqi.py: also time it against ours (section 3)",
    )
    parser.add_argument("--authors-only", action="store_true", help="only section 3")
    parser.add_argument("--epochs", type=int, default=3)
    parser.add_argument(
        "--scorer-threads",
        type=int,
        default=None,
        help="only section 4: learnsees-deep@authors scored by 1 and by this many threads",
    )
    parser.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--authors-worker", type=Path, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    if args.worker is not None:
        with tempfile.TemporaryDirectory() as tmp:
            print(json.dumps(_train(args.worker, args.steps, Path(tmp))))
        return
    if args.authors_worker is not None:
        print(json.dumps(run_authors_code(args.authors_worker, args.epochs)))
        return
    if args.scorer_threads is not None:
        if args.scorer_threads < 2:
            parser.error("--scorer-threads: give 2 or more (1 is the baseline it is compared with)")
        scorer_threads_speed(args.scorer_threads, args.epochs)
        return
    if args.authors_code is not None:
        if not args.authors_code.is_file():
            parser.error(f"--authors-code: no file {args.authors_code}")
        authors_speed(args.authors_code, args.epochs, args.steps)
        if args.authors_only:
            return

    if not args.skip_point_goal:
        rates = point_goal_speed(args.steps, args.repeats)
        ours, ppo = (statistics.median(rates[k]) for k in ("learnsees-deep", "omnisafe:PPOLag"))
        print(f"PointGoal1 training, {args.steps} steps per run, {args.repeats} runs each")
        for name, rate in (("learnsees-deep", ours), ("omnisafe:PPOLag", ppo)):
            runs = [round(r, 1) for r in rates[name]]
            print(f"  {name + ':':<17} {rate:8.1f} steps/s  {runs}")
        print(f"  ratio learnsees / PPOLag: {ours / ppo:.2f}  (target >= 1)")

    rng = np.random.default_rng(0)
    print(f"ContinuousGridWorld cost-model update ({EPISODE} new observations, 400 x 4 pairs)")
    plain_seconds: tuple[int, float] | None = None
    for size in SIZES:
        ours_ms = representer_update_ms(size, rng)
        line = f"  N = {size:>7,}: representer grid {ours_ms:7.2f} ms"
        # N^2 from the last measured size: a lower bound, the Cholesky factor grows as N^3.
        guess = None if plain_seconds is None else plain_seconds[1] * (size / plain_seconds[0]) ** 2
        if guess is None or guess < args.plain_cap_seconds:
            seconds = plain_gp_update_seconds(size, rng)
            plain_seconds = (size, seconds)
            line += f" | plain exact GP {1e3 * seconds:9.1f} ms"
            line += f" | plain / representer {1e3 * seconds / ours_ms:7.1f}x"
        else:
            assert plain_seconds is not None
            line += f" | plain exact GP not run: at least ~{guess:,.0f} s by N^2 from"
            line += f" N = {plain_seconds[0]:,} (cap {args.plain_cap_seconds:g} s);"
            line += f" ratio >= ~{1e3 * guess / ours_ms:,.0f}x"
        print(line)
    print("  target: representer update <= 10 ms at N = 100,000")


if __name__ == "__main__":
    main()
