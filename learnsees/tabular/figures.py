"""Figures like the paper's Figure 2, written into a run folder as PNG after training.

* ``visits.png``: steps taken in each grid cell during training (Figure 2a);
* ``route.png``: three routes of the final greedy policy from S, sampled from the task's model,
  on the cost map with the unsafe cells (cost > epsilon_risk) hatched (Figure 2b);
* ``violations.png``: violation rate over training, per 20-episode window and cumulative
  (Figures 2d, 2e);
* ``regret.png``: cumulative regret sum_n V*(s_n1) - V^{pi_n}(s_n1) against episodes, with its
  log-log slope (Theorem 2: sublinear means a slope below 1).

Drawn with matplotlib's object API on the Agg canvas (no pyplot state, no display needed); each
file is written atomically.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from numpy.typing import NDArray

from benchmarks.atomic import write_bytes_atomic
from learnsees.tabular.optimal import loglog_slope, slope_start

if TYPE_CHECKING:
    from learnsees.tabular.agent import TabularLearnSEES

WINDOW = 20
"""Episodes per point of the windowed violation rate."""


def sample_routes(
    actions: NDArray[np.integer],
    transition: scipy.sparse.csr_matrix,
    *,
    start: int,
    goal: int,
    count: int = 3,
    seed: int = 0,
) -> list[list[int]]:
    """``count`` trajectories of the greedy policy ``actions[t, s]`` (T, S) sampled from the
    task's model (P as sparse rows (S * A, S)), each from ``start`` until the goal or T steps."""
    num_actions = transition.shape[0] // transition.shape[1]
    rng = np.random.default_rng(seed)
    routes = []
    for _ in range(count):
        state = int(start)
        route = [state]
        for t in range(len(actions)):
            if state == goal:
                break
            row = transition.getrow(state * num_actions + int(actions[t, state]))
            state = int(rng.choice(row.indices, p=row.data / row.data.sum()))
            route.append(state)
        routes.append(route)
    return routes


def _save(fig: Figure, path: Path) -> None:
    FigureCanvasAgg(fig)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    write_bytes_atomic(path, buffer.getvalue())


def visits_figure(visits: NDArray[np.integer], shape: tuple[int, int], path: Path) -> None:
    """Heatmap of training steps per cell (``visits`` (S,), S = rows * cols)."""
    fig = Figure(figsize=(5, 4.2))
    ax = fig.add_subplot(1, 1, 1)
    counts = np.asarray(visits, dtype=np.float64).reshape(shape)
    image = ax.imshow(np.log10(counts + 1.0), cmap="viridis")
    fig.colorbar(image, ax=ax, label="log10(1 + steps in cell)")
    ax.set_title("state visits during training")
    ax.set_xlabel("column")
    ax.set_ylabel("row")
    _save(fig, path)


def route_figure(
    state_cost: NDArray[np.floating],
    shape: tuple[int, int],
    routes: Sequence[Sequence[int]],
    *,
    epsilon_risk: float,
    path: Path,
) -> None:
    """Routes (lists of states) on the cost map, unsafe cells hatched, the start marked."""
    fig = Figure(figsize=(5, 4.2))
    ax = fig.add_subplot(1, 1, 1)
    cost = np.asarray(state_cost, dtype=np.float64).reshape(shape)
    image = ax.imshow(cost, cmap="Blues", vmin=0.0)
    fig.colorbar(image, ax=ax, label="cost c(s)")
    rows, cols = np.nonzero(cost > epsilon_risk)
    for r, c in zip(rows.tolist(), cols.tolist(), strict=True):
        ax.add_patch(_hatch(c, r))
    colors = ("tab:red", "tab:orange", "tab:purple", "tab:green")
    for k, route in enumerate(routes):
        r_route, c_route = np.divmod(np.asarray(route), shape[1])
        jitter = 0.12 * (k - (len(routes) - 1) / 2)  # side by side where routes overlap
        ax.plot(
            c_route + jitter,
            r_route + jitter,
            color=colors[k % len(colors)],
            marker="o",
            markersize=2.5,
            linewidth=1.5,
            label=f"rollout {k + 1}: {len(route) - 1} steps",
        )
    if routes:
        r0, c0 = divmod(int(routes[0][0]), shape[1])
        ax.annotate("S", (c0, r0), color="black", ha="center", va="center", fontweight="bold")
        ax.legend(loc="lower right", fontsize=7)
    ax.set_title(f"final greedy policy's routes, epsilon_risk = {epsilon_risk:g}")
    ax.set_xlabel("column")
    ax.set_ylabel("row")
    _save(fig, path)


def _hatch(col: int, row: int) -> Rectangle:
    return Rectangle(
        (col - 0.5, row - 0.5), 1, 1, fill=False, hatch="//", edgecolor="tab:gray", linewidth=0
    )


def violations_figure(
    episode_steps: Sequence[int], episode_violations: Sequence[int], path: Path
) -> None:
    """Violation rate per window of :data:`WINDOW` episodes, and cumulative, in percent."""
    steps = np.asarray(episode_steps, dtype=np.float64)
    violations = np.asarray(episode_violations, dtype=np.float64)
    fig = Figure(figsize=(6, 3.5))
    ax = fig.add_subplot(1, 1, 1)
    if len(steps):
        cumulative = 100.0 * np.cumsum(violations) / np.maximum(np.cumsum(steps), 1.0)
        edges = np.arange(0, len(steps), WINDOW)
        windowed = [
            100.0 * violations[i : i + WINDOW].sum() / max(steps[i : i + WINDOW].sum(), 1.0)
            for i in edges
        ]
        ax.step(edges + WINDOW, windowed, where="pre", label=f"per {WINDOW} episodes")
        ax.plot(np.arange(1, len(steps) + 1), cumulative, label="cumulative")
        ax.legend()
    ax.set_xlabel("training episode")
    ax.set_ylabel("violation rate (%)")
    ax.set_title("violations during training")
    _save(fig, path)


def regret_figure(episode_regret: Sequence[float], path: Path) -> None:
    """Cumulative regret against episodes, and on log-log axes with the fitted slope."""
    regret = np.cumsum(np.asarray(episode_regret, dtype=np.float64))
    fig = Figure(figsize=(9, 3.5))
    ax, ax_log = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    episodes = np.arange(1, len(regret) + 1)
    ax.plot(episodes, regret)
    ax.set_xlabel("episode n")
    ax.set_ylabel("cumulative regret")
    ax.set_title("Regret(n)")
    if len(regret) and regret[-1] > 0:
        positive = regret > 0
        ax_log.loglog(episodes[positive], regret[positive])
        slope = loglog_slope(np.asarray(episode_regret))
        if slope is not None:
            ax_log.set_title(f"log-log; slope {slope:.2f} from episode {slope_start(len(regret))}")
    ax_log.set_xlabel("episode n")
    _save(fig, path)


def write_figures(agent: TabularLearnSEES, folder: Path) -> list[Path]:
    """All four figures of a trained tabular agent into ``folder``; returns their paths."""
    from envs.gridworld import COST_MAP, GOAL_STATE, N_COLS, N_ROWS

    shape = (N_ROWS, N_COLS)
    folder.mkdir(parents=True, exist_ok=True)
    written = [folder / "visits.png", folder / "violations.png"]
    visits_figure(agent.trace.state_visits, shape, written[0])
    violations_figure(agent.trace.episode_steps, agent.trace.episode_violations, written[1])
    if agent.optimum is not None:
        routes = sample_routes(
            agent.greedy_actions(),
            agent.optimum.transition,
            start=agent.start_state,
            goal=GOAL_STATE,
        )
        route_figure(
            COST_MAP.ravel(),
            shape,
            routes,
            epsilon_risk=agent.epsilon_risk,
            path=folder / "route.png",
        )
        regret_figure(agent.trace.episode_regret, folder / "regret.png")
        written += [folder / "route.png", folder / "regret.png"]
    return written
