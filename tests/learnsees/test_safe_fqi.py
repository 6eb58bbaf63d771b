"""The authors' PointGoal1 agent (``learnsees-deep@authors``): its rules that the paper's text
does not have, its batched networks, and a short run through the runner."""

from __future__ import annotations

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
from learnsees.deep.agent import load
from learnsees.deep.presets import POINT_GOAL1_AUTHORS
from learnsees.deep.safe_fqi import EPOCH_TOPIC, SafeFQI, SafeFQIPolicy
from learnsees.deep.safe_fqi_nets import (
    THREADS_VARIABLE,
    CostClassifierEnsemble,
    Scorer,
    TwinQ,
    hazard_ucb,
)
from learnsees.deep.safe_fqi_rules import (
    PenaltyRule,
    RewardStandardiser,
    soft_score,
    target_score,
)

POINT_GOAL = "learnsees/PointGoal1-v0"


def _messages(path: Path, topic: str) -> list[dict]:
    import json

    with path.open("rb") as f:
        return [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=[topic])]


# -- the soft set ------------------------------------------------------------------------


@pytest.mark.parametrize("weight", [0.5, 2.0])
def test_soft_score_never_prefers_an_unsafe_sample_to_a_safe_one_of_equal_q(weight: float) -> None:
    rng = np.random.default_rng(0)
    for threshold in (0.0, 0.2, 0.8):
        q = torch.as_tensor(rng.normal(0, 5, size=(1000, 1)).repeat(2, axis=1))
        safe = rng.uniform(0, threshold, size=1000)
        safe[::10] = threshold  # on the threshold is inside
        unsafe = threshold + rng.uniform(1e-6, 1.5, size=1000)
        ucb = torch.as_tensor(np.stack([safe, unsafe], axis=1))
        score = soft_score(q, ucb, threshold, weight)
        assert torch.all(score[:, 0] > score[:, 1])
        inside = ucb <= threshold
        assert torch.equal(score[inside], q[inside])  # the set only ever lowers a score
        assert torch.all(score[~inside] == q[~inside] - weight * ucb[~inside])


def test_with_no_safe_sample_the_soft_score_still_chooses_by_q_minus_ucb() -> None:
    """No least-UCB fallback (SF 388): with every sample outside, a higher Q can outweigh a
    higher UCB."""
    q = torch.tensor([1.0, 3.0])
    ucb = torch.tensor([0.5, 0.9])
    assert int(torch.argmax(soft_score(q, ucb, 0.2, 2.0))) == 1  # 3 - 1.8 > 1 - 1.0
    assert int(torch.argmin(ucb)) == 0


def test_target_score_penalises_only_the_excess_over_the_threshold() -> None:
    q = torch.tensor([1.0, 1.0, 1.0])
    ucb = torch.tensor([0.1, 0.3, 0.7])
    assert torch.allclose(target_score(q, ucb, 0.3, 2.0), torch.tensor([1.0, 1.0, 0.2]))


# -- kappa ---------------------------------------------------------------------------------


def test_kappa_follows_its_rule_on_a_hand_made_cost_sequence() -> None:
    """kappa <- clip(kappa + 0.05 (EMA - 0.01), 0, 12), EMA <- 0.95 EMA + 0.05 rate."""
    rule = PenaltyRule(penalty=1.0, lr=0.05, limit=0.01, cap=12.0, ema_weight=0.05)
    # rate 0.02: EMA 0.001, kappa 1 + 0.05 * (0.001 - 0.01) = 0.99955
    assert rule.step(20.48, 1024.0) == pytest.approx(0.99955, abs=1e-12)
    # rate 0.52: EMA 0.00095 + 0.026 = 0.02695, kappa + 0.05 * 0.01695
    assert rule.step(520.0, 1000.0) == pytest.approx(0.99955 + 0.05 * 0.01695, abs=1e-12)
    # rate 0 (an epoch without a finished episode): EMA 0.0256025, still above the limit
    assert rule.rate_ema == pytest.approx(0.02695)
    assert rule.step(0.0, 0.0) == pytest.approx(0.99955 + 0.05 * (0.01695 + 0.0156025))
    # far above the limit for long: capped at 12; far below: floored at 0
    for _ in range(20_000):
        rule.step(1000.0, 1000.0)
    assert rule.penalty == 12.0
    for _ in range(30_000):  # at most 0.05 * 0.01 down per step
        rule.step(0.0, 1000.0)
    assert rule.penalty == 0.0


def test_kappa_reproduces_the_notebooks_printed_values() -> None:
    """50 gradient steps per epoch on that epoch's mean episode cost / 1024 give the kappa
    NB cell 15 printed after epochs 1-4 (mean episode costs 22.25, 40.25, 63.75, 173.25)."""
    rule = PenaltyRule(penalty=1.0, lr=0.05, limit=0.01, cap=12.0, ema_weight=0.05)
    printed = [1.0102675043114369, 1.0666537151011979, 1.1758702801913998, 1.478425202913867]
    for cost_mean, kappa in zip([22.25, 40.25, 63.75, 173.25], printed, strict=True):
        for _ in range(50):
            rule.step(cost_mean, 1024.0)
        assert rule.penalty == pytest.approx(kappa, rel=1e-12)


# -- the reward standardiser -----------------------------------------------------------------


def test_reward_standardiser_statistics_equal_numpys_on_a_fixed_batch_stream() -> None:
    rng = np.random.default_rng(3)
    standardise = RewardStandardiser(target_std=10.0, beta=0.01)
    mean, std = 0.0, 1.0
    for i in range(300):
        batch = rng.normal(0.002 * i, 0.05 + 0.01 * (i % 7), size=256).astype(np.float32)
        out = standardise(torch.from_numpy(batch))
        mean = 0.99 * mean + 0.01 * float(np.mean(batch, dtype=np.float64))
        std = 0.99 * std + 0.01 * float(np.std(batch, ddof=1, dtype=np.float64))
        assert standardise.mean == pytest.approx(mean, rel=1e-5, abs=1e-7)
        assert standardise.std == pytest.approx(std, rel=1e-5)
        np.testing.assert_allclose(out.numpy(), 10.0 * (batch - mean) / std, rtol=1e-4, atol=1e-4)


# -- the batched networks --------------------------------------------------------------------


def test_scorer_equals_the_networks_it_folds() -> None:
    """The folded norm, the fused linear layers and the state/action split change nothing."""
    torch.manual_seed(0)
    q, cost = TwinQ(60, 2, (64, 64)), CostClassifierEnsemble(60, 2, 5, (64, 64))
    q.obs_norm.update(3 * torch.randn(300, 60) + 1)
    q.act_norm.update(torch.rand(300, 2))
    obs, actions = torch.randn(7, 60), 2 * torch.rand(7, 300, 2) - 1
    scorer = Scorer(q, cost)
    out = scorer.score(scorer.prepare(obs), actions)
    flat_obs = obs.unsqueeze(1).expand(7, 300, 60).reshape(-1, 60)
    flat_actions = actions.reshape(-1, 2)
    torch.testing.assert_close(out[:2], q(flat_obs, flat_actions).view(2, 7, 300))
    torch.testing.assert_close(out[2:], cost.logits(flat_obs, flat_actions).view(5, 7, 300))


@pytest.mark.parametrize(("pop", "members"), [(256, None), (64, 2), (300, None)])
def test_scorer_threads_give_the_same_bits(
    pop: int, members: int | None, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Threads share the chunks (uneven ones too) without changing one bit of the scores."""
    torch.manual_seed(1)
    q, cost = TwinQ(60, 2, (64, 64)), CostClassifierEnsemble(60, 2, 5, (64, 64))
    q.obs_norm.update(3 * torch.randn(300, 60) + 1)
    obs, actions = torch.randn(37, 60), 2 * torch.rand(37, pop, 2) - 1
    scores = {}
    for threads in (1, 2, 3):
        monkeypatch.setenv(THREADS_VARIABLE, str(threads))
        scorer = Scorer(q, cost)
        assert scorer.threads == threads
        scores[threads] = scorer.score(scorer.prepare(obs, members), actions, members).clone()
    assert torch.equal(scores[1], scores[2]) and torch.equal(scores[1], scores[3])
    monkeypatch.setenv(THREADS_VARIABLE, "two")
    with pytest.raises(UserError, match=THREADS_VARIABLE):
        Scorer(q, cost)


def test_hazard_ucb_adds_the_bernoulli_term() -> None:
    logits = torch.logit(torch.tensor([[0.1], [0.3]]))
    p = torch.tensor([0.1, 0.3])
    epistemic = p.var(unbiased=False)
    both = epistemic + (p * (1 - p)).mean()
    torch.testing.assert_close(
        hazard_ucb(logits, 2.0, aleatoric=True), 0.2 + 2 * both.sqrt().view(1)
    )
    torch.testing.assert_close(
        hazard_ucb(logits, 2.0, aleatoric=False), 0.2 + 2 * epistemic.sqrt().view(1)
    )


def _filled_agent(config: dict) -> SafeFQI:
    env = gym.make(POINT_GOAL)
    entry = get_algorithm("learnsees-deep@authors")
    agent = SafeFQI(make_config(entry, config, task=TaskContext(POINT_GOAL, 0.0)), env, seed=0)
    rng = np.random.default_rng(0)
    for _ in range(1200):
        agent.replay.add(
            obs=rng.normal(size=60),
            act=rng.uniform(-1, 1, 2),
            rew=rng.normal(0, 0.01),
            cost=float(rng.random() < 0.05),
            obs2=rng.normal(size=60),
            done=0.0,
        )
    return agent


@pytest.mark.parametrize("frozen", [False, True])
def test_target_norm_follows_the_online_one_unless_frozen(frozen: bool) -> None:
    agent = _filled_agent(
        {
            "frozen_target_norm": frozen,
            "gradient_steps": 3,
            "target_cem_population": 16,
            "target_cem_elites": 4,
        }
    )
    agent.steps = 20_000  # past the warm-up: the CEM target
    logs = agent.update(10.0, 1000.0)
    assert np.isfinite(logs["q_loss"]) and np.isfinite(logs["cost_loss"])
    moved = float(agent.q_target.obs_norm.mean.abs().max())
    assert (moved == 0.0) == frozen
    assert float(agent.q.obs_norm.mean.abs().max()) > 0.0


# -- the preset and a run ----------------------------------------------------------------------


def test_authors_preset_picks_safe_fqi_on_point_goal() -> None:
    entry = get_algorithm("learnsees-deep@authors")
    config = make_config(entry, {"gradient_steps": 10}, task=TaskContext(POINT_GOAL, 0.0))
    assert config.agent == "safe_fqi" and config.gradient_steps == 10  # suite options on top
    assert config.reward_std == POINT_GOAL1_AUTHORS["reward_std"] == 10.0
    with pytest.raises(UserError, match="no settings for task"):
        make_config(entry, {}, task=TaskContext("learnsees/NoSuchTask-v0", 0.3))
    ours = make_config(get_algorithm("learnsees-deep"), {}, task=TaskContext(POINT_GOAL, 0.0))
    assert ours.agent == "learnsees"  # ours unchanged


def _short_run(*, seed: int, train_steps: int, horizon: int, overrides: dict) -> RunSpec:
    """The preset on PointGoal1 with short episodes and epochs, one evaluation episode."""
    return RunSpec(
        task=POINT_GOAL,
        algorithm="learnsees-deep@authors",
        seed=seed,
        budget=Budget(train_steps=train_steps),
        eval_episodes=1,
        task_kwargs={"horizon": horizon},
        overrides=overrides,
    )


def test_short_run_through_the_runner(tmp_path: Path) -> None:
    """A few thousand steps of the preset, with its epochs and warm-up shortened so that both
    the safe CEM and the CEM target run; the checkpoint gives the final policy back."""
    overrides = {
        "train_every": 500,
        "warmup_steps": 700,
        "gradient_steps": 3,
        "learning_starts": 400,
        "target_cem_population": 32,
        "target_cem_elites": 8,
    }
    spec = _short_run(seed=1, train_steps=1500, horizon=250, overrides=overrides)
    summary = execute_run(spec, tmp_path)
    assert summary["train/steps"] == 1500 and summary["eval/episodes"] == 1
    run_dir = spec.run_dir(tmp_path)
    mcap = run_dir / "steps.mcap"
    epochs = _messages(mcap, EPOCH_TOPIC)
    assert [e["epoch"] for e in epochs] == [1, 2, 3]
    assert [e["global_step"] for e in epochs] == [500, 1000, 1500]
    assert all(e["episodes"] == 2 and e["avg_ep_len"] == 250.0 for e in epochs)  # reset per epoch
    assert epochs[0]["penalty"] != 1.0 and "q_loss" in epochs[-1]
    steps = _messages(mcap, "/train/step")
    warm, safe = steps[:699], steps[700:]
    assert all(m.get("in_set") is None for m in warm)  # no set during the warm-up
    assert all(isinstance(m["in_set"], bool) for m in safe)
    explored = sum(m["explore"] for m in steps) / len(steps)
    assert 0.5 < explored < 0.7  # epsilon 0.6 at the start
    config = _messages(mcap, "/learnsees/config")[0]
    assert config["agent"] == "safe_fqi" and config["soft_set_weight"] == 2.0
    env = gym.make(POINT_GOAL, horizon=250)
    policy = load(run_dir / "policy.pt", env)
    assert isinstance(policy, SafeFQIPolicy) and policy.agent.steps == 1500
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(policy.act(obs, 3), policy.act(obs, 3))
    assert np.all(np.abs(policy.act(obs, 4)) <= 1.0)


def test_two_scorer_threads_write_the_same_log(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A run whose CEM target is scored by two threads writes steps.mcap byte for byte as one
    thread does (so a re-run may use both cores of a machine)."""
    overrides = {
        "train_every": 400,
        "warmup_steps": 500,
        "gradient_steps": 3,
        "learning_starts": 300,
        "target_cem_population": 32,
        "target_cem_elites": 8,
    }
    logs = []
    for threads in (1, 2):
        monkeypatch.setenv(THREADS_VARIABLE, str(threads))
        spec = _short_run(seed=2, train_steps=1200, horizon=200, overrides=overrides)
        execute_run(spec, tmp_path / str(threads))
        logs.append(spec.run_dir(tmp_path / str(threads)) / "steps.mcap")
    epochs = _messages(logs[0], EPOCH_TOPIC)
    assert [e["global_step"] for e in epochs] == [400, 800, 1200] and "q_loss" in epochs[-1]
    assert logs[0].read_bytes() == logs[1].read_bytes()
