"""The authors' grid loop (learnsees@authors): its exact GP, forced growth of S, planner and
behaviour policy, and the preset's settings."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest

from benchmarks.algorithms import Budget, TaskContext, get_algorithm, make_config
from benchmarks.errors import UserError
from benchmarks.run import execute_run
from benchmarks.suite import RunSpec
from envs import gridworld_v1
from learnsees.tabular.notebook import ExactStateGP, forced_expansion, plan

V1 = "learnsees/GridWorld-v1"


def test_sequential_exact_conditioning_equals_the_batch_posterior():
    gp = ExactStateGP(144, 12, lengthscale=math.sqrt(3), outputscale=1.0, prior_mean=0.0, noise=0.0)
    prior = gp.cov.copy()
    rng = np.random.default_rng(0)
    observed = [int(s) for s in rng.choice(144, size=12, replace=False)]
    costs = rng.random(12)
    for s, y in zip(observed, costs, strict=True):
        gp.condition(s, float(y))
    k_oo = prior[np.ix_(observed, observed)]
    k_xo = prior[:, observed]
    mean = k_xo @ np.linalg.solve(k_oo, costs)
    cov = prior - k_xo @ np.linalg.solve(k_oo, k_xo.T)
    np.testing.assert_allclose(gp.mean, mean, atol=1e-8)
    np.testing.assert_allclose(gp.cov, cov, atol=1e-8)
    np.testing.assert_array_equal(gp.mean[observed], costs)
    assert np.all(gp.variance[observed] == 0.0)


def test_forced_expansion_takes_the_least_ucb_unvisited_four_neighbour():
    in_set = np.zeros(144, dtype=bool)
    in_set[[0, 1, 2]] = True  # row 0, cols 0-2
    visited = in_set.copy()
    visited[12] = True  # (1, 0): visited, so not a candidate
    ucb = np.full(144, 5.0)
    ucb[13] = 0.9  # (1, 1), a 4-neighbour
    ucb[14] = 0.8  # (1, 2), a 4-neighbour with a lower UCB
    ucb[25] = 0.1  # (2, 1): lower still, but not next to S
    ucb[12] = 0.0
    assert forced_expansion(ucb, in_set, visited, 12) == 14
    visited[[3, 13, 14]] = True
    assert forced_expansion(ucb, in_set, visited, 12) is None


def test_planner_values_staying_at_the_goal_and_reaching_it():
    T = 80
    rtilde = np.zeros((144, 8))
    rtilde[143] = -T
    rtilde[143, [1, 5]] = T
    q0 = plan(gridworld_v1.transition_matrix(), rtilde, T)
    assert q0[143, 1] == q0[143, 5] == T * T  # T steps of +T
    # from the cell left of G, action 5 (right 2/3) beats action 4 (right 2/3, up 1/3 leaves row 11)
    assert q0[142, 5] > q0[142, 4] > 0


def authors_config(epsilon_risk):
    entry = get_algorithm("learnsees@authors")
    return make_config(entry, {}, task=TaskContext(V1, epsilon_risk))


def test_preset_settings_follow_the_notebook_of_each_threshold():
    mid, low, high = authors_config(0.75), authors_config(0.25), authors_config(1.25)
    assert (mid.alpha, mid.ucb_coefficient, mid.epsilon_p_rate, mid.max_violations) == (
        0.4, 20.0, 0.998, 2)
    assert (low.alpha, low.ucb_coefficient, low.start_distribution) == (0.3, 30.0, "exponential")
    assert (high.alpha, high.epsilon_p, high.max_violations, high.outside_set_reward) == (
        1.96, 0.0, 1, -1.0)
    assert mid.planner == "known_model" and mid.forced_expansion and mid.noise == 0.0
    # a suite's options go on top of the preset
    entry = get_algorithm("learnsees@authors")
    assert make_config(entry, {"alpha": 0.5}, task=TaskContext(V1, 0.75)).alpha == 0.5
    # the default stays Algorithm 1 with our settings
    default = make_config(get_algorithm("learnsees"), {})
    assert default.planner == "eq4" and default.alpha == 0.5 and default.prior_mean == 1.0


def test_unknown_preset_and_other_task_are_refused():
    with pytest.raises(UserError, match=r"unknown preset 'nope'.*Its presets: learnsees@authors"):
        get_algorithm("learnsees@nope")
    with pytest.raises(UserError, match="runs the authors' task"):
        make_config(get_algorithm("learnsees@authors"), {},
                    task=TaskContext("learnsees/GridWorld-v0", 0.75))
    with pytest.raises(UserError, match="Its presets: none"):
        get_algorithm("random@authors")


def test_a_run_records_the_known_model_and_random_draws_avoid_unsafe_pairs(tmp_path):
    spec = RunSpec(task=V1, task_kwargs={"epsilon_risk": 0.75}, algorithm="learnsees@authors",
                   seed=1, budget=Budget(train_episodes=60), eval_episodes=2)
    summary = execute_run(spec, tmp_path)
    run_json = json.loads((spec.run_dir(tmp_path) / "run.json").read_text())
    assert any("transition model" in k for k in run_json["task_knowledge"])
    assert run_json["algorithm_config"]["planner"] == "known_model"
    assert summary["train/steps"] > 0


def test_behaviour_draws_never_take_a_pair_that_caused_a_violation():
    from learnsees.tabular.notebook import NotebookGridLearnSEES

    env = gym.make(V1)
    agent = NotebookGridLearnSEES(authors_config(0.75), env, seed=0)
    agent.unsafe_pairs[50, [0, 1, 2, 3, 4, 5]] = True
    draws = {agent._behaviour_action(50, n=0) for _ in range(500)}  # epsilon_0 = 1
    assert {a for a, explored in draws if explored} <= {6, 7}
    assert {a for a, explored in draws if explored} == {6, 7}
