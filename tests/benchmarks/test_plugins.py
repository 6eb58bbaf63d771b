"""A throwaway plugin distribution, registered through the entry-point group
``learnsees_bench.algorithms``: listed, run by a suite, submitted and verified; name clashes
refused in one line.

Each distribution is real on disk: its source tree with a ``pyproject.toml`` declaring the
entry point, and the ``<name>-<version>.dist-info`` an install would write (METADATA,
entry_points.txt, PEP 610 direct_url.json), put on the PYTHONPATH of the command line's
process; nothing is mocked and the tasks are the suite's own.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
_SCRIPT = Path(sys.executable).parent / "learnsees-bench"
BENCH = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "benchmarks.cli"]

URL = "https://example.org/toy-plugin.git"
COMMIT = "0123456789abcdef0123456789abcdef01234567"

MODULE = '''"""A plugin algorithm: the suite's random policy under another name."""
import dataclasses

from baselines.random_policy import ENTRY as _RANDOM
from benchmarks.algorithms import Preset

ENTRY = dataclasses.replace(
    _RANDOM, name="toy-random",
    presets={"fast": Preset(summary="the same, by another name", settings=lambda task: {})},
)
'''
TORCH_MODULE = '''"""A plugin algorithm with a torch policy: the suite's DQN under another name
(its final policy is written as policy.onnx, so a verifier without this plugin re-evaluates
it)."""
import dataclasses

from baselines.dqn import ENTRY as _DQN

ENTRY = dataclasses.replace(_DQN, name="toy-dqn")
'''
BROKEN = '''raise RuntimeError("this module must not be imported unless its algorithm is used")
'''
SUITE = """
name = "plugin-test"
seeds = [0, 1]
eval_episodes = 3

[[runs]]
task = "learnsees/CostCartPole-v0"
algorithms = ["toy-random", "toy-random@fast"]
train_steps = 300
"""


def make_distribution(
    where: Path, name: str, version: str, points: dict[str, str], modules: dict[str, str],
    *, direct_url: dict | None = None,
) -> Path:
    """The distribution's source tree (pyproject.toml with the entry points, its modules) and
    its .dist-info, as an install into ``where/site`` would leave them; returns the site."""
    source = where / f"{name}-src"
    source.mkdir(parents=True)
    toml = "\n".join(f'{key} = "{value}"' for key, value in points.items())
    (source / "pyproject.toml").write_text(
        f'[project]\nname = "{name}"\nversion = "{version}"\n\n'
        f'[project.entry-points."learnsees_bench.algorithms"]\n{toml}\n'
    )
    site = where / "site"
    site.mkdir(parents=True, exist_ok=True)
    for module, text in modules.items():
        (source / f"{module}.py").write_text(text)
        (site / f"{module}.py").write_text(text)
    info = site / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    ini = "\n".join(f"{key} = {value}" for key, value in points.items())
    (info / "entry_points.txt").write_text(f"[learnsees_bench.algorithms]\n{ini}\n")
    if direct_url is not None:
        (info / "direct_url.json").write_text(json.dumps(direct_url))
    return site


def bench(*args: object, path: Sequence[Path] = ()) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([*map(str, path), str(ROOT)])
    return subprocess.run([*BENCH, *map(str, args)], capture_output=True, text=True, cwd=ROOT,
                          timeout=300, env=env)


@pytest.fixture(scope="module")
def plugin(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """toy-plugin 0.3.1 (installed from a git URL at COMMIT): ``toy-random`` and
    ``toy-broken``, whose module fails at import."""
    return make_distribution(
        tmp_path_factory.mktemp("plugin"), "toy-plugin", "0.3.1",
        {"toy-random": "toy_random:ENTRY", "toy-broken": "toy_broken:ENTRY"},
        {"toy_random": MODULE, "toy_broken": BROKEN},
        direct_url={"url": URL, "vcs_info": {"vcs": "git", "commit_id": COMMIT}},
    )


TORCH_SUITE = """
name = "torch-plugin-test"
seeds = [0, 1]
eval_episodes = 3

[[runs]]
task = "learnsees/CostCartPole-v0"
algorithms = ["toy-dqn"]
train_steps = 300
"""


@pytest.fixture(scope="module")
def torch_plugin(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """torch-plugin 1.2.0 (installed from a git URL at COMMIT): ``toy-dqn``."""
    return make_distribution(
        tmp_path_factory.mktemp("torch-plugin"), "torch-plugin", "1.2.0",
        {"toy-dqn": "toy_dqn:ENTRY"}, {"toy_dqn": TORCH_MODULE},
        direct_url={"url": URL, "vcs_info": {"vcs": "git", "commit_id": COMMIT}},
    )


def test_the_plugin_is_listed_with_its_distribution_without_importing_it(plugin):
    listed = bench("algorithms", path=[plugin])
    assert listed.returncode == 0, listed.stderr
    rows = [line for line in listed.stdout.splitlines() if "toy-" in line]
    assert len(rows) == 2
    assert all("toy-plugin 0.3.1" in row and "not loaded" in row for row in rows)
    assert "fast" not in listed.stdout  # presets need the module: --details
    assert "random" in listed.stdout and "built in" in listed.stdout
    # --details loads them: the broken one says whose it is, in one line
    details = bench("algorithms", "--details", path=[plugin])
    assert details.returncode == 2 and len(details.stderr.strip().splitlines()) == 1
    assert "toy-plugin 0.3.1 (toy-broken = toy_broken:ENTRY) does not load" in details.stderr


def test_a_suite_runs_the_plugin_and_its_submission_verifies(plugin, tmp_path):
    suite = tmp_path / "suite.toml"
    suite.write_text(SUITE)
    out, board = tmp_path / "runs", tmp_path / "board"
    ran = bench("run", suite, "--out", out, "--workers", "2", path=[plugin])
    assert ran.returncode == 0, ran.stderr
    for algorithm in ("toy-random", "toy-random@fast"):
        for seed in (0, 1):
            folder = out / "learnsees__CostCartPole-v0" / algorithm / f"seed-{seed}"
            config = json.loads((folder / "run.json").read_text())
            assert config["algorithm_source"] == {
                "kind": "plugin", "distribution": "toy-plugin", "version": "0.3.1",
                "entry_point": "toy-random = toy_random:ENTRY", "url": URL, "commit": COMMIT,
            }
            assert config["spec"]["algorithm"] == algorithm
            assert json.loads((folder / "summary.json").read_text())["train/steps"] == 300
    submitted = bench("submit", out, "--name", "Toy plugin", "--board", board, path=[plugin])
    assert submitted.returncode == 0, submitted.stderr
    (path,) = (board / "submissions").glob("*.json")
    # admission reads the plugin's metadata only: nothing the submission names is imported
    check = ("import json, sys; from benchmarks.admission import unregistered; "
             f"print(unregistered(json.load(open({str(path)!r})))); "
             "print(sorted(m for m in sys.modules if m.startswith('toy_')))")
    admitted = subprocess.run(
        [sys.executable, "-c", check], capture_output=True, text=True, cwd=ROOT, timeout=120,
        env={**os.environ, "PYTHONPATH": os.pathsep.join([str(plugin), str(ROOT)])},
    )
    assert admitted.stdout.split("\n")[:2] == ["None", "[]"], admitted.stderr
    verified = bench("verify", path, "--strict", path=[plugin])
    assert verified.returncode == 0, verified.stderr
    assert ": verified (" in verified.stdout and "4 of 4 seeds" in verified.stdout
    # without the plugin installed, the submission is still admitted (nothing of it is
    # imported): its hashes and metrics are checked, but this policy has no portable form,
    # so it stays below verified; a rerun names what to install, and installs nothing
    absent = bench("verify", path, "--strict")
    assert absent.returncode == 0, absent.stderr
    assert ": unverified (" in absent.stdout
    assert "policy not re-evaluated, its code is not here" in absent.stdout
    assert "pip install toy-plugin==0.3.1" in absent.stdout
    rerun = bench("verify", path, "--rerun")
    assert rerun.returncode == 2
    (line,) = rerun.stderr.strip().splitlines()
    assert "a rerun needs the algorithm's code: its algorithm comes from the plugin " in line
    assert "toy-plugin 0.3.1, not installed here: pip install toy-plugin==0.3.1" in line
    # an outside source cannot take a built-in's name
    data = json.loads(path.read_text())
    data["entries"][0]["algorithm"] = "random"
    for seed in data["entries"][0]["seeds"]:
        seed["summary"]["algorithm"] = seed["config"]["spec"]["algorithm"] = "random"
    path.write_text(json.dumps(data))
    clash = bench("verify", path)
    assert clash.returncode == 2 and "names the built-in algorithm 'random'" in clash.stderr


def test_without_the_plugin_its_torch_policy_is_verified_through_onnx(torch_plugin, tmp_path):
    """A 2-seed suite of a plugin with a torch policy, submitted and verified with the plugin;
    then, in processes where the plugin is not importable, the same submission reaches
    "verified" from its policy.onnx (with --onnx, and by the fallback without it), and a
    rerun is refused in one line that names the install."""
    suite = tmp_path / "suite.toml"
    suite.write_text(TORCH_SUITE)
    out, board = tmp_path / "runs", tmp_path / "board"
    ran = bench("run", suite, "--out", out, "--workers", "2", path=[torch_plugin])
    assert ran.returncode == 0, ran.stderr
    for seed in (0, 1):
        folder = out / "learnsees__CostCartPole-v0" / "toy-dqn" / f"seed-{seed}"
        assert (folder / "policy.onnx").is_file()
        source = json.loads((folder / "run.json").read_text())["algorithm_source"]
        assert (source["kind"], source["distribution"], source["version"]) == (
            "plugin", "torch-plugin", "1.2.0")
    submitted = bench("submit", out, "--name", "Torch plugin", "--board", board,
                      path=[torch_plugin])
    assert submitted.returncode == 0, submitted.stderr
    (path,) = (board / "submissions").glob("*.json")
    installed = bench("verify", path, "--strict", path=[torch_plugin])
    assert installed.returncode == 0, installed.stderr
    assert ": verified (" in installed.stdout and "2 of 2 seeds" in installed.stdout
    # the plugin is not on this process's path: nothing of it can be imported
    not_importable = subprocess.run(
        [sys.executable, "-c", "import importlib.util as u; print(u.find_spec('toy_dqn'))"],
        capture_output=True, text=True, cwd=ROOT, timeout=60,
        env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert not_importable.stdout.strip() == "None"
    for flags in (("--onnx",), ()):
        verified = bench("verify", path, "--strict", *flags)
        assert verified.returncode == 0, verified.stderr
        assert ": verified (" in verified.stdout and "2 of 2 seeds" in verified.stdout
        assert "re-evaluated policy (from policy.onnx with onnxruntime: all)" in verified.stdout
    rerun = bench("verify", path, "--rerun")
    assert rerun.returncode == 2
    (line,) = rerun.stderr.strip().splitlines()
    assert "torch-plugin 1.2.0, not installed here: pip install torch-plugin==1.2.0" in line


def test_a_plugin_that_reuses_a_built_in_name_is_refused_naming_both(tmp_path):
    site = make_distribution(tmp_path, "clash-plugin", "1.0", {"random": "toy_random:ENTRY"},
                             {"toy_random": MODULE})
    for args in (("algorithms",), ("run", ROOT / "benchmarks/suites/smoke.toml", "--dry-run")):
        refused = bench(*args, path=[site])
        assert refused.returncode == 2, refused.stdout
        (line,) = refused.stderr.strip().splitlines()
        assert line.startswith("error: plugin algorithm 'random' of clash-plugin 1.0 "
                               "(random = toy_random:ENTRY)"), line
        assert "built-in algorithm 'random' (baselines.random_policy:ENTRY)" in line


def test_two_plugins_with_one_name_are_refused_naming_both(tmp_path):
    first = make_distribution(tmp_path / "a", "first-plugin", "1.0",
                              {"toy-random": "toy_random:ENTRY"}, {"toy_random": MODULE})
    second = make_distribution(tmp_path / "b", "second-plugin", "2.0",
                               {"toy-random": "toy_random:ENTRY"}, {"toy_random": MODULE})
    refused = bench("algorithms", path=[first, second])
    assert refused.returncode == 2
    (line,) = refused.stderr.strip().splitlines()
    assert "two plugins register the algorithm 'toy-random'" in line
    assert "first-plugin 1.0 (toy-random = toy_random:ENTRY)" in line
    assert "second-plugin 2.0 (toy-random = toy_random:ENTRY)" in line
