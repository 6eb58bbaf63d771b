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

How a checkpoint travels (:mod:`benchmarks.checkpoint`): after each complete checkpoint the
task sends the checkpoint file, the part of ``steps.mcap`` written since its last shipment (up
to the checkpoint's ``mcap_bytes``) and, once, ``run.json`` to a :class:`CheckpointStore`
actor pinned to the driver's node, and waits until the store has written them into the run's
folder under ``--out`` (the log first and fsynced, then the checkpoint atomically: the folder
is always one that ``run --resume`` continues, so a killed driver resumes from it too). The
task is retried by Ray when its worker process or node dies (``max_retries``; an error of the
run itself is the run's outcome and is not retried): each attempt first asks the store for the
run's latest checkpoint and log prefix, lays them into its temporary folder, and
:func:`benchmarks.run.execute_run` continues from there, to the bytes of an uninterrupted run.
The store numbers the attempts of a run and takes shipments from the latest attempt only,
so a worker that outlives its node's death cannot write over its successor's checkpoint.
Under Ray Client (``ray://``) the driver is not on a node of the cluster, so there is no
store: a retried run starts again from step 0 (the same bytes, later).

``address``: ``ray.init(address=...)`` of an existing cluster (``"auto"``, ``"ray://host:10001"``,
...); None starts a local instance with ``num_cpus`` CPUs. If Ray is already initialized
(a caller's own ``ray.init``), that instance is used and left running.
"""

from __future__ import annotations

import logging
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from benchmarks import checkpoint, numeric_regime
from benchmarks.atomic import write_bytes_atomic
from benchmarks.errors import UserError
from benchmarks.executors import (
    RunOutcome,
    SuiteProgress,
    describe_error,
    run_key,
    run_reporting,
)
from benchmarks.run import MCAP_NAME, RUN_CONFIG_NAME, SUMMARY_NAME
from benchmarks.suite import RunSpec

RETRIES = 3
"""Times Ray runs a task again after its worker process or node died (not after an error of
the run: that is the run's outcome)."""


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


def checkpoint_files(folder: Path) -> dict[str, bytes] | None:
    """What a run continues from: ``run.json``, ``steps.mcap`` up to the checkpoint's
    ``mcap_bytes`` and the checkpoint file of the run folder ``folder``; None without a
    checkpoint."""
    state = folder / checkpoint.STATE_NAME
    if not state.is_file():
        return None
    header = checkpoint.read_header(state)
    with (folder / MCAP_NAME).open("rb") as log:
        prefix = log.read(header.mcap_bytes)
    if len(prefix) != header.mcap_bytes:
        raise UserError(f"{folder}: steps.mcap is shorter than its checkpoint says")
    return {
        RUN_CONFIG_NAME: (folder / RUN_CONFIG_NAME).read_bytes(),
        MCAP_NAME: prefix,
        checkpoint.STATE_NAME: state.read_bytes(),
    }


def store_checkpoint(
    folder: Path, log_offset: int, log_part: bytes, state: bytes, run_config: bytes | None
) -> None:
    """Write one shipped checkpoint into the run folder ``folder``: ``run_config`` (when
    given), ``log_part`` at ``log_offset`` of ``steps.mcap`` (whose earlier bytes came with
    the earlier shipments; fsynced), then the checkpoint file atomically, so that the folder
    holds a checkpoint and a log at least as long as it says at every instant."""
    folder.mkdir(parents=True, exist_ok=True)
    if run_config is not None:
        write_bytes_atomic(folder / RUN_CONFIG_NAME, run_config)
    log_path = folder / MCAP_NAME
    fd = os.open(log_path, os.O_RDWR | os.O_CREAT, 0o644)
    with os.fdopen(fd, "r+b") as log:
        size = log.seek(0, os.SEEK_END)
        if log_offset > size:
            raise RuntimeError(
                f"{folder}: a shipment continues steps.mcap at byte {log_offset}, it has {size}"
            )
        log.seek(log_offset)
        log.write(log_part)
        log.truncate()
        log.flush()
        os.fsync(log.fileno())
    write_bytes_atomic(folder / checkpoint.STATE_NAME, state)


class CheckpointStore:
    """The runs' checkpoints in their folders under ``--out``: a Ray actor on the driver's
    node (so the driver's own file system is the one written), called by the tasks."""

    def __init__(self, out_dir: str) -> None:
        self.out_dir = Path(out_dir)
        self.attempts: dict[str, int] = {}

    def begin(self, key: str) -> tuple[int, dict[str, bytes] | None]:
        """A new attempt of the run ``key`` (its relative folder): the attempt's number (1
        for the first) and the files it continues from (:func:`checkpoint_files`)."""
        attempt = self.attempts.get(key, 0) + 1
        self.attempts[key] = attempt
        return attempt, checkpoint_files(self.out_dir / key)

    def save(
        self,
        key: str,
        attempt: int,
        log_offset: int,
        log_part: bytes,
        state: bytes,
        run_config: bytes | None,
    ) -> bool:
        """:func:`store_checkpoint` into the run's folder, unless ``attempt`` is not the run's
        latest (a worker that lives on after its successor began): then False."""
        if self.attempts.get(key) != attempt:
            return False
        store_checkpoint(self.out_dir / key, log_offset, log_part, state, run_config)
        return True


@dataclass
class Shipper:
    """``on_checkpoint`` of a run on a Ray worker: sends each checkpoint to the store and
    waits for it to be written."""

    store: Any
    """The :class:`CheckpointStore` actor handle."""
    key: str
    attempt: int
    shipped: int = 0
    """Bytes of ``steps.mcap`` the store already holds."""
    config_shipped: bool = False
    """The store holds ``run.json``."""

    def __call__(self, run_dir: Path, header: checkpoint.Header) -> None:
        import ray

        with (run_dir / MCAP_NAME).open("rb") as log:
            log.seek(self.shipped)
            part = log.read(header.mcap_bytes - self.shipped)
        config = None if self.config_shipped else (run_dir / RUN_CONFIG_NAME).read_bytes()
        state = (run_dir / checkpoint.STATE_NAME).read_bytes()
        ray.get(self.store.save.remote(self.key, self.attempt, self.shipped, part, state, config))
        self.shipped, self.config_shipped = header.mcap_bytes, True


def execute_packed(spec: RunSpec, events: Any, store: Any = None) -> PackedRun:
    """Execute one run into a temporary folder (on a Ray worker); return its files.

    With a :class:`CheckpointStore` ``store``, the run continues from the checkpoint the store
    holds (an earlier attempt's, or one in ``--out`` before ``--resume``) and ships each new
    one to it; an ``("attempt", key, number, node id, training step resumed from or None)``
    event tells the driver where it runs."""
    with tempfile.TemporaryDirectory(prefix="learnsees-ray-") as tmp:
        folder = spec.run_dir(tmp)
        shipper: Shipper | None = None
        if store is not None:
            import ray

            key = run_key(spec)
            attempt, files = ray.get(store.begin.remote(key))
            resumed_from = None
            if files is not None:
                folder.mkdir(parents=True)
                for name, data in files.items():
                    (folder / name).write_bytes(data)
                resumed_from = checkpoint.read_header(folder / checkpoint.STATE_NAME).train_steps
            node = ray.get_runtime_context().get_node_id()
            events.put(("attempt", key, attempt, node, resumed_from))
            shipper = Shipper(
                store, key, attempt, shipped=len(files[MCAP_NAME]) if files else 0,
                config_shipped=files is not None,
            )
        summary: dict[str, Any] | None = None
        error: str | None = None
        try:
            summary = run_reporting(spec, tmp, events, on_checkpoint=shipper)
        except Exception as exc:  # the driver records it like the local executor does
            error = describe_error(exc)
        files = {
            p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*"))
            if p.is_file()
        }
    return PackedRun(files=files, summary=summary, error=error)


def unpack(packed: PackedRun, spec: RunSpec, out_dir: Path) -> None:
    """Write a returned run folder under ``out_dir``, ``summary.json`` last; then, for a
    finished run, remove the checkpoint shipped during it (as a finished local run has
    none)."""
    folder = spec.run_dir(out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    for name in sorted(packed.files, key=lambda n: (n == SUMMARY_NAME, n)):
        relative = PurePosixPath(name)
        if relative.is_absolute() or ".." in relative.parts:
            raise RuntimeError(f"a Ray task returned a file outside its run folder: {name!r}")
        write_bytes_atomic(folder.joinpath(*relative.parts), packed.files[name])
    if SUMMARY_NAME in packed.files and checkpoint.STATE_NAME not in packed.files:
        (folder / checkpoint.STATE_NAME).unlink(missing_ok=True)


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
        self.attempts: list[Attempt] = []
        """Every run attempt of :meth:`run`, in the order the driver heard of them."""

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
        """Execute the runs as Ray tasks; a failed run does not stop the others. A task whose
        worker or node dies is run again from the run's last checkpoint (module docstring);
        :attr:`attempts` records where each attempt ran."""
        if not specs:
            return []
        import ray
        from ray.util.client import ray as client
        from ray.util.queue import Queue
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        started = self._connect()
        try:
            here: dict[str, Any] = {"num_cpus": 0}  # on the driver's node, taking no CPU
            store: Any = None
            if not client.is_connected():
                node = ray.get_runtime_context().get_node_id()
                here["scheduling_strategy"] = NodeAffinitySchedulingStrategy(node, soft=False)
                store = (
                    ray.remote(CheckpointStore)
                    .options(**here)
                    .remote(str(Path(out_dir).resolve()))
                )
            events = Queue(actor_options=here)
            task = ray.remote(
                num_cpus=self.cpus_per_run,
                max_calls=1,
                max_retries=RETRIES,
                retry_exceptions=False,
                runtime_env={"env_vars": self.env_vars} if self.env_vars else {},
            )(execute_packed)
            refs = {task.remote(spec, events, store): spec for spec in specs}
            outcomes: list[RunOutcome] = []
            pending = list(refs)
            while pending:
                done, pending = ray.wait(pending, num_returns=1, timeout=0.1)
                self._drain(events, display)
                for ref in done:
                    spec = refs[ref]
                    try:
                        packed: PackedRun = ray.get(ref)
                    except ray.exceptions.RayError as exc:  # the worker died, each retry too
                        outcomes.append(RunOutcome(spec, None, describe_error(exc)))
                    else:
                        unpack(packed, spec, out_dir)
                        outcomes.append(RunOutcome(spec, packed.summary, packed.error))
                    display.finished(spec)
            self._drain(events, display)
            events.shutdown()
            if store is not None:
                ray.kill(store)
            return outcomes
        finally:
            if started:
                ray.shutdown()

    def _drain(self, events: Any, display: SuiteProgress) -> None:
        """Apply every waiting event, fetched in one call rather than one call each; an
        ``attempt`` event goes to :attr:`attempts` (and, for a retry, a line on the console)."""
        waiting = events.size()
        if waiting:
            for event in events.get_nowait_batch(waiting):
                if event[0] == "attempt":
                    _, key, number, node, step = event
                    self.attempts.append(Attempt(key, number, node, step))
                    if number > 1:
                        display.note(
                            f"{key}: attempt {number} on node {node[:12]} continues from "
                            + ("step 0" if step is None else f"its checkpoint at step {step:,}")
                        )
                else:
                    display.handle(event)


@dataclass(frozen=True)
class Attempt:
    """One attempt of a run's task (the first, or a retry after its worker or node died)."""

    key: str
    """The run's relative folder."""
    number: int
    """1 for the first attempt."""
    node: str
    """The Ray node id it ran on."""
    resumed_from: int | None
    """The training step of the checkpoint it continued from; None: it started at step 0."""
