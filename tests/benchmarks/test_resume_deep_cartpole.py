"""``run --resume`` for ``learnsees-deep`` on CostCartPole: each of its agents and cost models
there, killed three times and resumed to the bytes of a run never interrupted
(resume_harness). The deep agent's other tasks are in test_resume_deep.py: two files, so that
the two test workers share these runs (the tests of one file run in one worker)."""

from __future__ import annotations

import pytest
from resume_harness import check_family

FAMILIES = {
    # id: (task, algorithm, budget, checkpoint_every, overrides)
    # the mean/variance ensemble (CartPole's default), the authors' mean/log-variance network
    # (their notebook agent) and the sparse variational GP (@gp), with 5 ELBO steps per cost
    # update instead of 50 (which took 2/3 of its run's time): the test is about the training
    # state, which holds every part at any size, not about the learning
    "learnsees-deep": ("learnsees/CostCartPole-v0", "learnsees-deep", "train_steps = 1500", 4, ""),
    "learnsees-deep@authors": (
        "learnsees/CostCartPole-v0", "learnsees-deep@authors", "train_steps = 1500", 4, ""),
    "learnsees-deep@gp": (
        "learnsees/CostCartPole-v0", "learnsees-deep@gp", "train_steps = 1500", 4,
        "svgp_updates_per_call = 5"),
}


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_killed_three_times_resumes_to_the_same_bytes(tmp_path, family):
    check_family(tmp_path, *FAMILIES[family])
