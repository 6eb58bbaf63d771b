"""``run --resume`` of the baselines ``actsafe`` and ``dqn``: a run killed three times (SIGKILL
mid-episode, during a checkpoint write, mid-chunk) and resumed each time ends with the bytes of
a run never interrupted (resume_harness)."""

from __future__ import annotations

import pytest
from resume_harness import check_kill_and_resume, suite_text

FAMILIES = {
    # id: (task, algorithm, budget, checkpoint_every, overrides)
    # actsafe's schedule ends before the budget (schedule_complete); the notebook preset's
    # budget ends before its schedule. A checkpoint every episode: the first ones are short
    "actsafe": (
        "learnsees/CostCartPole-v0", "actsafe", "train_episodes = 100", 1,
        "exploration_episodes = 4\nexploitation_episodes = 8\ncandidates = 30"),
    "actsafe@notebook": (
        "learnsees/CostCartPole-v0", "actsafe@notebook", "train_episodes = 10", 1, ""),
    # dqn by steps (SB3's linear epsilon schedule, the default 100,000-transition buffer);
    # dqn@authors by episodes (the per-episode epsilon); on GridWorld, a rollout of 4 steps
    # with as many gradient steps, so that an episode ends inside a rollout
    "dqn": ("learnsees/CostCartPole-v0", "dqn", "train_steps = 1200", 5, ""),
    "dqn@authors": ("learnsees/CostCartPole-v0", "dqn@authors", "train_episodes = 40", 5, ""),
    "dqn GridWorld": (
        "learnsees/GridWorld-v0", "dqn", "train_steps = 1500", 1,
        "train_freq = 4\ngradient_steps = -1\nlearning_starts = 200"),
}


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_killed_three_times_resumes_to_the_same_bytes(tmp_path, family):
    task, algorithm, budget, every, overrides = FAMILIES[family]
    run = f"{task.replace('/', '__')}/{algorithm}/seed-0"
    check_kill_and_resume(tmp_path, suite_text(task, algorithm, budget, every, overrides), run)
