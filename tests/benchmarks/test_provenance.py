"""The processor a run records, and what a verifier says when it re-runs on another one."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from benchmarks.provenance import algorithm_sources, machine, machine_difference


def test_machine_names_this_processor_and_torchs_kernel_path():
    info = machine()
    assert info["torch_cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    cpuinfo = Path("/proc/cpuinfo")
    if not cpuinfo.exists():
        pytest.skip("no /proc/cpuinfo to compare with")
    models = {line.split(":", 1)[1].strip() for line in cpuinfo.read_text().splitlines()
              if line.startswith("model name")}
    assert info["cpu"] in models


def test_the_same_processor_gives_no_hint_and_another_names_both():
    here = machine()
    assert machine_difference(dict(here)) == ""
    other = {**here, "cpu": "Another CPU 9000", "torch_cpu_capability": "AVX2"}
    hint = machine_difference(other)
    assert f"Another CPU 9000 family {here['family']} model {here['model']} (AVX2)" in hint
    assert f"{here['cpu']} family {here['family']}" in hint
    assert "recorded no processor" in machine_difference(None)


def test_the_board_names_where_each_algorithm_comes_from():
    built_in = {"spec": {}}
    plugin = {"algorithm_source": {"kind": "plugin", "distribution": "toy-plugin",
                                   "version": "0.3.1"}}
    own = {"algorithm_source": {"kind": "own loop", "code_url": "https://example.org/x.git",
                                "code_commit": "abc123"}}
    assert algorithm_sources([built_in, built_in]) == "built in"
    assert algorithm_sources([plugin, own]) == (
        "plugin toy-plugin 0.3.1; own loop https://example.org/x.git@abc123")
    assert algorithm_sources([{"algorithm_source": {"kind": "own loop"}}]) == (
        "own loop (code not recorded)")
