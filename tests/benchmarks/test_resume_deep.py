"""``run --resume`` for ``learnsees-deep`` on ContinuousGridWorld and PointGoal1: each cost
model and agent there, killed three times and resumed to the bytes of a run never interrupted
(resume_harness); its CostCartPole agents are in test_resume_deep_cartpole.py."""

from __future__ import annotations

import pytest
from resume_harness import check_family

FAMILIES = {
    # id: (task, algorithm, budget, checkpoint_every, overrides[, task_kwargs])
    # learnsees-deep with the representer GP (ContinuousGridWorld's default) and the classifier
    # ensemble (PointGoal1's default), and the authors' safe_fqi agent (PointGoal1 @authors, by
    # epoch). On PointGoal1 the learning's sizes are cut (the classifier's gradient steps, and
    # safe_fqi's 512 uniform target actions, which took 3/4 of its run's time): the test is
    # about the training state, which holds every part at any size, not about the learning
    "learnsees-deep representer_gp": (
        "learnsees/ContinuousGridWorld-v0", "learnsees-deep", "train_steps = 1500", 4, ""),
    "learnsees-deep classifier": (
        "learnsees/PointGoal1-v0", "learnsees-deep", "train_steps = 1500", 1,
        "cost_gradient_steps = 10", "horizon = 150"),
    "learnsees-deep@authors safe_fqi": (
        "learnsees/PointGoal1-v0", "learnsees-deep@authors", "train_steps = 1500", 1,
        "train_every = 200\ntarget_samples = 16", "horizon = 150"),
}


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_killed_three_times_resumes_to_the_same_bytes(tmp_path, family):
    check_family(tmp_path, *FAMILIES[family])
