"""Plots of follow-ahead episodes: robot (arrows) and person (triangles) paths, like thesis Fig. 3.8 / 3.10,
and, for a policy that predicts the person, the predicted hip paths (Fig. 3.11-3.13).

Built with matplotlib's object API (``matplotlib.figure.Figure``): no pyplot,
no backend chosen or switched.
"""

from __future__ import annotations

import math
import os

import numpy as np
from matplotlib.figure import Figure


def plot_episode(ax, robot: np.ndarray, person: np.ndarray, n: int | None = None, every: int = 3, title: str = "",
                 pred: np.ndarray | None = None, pred_every: int = 6):
    """Draw one episode on ``ax``.

    Args:
      robot: ``(T + 1, >= 3)`` robot states (x, y m, theta rad, ...).
      person: ``(T + 1, >= 3)`` person states (x, y m, heading rad, ...).
      n: number of steps that happened (the rest is not drawn); ``None`` = all.
      every: draw a marker every ``every`` steps.
      title: axis title.
      pred: optional ``(T, H, 2)`` person positions predicted at each step (world, m; a rollout's
        ``pred``), drawn every ``pred_every`` steps from the person's position then (green dashes).
    """
    robot, person = np.asarray(robot), np.asarray(person)
    if robot.ndim != 2 or person.ndim != 2 or robot.shape[1] < 3 or person.shape[1] < 3:
        raise ValueError(f"plot_episode: expected (T, >=3) robot and person states, got {robot.shape}, {person.shape}")
    k = robot.shape[0] if n is None else int(n) + 1
    r, p = robot[:k], person[:k]
    ax.plot(p[:, 0], p[:, 1], "-", color="tab:orange", lw=1, alpha=0.6)
    ax.plot(r[:, 0], r[:, 1], "-", color="tab:blue", lw=1, alpha=0.6)
    idx = np.arange(0, k, max(int(every), 1))
    for i in idx:  # person: triangles pointing along the heading
        ax.plot(p[i, 0], p[i, 1], marker=(3, 0, math.degrees(p[i, 2]) - 90.0), ms=7, color="tab:orange", alpha=0.4 + 0.6 * i / max(k - 1, 1), ls="none")
    ax.quiver(r[idx, 0], r[idx, 1], np.cos(r[idx, 2]), np.sin(r[idx, 2]), color="tab:blue", angles="xy",
              scale_units="xy", scale=3.0, width=0.006, alpha=0.9)
    if pred is not None:
        pr = np.asarray(pred)
        if pr.ndim != 3 or pr.shape[-1] != 2:
            raise ValueError(f"plot_episode: pred must be (T, H, 2) positions, got {pr.shape}")
        for i in range(0, min(k - 1, pr.shape[0]), max(int(pred_every), 1)):
            path = np.concatenate([p[i : i + 1, :2], pr[i]], 0)
            ax.plot(path[:, 0], path[:, 1], "--", color="tab:green", lw=0.9, alpha=0.8)
    ax.plot(r[0, 0], r[0, 1], "o", color="tab:blue", ms=4)
    ax.plot(p[0, 0], p[0, 1], "o", color="tab:orange", ms=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title, fontsize=8)
    ax.tick_params(labelsize=6)


def plot_rollouts(rollouts: dict, path: str, episode: int = 0, cols: int = 3, suptitle: str = "") -> str:
    """One panel per setting from ``evaluate(..., return_rollouts=True)``'s rollouts; saves ``path`` (PNG).

    Returns the path written.
    """
    if not rollouts:
        raise ValueError("plot_rollouts: no rollouts")
    names = list(rollouts)
    cols = min(cols, len(names))
    rows = int(math.ceil(len(names) / cols))
    fig = Figure(figsize=(3.2 * cols, 3.0 * rows))
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax, name in zip(axes.flat, names):
        ro = rollouts[name]
        n = int(np.asarray(ro["valid"])[episode].sum())
        pred = ro["pred"][episode] if "pred" in ro else None
        plot_episode(ax, ro["robot"][episode], ro["person"][episode], n=n, title=name, pred=pred)
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    if suptitle:
        legend = "robot: arrows, person: triangles" + (", predicted: green dashes" if "pred" in rollouts[names[0]] else "")
        fig.suptitle(f"{suptitle}  ({legend})", fontsize=9)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=110)
    return path
