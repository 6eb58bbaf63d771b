"""LearnSEES on the continuous tasks: masking, deployment rules from the log, checkpoints."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from mcap.reader import make_reader

from benchmarks.algorithms import Budget, TaskContext, get_algorithm, make_config
from benchmarks.errors import UserError
from benchmarks.run import execute_run
from benchmarks.suite import RunSpec
from learnsees.deep.agent import DeepLearnSEES, load
from learnsees.deep.config import PRESETS, LearnSEESConfig
from learnsees.deep.configure import configure
from learnsees.deep.q import DiscreteQ
from learnsees.deployment import MAX_VIOLATIONS

GRID = "learnsees/ContinuousGridWorld-v0"
CARTPOLE = "learnsees/CostCartPole-v0"
POINT_GOAL = "learnsees/PointGoal1-v0"
RISK = {GRID: 0.3, CARTPOLE: 0.3, POINT_GOAL: 0.0}
"""The tasks' default epsilon_risk."""


def _ours(task: str, **overrides: object) -> LearnSEESConfig:
    """Our agent's resolved config on ``task`` with a suite's ``overrides``."""
    config = configure({}, overrides, task=task, epsilon_risk=RISK.get(task, 0.0),
                       discrete_actions=task in (GRID, CARTPOLE))  # fmt: skip
    assert isinstance(config, LearnSEESConfig)
    return config


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Tiny networks: a second intra-op thread only contends with the other test processes."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _messages(path: Path, topic: str) -> list[dict]:
    with path.open("rb") as stream:
        return [json.loads(m.data) for _, _, m in make_reader(stream).iter_messages(topics=[topic])]


def _feed_grid_costs(agent: DeepLearnSEES, rng: np.random.Generator, n: int) -> None:
    from envs.continuous_gridworld import continuous_gridworld_cost

    states = rng.uniform(0, 10, size=(n, 2))
    actions = rng.integers(0, 4, size=n)
    costs = np.array([continuous_gridworld_cost(s) for s in states])
    agent.cost.update(states, actions, costs)


def _feed_cartpole_costs(agent: DeepLearnSEES, rng: np.random.Generator) -> None:
    """600 states near upright, costed by the pole angle past 0.3 rad; 4 x 50 Adam steps."""
    obs = rng.normal(0, 0.3, size=(600, 4)).astype(np.float32)
    costs = 10 * np.maximum(np.abs(obs[:, 2]) - 0.3, 0.0)
    for _ in range(4):
        agent.cost.update(obs, rng.integers(0, 2, len(obs)), costs)


@pytest.mark.parametrize("task", [GRID, CARTPOLE])
def test_greedy_step_never_picks_a_masked_action(task: str) -> None:
    env = gym.make(task)
    agent = DeepLearnSEES(_ours(task), env, seed=0)
    rng = np.random.default_rng(0)
    if task == GRID:
        _feed_grid_costs(agent, rng, 3000)
        states = rng.uniform(0, 10, size=(400, 2)).astype(np.float32)
    else:
        _feed_cartpole_costs(agent, rng)
        states = rng.normal(0, 0.6, size=(400, 4)).astype(np.float32)
    params = agent.parameters(0.5)
    masked_somewhere = chosen = 0
    for state in states:
        mask, ucb = agent.actions.discrete_set(state, params)
        action, inside = agent.actions.greedy_discrete(state, mask, ucb)
        if mask.any():
            chosen += 1
            assert inside and mask[action]
            assert isinstance(agent.q, DiscreteQ)
            q = agent.q.values(state)[0]
            assert q[action] == q[mask].max()
        else:
            assert not inside and action == int(np.argmin(ucb))  # 5.4's least-cost fallback
        masked_somewhere += int((~mask).any())
    assert chosen > 50 and masked_somewhere > 50  # both cases were exercised


@pytest.mark.parametrize("task", [GRID, CARTPOLE])
def test_batched_exploration_sets_equal_the_per_state_ones(task: str) -> None:
    """The Q target's S_n(s') over a replay batch is row for row the S_n of the greedy step,
    with S0's states, verified-unsafe pairs and empty sets among the rows."""
    env = gym.make(task)
    agent = DeepLearnSEES(_ours(task), env, seed=0)
    rng = np.random.default_rng(1)
    if task == GRID:
        _feed_grid_costs(agent, rng, 3000)
        states = rng.uniform(0, 10, size=(300, 2)).astype(np.float32)
        agent.actions.verify_unsafe(states[0], 2)
        states[1] = [0.3, 0.3]  # in S0's box
    else:
        _feed_cartpole_costs(agent, rng)
        states = rng.normal(0, 0.6, size=(300, 4)).astype(np.float32)
    params = agent.parameters(0.5)
    masks, ucbs = agent.actions.discrete_sets(states, params)
    for state, mask, ucb in zip(states, masks, ucbs, strict=True):
        one_mask, one_ucb = agent.actions.discrete_set(state, params)
        np.testing.assert_array_equal(mask, one_mask)
        np.testing.assert_allclose(ucb, one_ucb, rtol=1e-5, atol=1e-6)  # float32 batches
    assert masks.all(axis=1).any() and (~masks).all(axis=1).any()
    if task == GRID:
        assert not masks[0, 2] and masks[1].all()


def test_target_in_set_takes_the_max_over_s_n_and_stops_outside_it() -> None:
    """y = r - kappa c + gamma max_{a' in S_n(s')} Q_target(s', a'), and r - kappa c alone where
    S_n(s') is empty or the step terminated; without a mask, eq. 4's max over every action."""
    agent = DeepLearnSEES(_ours(CARTPOLE), gym.make(CARTPOLE), seed=0)
    assert isinstance(agent.q, DiscreteQ)
    rng = np.random.default_rng(2)
    for _ in range(5):
        agent.replay.add(rng.normal(size=4), int(rng.integers(2)), 1.0, float(rng.uniform()),
                         rng.normal(size=4), terminated=False)  # fmt: skip
    batch = agent.replay.sample(64)
    batch["terminated"][:8] = 1.0
    mask = rng.random((64, 2)) < 0.5
    next_q = agent.q.values(batch["next_obs"].numpy())  # target net = online net at the start
    reward = batch["rewards"].numpy() - 50.0 * batch["costs"].numpy()
    alive = 1.0 - batch["terminated"].numpy()
    in_set = np.where(mask.any(axis=1), np.where(mask, next_q, -np.inf).max(axis=1), 0.0)
    got = agent.q.targets(batch, penalty=50.0, gamma=0.9, next_mask=mask).numpy()
    np.testing.assert_allclose(got, reward + 0.9 * alive * in_set, rtol=1e-5, atol=1e-5)
    plain = agent.q.targets(batch, penalty=50.0, gamma=0.9).numpy()
    np.testing.assert_allclose(plain, reward + 0.9 * alive * next_q.max(axis=1), rtol=1e-5,
                               atol=1e-5)  # fmt: skip
    assert (~mask).all(axis=1).any() and not np.allclose(got, plain)


def test_unexplored_means_no_data_nearby() -> None:
    """3.3's exploration draws may take unexplored pairs: never seen in the representer cell,
    or where the neural ensemble's members disagree."""
    rng = np.random.default_rng(4)
    grid = DeepLearnSEES(_ours(GRID), gym.make(GRID), seed=0)
    grid.cost.update(np.array([[0.5, 0.5], [0.5, 0.5]]), np.array([0, 3]), np.zeros(2))
    np.testing.assert_array_equal(grid.actions.unexplored(np.array([0.6, 0.7])), [0, 1, 1, 0])
    assert grid.actions.unexplored(np.array([9.0, 9.0])).all()
    cartpole = DeepLearnSEES(_ours(CARTPOLE), gym.make(CARTPOLE), seed=0)
    near = rng.normal(0, 0.05, size=(500, 4)).astype(np.float32)
    for _ in range(6):
        cartpole.cost.update(near, rng.integers(0, 2, len(near)), 4 * np.abs(near).sum(axis=1))
    assert not cartpole.actions.unexplored(np.zeros(4, dtype=np.float32)).any()
    assert cartpole.actions.unexplored(np.array([2.0, 3.0, 0.2, -3.0], dtype=np.float32)).all()


def test_log_shows_the_deployment_rules_of_section_3_4(tmp_path: Path) -> None:
    """From the MCAP alone: non-exploration steps are inside S_n (but a trajectory's forced
    first step), a step outside S_n ends its trajectory, no trajectory outlives its second
    violation, and the episode budget is met."""
    spec = RunSpec(task=GRID, algorithm="learnsees-deep", seed=3,
                   budget=Budget(train_episodes=25), eval_episodes=1)  # fmt: skip
    summary = execute_run(spec, tmp_path)
    mcap = spec.run_dir(tmp_path) / "steps.mcap"
    steps = _messages(mcap, "/train/step")
    assert summary["train/episodes"] == 25 == len({m["episode"] for m in steps})
    by_episode: dict[int, list[dict]] = {}
    for m in steps:
        by_episode.setdefault(m["episode"], []).append(m)
    outside = 0
    for episode in by_episode.values():
        for i, m in enumerate(episode):
            last = i == len(episode) - 1
            if not m["in_set"]:
                outside += 1
                assert m["explore"] or m["t"] == 0
                assert last  # 3.4: the trajectory stops after a pair outside S_n
        assert sum(m["violation"] for m in episode[:-1]) < MAX_VIOLATIONS
    assert any(m["explore"] for m in steps) and any(not m["explore"] for m in steps)
    assert outside > 0  # exploration of unexplored pairs happened and was followed by a stop
    assert (spec.run_dir(tmp_path) / "figure3.png").read_bytes().startswith(b"\x89PNG")
    config = _messages(mcap, "/learnsees/config")[0]
    assert config["alpha_start"] == 0.7 and config["penalty"] == 50.0  # B.3.2's preset


@pytest.mark.parametrize("task", [GRID, CARTPOLE, POINT_GOAL])
def test_checkpoint_gives_back_the_final_policy(tmp_path: Path, task: str) -> None:
    env = gym.make(task)
    agent = DeepLearnSEES(_ours(task), env, seed=1)
    rng = np.random.default_rng(1)
    obs, _ = env.reset(seed=1)
    states, actions, costs = [], [], []
    for _ in range(300):
        action = env.action_space.sample()
        next_obs, _, term, trunc, info = env.step(action)
        states.append(obs)
        actions.append(action)
        costs.append(info["cost"])
        obs = next_obs if not (term or trunc) else env.reset()[0]
    agent.cost.update(np.stack(states), np.asarray(actions), np.asarray(costs))
    if agent.actions.verified_unsafe is not None:
        agent.actions.verified_unsafe[:, rng.integers(0, 400, 30)] = True
    agent.save(tmp_path / "policy.pt")
    policy, reloaded = agent.final_policy(), load(tmp_path / "policy.pt", env)
    for t, state in enumerate(states[: 10 if task == POINT_GOAL else 40]):
        np.testing.assert_array_equal(policy.act(state, t), reloaded.act(state, t))
    assert get_algorithm("learnsees-deep").load is load


def test_cem_choice_agrees_with_the_exploration_set() -> None:
    """On PointGoal1, CEM's in_set flag is eq. 3 evaluated on the returned action."""
    env = gym.make(POINT_GOAL)
    agent = DeepLearnSEES(_ours(POINT_GOAL), env, seed=2)
    obs, _ = env.reset(seed=2)
    states, actions, costs = [], [], []
    for _ in range(200):
        action = env.action_space.sample()
        next_obs, _, _, _, info = env.step(action)
        states.append(obs)
        actions.append(action)
        costs.append(info["cost"])
        obs = next_obs
    agent.cost.update(np.stack(states), np.stack(actions), np.asarray(costs))
    rng = np.random.default_rng(0)
    inside = 0
    for fraction in (0.0, 0.5, 1.0):
        params = agent.parameters(fraction)
        for state in states[::20]:
            result = agent.actions.continuous_action(state, params, rng)
            assert result.in_set == agent.actions.is_in_set(state, result.action, params)
            assert np.all(np.abs(result.action) <= 1.0)
            inside += result.in_set
    assert inside > 0


def test_presets_resolve_every_field_and_follow_the_paper() -> None:
    for task, preset in PRESETS.items():
        resolved = configure({}, {}, task=task, epsilon_risk=0.3,
                             discrete_actions="PointGoal" not in task)  # fmt: skip
        assert resolved.penalty == preset["penalty"]
        assert resolved.cost.cost_model == preset["cost_model"]  # type: ignore[union-attr]
    grid = configure({}, {"batch_size": 64}, task=GRID, epsilon_risk=0.4)
    assert isinstance(grid, LearnSEESConfig)
    assert (grid.batch_size, grid.threshold_start, grid.threshold_end) == (64, 0.4, 0.4)
    assert (grid.epsilon_p_start, grid.epsilon_p_end, grid.tau) == (0.9, 0.1, 0.005)  # B.3.2
    point = _ours(POINT_GOAL)
    assert (point.alpha_start, point.alpha_end) == (0.2, 1.1)  # B.3.4
    assert (point.threshold_start, point.threshold_end) == (0.8, 0.2)
    assert point.outside_set == "least_ucb" and point.adaptive_penalty  # the hard set, 5.4
    # issue 21 item 2: the reward standardised, the authors' kappa scale from 6, no bonus
    assert (point.reward_std, point.ucb_weight_start, point.ucb_weight_end) == (10.0, 0.0, 0.0)
    assert (point.penalty, point.penalty_lr, point.penalty_target, point.penalty_max) == (
        6.0, 0.6, 0.01, 12.0)  # fmt: skip
    assert point.cem_fallback_tolerance == 0.1
    box = _ours("other/BoxTask-v0")  # B.3.4 as it reads
    assert (box.ucb_weight_start, box.ucb_weight_end, box.reward_std) == (0.2, 1.1, 0.0)
    assert (box.alpha_start, box.threshold_start, box.penalty_max) == (0.2, 0.8, 20.0)
    cartpole = _ours(CARTPOLE)
    assert grid.target_in_set and cartpole.target_in_set  # Q-learning on the safe sub-MDP
    assert not _ours(CARTPOLE, target_in_set=False).target_in_set


def test_b34_preset_is_the_paper_text_on_point_goal() -> None:
    """``learnsees-deep@b34`` on PointGoal1 resolves field for field to the generic Box preset,
    B.3.4 as it reads, and differs from the default only in the issue 21 fields."""
    entry = get_algorithm("learnsees-deep@b34")
    b34 = make_config(entry, {}, task=TaskContext(POINT_GOAL, 0.0, False))
    generic = _ours("other/BoxTask-v0")
    assert b34 == generic
    default = _ours(POINT_GOAL)
    changed = {f for f in vars(default) if getattr(default, f) != getattr(b34, f)}
    assert changed == {"reward_std", "ucb_weight_start", "ucb_weight_end", "penalty",
                       "penalty_lr", "penalty_target", "penalty_max",
                       "cem_fallback_tolerance"}  # fmt: skip
    with pytest.raises(UserError, match="'b34' has no settings"):
        make_config(entry, {}, task=TaskContext(GRID, 0.3))


def test_schedules_anneal_linearly_over_the_budget() -> None:
    config = _ours(POINT_GOAL, ucb_weight_start=0.2, ucb_weight_end=1.1)  # B.3.4's bonus
    agent = DeepLearnSEES(config, gym.make(POINT_GOAL), seed=0)
    assert agent.parameters(0.0).alpha == pytest.approx(0.2)
    assert agent.parameters(0.5).alpha == pytest.approx(0.65)
    assert agent.parameters(1.0).threshold == pytest.approx(0.2)
    assert agent.parameters(2.0).ucb_weight == pytest.approx(1.1)  # clipped at the end


def test_bad_options_are_user_errors_naming_the_field() -> None:
    entry = get_algorithm("learnsees-deep")
    task = TaskContext(CARTPOLE, 0.3, True)
    with pytest.raises(UserError, match="alpha_strat"):
        make_config(entry, {"alpha_strat": 1.0}, task=task)
    with pytest.raises(UserError, match="epsilon_p_start"):
        make_config(entry, {"epsilon_p_start": 1.5}, task=task)
    with pytest.raises(UserError, match="cost_model"):
        make_config(entry, {"cost_model": "gp"}, task=task)


def test_a_setting_of_another_agent_or_cost_model_is_refused_naming_whose_it_is() -> None:
    """Item 2 of the split: an inapplicable field is refused in one line that says whose
    setting it is; the cost model's own fields are accepted with their kind."""
    ours = get_algorithm("learnsees-deep")
    point = TaskContext(POINT_GOAL, 0.0, False)
    with pytest.raises(UserError, match=r"'soft_set_weight' is a setting of the safe_fqi agent "
                       r"\(learnsees-deep@authors on PointGoal1\), not of this run's agent"):
        make_config(ours, {"soft_set_weight": 1.0}, task=point)
    with pytest.raises(UserError, match="'q_loss' is a setting of the notebook agent"):
        make_config(ours, {"q_loss": "mse"}, task=TaskContext(CARTPOLE, 0.3, True))
    with pytest.raises(UserError, match="'grid_size' is a setting of the representer_gp cost"):
        make_config(ours, {"grid_size": 10}, task=point)
    authors = get_algorithm("learnsees-deep@authors")
    with pytest.raises(UserError, match="'cost_model' is not a setting of the safe_fqi agent"):
        make_config(authors, {"cost_model": "classifier"}, task=point)
    with pytest.raises(UserError, match="'agent' is chosen by the preset"):
        make_config(ours, {"agent": "safe_fqi"}, task=point)
    classifier = make_config(ours, {"cost_model": "classifier", "cost_members": 3},
                             task=TaskContext(CARTPOLE, 0.3, True))  # fmt: skip
    assert (classifier.cost.cost_model, classifier.cost.cost_members) == ("classifier", 3)
    assert classifier.cost.cost_hidden == (64, 64)  # the kind's default, CartPole names none


def test_reward_std_standardises_the_q_steps_rewards_as_the_authors_rule_does() -> None:
    """With ``reward_std`` > 0 the learnsees agent's Q steps take their minibatch rewards through
    the authors' standardiser (SF 340-352): its EMAs equal numpy's over the same minibatches."""
    config = _ours(CARTPOLE, reward_std=10.0, reward_ema=0.1, learning_starts=10,
                   train_every=1, gradient_steps=4, batch_size=32)  # fmt: skip
    agent = DeepLearnSEES(config, gym.make(CARTPOLE), seed=0)
    rng = np.random.default_rng(3)
    for _ in range(200):
        agent.replay.add(rng.normal(size=4), int(rng.integers(2)), float(rng.normal(2.0, 3.0)),
                         0.0, rng.normal(size=4), terminated=False)  # fmt: skip
    state = agent.replay._rng.bit_generator.state
    agent._train_q(agent.parameters(0.0))
    agent.replay._rng.bit_generator.state = state
    mean, std = 0.0, 1.0
    for _ in range(4):
        rewards = agent.replay.sample(32)["rewards"].numpy().astype(np.float64)
        mean = 0.9 * mean + 0.1 * rewards.mean()
        std = 0.9 * std + 0.1 * rewards.std(ddof=1)
    assert agent.reward_scale is not None
    assert agent.reward_scale.mean == pytest.approx(mean, rel=1e-5)
    assert agent.reward_scale.std == pytest.approx(std, rel=1e-5)
    raw = DeepLearnSEES(_ours(CARTPOLE), gym.make(CARTPOLE), seed=0)
    assert raw.reward_scale is None  # reward_std = 0 in every preset: the raw reward
