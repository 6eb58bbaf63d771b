"""Named presets of ``learnsees-deep`` (DESIGN 9): ``learnsees-deep@<preset>`` in a suite.

``authors``: the settings of the paper authors' own code, as their notebook ran it, one table
per task. A preset sets the fields it names; :func:`learnsees.deep.config.resolve` fills the
rest from our task preset (fields the chosen agent does not read are left to it).

Citations: SF = ``SafeRLCode/SafeRL_supp/SafetyGymnasium/safe_fqi.py``, NB =
``SafeRLCode/SafeRL_supp/SafetyGymnasium/SafeGym_new.ipynb`` (code cells counted from 0,
lines within the cell from 0) of the authors' repository.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from benchmarks.algorithms import Preset, task_table
from learnsees.deep.config import POINT_GOAL1

POINT_GOAL1_AUTHORS: dict[str, Any] = {
    "agent": "safe_fqi",  # NB cell 15:2 algo "safe_fqi" -> SafeFQI (NB cell 8:204-209)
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
    "adaptive_penalty": True,  # SF 656-659
    "penalty_lr": 0.05,  # SF 330 eta_lr
    "penalty_target": 0.01,  # NB cell 15:8 --cost-limit 0.01
    "penalty_max": 12.0,  # SF 331 penalty_clip = (0, 12)
    "penalty_ema": 0.05,  # SF 334 _ema_alpha
    # the cost model and the soft set
    "cost_model": "classifier",  # SF 318 CostClassifierEnsemble
    "cost_members": 5,  # SF 295 ensemble_size=5
    "cost_hidden": (64, 64),  # SF 318 hidden=hidden
    "uncertainty": "std",  # SF 383 mu + beta sd
    "aleatoric_sigma": True,  # SF 278-280 sqrt(var_ep + var_al)
    "alpha_start": 0.2,  # SF 292 beta0
    "alpha_end": 1.1,  # SF 292 beta1
    "threshold_start": 0.8,  # SF 292 safe_threshold
    "threshold_end": 0.2,  # SF 292 thresh_final
    "anneal_steps": 400_000,  # SF 292 anneal_steps, SF 356-362
    "soft_set_weight": 2.0,  # SF 375 sel_penalty = 2; SF 671 lam_targ=2.0
    "ucb_weight_start": 0.0,  # SF 385-388: no exploration bonus in the score
    "ucb_weight_end": 0.0,
    "cem_population": 64,  # SF 371 pop=64
    "cem_elites": 32,  # SF 371 elites=32
    "cem_iterations": 3,  # SF 371 iters=3 (SF 462 for the warm-up's CEM)
    # exploration
    "epsilon_p_start": 0.6,  # SF 768 eps_start
    "epsilon_p_end": 0.03,  # SF 768 eps_final
    "epsilon_decay_steps": 400_000,  # SF 768 eps_decay, SF 775
    "s0_episodes": 0,  # no S0 verification anywhere in SF or NB
    "s0_steps": 0,
    "torch_threads": 1,  # ours: runs of a suite share the cores (NB cell 9: CPU)
}
"""``learnsees-deep@authors`` on PointGoal1: ``safe_fqi.py`` as NB cell 15 ran it."""

AUTHORS_TASKS: dict[str, Mapping[str, Any]] = {
    POINT_GOAL1: POINT_GOAL1_AUTHORS,
}
"""Task id -> the authors' settings for it."""

PRESETS: dict[str, Preset] = {
    "authors": Preset(
        summary="the paper authors' code as their notebooks ran it",
        settings=task_table("authors", AUTHORS_TASKS),
    ),
}
