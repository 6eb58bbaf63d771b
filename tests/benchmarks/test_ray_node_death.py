"""``--executor ray`` on a real two-node cluster (two ``ray start`` on this machine, one CPU and
one temporary folder each): the node holding a run is killed (its raylet) mid-run, after the
run shipped a checkpoint to the driver; Ray retries the task on the other node, which continues
from that checkpoint, and both runs end with the bytes of the same suite run locally.

Each node's workers have their own ``TMPDIR``, where their runs' folders are (the killed run is
found under the second node's), so the test also shows that the nodes need no shared file
system: the retry on the head continues from what the dead node shipped to the driver's
checkpoint store, not from the dead node's folder.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import ray

from benchmarks.checkpoint import STATE_NAME, read_header
from benchmarks.executors import LocalExecutor
from benchmarks.ray_executor import RayExecutor
from benchmarks.runner import run_suite

ROOT = Path(__file__).resolve().parents[2]
RAY = Path(sys.executable).parent / "ray"

SUITE = """
name = "ray-node-death"
seeds = [0, 1]
eval_episodes = 2

[[runs]]
task = "learnsees/CostCartPole-v0"
algorithms = ["random"]
train_steps = 40000
checkpoint_every = 20
"""


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (from /proc)."""
    parents: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parents.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    found, frontier = [], [pid]
    while frontier:
        children = parents.get(frontier.pop(), [])
        found += children
        frontier += children
    return found


def command_name(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/comm").read_text().strip()
    except OSError:
        return ""


class Node:
    """One ``ray start --block`` in its own process group, with its own temporary folders
    (``ray`` for Ray's session, ``tmp`` for the workers' ``TMPDIR``) under ``folder``."""

    def __init__(self, folder: Path, args: list[str]) -> None:
        self.folder = folder
        self.tmp = folder / "tmp"  # where the node's runs execute
        self.tmp.mkdir(parents=True)
        env = {
            **os.environ,
            "TMPDIR": str(self.tmp),
            "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
            "RAY_health_check_period_ms": "500",  # the head notices a dead node in ~2 s
            "RAY_health_check_failure_threshold": "3",
            "RAY_USAGE_STATS_ENABLED": "0",
        }
        self.log = (folder / "ray-start.log").open("wb")
        self.process = subprocess.Popen(
            [str(RAY), "start", "--block", "--num-cpus=1", f"--temp-dir={folder / 'ray'}",
             f"--dashboard-agent-listen-port={free_port()}", *args],
            env=env, stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True,
        )
        self.processes: set[int] = {self.process.pid}

    def raylet(self) -> int:
        """The node's raylet (its other processes noted first: killed, the raylet's workers
        are no longer below ``ray start``)."""
        below = descendants(self.process.pid)
        self.processes.update(below)
        pids = [p for p in below if command_name(p) == "raylet"]
        assert len(pids) == 1, pids
        return pids[0]

    def stop(self) -> None:
        """Kill every process of the node: its group, and anything started below it."""
        self.processes.update(descendants(self.process.pid))
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.process.pid, signal.SIGKILL)
        for pid in self.processes:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        self.process.wait(timeout=30)
        self.log.close()

    def log_tail(self) -> str:
        return (self.folder / "ray-start.log").read_text(errors="replace")[-2000:]


@pytest.fixture
def two_nodes() -> Iterator[tuple[Node, Node]]:
    """A head and a second node, one CPU each; the test's process is the driver (on the
    head's raylet, which ``ray.init`` prefers on a shared host). The nodes' folders are in a
    short folder of /tmp: Ray's socket paths must stay under 108 bytes."""
    if not RAY.exists():
        pytest.skip("no `ray` command beside this Python")
    if not Path("/proc/self/stat").exists():
        pytest.skip("finding a node's raylet needs /proc")
    port = free_port()
    nodes: list[Node] = []
    folder = Path(tempfile.mkdtemp(prefix="lsb-ray-", dir="/tmp"))
    try:
        nodes.append(Node(folder / "head", ["--head", f"--port={port}",
                                              "--include-dashboard=false"]))
        deadline = time.monotonic() + 60
        while True:  # the second node needs the head's GCS up
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if time.monotonic() > deadline or nodes[0].process.poll() is not None:
                    pytest.skip(f"`ray start --head` did not start: {nodes[0].log_tail()}")
                time.sleep(0.2)
        nodes.append(Node(folder / "other", [f"--address=127.0.0.1:{port}"]))
        ray.init(address=f"127.0.0.1:{port}", log_to_driver=False)
        while len([n for n in ray.nodes() if n["Alive"]]) < 2:
            if time.monotonic() > deadline or nodes[1].process.poll() is not None:
                pytest.fail(f"the second node did not join: {nodes[1].log_tail()}")
            time.sleep(0.2)
        yield nodes[0], nodes[1]
    finally:
        ray.shutdown()
        for node in nodes:
            node.stop()
        shutil.rmtree(folder, ignore_errors=True)


def run_files(folder: Path) -> dict[str, object]:
    """Every file's bytes, the summary without its wall time. ``run.json`` records the git
    commit of the code that ran: equal, the nodes' workers imported this checkout."""
    files: dict[str, object] = {p.name: p.read_bytes() for p in folder.iterdir()}
    summary = json.loads(files.pop("summary.json"))  # type: ignore[arg-type]
    summary.pop("wall_seconds")
    files["summary"] = summary
    return files


def test_a_run_whose_node_dies_resumes_on_the_other_node(two_nodes, tmp_path):
    head, other = two_nodes
    suite = tmp_path / "suite.toml"
    suite.write_text(SUITE)
    out = tmp_path / "ray-out"
    killed: dict[str, object] = {}
    over = threading.Event()

    def kill_the_other_node_after_its_first_shipment() -> None:
        while not over.is_set():
            there = list(other.tmp.glob(f"learnsees-ray-*/*/*/seed-*/{STATE_NAME}"))
            if there:
                key = there[0].parent.relative_to(there[0].parents[3]).as_posix()
                shipped = out / key / STATE_NAME
                if shipped.is_file():
                    killed["key"] = key
                    killed["step"] = read_header(shipped).train_steps
                    killed["summary before"] = (out / key / "summary.json").exists()
                    os.kill(other.raylet(), signal.SIGKILL)
                    return
            over.wait(0.05)

    watcher = threading.Thread(target=kill_the_other_node_after_its_first_shipment)
    watcher.start()
    executor = RayExecutor()
    try:
        result = run_suite(suite, out, executor=executor)
    finally:
        over.set()
        watcher.join()
    assert "key" in killed, "the second node's run never shipped a checkpoint"
    assert not result.failed, result.failed
    assert killed["summary before"] is False
    key = str(killed["key"])
    nodes = {n["NodeID"]: n for n in ray.nodes()}
    attempts = [a for a in executor.attempts if a.key == key]
    assert [a.number for a in attempts] == [1, 2], executor.attempts
    first, retry = attempts
    assert not nodes[first.node]["Alive"] and first.resumed_from is None
    assert nodes[retry.node]["Alive"] and retry.node != first.node
    # the retry continued from a checkpoint the dead node shipped, at or after the one seen
    assert retry.resumed_from is not None and int(killed["step"]) <= retry.resumed_from < 40000

    local = tmp_path / "local-out"
    assert not run_suite(suite, local, executor=LocalExecutor(2)).failed
    for outcome in result.outcomes:
        relative = outcome.spec.relative_dir
        assert run_files(out / relative) == run_files(local / relative), relative
    digest = hashlib.sha256((out / key / "steps.mcap").read_bytes()).hexdigest()
    print(f"\n{key}: node {first.node[:12]} killed after its checkpoint at step "
          f"{killed['step']}; attempt 2 on node {retry.node[:12]} resumed from step "
          f"{retry.resumed_from}; steps.mcap sha256 {digest[:16]} as the local run's")
    assert not list(out.rglob(STATE_NAME)) and not list(head.tmp.glob("learnsees-ray-*"))
