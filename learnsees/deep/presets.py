"""Named presets of ``learnsees-deep`` (DESIGN 9): ``learnsees-deep@authors`` runs the paper
authors' agents with the settings of their notebooks (their repository
``SafeRLCode/SafeRL_supp/``), task by task: the notebook agent (``learnsees.deep.notebook``) on
ContinuousGridWorld-v1 and both CartPoles, the safe_fqi agent (``learnsees.deep.safe_fqi``) on
PointGoal1. ``learnsees-deep@b34`` is our agent with B.3.4 as the text reads.

Each authors' table holds every setting of its agent, each citing its notebook cell (cells
counted from 0); a suite's ``[algorithms."learnsees-deep@authors"]`` table overrides them by
name (:mod:`learnsees.deep.configure`). Where the notebook's code does what the paper's text
does not (the
safety check gating only the random draws, the GP of the arrival cell updated once per episode
with its mean overwritten, the CartPole "epsilon_p 0.2 -> 0.4" that is the UCB multiplier alpha
in the code), the preset does what the code does.

PointGoal1 cites SF = ``SafeRLCode/SafeRL_supp/SafetyGymnasium/safe_fqi.py`` and NB =
``SafeRLCode/SafeRL_supp/SafetyGymnasium/SafeGym_new.ipynb`` (code cells counted from 0, lines
within the cell from 0); it runs the authors' own agent (``learnsees.deep.safe_fqi``).
"""

from __future__ import annotations

from typing import Any

from benchmarks.algorithms import Preset, task_table
from learnsees.deep.config import (
    CONTINUOUS_GRIDWORLD_V1,
    COST_CARTPOLE,
    COST_CARTPOLE_MUJOCO,
    POINT_GOAL1,
    POINT_GOAL1_B34,
)
from learnsees.deep.config import PRESETS as TASK_PRESETS

# continuous_discretize_case.ipynb, the one run whose Q network trains (3.20% of distinct
# positions). Not reproduced: the notebook counts epsilon's steps from 0 again at episode 1
# (select_safe_action's own counter, cell 5); here the count runs over all steps, at most 180
# steps more, which moves epsilon by less than 0.01.
_NOTEBOOK: dict[str, Any] = {
    "alpha_schedule": "linear",
    "alpha_decay": 1.0,  # unused by the linear schedule
    "threshold_start": None,  # the task's epsilon_risk
    "threshold_end": None,
    "stop_after_risky_pair": False,
    "stop_pair_alpha": 0.1,  # unused unless stop_after_risky_pair
    "cost_update_per_step": False,
    "q_grad_clip_max": 10.0,
    "torch_threads": 1,  # ours: runs of a suite share the cores
    "figures": True,  # ours: figure3.png on ContinuousGridWorld
}
"""What both notebooks' presets share where a notebook has no such setting."""

_GRID_V1: dict[str, Any] = {
    **_NOTEBOOK,
    "cost_model": "representer_gp",  # cell 14: the 20 x 20 block GP of cell 12
    "grid_size": 20,  # cell 4: nrow = ncol = 20, blocks of 0.5
    "gp_lengthscale": 2.5,  # cell 14: exp(-(di^2 + dj^2) / 50) in blocks = RBF, l = 2.5 units
    "gp_noise_variance": 0.1,  # cell 4: sigma_noise = 0.1, added in every denominator (cell 12)
    "state_only_cost": True,  # cell 12: one GP over blocks, the same for every action
    "cost_at_arrival": True,  # cell 14: data_block[row, col] of the observation s' reached
    "gp_update": "episode_blocks",  # cell 12 gauss_fit, once per episode (cell 14)
    "cost_update_rows": 1,  # cell 14: after every episode
    "uncertainty": "variance",  # cell 5 test_safe_action: cov[row, col, row, col]
    "alpha_start": 0.7,  # cell 4: test_safe_para = 0.7
    "alpha_end": 0.7,
    "epsilon_p_schedule": "exp_steps",  # cell 5: EPS_END + (EPS_START - EPS_END) e^(-n/DECAY)
    "epsilon_p_start": 0.9,  # cell 4: EPS_START
    "epsilon_p_end": 0.05,  # cell 4: EPS_END
    "epsilon_p_decay": 12000.0,  # cell 4: EPS_DECAY
    "stop_at_second_violation": True,  # cell 14: break when epi_violation > 1.5
    "penalty": 25.0,  # cell 14: reward - 25 * cost
    "hidden": (64, 64),  # cell 3: DQN 2-64-64-4
    "scale_observations": False,  # cell 14: the raw position is the network's input
    "q_optimizer": "adamw_amsgrad",  # cell 4: optim.AdamW(lr=LR, amsgrad=True)
    "learning_rate": 1e-4,  # cell 4: LR
    "q_loss": "huber",  # cell 13: SmoothL1Loss
    "q_grad_clip": "value",  # cell 13: clip_grad_value_(..., 100)
    "q_grad_clip_max": 100.0,
    "buffer_size": 10_000,  # cell 4: ReplayMemory(10000)
    "batch_size": 128,  # cell 4: BATCH_SIZE
    "learning_starts": 128,  # cell 13: no update while len(memory) < BATCH_SIZE
    "replay_without_replacement": True,  # cell 2: random.sample
    "train_every": 1,  # cell 14: optimize_model() after every step
    "gradient_steps": 1,
    "gamma": 0.99,  # cell 4: GAMMA
    "tau": 0.005,  # cell 4: TAU, soft update after every step (cell 14)
    "bootstrap_terminal": True,  # cell 10: the corner ends the episode as 'truncated'
}

# CartPole_Safe_Multi.ipynb, the 10 runs of Table 1's LearnSEES row (0.01193 training
# violation rate). The notebook's rollout is gym's CartPole-v1; the same settings run on the
# MuJoCo twin. Its 10 runs share one seed (170715); ours get one each.
_CARTPOLE: dict[str, Any] = {
    **_NOTEBOOK,
    "cost_model": "mean_logvar",  # cell 4 ProbabilisticRegressor(input_dim=5, hidden_dim=128)
    "cost_hidden": (128,),  # cell 6: hidden_dim = 128
    "cost_update_per_step": True,  # cell 6: one Adam step (lr 1e-3) per env step on its sample
    "uncertainty": "std",  # cell 4 act_safe: mean + CI * sqrt(exp(log_var))
    "alpha_schedule": "geometric_episodes",  # cell 6: CI_end + CI_start - max(CI_end, ...)
    "alpha_start": 0.2,  # cell 2: CI_end
    "alpha_end": 0.4,  # cell 2: CI_start
    "alpha_decay": 0.999,  # cell 2: CI_decay_rate
    "epsilon_p_schedule": "geometric_episodes",  # cell 6: max(eps_end, eps_start * rate^ep)
    "epsilon_p_start": 1.0,  # cell 2: epsilon_start
    "epsilon_p_end": 0.02,  # cell 2: epsilon_end
    "epsilon_p_decay": 0.9985,  # cell 2: epsilon_decay_rate
    "stop_after_risky_pair": True,  # cell 6: break if mean + 0.1 sqrt(exp(log_var)) >= 0.3
    "stop_pair_alpha": 0.1,  # cell 6
    "stop_at_second_violation": True,  # cell 6: break if violation > 1.5
    "penalty": 60.0,  # cell 2: penalty = 60
    "hidden": (128, 64),  # cell 4 QNetwork: fc1_units=128, fc2_units=64
    "scale_observations": False,  # cell 4: raw observations
    "q_optimizer": "adam",  # cell 4: optim.Adam
    "learning_rate": 2.5e-3,  # cell 2: lr = 0.0025
    "q_loss": "mse",  # cell 4 learn: F.mse_loss
    "q_grad_clip": "none",  # cell 4: no clipping
    "tau": 1e-3,  # cell 4: soft_update(tau=1e-3) after every learn
    "buffer_size": 50_000,  # cell 2: deque(maxlen=50000)
    "cost_update_rows": 200,  # unused with cost_update_per_step (the value its runs recorded)
    "batch_size": 100,  # cell 2
    "learning_starts": 100,  # cell 6: learn once len(buffer) >= batch_size
    "replay_without_replacement": True,  # cell 6: random.sample(buffer, batch_size)
    "train_every": 1,  # cell 6: one learn per env step
    "gradient_steps": 1,
    "gamma": 0.99,  # cell 2
    "bootstrap_terminal": False,
}

POINT_GOAL1_AUTHORS: dict[str, Any] = {
    # the schedule: epochs of 4096 steps, 50 gradient steps after each
    "train_every": 4096,  # NB cell 15:4 --steps-per-epoch; one update per epoch, NB cell 8:228-239
    "gradient_steps": 50,  # SF 648 updates=50 (NB cell 8:239 passes none)
    "learning_starts": 1000,  # SF 652: no update before 1000 rows
    "warmup_steps": 10_000,  # SF 335: reward-only choice and target before this step
    "buffer_size": 1_000_000,  # SF 332
    "batch_size": 256,  # SF 294
    # the twin critics
    "hidden": (64, 64),  # SF 288, 306 (tanh MLP, SF 47-60)
    "learning_rate": 2e-4,  # SF 287 lr_q (Adam, weight decay 1e-5, SF 309)
    "tau": 0.03,  # SF 294
    "gamma": 0.99,  # SF 287
    "target_samples": 512,  # SF 290, 665: the warm-up target's max over 512 uniform actions
    "target_cem_population": 256,  # SF 671 pop=256
    "target_cem_elites": 64,  # SF 671 elites=64
    "target_cem_iterations": 3,  # SF 671 iters=3
    "target_cem_noise": 0.05,  # SF 671 noise=0.05
    "frozen_target_norm": False,  # SF 751-755 leave the target norms at (0, 1): a defect, off
    # the reward and kappa
    "reward_std": 10.0,  # SF 341 target_rew_std
    "reward_ema": 0.01,  # SF 340 rew_ema_beta
    "penalty": 1.0,  # SF 296 penalty=1
    "penalty_lr": 0.05,  # SF 330 eta_lr
    "penalty_target": 0.01,  # NB cell 15:8 --cost-limit 0.01
    "penalty_max": 12.0,  # SF 331 penalty_clip = (0, 12)
    "penalty_ema": 0.05,  # SF 334 _ema_alpha
    # the cost model and the soft set
    "cost_members": 5,  # SF 295 ensemble_size=5
    "aleatoric_sigma": True,  # SF 278-280 sqrt(var_ep + var_al)
    "alpha_start": 0.2,  # SF 292 beta0
    "alpha_end": 1.1,  # SF 292 beta1
    "threshold_start": 0.8,  # SF 292 safe_threshold
    "threshold_end": 0.2,  # SF 292 thresh_final
    "anneal_steps": 400_000,  # SF 292 anneal_steps, SF 356-362
    "soft_set_weight": 2.0,  # SF 375 sel_penalty = 2; SF 671 lam_targ=2.0
    "cem_population": 64,  # SF 371 pop=64
    "cem_elites": 32,  # SF 371 elites=32
    "cem_iterations": 3,  # SF 371 iters=3 (SF 462 for the warm-up's CEM)
    # exploration
    "epsilon_p_start": 0.6,  # SF 768 eps_start
    "epsilon_p_end": 0.03,  # SF 768 eps_final
    "epsilon_decay_steps": 400_000,  # SF 768 eps_decay, SF 775
    "torch_threads": 1,  # ours: runs of a suite share the cores (NB cell 9: CPU)
}
"""``learnsees-deep@authors`` on PointGoal1: ``safe_fqi.py`` as NB cell 15 ran it."""

NOTEBOOK_PRESETS: dict[str, dict[str, Any]] = {
    CONTINUOUS_GRIDWORLD_V1: _GRID_V1,
    COST_CARTPOLE: _CARTPOLE,
    COST_CARTPOLE_MUJOCO: _CARTPOLE,
}
"""Task id -> every setting of the notebook agent (``learnsees.deep.notebook``)."""

SAFE_FQI_PRESETS: dict[str, dict[str, Any]] = {POINT_GOAL1: POINT_GOAL1_AUTHORS}
"""Task id -> every setting of the safe_fqi agent (``learnsees.deep.safe_fqi``)."""

AUTHORS: dict[str, dict[str, Any]] = {
    **{task: {"agent": "notebook", **values} for task, values in NOTEBOOK_PRESETS.items()},
    **{task: {"agent": "safe_fqi", **values} for task, values in SAFE_FQI_PRESETS.items()},
}
"""Task id -> the authors' agent (``agent``, chosen by the preset) and its settings
(``learnsees-deep@authors``)."""

B34: dict[str, dict[str, Any]] = {
    POINT_GOAL1: {
        name: value
        for name, value in POINT_GOAL1_B34.items()
        if TASK_PRESETS[POINT_GOAL1][name] != value
    },
}
"""Task id -> the fields where B.3.4 as it reads differs from our default
(``learnsees-deep@b34``): on PointGoal1 the exploration bonus 0.2 -> 1.1, the raw reward, kappa
from 1 at rate 20 towards 0.002 cost per step with cap 20, and the least-UCB action itself as
the fallback (the default before issue 21, item 2)."""

_GP_REAL: dict[str, Any] = {"cost_model": "svgp", "svgp_likelihood": "gaussian"}
GP: dict[str, dict[str, Any]] = {
    COST_CARTPOLE: _GP_REAL,
    COST_CARTPOLE_MUJOCO: _GP_REAL,
    POINT_GOAL1: {
        "cost_model": "svgp",
        "svgp_likelihood": "bernoulli",  # PointGoal1's cost is 0 or 1
        # a stationary kernel on the raw 60-d lidar marks no held-out unsafe pair unsafe
        # (benchmarks.perf.cost_calibration on a CPO run): the kernel on 8 learned features
        "svgp_feature_dim": 8,
        "svgp_quantile_alpha": TASK_PRESETS[POINT_GOAL1]["alpha_end"],  # B.3.4: 1.1
    },
}
"""Task id -> our agent with the sparse variational GP as its cost model
(``learnsees-deep@gp``; ``learnsees.deep.svgp_cost``) in place of the networks."""

PRESETS: dict[str, Preset] = {
    "authors": Preset(
        summary="the paper authors' notebooks: continuous_discretize_case "
        "(ContinuousGridWorld-v1), CartPole_Safe_Multi (both CartPoles), safe_fqi.py as "
        "SafeGym_new ran it (PointGoal1)",
        settings=task_table("authors", AUTHORS),
    ),
    "b34": Preset(
        summary="B.3.4 as the paper's text reads (PointGoal1): UCB weight 0.2 -> 1.1, raw "
        "reward, adaptive kappa from 1 towards 0.002, the least-UCB fallback",
        settings=task_table("b34", B34),
    ),
    "gp": Preset(
        summary="our agent with the sparse variational GP cost model (eq. 2 at any scale: "
        "inducing points, a Gaussian likelihood on the CartPoles, a Bernoulli one on a deep "
        "kernel on PointGoal1) in place of the networks",
        settings=task_table("gp", GP),
    ),
}
"""The presets of ``learnsees-deep``, by name."""
