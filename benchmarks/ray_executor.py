"""``--executor ray``: each run of a suite is one Ray task, on a cluster or a local instance.

The suite file is the same as for the local executor; so are the run folders, the progress
bars and the summaries (runs are deterministic given their seed).

How a run travels: the Ray task executes :func:`benchmarks.executors.run_reporting` into a
temporary folder on whichever node it lands, then returns the run folder's files as bytes;
the driver writes them into ``--out`` (``summary.json`` last and atomically, so a run is
finished exactly when the local executor would call it finished). Nodes therefore need no
shared file system, only this package installed at the same version. Progress events go
through a :class:`ray.util.queue.Queue`. Each task runs in a fresh worker process
(``max_calls=1``), as each local run gets a fresh process, so no state leaks between runs.

``address``: ``ray.init(address=...)`` of an existing cluster (``"auto"``, ``"ray://host:10001"``,
...); None starts a local instance with ``num_cpus`` CPUs. If Ray is already initialized
(a caller's own ``ray.init``), that instance is used and left running.
"""

from __future__ import annotations

import logging
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from benchmarks import numeric_regime
from benchmarks.atomic import write_bytes_atomic
from benchmarks.errors import UserError
from benchmarks.executors import RunOutcome, SuiteProgress, describe_error, run_reporting
from benchmarks.run import SUMMARY_NAME
from benchmarks.suite import RunSpec


@dataclass(frozen=True)
class PackedRun:
    """A run folder's files as a Ray task returns them."""

    files: dict[str, bytes]
    """Path inside the run folder (POSIX) -> content: everything the run wrote there,
    including an algorithm's own subfolders (OmniSafe's ``omnisafe/``)."""
    summary: dict[str, Any] | None
    """The summary, None when the run failed."""
    error: str | None
    """One line saying why the run failed."""


def execute_packed(spec: RunSpec, events: Any) -> PackedRun:
    """Execute one run into a temporary folder (on a Ray worker); return its files."""
    with tempfile.TemporaryDirectory(prefix="learnsees-ray-") as tmp:
        summary: dict[str, Any] | None = None
        error: str | None = None
        try:
            summary = run_reporting(spec, tmp, events)
        except Exception as exc:  # the driver records it like the local executor does
            error = describe_error(exc)
        folder = spec.run_dir(tmp)
        files = {
            p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*"))
            if p.is_file()
        }
    return PackedRun(files=files, summary=summary, error=error)


def unpack(packed: PackedRun, spec: RunSpec, out_dir: Path) -> None:
    """Write a returned run folder under ``out_dir``, ``summary.json`` last."""
    folder = spec.run_dir(out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    for name in sorted(packed.files, key=lambda n: (n == SUMMARY_NAME, n)):
        relative = PurePosixPath(name)
        if relative.is_absolute() or ".." in relative.parts:
            raise RuntimeError(f"a Ray task returned a file outside its run folder: {name!r}")
        write_bytes_atomic(folder.joinpath(*relative.parts), packed.files[name])


class RayExecutor:
    """Runs as Ray tasks, each with ``cpus_per_run`` CPUs, as many at a time as Ray schedules,
    each task's worker process started under the numeric ``regime``
    (:mod:`benchmarks.numeric_regime`: its variables are the task's ``runtime_env``, set before
    the worker imports anything, on whichever node it lands)."""

    def __init__(
        self,
        address: str | None = None,
        *,
        num_cpus: int | None = None,
        cpus_per_run: float = 1,
        regime: int | None = numeric_regime.CURRENT,
    ) -> None:
        if address is not None and num_cpus is not None:
            raise UserError("--workers sizes a local Ray instance; a cluster has its own size")
        if num_cpus is not None and num_cpus < 1:
            raise UserError(f"--workers must be at least 1, got {num_cpus}")
        self.address = address
        self.num_cpus = num_cpus
        self.cpus_per_run = cpus_per_run
        self.env_vars = numeric_regime.variables(regime)

    def _connect(self) -> bool:
        """Initialize Ray unless it is; True when this executor started it."""
        import ray

        if ray.is_initialized():
            return False
        try:
            ray.init(
                address=self.address,
                num_cpus=self.num_cpus if self.address is None else None,
                include_dashboard=False,
                log_to_driver=False,
                configure_logging=True,
                logging_level=logging.WARNING,
            )
        except ConnectionError as exc:
            raise UserError(f"cannot connect to the Ray cluster at {self.address}: {exc}") from None
        return True

    def run(
        self, specs: Sequence[RunSpec], out_dir: Path, display: SuiteProgress
    ) -> list[RunOutcome]:
        """Execute the runs as Ray tasks; a failed run does not stop the others."""
        if not specs:
            return []
        import ray
        from ray.util.queue import Queue

        started = self._connect()
        try:
            events = Queue()
            task = ray.remote(
                num_cpus=self.cpus_per_run,
                max_calls=1,
                max_retries=0,
                runtime_env={"env_vars": self.env_vars} if self.env_vars else {},
            )(execute_packed)
            refs = {task.remote(spec, events): spec for spec in specs}
            outcomes: list[RunOutcome] = []
            pending = list(refs)
            while pending:
                done, pending = ray.wait(pending, num_returns=1, timeout=0.1)
                _drain(events, display)
                for ref in done:
                    spec = refs[ref]
                    try:
                        packed: PackedRun = ray.get(ref)
                    except ray.exceptions.RayError as exc:  # the worker died, not the run
                        outcomes.append(RunOutcome(spec, None, describe_error(exc)))
                    else:
                        unpack(packed, spec, out_dir)
                        outcomes.append(RunOutcome(spec, packed.summary, packed.error))
                    display.finished(spec)
            _drain(events, display)
            events.shutdown()
            return outcomes
        finally:
            if started:
                ray.shutdown()


def _drain(events: Any, display: SuiteProgress) -> None:
    """Apply every waiting event, fetched in one call rather than one call each."""
    waiting = events.size()
    if waiting:
        for event in events.get_nowait_batch(waiting):
            display.handle(event)
