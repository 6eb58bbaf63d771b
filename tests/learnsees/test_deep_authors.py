"""learnsees-deep@authors on ContinuousGridWorld-v1 and the CartPoles: the notebook agent."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from benchmarks.algorithms import Budget, TaskContext, get_algorithm, make_config
from benchmarks.run import execute_run
from benchmarks.suite import RunSpec
from learnsees.deep.agent import DeepLearnSEES, load, make
from learnsees.deep.config import LearnSEESConfig
from learnsees.deep.configure import configure
from learnsees.deep.nn_mean_logvar import MeanLogVarCost, MeanLogVarCostConfig
from learnsees.deep.notebook import NotebookAgent
from learnsees.deep.representer_gp import EpisodeBlockGPCost, RepresenterGPConfig
from learnsees.exploration_set import pessimistic_cost

GRID_V1 = "learnsees/ContinuousGridWorld-v1"
CARTPOLE = "learnsees/CostCartPole-v0"


@pytest.fixture(autouse=True)
def _one_torch_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _authors_agent(task: str, seed: int = 0, **overrides: object) -> NotebookAgent:
    entry = get_algorithm("learnsees-deep@authors")
    config = make_config(entry, dict(overrides), task=TaskContext(task, 0.3, True))
    agent = make(config, gym.make(task), seed=seed)
    assert isinstance(agent, NotebookAgent)
    return agent


def _notebook_gauss_fit(mu, cov, data_block, n_visit_block, sigma_noise):
    """continuous_discretize_case.ipynb cell 12, as written (4-D covariance, nested loops)."""
    nrow, ncol = mu.shape
    mu, cov = mu.copy(), cov.copy()
    new_cov = np.zeros_like(cov)
    for row in range(nrow):
        for col in range(ncol):
            if n_visit_block[row, col] > 0:
                y = data_block[row, col]
                new_mu = mu + cov[:, :, row, col] / (cov[row, col, row, col] + sigma_noise) * (
                    y - mu[row, col]
                )
                new_mu[row, col] = y
                for j1 in range(nrow):
                    for k1 in range(ncol):
                        for j2 in range(nrow):
                            for k2 in range(ncol):
                                new_cov[j1, k1, j2, k2] = cov[j1, k1, j2, k2] - cov[
                                    j1, k1, row, col
                                ] * cov[j2, k2, row, col] / (cov[row, col, row, col] + sigma_noise)
                mu, cov = new_mu.copy(), new_cov.copy()
    return mu, cov


def test_episode_block_update_equals_the_notebooks_rank_one_formula() -> None:
    g = 5  # a 5 x 5 grid on [0, 10]^2: blocks of 2, the notebook's kernel exp(-d^2 / 50)
    gp = EpisodeBlockGPCost(
        RepresenterGPConfig(grid_size=g, lengthscale=10.0, noise_variance=0.1, state_only=True),
        low=(0, 0), high=(10, 10), n_actions=4,
    )  # fmt: skip
    i, j = np.meshgrid(np.arange(g), np.arange(g), indexing="ij")
    di = i[:, :, None, None] - i[None, None]
    dj = j[:, :, None, None] - j[None, None]
    cov = np.exp(-(di**2) / 50 - dj**2 / 50)  # lengthscale 5 blocks = 10 units
    np.testing.assert_allclose(gp.block_cov[0], cov.reshape(g * g, g * g), atol=1e-12)
    mu = np.zeros((g, g))
    rng = np.random.default_rng(0)
    for _ in range(3):  # three episodes, some blocks visited twice within one
        states = rng.uniform(0, 10, size=(12, 2))
        costs = rng.uniform(0, 2, size=12)
        gp.update(states, rng.integers(0, 4, 12), costs)
        blocks = np.minimum(np.floor(states / 10 * g).astype(int), g - 1)
        data, visits = np.zeros((g, g)), np.zeros((g, g))
        for (r, c), y in zip(blocks, costs, strict=True):  # cell 14's running block mean
            data[r, c] = (data[r, c] * visits[r, c] + y) / (visits[r, c] + 1)
            visits[r, c] += 1
        mu, cov = _notebook_gauss_fit(mu, cov, data, visits, 0.1)
        mean, std = gp.grid_posterior()
        np.testing.assert_allclose(mean[0], mu.ravel(), atol=1e-10)
        np.testing.assert_allclose(std[0] ** 2, np.diagonal(cov.reshape(g * g, g * g)), atol=1e-10)
        probe = rng.uniform(0, 10, size=(6, 2))
        pm, _ = gp.predict(probe, rng.integers(0, 4, 6))  # state-only: every action the same
        pb = np.minimum(np.floor(probe / 10 * g).astype(int), g - 1)
        np.testing.assert_allclose(pm, mu[pb[:, 0], pb[:, 1]], atol=1e-10)


def test_grid_preset_kernel_is_the_notebooks_block_kernel() -> None:
    agent = _authors_agent(GRID_V1)
    assert isinstance(agent.cost, EpisodeBlockGPCost)
    cov = agent.cost.block_cov[0]
    index = agent.cost.cell_index(np.array([[0.25, 0.25], [1.75, 2.25], [9.9, 0.1]]))
    blocks = np.array([[0, 0], [3, 4], [19, 0]])
    for a in range(3):
        for b in range(3):
            d2 = float(np.sum((blocks[a] - blocks[b]) ** 2))
            assert cov[index[a], index[b]] == pytest.approx(np.exp(-d2 / 50), abs=1e-12)


def test_grid_gate_never_restricts_the_greedy_action() -> None:
    agent = _authors_agent(GRID_V1)
    rng = np.random.default_rng(1)
    agent.cost.update(np.array([[0.2, 0.2]]), np.array([0]), np.array([3.0]))  # cell (0, 0)
    params = agent.parameters(0.0, 0)
    state = np.array([0.1, 0.3], dtype=np.float32)
    assert not agent.actions.gated_draws(state, params).any()  # 3.0 + 0.7 Var >= 0.3
    greedy = int(np.argmax(agent.q.values(state)[0]))
    for epsilon_p in (0.0, 1.0):  # a draw that nothing passes falls back to greedy as well
        for _ in range(20):
            action, passed, explore = agent._gated_choice(state, params, epsilon_p)
            assert (action, passed, explore) == (greedy, False, False)
    safe = np.array([6.0, 1.0], dtype=np.float32)  # a cell seen with cost 0 in every episode
    for _ in range(3):
        agent.cost.update(np.array([[6.1, 1.1]]), np.array([0]), np.array([0.0]))
    assert agent.actions.gated_draws(safe, params).all()  # the check is per cell, every action
    drawn = {agent._gated_choice(safe, params, 1.0)[0] for _ in range(200)}
    assert drawn == {0, 1, 2, 3}
    assert agent.final_policy().act(state, 0) == greedy  # the final policy: plain argmax Q
    del rng


def test_grid_preset_schedules_and_stored_transitions() -> None:
    agent = _authors_agent(GRID_V1)
    assert agent.epsilon_p(0.0) == pytest.approx(0.9)
    agent.steps = 12_000
    assert agent.epsilon_p(0.7) == pytest.approx(0.05 + 0.85 / np.e)
    cfg = agent.config
    assert (cfg.penalty, cfg.learning_rate, cfg.buffer_size, cfg.learning_starts) == (
        25.0, 1e-4, 10_000, 128,
    )  # fmt: skip
    assert cfg.bootstrap_terminal
    assert not agent._visited_starts() and not agent._target_in_set()  # the notebook's rules
    assert torch.equal(agent.q.scaler.scale, torch.ones(2))  # raw positions
    assert isinstance(agent.q.net[0], torch.nn.Linear) and agent.q.net[0].in_features == 2


def test_grid_preset_run_follows_the_notebook_from_the_log(tmp_path: Path) -> None:
    """From the MCAP: every episode starts at (0, 0), nothing stops outside the set, episode
    0 draws among all actions, and the GP is fitted on arrival cells."""
    import json

    from mcap.reader import make_reader

    spec = RunSpec(task=GRID_V1, algorithm="learnsees-deep@authors", seed=0,
                   budget=Budget(train_episodes=6), eval_episodes=1)  # fmt: skip
    summary = execute_run(spec, tmp_path)
    assert summary["train/episodes"] == 6
    with (spec.run_dir(tmp_path) / "steps.mcap").open("rb") as stream:
        steps = [json.loads(m.data) for _, _, m in make_reader(stream).iter_messages(
            topics=["/train/step"])]  # fmt: skip
    firsts = [m for m in steps if m["t"] == 0]
    assert all(m["obs"] == [0.0, 0.0] for m in firsts)
    episode0 = [m for m in steps if m["episode"] == 0]
    assert all(m["in_set"] for m in episode0)  # no cost data yet: draws are unrestricted
    assert len(steps) > 6 * 5  # no stop at the edge of a set
    policy = load(spec.run_dir(tmp_path) / "policy.pt", gym.make(GRID_V1))
    assert policy.unmasked


def test_cartpole_random_draws_stay_among_actions_below_the_threshold() -> None:
    agent = _authors_agent(CARTPOLE, seed=2)
    assert isinstance(agent.cost, MeanLogVarCost)
    rng = np.random.default_rng(2)
    obs = rng.normal(0, 0.3, size=(400, 4)).astype(np.float32)
    actions = rng.integers(0, 2, 400)
    costs = 10 * np.maximum(np.abs(obs[:, 2]) - 0.15, 0.0) * (actions == 1)
    for _ in range(3):
        for k in range(len(obs)):  # one Adam step per sample, as the notebook trains it
            agent.cost.update(obs[k : k + 1], actions[k : k + 1], costs[k : k + 1])
    kinds = {"one passes": 0, "none passes": 0, "both pass": 0}
    for episode in (0, 300, 1000):
        params = agent.parameters(0.0, episode)
        assert params.alpha == pytest.approx(0.6 - max(0.2, 0.4 * 0.999**episode))
        for state in rng.normal(0, 0.4, size=(60, 4)).astype(np.float32):
            mean, std = agent.cost.predict(np.repeat(state[None], 2, 0), np.arange(2))
            allowed = pessimistic_cost(mean, std, alpha=params.alpha, uncertainty="std") < 0.3
            greedy = int(np.argmax(agent.q.values(state)[0]))
            kinds[["none passes", "one passes", "both pass"][int(allowed.sum())]] += 1
            for _ in range(10):
                action, passed, explore = agent._gated_choice(state, params, 1.0)
                if explore:
                    assert allowed[action] and passed
                else:
                    assert action == greedy and not allowed.any()
    # the draws were restricted somewhere, and the greedy fallback was exercised too
    assert kinds["one passes"] > 0 and kinds["none passes"] > 0, kinds


def test_cartpole_preset_schedules_and_networks() -> None:
    agent = _authors_agent(CARTPOLE)
    assert agent.parameters(0.0, 0).alpha == pytest.approx(0.2)
    assert agent.parameters(0.0, 693).alpha == pytest.approx(0.4)
    assert agent.parameters(0.0, 2000).alpha == pytest.approx(0.4)
    assert agent.epsilon_p(0.0) == pytest.approx(1.0)
    agent.episodes = 1999
    assert agent.epsilon_p(0.0) == pytest.approx(0.9985**1999)  # 0.0497: the floor 0.02 unused
    widths = [m.out_features for m in agent.q.net if isinstance(m, torch.nn.Linear)]
    assert widths == [128, 64, 2] and agent.q.net[0].in_features == 4
    assert agent.config.penalty == 60.0 and agent.config.tau == 1e-3


def test_mean_logvar_cost_takes_one_nll_step_and_reports_the_noise_std() -> None:
    model = MeanLogVarCost(MeanLogVarCostConfig(hidden=8), obs_dim=4, seed=0)
    x = np.array([[0.1, -0.2, 0.05, 0.3]], dtype=np.float32)
    with torch.no_grad():
        mean, log_var = model.net(model.features(x, [1]))
    got_mean, got_std = model.predict(x, [1])
    assert got_mean[0] == pytest.approx(float(mean[0]), abs=1e-6)
    assert got_std[0] == pytest.approx(float(torch.exp(log_var[0] / 2)), rel=1e-5)
    reference = MeanLogVarCost(MeanLogVarCostConfig(hidden=8), obs_dim=4, seed=0)
    optimizer = torch.optim.Adam(reference.net.parameters(), lr=1e-3)
    m, lv = reference.net(reference.features(x, [1]))
    loss = (0.5 * (lv + (torch.tensor([0.7]) - m) ** 2 / torch.exp(lv))).mean()
    loss.backward()
    optimizer.step()
    model.update(x, [1], [0.7])
    for a, b in zip(model.net.parameters(), reference.net.parameters(), strict=True):
        torch.testing.assert_close(a, b)
    assert model.seen == 1


def test_cartpole_stop_after_a_risky_pair_uses_the_prediction_before_the_update() -> None:
    agent = _authors_agent(CARTPOLE)
    state = np.zeros(4, dtype=np.float32)
    params = agent.parameters(0.0, 0)
    mean, std = agent.cost.predict(state[None], [0])
    expected = float(mean[0] + 0.1 * std[0]) >= 0.3
    assert agent._risky_pair(state, 0, params) == expected


def test_default_config_keeps_our_rules() -> None:
    config = configure({}, {}, task=GRID_V1, epsilon_risk=0.3)
    assert isinstance(config, LearnSEESConfig)
    agent = DeepLearnSEES(config, gym.make(GRID_V1), seed=0)
    assert not agent.gated and type(agent) is DeepLearnSEES
    assert config.cost.cost_model == "representer_gp"
    assert config.cost.gp_update == "pooled"  # type: ignore[union-attr]
    assert config.visited_starts and config.penalty == 50.0  # our v0 settings on v1
