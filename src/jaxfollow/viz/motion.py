"""Skeleton and motion figures (thesis Fig. 2.15 style).

Functions return a ``matplotlib.figure.Figure`` built with matplotlib's
object API (no pyplot, no backend chosen or switched: ``fig.savefig(path)``
renders to a file whatever matplotlib's backend); saving is the caller's
choice, so nothing here writes files unasked.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from matplotlib.figure import Figure

from jaxfollow import skeleton

#: Colours of the thesis figures: observed blue, prediction red, truth green.
COLORS = {"observed": "tab:blue", "prediction": "tab:red", "truth": "tab:green"}


def draw_skeleton(ax, joints: np.ndarray, color: str = "k", alpha: float = 1.0, lw: float = 1.5) -> None:
    """Draw one pose ``(17, 3)`` on a 3D axis; left limbs dashed-lighter to tell sides apart."""
    left = set(skeleton.LEFT_JOINTS)
    for child, parent in skeleton.BONES:
        seg = joints[[parent, child]]
        ls = "-" if child not in left else (0, (3, 1))
        ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color=color, alpha=alpha, lw=lw, ls=ls)


def _equal_axes(ax, pts: np.ndarray) -> None:
    lo, hi = pts.reshape(-1, 3).min(0), pts.reshape(-1, 3).max(0)
    c, r = (lo + hi) / 2, max((hi - lo).max() / 2, 0.5)
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(max(0.0, c[2] - r), c[2] + r)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")


def plot_motion(
    ax,
    past: np.ndarray,
    future: np.ndarray | None = None,
    prediction: np.ndarray | None = None,
    every: int = 4,
    title: str = "",
) -> None:
    """One window on a 3D axis: observed skeletons blue, truth green, prediction red, hip paths dashed black.

    Args:
      past: ``(P, 17, 3)``; future, prediction: ``(F, 17, 3)`` or None.
      every: draw every k-th future frame (all observed frames are drawn).
    """
    pts = [past]
    for t in range(past.shape[0]):
        draw_skeleton(ax, past[t], COLORS["observed"], alpha=0.3 + 0.7 * (t + 1) / past.shape[0])
    for seq, key in ((future, "truth"), (prediction, "prediction")):
        if seq is None:
            continue
        pts.append(seq)
        for t in range(every - 1, seq.shape[0], every):
            draw_skeleton(ax, seq[t], COLORS[key], alpha=0.35 + 0.65 * (t + 1) / seq.shape[0])
        hip = np.concatenate([past[-1:, skeleton.ROOT], seq[:, skeleton.ROOT]])
        ax.plot(hip[:, 0], hip[:, 1], hip[:, 2], "k--", lw=1.0)
    hip = past[:, skeleton.ROOT]
    ax.plot(hip[:, 0], hip[:, 1], hip[:, 2], "k--", lw=1.0)
    _equal_axes(ax, np.concatenate([p.reshape(-1, 3) for p in pts]))
    if title:
        ax.set_title(title, fontsize=9)


def plot_windows(
    pasts: Sequence[np.ndarray],
    futures: Sequence[np.ndarray | None],
    predictions: Sequence[np.ndarray | None] | None = None,
    titles: Sequence[str] | None = None,
    every: int = 4,
):
    """A row of windows (thesis Fig. 2.15): each panel one observed + future (+ prediction) sequence."""
    n = len(pasts)
    fig = Figure(figsize=(4.2 * n, 4.4))
    for i in range(n):
        ax = fig.add_subplot(1, n, i + 1, projection="3d")
        pred = predictions[i] if predictions is not None else None
        plot_motion(ax, pasts[i], futures[i], pred, every=every, title=titles[i] if titles else "")
        ax.view_init(elev=18, azim=-60)
    fig.tight_layout()
    return fig


def plot_clips(clips, seconds: float = 3.0, every: int = 5, cols: int = 4):
    """Skeletons of the first ``seconds`` of each clip, every k-th frame, with the hip path."""
    n = len(clips)
    rows = int(np.ceil(n / cols))
    fig = Figure(figsize=(4.0 * min(n, cols), 4.0 * rows))
    for i, clip in enumerate(clips):
        ax = fig.add_subplot(rows, min(n, cols), i + 1, projection="3d")
        j = clip.joints[: max(2, int(seconds * clip.fps))]
        for t in range(0, j.shape[0], every):
            draw_skeleton(ax, j[t], "tab:blue", alpha=0.3 + 0.7 * (t + 1) / j.shape[0])
        ax.plot(j[:, 0, 0], j[:, 0, 1], j[:, 0, 2], "k--", lw=1.0)
        _equal_axes(ax, j)
        ax.set_title(clip.name, fontsize=8)
        ax.view_init(elev=18, azim=-60)
    fig.tight_layout()
    return fig


def _figure_and_axis(ax, figsize: tuple[float, float]):
    """``(ax.figure, ax)``, or a new one-axis ``Figure`` of ``figsize`` (inches) when ``ax`` is None."""
    if ax is not None:
        return ax.figure, ax
    fig = Figure(figsize=figsize)
    return fig, fig.add_subplot()


def plot_hip_paths(clips, ax=None, max_clips: int = 24):
    """Top view (x, y) of the hip paths of several clips."""
    fig, ax = _figure_and_axis(ax, (5, 5))
    for clip in clips[:max_clips]:
        xy = clip.joints[:, skeleton.ROOT, :2]
        ax.plot(xy[:, 0] - xy[0, 0], xy[:, 1] - xy[0, 1], lw=1, label=clip.action or clip.name)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, from start)")
    ax.set_ylabel("y (m, from start)")
    ax.grid(alpha=0.3)
    return fig


def plot_horizon_curves(curves: dict[str, dict[float, float]], ylabel: str = "error (m)", ax=None):
    """Error against prediction horizon, one line per method."""
    fig, ax = _figure_and_axis(ax, (5, 3.5))
    for name, curve in curves.items():
        hs = sorted(curve)
        ax.plot(hs, [curve[h] for h in hs], marker="o", ms=3, label=name)
    ax.set_xlabel("horizon (s)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def plot_horizon_pair(pose: dict[str, dict[float, float]], traj: dict[str, dict[float, float]], title: str = ""):
    """Two panels of :func:`plot_horizon_curves`: pose error (48-D, m) and hip trajectory error (m)."""
    fig = Figure(figsize=(10, 3.6))
    axes = fig.subplots(1, 2)
    plot_horizon_curves(pose, ylabel="pose error (m, 48-D)", ax=axes[0])
    plot_horizon_curves(traj, ylabel="hip trajectory error (m)", ax=axes[1])
    axes[0].set_title(f"{title}: pose" if title else "pose")
    axes[1].set_title(f"{title}: trajectory" if title else "trajectory")
    fig.tight_layout()
    return fig


def plot_end_poses(pasts: Sequence[np.ndarray], futures: Sequence[np.ndarray], samples: Sequence[np.ndarray],
                   titles: Sequence[str] | None = None, spacing: float = 0.8):
    """The N predicted end poses of a few windows beside the true one (thesis Fig. 2.11).

    One 3D panel per window: the last observed pose (blue), the true final
    pose (green) and the final pose of each of the ``N`` samples (red), all
    hip-relative and set side by side ``spacing`` metres apart along x.

    Args:
      pasts: per window ``(P, 17, 3)``; futures ``(F, 17, 3)``; samples ``(N, F, 17, 3)`` (metres).
    """
    n = len(pasts)
    fig = Figure(figsize=(min(4.0 + 1.2 * max(s.shape[0] for s in samples), 16.0), 3.6 * n))
    for i in range(n):
        ax = fig.add_subplot(n, 1, i + 1, projection="3d")
        poses = [(pasts[i][-1], COLORS["observed"]), (futures[i][-1], COLORS["truth"])]
        poses += [(s[-1], COLORS["prediction"]) for s in samples[i]]
        pts = []
        for k, (pose, color) in enumerate(poses):
            rel = pose - pose[skeleton.ROOT] * np.array([1.0, 1.0, 0.0])  # hip over (k·spacing, 0), height kept
            rel = rel + np.array([k * spacing, 0.0, 0.0])
            draw_skeleton(ax, rel, color)
            pts.append(rel)
        pts = np.stack(pts)
        lo, hi = pts.reshape(-1, 3).min(0), pts.reshape(-1, 3).max(0)
        ax.set_xlim(lo[0] - 0.2, hi[0] + 0.2)
        ax.set_ylim(-1.0, 1.0)
        ax.set_zlim(min(0.0, lo[2]), max(2.0, hi[2]))
        ax.set_box_aspect((hi[0] - lo[0] + 0.4, 2.0, max(2.0, hi[2]) - min(0.0, lo[2])))  # metres on every axis
        ax.set_xlabel("x (m)")
        ax.set_zlabel("z (m)")
        ax.set_yticks([])
        ax.view_init(elev=10, azim=-90)
        ax.set_title((titles[i] + ": " if titles else "") + "observed last, true end, then the N predicted end poses",
                     fontsize=9)
    fig.tight_layout()
    return fig


def plot_sample_paths(pasts: Sequence[np.ndarray], futures: Sequence[np.ndarray], samples: Sequence[np.ndarray],
                      titles: Sequence[str] | None = None, cols: int = 3):
    """Top view of the N predicted hip paths of a few windows over the ground plane (x, y).

    Observed hips blue, the true future green, each sample a thin red line
    starting at the last observed hip.  ``pasts`` ``(P, 17, 3)``, ``futures``
    ``(F, 17, 3)``, ``samples`` ``(N, F, 17, 3)`` per window (metres).
    """
    n = len(pasts)
    cols = min(cols, n)
    rows = int(np.ceil(n / cols))
    fig = Figure(figsize=(4.0 * cols, 4.0 * rows))
    for i in range(n):
        ax = fig.add_subplot(rows, cols, i + 1)
        hip = pasts[i][:, skeleton.ROOT, :2]
        start = hip[-1:]
        for s in samples[i]:
            xy = np.concatenate([start, s[:, skeleton.ROOT, :2]])
            ax.plot(xy[:, 0], xy[:, 1], color=COLORS["prediction"], lw=0.8, alpha=0.7)
        true = np.concatenate([start, futures[i][:, skeleton.ROOT, :2]])
        ax.plot(true[:, 0], true[:, 1], color=COLORS["truth"], lw=2.0, label="truth")
        ax.plot(hip[:, 0], hip[:, 1], color=COLORS["observed"], lw=2.0, marker="o", ms=3, label="observed")
        ax.plot([], [], color=COLORS["prediction"], lw=0.8, label=f"{len(samples[i])} samples")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        if titles:
            ax.set_title(titles[i], fontsize=9)
    fig.tight_layout()
    return fig
