"""Executors: where the runs of a suite execute, and the progress bars that follow them.

An executor takes the runs still to do and returns one :class:`RunOutcome` per run. Each run
executes :func:`run_reporting` somewhere (a worker process here, a Ray task in the Ray
executor): it calls :func:`benchmarks.run.execute_run` and puts progress events on a queue
(anything with ``put``), which the executor drains into :class:`SuiteProgress` on the main
process. Adding an executor means: start the runs, hand each a queue, drain it, collect
outcomes.

Events: ``("start", key)``, ``("progress", key, phase, steps_done, episodes_done)``,
``("end", key)`` with ``key`` the run's relative folder.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.forkserver
import os
import queue as queue_module
import signal
import threading
import traceback
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Protocol

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from benchmarks import numeric_regime
from benchmarks.atomic import write_text_atomic
from benchmarks.checkpoint import FAILPOINT_VAR
from benchmarks.errors import UserError
from benchmarks.run import CheckpointCallback, execute_run
from benchmarks.suite import RunSpec

THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
"""Environment variables that bound the threads of the numeric libraries (OpenMP, MKL, BLAS)."""

ERROR_LOG_NAME = "error.log"
"""Written into a run folder when the run fails: the full traceback."""


class EventQueue(Protocol):
    """Where a run puts its progress events (a multiprocessing or Ray queue)."""

    def put(self, item: Any) -> None:
        """Add one event."""
        ...


@dataclass(frozen=True)
class RunOutcome:
    """How one run ended: its summary, or a one-line error."""

    spec: RunSpec
    """The run."""
    summary: dict[str, Any] | None
    """The run's summary.json content when it finished."""
    error: str | None = None
    """One line saying why it failed (the traceback is in the run folder's error.log)."""


class Executor(Protocol):
    """Runs a list of runs and reports their progress."""

    def run(
        self, specs: Sequence[RunSpec], out_dir: Path, display: SuiteProgress
    ) -> list[RunOutcome]:
        """Execute every run of ``specs`` under ``out_dir``; one outcome per run."""
        ...


def run_key(spec: RunSpec) -> str:
    """The run's name in progress events: its folder relative to the output folder."""
    return spec.relative_dir.as_posix()


def run_reporting(
    spec: RunSpec,
    out_dir: str | Path,
    events: EventQueue,
    *,
    on_checkpoint: CheckpointCallback | None = None,
) -> dict[str, Any]:
    """Execute ``spec`` (in a worker), reporting progress on ``events``; ``on_checkpoint`` as
    for :func:`benchmarks.run.execute_run` (the Ray executor ships each checkpoint with it).

    On failure the traceback goes to the run folder's error.log and the exception is raised.
    """
    key = run_key(spec)
    events.put(("start", key))

    def progress(phase: str, steps: int, episodes: int) -> None:
        events.put(("progress", key, phase, steps, episodes))

    try:
        return execute_run(spec, out_dir, progress=progress, on_checkpoint=on_checkpoint)
    except BaseException:
        folder = spec.run_dir(out_dir)
        if folder.is_dir():
            write_text_atomic(folder / ERROR_LOG_NAME, traceback.format_exc())
        raise
    finally:
        events.put(("end", key))


def describe_error(exc: BaseException) -> str:
    """One line for a failed run."""
    if isinstance(exc, UserError):
        return str(exc)
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


class SuiteProgress:
    """Rich progress bars: the suite (runs finished of all), and one bar per run in progress
    (training steps or episodes of its budget, then evaluation episodes)."""

    def __init__(self, specs: Sequence[RunSpec], *, console: Console | None = None) -> None:
        self._console = console or Console(stderr=True)
        self._specs = {run_key(spec): spec for spec in specs}
        self._progress = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[unit]}"),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            console=self._console,
            disable=not self._console.is_terminal,
        )
        self._overall: TaskID | None = None
        self._runs: dict[str, TaskID] = {}
        self._phase: dict[str, str] = {}
        self._over: set[str] = set()

    def __enter__(self) -> SuiteProgress:
        self._progress.start()
        self._overall = self._progress.add_task("suite", total=len(self._specs), unit="runs")
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._progress.stop()

    def handle(self, event: tuple[Any, ...]) -> None:
        """Apply one event from a run."""
        kind, key = event[0], event[1]
        spec = self._specs.get(key)
        if spec is None or key in self._over:
            return
        if kind == "start" and key not in self._runs:
            total, unit = train_total(spec)
            self._runs[key] = self._progress.add_task(f"{key} train", total=total, unit=unit)
            self._phase[key] = "train"
        elif kind == "progress" and key in self._runs:
            _, _, phase, steps, episodes = event
            task = self._runs[key]
            if phase == "eval":
                if self._phase[key] != "eval":
                    self._phase[key] = "eval"
                    self._progress.update(
                        task, description=f"{key} eval", total=spec.eval_episodes,
                        completed=0, unit="episodes",
                    )
                self._progress.update(task, completed=episodes)
            else:
                done = steps if spec.budget.train_steps is not None else episodes
                self._progress.update(task, completed=done)
        elif kind == "end" and key in self._runs:
            self._progress.remove_task(self._runs.pop(key))

    def note(self, text: str) -> None:
        """Print one line above the bars (an executor's word on a run, e.g. a retry)."""
        self._progress.console.print(text, markup=False, highlight=False)

    def finished(self, spec: RunSpec) -> None:
        """A run is over (finished or failed)."""
        key = run_key(spec)
        self._over.add(key)
        if key in self._runs:
            self._progress.remove_task(self._runs.pop(key))
        if self._overall is not None:
            self._progress.advance(self._overall)

    def drain(self, events: Any) -> None:
        """Apply every event waiting on a queue with ``get_nowait``."""
        while True:
            try:
                event = events.get_nowait()
            except queue_module.Empty:
                return
            self.handle(event)


def train_total(spec: RunSpec) -> tuple[int, str]:
    """The run's training budget as (amount, unit): steps or episodes."""
    if spec.budget.train_steps is not None:
        return spec.budget.train_steps, "steps"
    assert spec.budget.train_episodes is not None
    return spec.budget.train_episodes, "episodes"


# -- local processes -------------------------------------------------------------------------


PRELOAD = ("benchmarks.run", "torch", "torch._dynamo", "learnsees.deep.agent")
"""What the fork server imports once, before it forks the first run: the run's code, torch,
torch._dynamo (which torch imports at the first optimizer's construction) and the deep agent.
A run imports anything else it needs itself, as a spawned process would."""

PER_RUN_VARIABLES = (FAILPOINT_VAR, "PYTEST_CURRENT_TEST")
"""Environment variables handed to each run rather than to the fork server: no library reads
them when it loads, and they change from one run (or one test) to the next. Every other
variable is the fork server's, read once at its start."""

_server_environment: dict[str, str] | None = None
"""The environment the running fork server was started in (None: none started by us)."""


def _process_context() -> Any:
    """The multiprocessing context runs start from: a fork server started in this process's
    environment (less :data:`PER_RUN_VARIABLES`), restarted when that environment changed, so
    that each run's numeric libraries load under the same variables as in a spawned process;
    ``spawn`` where the platform has no fork server.

    A run forked from the server costs about 0.6 s to start instead of the 4-7 s of a fresh
    interpreter that imports torch (``python -m benchmarks.perf.process_start``); it writes
    the same bytes.
    """
    global _server_environment
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    environment = {k: v for k, v in os.environ.items() if k not in PER_RUN_VARIABLES}
    if environment != _server_environment:
        # ``_stop`` is the stdlib's own way to end its server (its tests use it); the next
        # process start launches a new one in the current environment.
        server: Any = multiprocessing.forkserver._forkserver
        server._stop()
        context.set_forkserver_preload(list(PRELOAD))
        _server_environment = environment
    return context


def _run_in_process(
    spec: RunSpec, out_dir: str, events: Any, results: Any, per_run: Mapping[str, str | None]
) -> None:
    """A worker process's whole life: one run, its outcome put on ``results``; ``per_run``:
    the :data:`PER_RUN_VARIABLES` as the starting process had them (None: unset)."""
    for name, value in per_run.items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value
    key = run_key(spec)
    try:
        results.put((key, run_reporting(spec, out_dir, events), None))
    except BaseException as exc:
        results.put((key, None, describe_error(exc)))


def default_workers() -> int:
    """min(2, number of CPUs)."""
    return max(1, min(2, os.cpu_count() or 1))


@contextmanager
def _thread_limits(workers: int) -> Iterator[None]:
    """Give each worker its share of the CPUs for BLAS/OpenMP/torch threads (unless the user
    already set the limits): the fork server, and so every run, inherits the environment."""
    share = str(max(1, (os.cpu_count() or 1) // workers))
    added = [name for name in THREAD_VARIABLES if name not in os.environ]
    for name in added:
        os.environ[name] = share
    try:
        yield
    finally:
        for name in added:
            os.environ.pop(name, None)


def _stop_on_sigterm(signum: int, frame: Any) -> None:
    """SIGTERM (``kill``, a job scheduler) stops the suite like Ctrl-C, workers included."""
    for child in multiprocessing.active_children():
        child.terminate()
    raise KeyboardInterrupt


@contextmanager
def sigterm_stops_workers() -> Iterator[None]:
    """While it is open, SIGTERM to this process ends its worker processes and raises
    KeyboardInterrupt here, as Ctrl-C does (Ctrl-C reaches the workers through the process
    group; a plain ``kill`` of the CLI would orphan them)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _stop_on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _drain(results: Any, *, timeout: float) -> list[tuple[str, dict[str, Any] | None, str | None]]:
    """The outcomes on ``results``: waits up to ``timeout`` for the first, takes the rest."""
    found = []
    try:
        found.append(results.get(timeout=timeout))
        while True:
            found.append(results.get_nowait())
    except queue_module.Empty:
        return found


class LocalExecutor:
    """Processes on this machine: one fresh process per run, ``workers`` at a time, each
    started under the numeric ``regime`` (:mod:`benchmarks.numeric_regime`; ``None``: the
    environment as it is), forked from a server that imported torch once
    (:func:`_process_context`)."""

    def __init__(
        self, workers: int | None = None, *, regime: int | None = numeric_regime.CURRENT
    ) -> None:
        workers = default_workers() if workers is None else workers
        if workers < 1:
            raise UserError(f"--workers must be at least 1, got {workers}")
        numeric_regime.variables(regime)  # an unknown regime is refused before anything runs
        self.workers = workers
        self.regime = regime

    def run(
        self, specs: Sequence[RunSpec], out_dir: Path, display: SuiteProgress
    ) -> list[RunOutcome]:
        """Execute the runs, each in a fresh process, ``workers`` at a time; a failed run does
        not stop the others.

        Plain processes rather than a ``ProcessPoolExecutor`` with one task per child: on
        Ctrl-C or SIGTERM between two runs, that pool's thread can wait forever for a worker
        it never starts, and the interpreter waits on that thread at exit.
        """
        if not specs:
            return []
        todo = list(specs)
        running: dict[str, tuple[Any, RunSpec]] = {}
        outcomes: list[RunOutcome] = []
        with (
            _thread_limits(self.workers),
            numeric_regime.applied(self.regime),
            sigterm_stops_workers(),
        ):
            context = _process_context()
            events, results = context.Queue(), context.Queue()
            per_run = {name: os.environ.get(name) for name in PER_RUN_VARIABLES}
            try:
                while todo or running:
                    while todo and len(running) < self.workers:
                        spec = todo.pop(0)
                        process = context.Process(
                            target=_run_in_process,
                            args=(spec, str(out_dir), events, results, per_run),
                        )
                        process.start()
                        running[run_key(spec)] = (process, spec)
                    exited = [key for key, (process, _) in running.items()
                              if not process.is_alive()]  # fmt: skip
                    for key, summary, error in _drain(results, timeout=0.1):
                        process, spec = running.pop(key)
                        process.join()
                        outcomes.append(RunOutcome(spec, summary, error))
                        display.finished(spec)
                    for key in exited:  # gone without an outcome: killed, or crashed
                        if key in running:
                            process, spec = running.pop(key)
                            error = f"the run's process ended with exit code {process.exitcode}"
                            outcomes.append(RunOutcome(spec, None, error))
                            display.finished(spec)
                    display.drain(events)
            except KeyboardInterrupt:
                # Ctrl-C reaches the workers too (same process group); start no new run.
                for process, _ in running.values():
                    process.terminate()
                for process, _ in running.values():
                    process.join()
                raise
        display.drain(events)
        events.close()
        results.close()
        return outcomes
