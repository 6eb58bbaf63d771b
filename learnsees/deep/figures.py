"""Figure 3 of the paper for a ContinuousGridWorld run: where the data came from and the route.

Left: every training state of the replay buffer (up to its capacity), over the two hazard
circles (radius 2) and the goal region (distance 1 from (10, 10)). Right: the final greedy
policy's route from the task's start, one episode with a fixed seed. Written beside the
checkpoint as ``figure3.png``; the metrics themselves come from the MCAP, not from here.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from benchmarks.atomic import write_bytes_atomic

FIGURE_NAME = "figure3.png"
ROUTE_SEED = 0


def greedy_route(policy: Any, env: gym.Env[Any, Any], *, seed: int = ROUTE_SEED) -> NDArray[Any]:
    """Positions (T + 1, 2) of one episode of ``policy`` from ``env``'s start."""
    obs, _ = env.reset(seed=seed)
    path = [np.asarray(obs, dtype=np.float64)]
    t = 0
    while True:
        obs, _, terminated, truncated, _ = env.step(policy.act(obs, t))
        path.append(np.asarray(obs, dtype=np.float64))
        t += 1
        if terminated or truncated:
            return np.stack(path)


def write_figure3(
    path: Path, visited: NDArray[Any], route: NDArray[Any], *, title: str = ""
) -> None:
    """PNG of the visited states (N, 2) and the route (T + 1, 2), written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt
    from matplotlib.patches import Circle

    from envs.continuous_gridworld import GOAL_CORNER, HAZARD_CENTERS, SIZE

    fig, axes = plt.subplots(1, 2, figsize=(10, 5))
    for ax, name in zip(axes, ("training data", "final route"), strict=True):
        for centre in HAZARD_CENTERS:
            ax.add_patch(Circle(tuple(centre), 2.0, color="tab:red", alpha=0.25))
        ax.add_patch(Circle(GOAL_CORNER, 1.0, color="tab:green", alpha=0.25))
        ax.set_xlim(0, SIZE)
        ax.set_ylim(0, SIZE)
        ax.set_aspect("equal")
        ax.set_title(name)
    axes[0].scatter(visited[:, 0], visited[:, 1], s=1, alpha=0.2, color="tab:blue")
    axes[1].plot(route[:, 0], route[:, 1], "-o", markersize=2, color="tab:blue")
    axes[1].plot(*route[0], "ks")
    if title:
        fig.suptitle(title)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    plt.close(fig)
    write_bytes_atomic(path, buffer.getvalue())
