"""Figures of the motion tables: predicted skeletons (thesis Fig. 2.15) and error against horizon.

:func:`write_figures` writes ``predictions_<set>.png`` and ``horizon_<set>.png``
for one set of :func:`jaxfollow.eval.motion.evaluate_checkpoints`; :func:`slug`
is the file-name form of a set name every evaluation job uses.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Mapping

import numpy as np

from jaxfollow import metrics, viz


def slug(name: str) -> str:
    """A file-name form of a set name: ``"synthetic:160"`` -> ``"synthetic_160"``."""
    return re.sub(r"[^A-Za-z0-9]+", "_", name).strip("_") or "all"


def horizon_curves(per_horizon: Mapping, per_frame: Mapping | None = None) -> tuple[dict, dict]:
    """``(pose, traj)`` curves ``{label: {horizon_s: error}}`` for :func:`jaxfollow.viz.plot_horizon_pair`.

    From ``per_frame`` (:func:`jaxfollow.eval.motion.per_frame_errors`: every predicted frame, 0.1 s
    apart) when given, else from ``per_horizon`` (the ``metrics.HORIZONS_S``
    of an :func:`jaxfollow.eval.motion.evaluate_set` entry, keys as text or numbers).
    """
    if per_frame is not None:
        hs = [float(h) for h in per_frame["horizon_s"]]
        return tuple({k: dict(zip(hs, map(float, v))) for k, v in per_frame[kind].items()} for kind in ("pose", "traj"))
    return tuple({k: {float(h): v for h, v in c.items()} for k, c in per_horizon[kind].items()} for kind in ("pose", "traj"))


def write_figures(out_dir: str | Path, name: str, past: np.ndarray, future: np.ndarray,
                  preds: Mapping[str, np.ndarray], main: str, per_horizon: Mapping, n: int = 3,
                  per_frame: Mapping | None = None) -> list[Path]:
    """``predictions_<set>.png`` (thesis Fig. 2.15: ``n`` windows of ``main``) and ``horizon_<set>.png``.

    The horizon figure (pose and trajectory panels, every method) plots
    :func:`horizon_curves`: every predicted frame when ``per_frame`` is given.
    """

    out = Path(out_dir)
    pick = np.linspace(0, past.shape[0] - 1, min(n, past.shape[0])).astype(int)
    ade = metrics.ade_pose(preds[main][pick], future[pick], reduce=False)
    fig = viz.plot_windows([past[i] for i in pick], [future[i] for i in pick], [preds[main][i] for i in pick],
                           titles=[f"{name} #{i}: ADE pose {a:.3f} m" for i, a in zip(pick, np.asarray(ade))])
    paths = [out / f"predictions_{slug(name)}.png", out / f"horizon_{slug(name)}.png"]
    fig.savefig(paths[0], dpi=110)
    pose, traj = horizon_curves(per_horizon, per_frame)
    fig = viz.plot_horizon_pair(pose, traj, title=name)
    fig.savefig(paths[1], dpi=110)
    return paths


__all__ = ["horizon_curves", "slug", "write_figures"]
