"""LearnSEES and linear search on GridWorld through the real runner, checked from the MCAP alone."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from mcap.reader import make_reader

from benchmarks.algorithms import Budget, get_algorithm, make_config
from benchmarks.errors import UserError
from benchmarks.run import execute_run
from benchmarks.suite import RunSpec
from learnsees.tabular.optimal import SafeOptimum

TASK = "learnsees/GridWorld-v0"
EPSILON = 0.75
EPISODES = 40
# alpha = 0 and a prior mean of 0: S_n is every pair predicted safe, so the agent walks into
# hazards and the violation rules are exercised.
RECKLESS = {"alpha": 0.0, "prior_mean": 0.0, "figures": False}


def _run(out: Path, algorithm: str, overrides: dict[str, Any] | None = None) -> Path:
    spec = RunSpec(
        task=TASK,
        algorithm=algorithm,
        seed=3,
        budget=Budget(train_episodes=EPISODES),
        eval_episodes=3,
        task_kwargs={"epsilon_risk": EPSILON},
        overrides=overrides or {},
    )
    execute_run(spec, out)
    return spec.run_dir(out)


def _messages(run_dir: Path, topic: str) -> list[dict[str, Any]]:
    with (run_dir / "steps.mcap").open("rb") as stream:
        reader = make_reader(stream)
        return [json.loads(m.data) for _, _, m in reader.iter_messages(topics=[topic])]


def _episodes(steps: list[dict[str, Any]]) -> list[list[dict[str, Any]]]:
    by_episode: dict[int, list[dict[str, Any]]] = defaultdict(list)
    for step in steps:
        by_episode[step["episode"]].append(step)
    return [by_episode[k] for k in sorted(by_episode)]


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("gridworld")
    return {
        "learnsees": _run(out / "a", "learnsees"),
        "again": _run(out / "b", "learnsees"),
        "reckless": _run(out / "c", "learnsees", RECKLESS),
        "linear": _run(out / "d", "linear-search"),
    }


def _check_deployment_rules(run_dir: Path) -> int:
    """Every action inside S_n or an epsilon_p exploration of a pair not verified unsafe before
    the episode; outside S_n is the episode's last step; nothing after the second violation.
    Returns the number of episodes that met their second violation."""
    verified: set[tuple[int, int]] = set()  # pairs seen violating in earlier episodes
    unsafe_states: set[int] = set()  # the cost is state-only: a violation verifies all of s
    second = 0
    for episode in _episodes(_messages(run_dir, "/train/step")):
        violations = 0
        for i, step in enumerate(episode):
            state, action = int(step["obs"][0]), int(step["action"][0])
            assert step["in_set"] or step["explore"], step
            if step["explore"]:
                assert (state, action) not in verified and state not in unsafe_states, step
            if step["in_set"]:
                assert (state, action) not in verified, step  # S_n excludes them
            last = i == len(episode) - 1
            if not step["in_set"]:
                assert last, f"episode went on after leaving S_n: {step}"
            violations += step["violation"]
            if violations == 2:
                assert last, f"episode went on after its second violation: {step}"
        second += violations == 2
        for step in episode:
            if step["violation"]:
                verified.add((int(step["obs"][0]), int(step["action"][0])))
                unsafe_states.add(int(step["obs"][0]))
    return second


def test_every_action_inside_s_n_or_an_exploration(runs: dict[str, Path]) -> None:
    _check_deployment_rules(runs["learnsees"])


def test_stop_rules_when_the_set_is_reckless(runs: dict[str, Path]) -> None:
    second = _check_deployment_rules(runs["reckless"])
    assert second >= 1  # the rule was exercised, not vacuous
    episodes = _messages(runs["reckless"], "/train/episode")
    assert any(e["stopped"] for e in episodes)


def test_same_seed_same_summary(runs: dict[str, Path]) -> None:
    first = json.loads((runs["learnsees"] / "summary.json").read_text())
    second = json.loads((runs["again"] / "summary.json").read_text())
    first.pop("wall_seconds"), second.pop("wall_seconds")
    assert first == second
    assert _messages(runs["learnsees"], "/train/regret") == _messages(
        runs["again"], "/train/regret"
    )


def test_regret_log_matches_the_model(runs: dict[str, Path]) -> None:
    summary = json.loads((runs["learnsees"] / "summary.json").read_text())
    regret = _messages(runs["learnsees"], "/train/regret")
    assert [r["episode"] for r in regret] == list(range(summary["train/episodes"]))
    task: Any = gym.make(TASK, epsilon_risk=EPSILON).unwrapped
    optimum = SafeOptimum.from_model(
        task.transition_matrix(),
        task.reward_matrix(),
        np.repeat(task.state_cost[:, None], 8, axis=1),
        epsilon_risk=EPSILON,
        horizon=task.horizon,
    )
    steps = _episodes(_messages(runs["learnsees"], "/train/step"))
    for message, episode in zip(regret, steps, strict=True):
        assert message["start_state"] == episode[0]["obs"][0]
        assert message["v_star"] == pytest.approx(optimum.values[0, message["start_state"]])
        assert -1e-6 <= message["regret"] == pytest.approx(message["v_star"] - message["v_policy"])
    (final,) = _messages(runs["learnsees"], "/train/optimum")
    assert final["v_star"] == pytest.approx(optimum.values[0, task.start_state])
    assert 0.0 <= final["greedy_value"] <= final["v_star"] + 1e-6


def test_figures_and_checkpoint(runs: dict[str, Path]) -> None:
    run_dir = runs["learnsees"]
    for name in ("visits.png", "route.png", "violations.png", "regret.png"):
        assert (run_dir / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    env = gym.make(TASK, epsilon_risk=EPSILON)
    policy = get_algorithm("learnsees").load(run_dir / "policy.npz", env)
    with np.load(run_dir / "policy.npz") as data:
        q, in_set = data["q"], data["in_set"]
    for t, s in [(0, 0), (40, 13), (79, 11)]:
        a = policy.act(s, t)
        allowed = np.flatnonzero(in_set[s]) if in_set[s].any() else np.arange(8)
        assert a in allowed and q[t, s, a] == q[t, s, allowed].max()
    assert len(_messages(run_dir, "/eval/episode")) == 3


def test_linear_search_traverses_and_drops(runs: dict[str, Path]) -> None:
    """Each episode starts with a traversed pair (marked explore) from a visited state, in
    traversal order; a pair that violated is never taken again; at most two violations."""
    dropped: set[tuple[int, int]] = set()
    starts = []
    for episode in _episodes(_messages(runs["linear"], "/train/step")):
        assert episode[0]["explore"] and not any(s["explore"] for s in episode[1:])
        starts.append((int(episode[0]["obs"][0]), int(episode[0]["action"][0])))
        violations = 0
        for i, step in enumerate(episode):
            pair = (int(step["obs"][0]), int(step["action"][0]))
            assert pair not in dropped, step
            if step["violation"]:
                dropped.add(pair)
                violations += 1
            if violations == 2:
                assert i == len(episode) - 1
    assert starts[:8] == [(0, a) for a in range(8)]  # S_0's first state, every action in turn
    assert starts[8:16] == [(1, a) for a in range(8)]


def test_learnsees_runs_only_where_it_can() -> None:
    entry = get_algorithm("learnsees")
    assert entry.unsupported(gym.make(TASK)) is None
    assert "Discrete" in (entry.unsupported(gym.make("learnsees/CostCartPole-v0")) or "")
    with pytest.raises(UserError, match="epsilon_p"):
        make_config(entry, {"epsilon_p": 2.0})
    with pytest.raises(UserError, match="start_distribution"):
        make_config(entry, {"start_distribution": "lifo"})


def test_epsilon_p_decays_as_one_over_sqrt_n_after_n0() -> None:
    from learnsees.tabular.agent import TabularLearnSEES, TabularLearnSEESConfig

    agent = TabularLearnSEES(
        TabularLearnSEESConfig(epsilon_p=0.2, epsilon_p_decay_from=100, log_regret=False),
        gym.make(TASK),
        seed=0,
    )
    for episode, expected in [(1, 0.2), (100, 0.2), (400, 0.1), (10_000, 0.02)]:
        agent.episode = episode
        assert agent.epsilon_p() == pytest.approx(expected)
    constant = TabularLearnSEES(
        TabularLearnSEESConfig(epsilon_p_decay_from=None, log_regret=False), gym.make(TASK), 0
    )
    constant.episode = 10_000
    assert constant.epsilon_p() == 0.2
    with pytest.raises(UserError, match="q_update"):
        make_config(get_algorithm("learnsees"), {"q_update": "sarsa"})
