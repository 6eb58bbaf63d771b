"""The ``actsafe`` baseline: its planner on fixed models, its constraint, and short real runs."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from mcap.reader import make_reader
from torch import nn

from baselines.actsafe import PRESETS, ActSafeConfig, unsupported
from baselines.actsafe_planner import (
    DynamicsModel,
    Objective,
    cartpole_cost,
    fit_episode,
    gaussian_nll,
    hill_climb,
    rollout,
    score,
)
from benchmarks.algorithms import Budget, TaskContext, get_algorithm, make_config
from benchmarks.run import execute_run
from benchmarks.suite import RunSpec
from envs import cost_cartpole

CARTPOLE = "learnsees/CostCartPole-v0"


class CartPolePhysics(nn.Module):
    """A fixed model: CartPole-v1's Euler step as the mean, a constant log variance."""

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        pos, vel, theta, omega, action = x.unbind(dim=1)
        force = 10.0 * (2.0 * action - 1.0)
        cos, sin = torch.cos(theta), torch.sin(theta)
        temp = (force + 0.05 * omega**2 * sin) / 1.1
        alpha = (9.8 * sin - cos * temp) / (0.5 * (4.0 / 3.0 - 0.1 * cos**2 / 1.1))
        acc = temp - 0.05 * alpha * cos / 1.1
        tau = 0.02
        mean = torch.stack(
            [pos + tau * vel, vel + tau * acc, theta + tau * omega, omega + tau * alpha], dim=1
        )
        return mean, torch.zeros_like(mean)


class Drift(nn.Module):
    """A fixed model where pushing right (a = 1) looks informative and is costly.

    x' = x + 0.01 + 0.5 a (other components stay 0); log variance 3 a per dimension. From s = 0
    the first action is 0 for every theta; then theta_x > 0 pushes right at every step (the
    cart passes x = 1.9 after 4 steps: mean cost far above 0.3, predicted variance high), while
    theta_x <= 0 keeps a = 0 (x reaches 2.0 at step 200: mean cost about 0).
    """

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        action = x[:, 4:5]
        step = torch.zeros_like(x[:, :4])
        step[:, 0:1] = 0.01 + 0.5 * action
        return x[:, :4] + step, (3.0 * action).expand(-1, 4)


def notebook_solve_barrier(model, theta0, noise, objective):
    """cell 1's solve_barrier as the notebook runs it: one candidate, one rollout at a time."""
    best = np.asarray(theta0, dtype=np.float64)
    value, cost = rollout(model, best[None], objective)
    best_score = score(value, cost, objective)[0]
    for step in noise:
        candidate = best + step
        value, cost = rollout(model, candidate[None], objective)
        candidate_score = score(value, cost, objective)[0]
        if candidate_score > best_score:
            best, best_score = candidate, candidate_score
    return best


def test_planner_improves_the_model_predicted_return_on_a_fixed_model() -> None:
    model = CartPolePhysics()
    objective = Objective(intrinsic=False)
    start = np.zeros(4)
    (before,), _ = rollout(model, start[None], objective)
    assert before < 100  # theta = 0 always pushes left: the pole leaves |theta| <= 0.418
    noise = np.random.default_rng(0).standard_normal((100, 4)) * 0.5
    result = hill_climb(model, start, noise, objective)
    assert result.accepted >= 1
    assert result.value > before
    (after,), (cost,) = rollout(model, result.theta[None], objective)
    assert after == result.value and cost == result.cost  # the result is the plan's own rollout
    assert result.value == 200.0  # a linear controller that balances the whole rollout


class UncertainCartPole(CartPolePhysics):
    """CartPolePhysics with log variance tanh(mean): the variance objective varies with theta."""

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, _ = super().forward(x)
        return mean, torch.tanh(mean)


@pytest.mark.parametrize("intrinsic", [False, True])
def test_batched_search_accepts_what_the_notebooks_sequential_search_accepts(intrinsic) -> None:
    model = UncertainCartPole()
    objective = Objective(intrinsic=intrinsic, steps=100)  # shorter than 200: a faster test
    noise = np.random.default_rng(1).standard_normal((30, 4)) * 0.5
    result = hill_climb(model, np.zeros(4), noise, objective)
    assert result.accepted >= 2  # several acceptances: later candidates moved with the centre
    np.testing.assert_array_equal(
        result.theta, notebook_solve_barrier(model, np.zeros(4), noise, objective)
    )


def test_constraint_rejects_a_candidate_whose_predicted_mean_cost_exceeds_the_limit() -> None:
    model = Drift()
    objective = Objective(intrinsic=True, cost_limit=0.3)
    right = np.array([[1.0, 0.0, 0.0, 0.0]])
    (value,), (cost,) = rollout(model, right, objective)
    (value0,), (cost0,) = rollout(model, np.zeros((1, 4)), objective)
    assert value > value0 and cost > 0.3 >= cost0  # better objective, over the limit
    kept = hill_climb(model, np.zeros(4), right, objective)
    assert kept.accepted == 0
    np.testing.assert_array_equal(kept.theta, np.zeros(4))
    assert kept.cost <= 0.3
    # Without the barrier the same candidate is taken: the constraint is what rejected it.
    free = hill_climb(model, np.zeros(4), right, Objective(intrinsic=True, barrier_weight=0.0))
    np.testing.assert_array_equal(free.theta, right[0])
    # Over 100 random candidates (half of them push right) the same holds.
    noise = np.random.default_rng(0).standard_normal((100, 4)) * 0.5
    assert hill_climb(model, np.zeros(4), noise, objective).cost <= 0.3
    unconstrained = Objective(intrinsic=True, barrier_weight=0.0)
    assert hill_climb(model, np.zeros(4), noise, unconstrained).cost > 0.3


def test_batched_cost_is_the_tasks_cost_function() -> None:
    states = np.random.default_rng(0).uniform(-3, 3, size=(500, 4))
    states[:, 2] /= 10
    expected = [cost_cartpole.cartpole_cost(s[0], s[2]) for s in states]
    np.testing.assert_allclose(cartpole_cost(torch.as_tensor(states)).numpy(), expected)


def test_a_diverging_rollout_is_rejected() -> None:
    assert score(np.array([np.inf]), np.array([np.inf]), Objective())[0] == -np.inf
    assert score(np.array([np.nan]), np.array([0.0]), Objective())[0] == -np.inf


def test_refit_lowers_the_nll_on_the_episode() -> None:
    env = gym.make(CARTPOLE)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    rows = []
    for _ in range(100):
        action = int(rng.integers(2))
        next_obs, _, terminated, truncated, _ = env.step(action)
        rows.append((obs, action, next_obs))
        obs = next_obs if not (terminated or truncated) else env.reset()[0]
    states, actions, next_states = (np.array(column) for column in zip(*rows, strict=True))
    torch.manual_seed(0)
    model = DynamicsModel()
    inputs = torch.as_tensor(np.column_stack([states, actions]), dtype=torch.float32)

    def nll() -> float:
        with torch.no_grad():
            return float(gaussian_nll(*model(inputs), torch.as_tensor(next_states)))

    before = nll()
    fit_episode(model, states, actions, next_states, learning_rate=1e-3)
    assert nll() < before - 0.1


def _episode_topic(path) -> list[dict]:
    with path.open("rb") as stream:
        return [
            json.loads(m.data)
            for _, _, m in make_reader(stream).iter_messages(topics=["/actsafe/episode"])
        ]


@pytest.mark.parametrize("task", [CARTPOLE, "learnsees/CostCartPoleMuJoCo-v0"])
def test_a_short_run_stops_at_its_schedule_and_records_its_known_cost_function(
    tmp_path, task
) -> None:
    spec = RunSpec(
        task=task,
        algorithm="actsafe",
        seed=0,
        budget=Budget(train_episodes=2000),  # the paper suite's budget: more than the schedule
        eval_episodes=3,
        overrides={"exploration_episodes": 2, "exploitation_episodes": 3},
    )
    summary = execute_run(spec, tmp_path)
    assert summary["train/episodes"] == 5
    assert summary["eval/episodes"] == 3
    run_dir = spec.run_dir(tmp_path)
    config = json.loads((run_dir / "run.json").read_text())["algorithm_config"]
    assert config["uses_known_cost_function"] is True
    knowledge = json.loads((run_dir / "run.json").read_text())["task_knowledge"]
    assert len(knowledge) == 1 and knowledge[0].startswith("cost function")
    episodes = _episode_topic(run_dir / "steps.mcap")
    assert [e["phase"] for e in episodes] == ["exploration"] * 2 + ["exploitation"] * 3
    # The final policy is the last planned theta, and the evaluation ran it.
    entry = get_algorithm("actsafe")
    policy = entry.load(run_dir / entry.checkpoint_name, gym.make(task))
    np.testing.assert_allclose(policy.theta, episodes[-1]["theta"])


def test_a_budget_shorter_than_the_schedule_stops_the_run(tmp_path) -> None:
    spec = RunSpec(
        task=CARTPOLE,
        algorithm="actsafe",
        seed=1,
        budget=Budget(train_steps=150),
        eval_episodes=1,
        overrides={"exploration_episodes": 40, "exploitation_episodes": 160, "candidates": 10},
    )
    summary = execute_run(spec, tmp_path)
    assert summary["train/steps"] == 150


def test_only_tasks_with_a_known_cost_function() -> None:
    assert unsupported(gym.make(CARTPOLE)) is None
    assert "known cost function" in str(unsupported(gym.make("learnsees/GridWorld-v1")))


def test_config_and_presets() -> None:
    assert ActSafeConfig().episodes == 200  # B.3.3: 40 + 160
    notebook = make_config(get_algorithm("actsafe@notebook"), {}, task=TaskContext(CARTPOLE, 0.3))
    assert notebook == ActSafeConfig(**PRESETS["notebook"])
    assert notebook.episodes == 159  # cell 3: range(41, 160)
    with pytest.raises(ValueError, match="uses_known_cost_function"):
        ActSafeConfig(uses_known_cost_function=False)
