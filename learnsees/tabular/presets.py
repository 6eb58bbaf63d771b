"""Presets of ``learnsees`` (tabular): ``learnsees@authors``, the authors' notebooks.

The settings of ``discrete_middle_10rep.ipynb`` (10repNB, the 10 runs behind the paper's 0.43%
at epsilon_risk 0.75), and at 0.25 and 1.25 those of ``SafeRL_random_dynamic_12_low.ipynb``
(lowNB) and ``..._high.ipynb`` (highNB), each single runs. Cells are counted from 0. They run the
notebook loop (``learnsees.tabular.notebook``) on ``learnsees/GridWorld-v1``, the authors' task.

Left out: lowNB's bonus loop without ``for a`` (only action 7 got a bonus, c14), highNB's
episodes that do not count their last state as visited and its episode 0 stopping at the second
violation (c15): bugs or one-notebook details, not settings.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from benchmarks.algorithms import Preset, TaskContext
from benchmarks.errors import UserError

GRIDWORLD_V1 = "learnsees/GridWorld-v1"

NOTEBOOK_10REP: dict[str, Any] = {
    "planner": "known_model",  # 10repNB c5 Qlearning: exact DP on the known kernel
    "state_only_cost": True,  # c4: true_cost[s, a] = c(s), one GP over states
    "prior_mean": 0.0,  # c7: mu_0 = np.zeros(nS)
    "lengthscale": math.sqrt(3.0),  # c7: cov_0 = exp(-d^2 / 6)
    "outputscale": 1.0,  # c7
    "noise": 0.0,  # c1: sigma_noise = 0 (exact conditioning, c2 gauss_fit)
    "initial_data_rows": 3,  # c1: initial_gauss_set = rows 0-2 x cols 0-5
    "initial_data_cols": 6,
    "uncertainty": "variance",  # c7: sigma = np.diag(cov)
    "alpha": 0.4,  # c1: alpha = 0.4 * np.ones(N)
    "forced_expansion": True,  # c7: if test_bool ... B[min_index] = 0
    "ucb_coefficient": 20.0,  # c1: c_Qlearning = 20
    "epsilon_p": 1.0,  # c1: epsilon_start = 1.0
    "epsilon_p_rate": 0.998,  # c1: epsilon_decay_rate = 0.998
    "epsilon_p_floor": 0.1,  # c1: epsilon_end = 0.1
    "start_distribution": "uniform",  # c7: np.random.choice(start_set, p=uniform)
    "max_violations": 2,  # c7: n_violate < 1.5
    "outside_set_reward": 0.0,  # c7: rtilde = -T outside S is commented out
    "step_from_outside_start": False,  # c7: a start outside S takes no step
    "figures": False,  # the figures draw Algorithm 1's Q tables
}

NOTEBOOK_LOW: dict[str, Any] = {
    **NOTEBOOK_10REP,
    "alpha": 0.3,  # lowNB c1: alpha = 0.3 * np.ones(N)
    "ucb_coefficient": 30.0,  # lowNB c1: c_Qlearning = 30
    "epsilon_p_rate": 0.9985,  # lowNB c1: epsilon_decay_rate = 0.9985
    "start_distribution": "exponential",  # lowNB c14: start_p = exp(-2 state_visit)
    "kappa": 2.0,
    "step_from_outside_start": True,  # lowNB c14: if s not in S: one greedy step
}

NOTEBOOK_HIGH: dict[str, Any] = {
    **NOTEBOOK_10REP,
    "alpha": 1.96,  # highNB c16: alpha = 1.96 * np.ones(N)
    "ucb_coefficient": 20.0,  # highNB c1
    "epsilon_p": 0.0,  # highNB c16: the greedy action only
    "epsilon_p_rate": None,
    "epsilon_p_floor": 0.0,
    "max_violations": 1,  # highNB c16: n_violate < 0.5
    "outside_set_reward": -1.0,  # highNB c16: rtilde[s, a] = -T outside S
}

BY_THRESHOLD: dict[float, dict[str, Any]] = {
    0.25: NOTEBOOK_LOW,
    0.75: NOTEBOOK_10REP,
    1.25: NOTEBOOK_HIGH,
}
"""epsilon_risk -> the notebook run at it; other thresholds take 10repNB's settings."""


def authors(context: TaskContext) -> Mapping[str, Any]:
    """The notebooks' settings for ``context`` (GridWorld-v1 only)."""
    if context.task != GRIDWORLD_V1:
        raise UserError(
            f"learnsees@authors runs the authors' task {GRIDWORLD_V1!r} only, not "
            f"{context.task!r}: their loop plans on that task's known model"
        )
    for threshold, settings in BY_THRESHOLD.items():
        if math.isclose(context.epsilon_risk, threshold):
            return settings
    return NOTEBOOK_10REP


PRESETS: dict[str, Preset] = {
    "authors": Preset(
        summary="the authors' notebooks (10rep at 0.75, low at 0.25, high at 1.25) on GridWorld-v1",
        settings=authors,
    ),
}
