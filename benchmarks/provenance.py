"""What produced a run: package versions, the git commit of the code and the processor (for
``run.json``)."""

from __future__ import annotations

import platform
import subprocess
from collections.abc import Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

PACKAGES = (
    "learnsees-bench", "numpy", "torch", "gymnasium", "mujoco", "dm-control",
    "safety-gymnasium", "omnisafe", "gpytorch", "stable-baselines3", "mcap", "ray",
    "orjson", "zstandard",
)
"""Distributions whose versions every run records (orjson and zstandard write the log's bytes)."""

_SOURCE = Path(__file__).resolve().parent.parent


def package_versions() -> dict[str, str | None]:
    """``{"python": ..., "<distribution>": version or None when not installed}``."""
    versions: dict[str, str | None] = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def machine() -> dict[str, str | None]:
    """``{"cpu": model name, "vendor": vendor id, "family": ..., "model": ...,
    "torch_cpu_capability": ...}`` of this processor (None where it cannot be read; a
    virtual machine's model name can be as bare as "AMD EPYC", its family and model tell its
    generation).

    A rerun reproduces a run byte for byte only on the kind of processor it ran on: torch's
    CPU kernels (MKL's matrix products above all) choose their code path by the processor, the
    last bits of a network's outputs follow it, and an RL trajectory amplifies them. Seen
    here: a ContinuousGridWorld-v1 PPO-Lagrangian run recorded on one machine, re-run on an
    AMD EPYC with AVX-512, trained for 29,920 steps instead of 29,801, the same every time.
    """
    info: dict[str, str | None] = {}
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        lines = []
    fields = (("cpu", "model name"), ("vendor", "vendor_id"), ("family", "cpu family"),
              ("model", "model"))
    for key, field in fields:
        value = next((line.split(":", 1)[1].strip() for line in lines
                      if line.split(":", 1)[0].strip() == field and ":" in line), None)
        info[key] = value or None
    if info["cpu"] is None:
        info["cpu"] = platform.processor() or platform.machine() or None
    import torch  # the runs' own dependency; imported here so provenance stays light

    info["torch_cpu_capability"] = torch.backends.cpu.get_cpu_capability()
    return info


def machine_difference(recorded: dict[str, Any] | None) -> str:
    """Why a rerun may differ from its run: ``""`` when the run's recorded :func:`machine`
    equals this one's, else a clause naming both (or saying that the run recorded none)."""
    here = machine()
    if recorded is None:
        return ("the run recorded no processor (it predates run.json's machine field) and a "
                "rerun can differ on another processor kind; this one is " + describe_machine(here))
    if dict(recorded) == here:
        return ""
    return (f"the run was recorded on {describe_machine(recorded)}, this rerun ran on "
            f"{describe_machine(here)}: re-run it on the recorded kind")


def describe_machine(info: Mapping[str, Any]) -> str:
    """``"AMD EPYC family 26 model 2 (AVX512)"``."""
    return (f"{info.get('cpu')} family {info.get('family')} model {info.get('model')} "
            f"({info.get('torch_cpu_capability')})")


def git_state() -> dict[str, Any]:
    """``{"commit": sha or None, "dirty": tracked files differ from it (or None)}`` of the
    checkout this package runs from; both None outside a git checkout."""
    def git(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            ["git", "-C", str(_SOURCE), *args], capture_output=True, text=True, timeout=10
        )

    try:
        head = git("rev-parse", "HEAD")
        if head.returncode != 0:
            return {"commit": None, "dirty": None}
        dirty = git("diff", "--quiet", "HEAD", "--").returncode != 0
    except (OSError, subprocess.TimeoutExpired):
        return {"commit": None, "dirty": None}
    return {"commit": head.stdout.strip(), "dirty": dirty}


def version_differences(recorded: dict[str, Any]) -> list[str]:
    """``"<name> <recorded> (recorded) != <here>"`` for each version a run recorded that
    differs from this installation's (:func:`package_versions`), in ``recorded``'s order."""
    here = package_versions()
    return [
        f"{name} {value} (recorded) != {here.get(name)}"
        for name, value in recorded.items()
        if name in here and here[name] != value
    ]


def processor_kinds(configs: Sequence[Mapping[str, Any]]) -> str:
    """The processor kinds (:func:`describe_machine`) that runs with these ``run.json``
    configs recorded, ``" or "``-joined; ``"not recorded"`` for runs that predate the record."""
    kinds = sorted({describe_machine(config["machine"]) for config in configs
                    if isinstance(config.get("machine"), Mapping)})
    return " or ".join(kinds) if kinds else "not recorded"


def numeric_regimes(configs: Sequence[Mapping[str, Any]]) -> str:
    """The numeric regimes these runs recorded (:mod:`benchmarks.numeric_regime`), ``", "``
    joined, ``"none"`` for a run made before regimes."""
    from benchmarks.numeric_regime import recorded_regime

    found = {recorded_regime(config) for config in configs}
    return ", ".join(sorted("none" if r is None else str(r) for r in found))


def reproducible_on(configs: Sequence[Mapping[str, Any]]) -> str:
    """Where runs with these ``run.json`` configs reproduce byte for byte: ``"any x86-64
    (regime N)"`` when every one ran under numeric regime N, else on the processor kind(s) they
    recorded (runs made before the regime reproduce on the kind that made them)."""
    from benchmarks.numeric_regime import recorded_regime

    regimes = {recorded_regime(config) for config in configs}
    if len(regimes) == 1 and None not in regimes:
        return f"any x86-64 (regime {regimes.pop()})"
    kinds = processor_kinds(configs)
    return "its own processor kind (not recorded)" if kinds == "not recorded" else kinds


def run_configs(submission: Mapping[str, Any]) -> list[Mapping[str, Any]]:
    """Every seed's recorded ``run.json`` of a submission."""
    return [seed["config"] for entry in submission["entries"] for seed in entry["seeds"]]


def algorithm_sources(configs: Sequence[Mapping[str, Any]]) -> str:
    """Where the algorithms of runs with these ``run.json`` configs come from, ``"; "``-joined:
    ``"built in"``, ``"plugin <distribution> <version>"``, ``"own loop <url>@<commit>"``."""
    found = []
    for config in configs:
        source = config.get("algorithm_source")
        if not isinstance(source, Mapping):
            text = "built in"
        elif source.get("kind") == "plugin":
            text = f"plugin {source.get('distribution')} {source.get('version')}"
        else:
            code = "@".join(str(source[k]) for k in ("code_url", "code_commit") if source.get(k))
            text = f"{source.get('kind')} {code or '(code not recorded)'}"
        if text not in found:
            found.append(text)
    return "; ".join(found)
