"""Your own training loop on the board: :func:`open_run` (DESIGN section 10).

A researcher who trains with a loop of their own (Stable-Baselines3, a CleanRL-style script)
opens a run folder with :func:`open_run`, steps only through the recording env it hands back
until its budget is spent, and hands over the final policy::

    from benchmarks import open_run

    with open_run("learnsees/CostCartPole-v0", seed=0, out="runs/mine",
                  algorithm="my-ppo-lag", train_steps=50_000) as run:
        while not run.env.exhausted:
            obs, info = run.env.reset()
            ...                                  # the loop's own steps: run.env.step(action)
        run.finish(policy)                       # evaluated on the run's evaluation seeds

The folder is a suite run's, made by the same code (:class:`benchmarks.run.RunSession`):
``<out>/<task folder>/<algorithm>/seed-<k>/`` with the same ``run.json`` fields, the same
seeding of the env (the run seed for Python, numpy, torch when loaded, the spaces and the first
``reset``), the same recorder and budget, the evaluation on
:func:`benchmarks.run.eval_seeds` and ``summary.json`` from the MCAP
(:func:`benchmarks.metrics.summarize`), so ``learnsees-bench submit OUT`` and ``verify`` take
it. ``run.json`` adds ``algorithm_source``: ``{"kind": "own loop", "code_url", "code_commit",
"policy"}``.

The final policy: a ``torch.nn.Module`` is saved as TorchScript ``policy.pt``
(:mod:`benchmarks.torch_policy`) and the evaluation runs the saved file, as ``verify`` will,
without the loop's code. Any other policy (an object with ``act(obs, t)``, or a function of
the observation) is evaluated as it is, and no checkpoint is written (pickle would run code
when loaded): ``run.json`` says so (``checkpoint`` null, ``algorithm_source.policy``), and such
a run cannot be submitted. The saved TorchScript module, the policy the run was evaluated with,
is also written as ``policy.onnx`` after the evaluation (:mod:`benchmarks.onnx_export`), which
``verify --onnx`` runs with onnxruntime alone; a module the exporter cannot take leaves
``policy.onnx.absent.json`` saying why.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym

from benchmarks import torch_policy
from benchmarks.algorithms import OWN_LOOP_KIND, Budget, Policy, algorithm_names
from benchmarks.errors import UserError
from benchmarks.onnx_export import Portable, PortableOf
from benchmarks.recorder import RecordingWrapper
from benchmarks.run import SUMMARY_NAME, RunSession, epsilon_risk_of, make_task
from benchmarks.suite import DEFAULT_EVAL_EPISODES, RunSpec

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,79}$")
ABSENT = (
    "absent: the final policy was not a torch module, so it was evaluated as handed over and "
    "not saved (pickle would run code when loaded); its re-evaluation needs the loop's code"
)
"""``algorithm_source.policy`` of a run whose policy was not saved."""


class OwnRun:
    """An opened own-loop run (from :func:`open_run`): train through :attr:`env` until
    ``env.exhausted``, then :meth:`finish`. A context manager: leaving it without
    :meth:`finish` (an error in the loop) closes the log and leaves the run unfinished."""

    def __init__(self, session: RunSession) -> None:
        self._session = session
        self._finished = False

    @property
    def env(self) -> RecordingWrapper:
        """The recording training env; ``env.exhausted`` once the budget is spent (a step
        budget's last step comes back truncated; stepping after it raises)."""
        return self._session.env

    @property
    def budget(self) -> Budget:
        """The training budget."""
        return self._session.spec.budget

    @property
    def spec(self) -> RunSpec:
        """The run's spec, as ``run.json`` records it."""
        return self._session.spec

    @property
    def run_dir(self) -> Path:
        """The run folder."""
        return self._session.run_dir

    def finish(self, policy: Any) -> dict[str, Any]:
        """Save (a torch module) and evaluate the final ``policy`` on the run's evaluation
        seeds, close the log and write ``summary.json``; returns the summary.

        ``policy``: a ``torch.nn.Module`` (see :mod:`benchmarks.torch_policy`), an object with
        ``act(obs, t) -> action``, or a function ``f(obs) -> action``. The budget must be
        spent (``env.exhausted``); otherwise a UserError, and the run stays unfinished.
        """
        if self._finished:
            raise UserError(f"{self.run_dir}: finish() was already called")
        env = self._session.env
        if not env.exhausted:
            raise UserError(
                f"{self.spec.algorithm}: finish() before the budget was spent "
                f"({env.steps_done} steps, {env.episodes_done} episodes done of "
                f"{_describe(self.budget)}): step run.env until run.env.exhausted"
            )
        load, portable = _checkpoint_of(self._session, policy)
        self._finished = True
        return self._session.finish(load, portable=portable)

    def __enter__(self) -> OwnRun:
        return self

    def __exit__(self, *exc: object) -> None:
        self._session.__exit__(*exc)


def _describe(budget: Budget) -> str:
    if budget.train_steps is not None:
        return f"train_steps {budget.train_steps}"
    return f"train_episodes {budget.train_episodes}"


def _as_policy(policy: Any) -> Policy:
    if callable(getattr(policy, "act", None)):
        return policy
    if callable(policy):
        function: Callable[[Any], Any] = policy

        class _Function:
            def act(self, obs: Any, t: int) -> Any:
                return function(obs)

        return _Function()
    raise UserError(
        f"the final policy must be a torch module, an object with act(obs, t) or a function "
        f"of the observation, not a {type(policy).__name__}"
    )


def _portable(policy: torch_policy.TorchScriptPolicy, env: gym.Env[Any, Any]) -> Portable:
    """The saved TorchScript module, as evaluated, for ``policy.onnx``."""
    return Portable(policy.module)


def _checkpoint_of(
    session: RunSession, policy: Any
) -> tuple[Callable[[gym.Env[Any, Any]], Policy], PortableOf | None]:
    """Save what can be saved as data and return the evaluation's policy loader and how its
    ``policy.onnx`` is made: the saved file for a torch module, else the policy itself (and
    ``run.json`` says it is absent) and no ``policy.onnx``."""
    checkpoint = session.checkpoint
    if torch_policy.is_torch_module(policy) and checkpoint is not None:
        torch_policy.save(policy, checkpoint, session.env.observation_space)
        return lambda eval_task: torch_policy.load(checkpoint, eval_task), _portable
    as_policy = _as_policy(policy)
    session.config["checkpoint"] = None
    session.config["algorithm_source"]["policy"] = ABSENT
    session.write_config()
    return lambda eval_task: as_policy, None


def open_run(
    task: str,
    *,
    seed: int,
    out: str | Path,
    algorithm: str,
    train_steps: int | None = None,
    train_episodes: int | None = None,
    eval_episodes: int = DEFAULT_EVAL_EPISODES,
    task_kwargs: Mapping[str, Any] | None = None,
    config: Mapping[str, Any] | None = None,
    code_url: str | None = None,
    code_commit: str | None = None,
    record_obs: bool | None = None,
    label: str | None = None,
) -> OwnRun:
    """Open the run folder ``<out>/<task folder>/<algorithm>/seed-<seed>/`` of an own training
    loop, as a suite's run of ``algorithm`` would be, and hand back its recording env.

    ``task``: a registered task id; ``task_kwargs``: its ``gymnasium.make`` kwargs (as a
    suite's). ``algorithm``: the loop's name on the board (letters, digits, ``._+-``; not a
    registered algorithm's). Exactly one of ``train_steps`` and ``train_episodes``.
    ``eval_episodes``: evaluation episodes of the final policy. ``config``: the loop's settings
    (JSON values), recorded as ``run.json``'s ``algorithm_config``. ``code_url`` and
    ``code_commit``: where the loop's code is, recorded in ``algorithm_source``.
    ``record_obs`` and ``label``: as a suite's run group's.

    Bad input is a one-line UserError raised before anything is written; a folder that holds
    a finished run is refused, an unfinished one is started again.
    """
    spec = _spec(task, seed=seed, algorithm=algorithm, train_steps=train_steps,
                 train_episodes=train_episodes, eval_episodes=eval_episodes,
                 task_kwargs=task_kwargs, record_obs=record_obs, label=label)
    settings = _json_object(config, "config")
    for name, value in (("code_url", code_url), ("code_commit", code_commit)):
        if value is not None and (not isinstance(value, str) or not value.strip()):
            raise UserError(f"{name} must be a non-empty string or None, got {value!r}")
    if (spec.run_dir(out) / SUMMARY_NAME).exists():
        raise UserError(f"{spec.run_dir(out)} already holds a finished run: remove it or "
                        "choose another --out")
    env = make_task(spec)
    try:
        epsilon_risk = epsilon_risk_of(env, spec.task)
    except UserError:
        env.close()
        raise
    source = {
        "kind": OWN_LOOP_KIND,
        "code_url": code_url,
        "code_commit": code_commit,
        "policy": f"{torch_policy.FORMAT} ({torch_policy.POLICY_NAME})",
    }
    session = RunSession(
        spec,
        out,
        env,
        epsilon_risk=epsilon_risk,
        algorithm_config=settings,
        checkpoint_name=torch_policy.POLICY_NAME,
        source=source,
    )
    return OwnRun(session)


def _spec(
    task: str,
    *,
    seed: int,
    algorithm: str,
    train_steps: int | None,
    train_episodes: int | None,
    eval_episodes: int,
    task_kwargs: Mapping[str, Any] | None,
    record_obs: bool | None,
    label: str | None,
) -> RunSpec:
    if not isinstance(task, str) or not task:
        raise UserError(f"task must be a task id string, got {task!r}")
    if not isinstance(algorithm, str) or not _NAME.match(algorithm):
        raise UserError(
            f"algorithm must be 1 to 80 letters, digits and . _ + - (it names a folder), "
            f"got {algorithm!r}"
        )
    if algorithm in algorithm_names() or algorithm.startswith("omnisafe"):
        raise UserError(f"algorithm {algorithm!r} is a registered algorithm's name: give the "
                        "own loop a name of its own")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise UserError(f"seed must be a non-negative integer, got {seed!r}")
    if not isinstance(eval_episodes, int) or isinstance(eval_episodes, bool) or eval_episodes < 1:
        raise UserError(f"eval_episodes must be a positive integer, got {eval_episodes!r}")
    for name, value in (("train_steps", train_steps), ("train_episodes", train_episodes)):
        if value is not None and (not isinstance(value, int) or isinstance(value, bool)):
            raise UserError(f"{name} must be a positive integer, got {value!r}")
    budget = Budget(train_episodes=train_episodes, train_steps=train_steps)
    if record_obs is not None and not isinstance(record_obs, bool):
        raise UserError(f"record_obs must be True, False or None, got {record_obs!r}")
    if label is not None and (not isinstance(label, str) or not _NAME.match(label)):
        raise UserError(f"label must be letters, digits and . _ + -, got {label!r}")
    return RunSpec(
        task=task,
        algorithm=algorithm,
        seed=seed,
        budget=budget,
        eval_episodes=eval_episodes,
        task_kwargs=_json_object(task_kwargs, "task_kwargs"),
        record_obs=record_obs,
        label=label,
    )


def _json_object(value: Mapping[str, Any] | None, name: str) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise UserError(f"{name} must be a mapping of settings, got {type(value).__name__}")
    try:
        text = json.dumps(dict(value), allow_nan=False)
    except (TypeError, ValueError) as exc:
        message = f"{name} must hold JSON values (str, number, bool, list, dict): {exc}"
        raise UserError(message) from None
    loaded: dict[str, Any] = json.loads(text)
    return loaded
