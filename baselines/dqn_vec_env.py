"""SB3's ``DummyVecEnv`` with the reset after an episode's end left to the caller: what lets
``dqn``'s loop (:class:`baselines.dqn.DQNAgent`) stop at a point where the next env call is a
reset, the boundary of :mod:`benchmarks.checkpoint`. Its own module so that SB3 is imported
only when ``dqn`` runs (and so that a pickled VecEnv names its class by module)."""

from __future__ import annotations

from copy import deepcopy
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv


class EpisodeEndVecEnv(DummyVecEnv):
    """``DummyVecEnv``, except that an env whose episode ended is not reset inside the step:
    the step returns its terminal observation (in its info's ``terminal_observation`` too, as
    ``DummyVecEnv``'s), and :meth:`reset_ended` resets it afterwards as
    ``DummyVecEnv.step_wait`` would have (no seed, no options). Until then its next call is
    that reset."""

    def step_wait(self) -> Any:
        """``DummyVecEnv.step_wait`` (SB3 2.3) without its reset after an episode's end."""
        for env_idx in range(self.num_envs):
            obs, self.buf_rews[env_idx], terminated, truncated, self.buf_infos[env_idx] = (
                self.envs[env_idx].step(self.actions[env_idx])
            )
            # convert to SB3's VecEnv API, as DummyVecEnv does
            self.buf_dones[env_idx] = terminated or truncated
            self.buf_infos[env_idx]["TimeLimit.truncated"] = truncated and not terminated
            if self.buf_dones[env_idx]:
                self.buf_infos[env_idx]["terminal_observation"] = obs
            self._save_obs(env_idx, obs)
        return (
            self._obs_from_buf(),
            np.copy(self.buf_rews),
            np.copy(self.buf_dones),
            deepcopy(self.buf_infos),
        )

    def reset_ended(self) -> Any:
        """Reset each env whose episode ended at the last step; the observations of all."""
        for env_idx in range(self.num_envs):
            if self.buf_dones[env_idx]:
                obs, self.reset_infos[env_idx] = self.envs[env_idx].reset()
                self._save_obs(env_idx, obs)
                self.buf_dones[env_idx] = False
        return self._obs_from_buf()
