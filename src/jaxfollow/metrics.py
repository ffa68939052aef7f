"""Motion prediction metrics, in metres (thesis §2.2.3, §2.3.2.5; prediction notes).

All functions take world joints ``(..., T, 17, 3)`` and work on numpy or jax
arrays.  Sample axes (best-of-N, APD) sit right before time:
``(..., N, T, 17, 3)``.

Definitions (``p`` prediction, ``g`` ground truth, frames ``t = 1..T``,
pose ``P(x) = x[1:17] - x[0]`` the 16 hip-relative joints flattened to 48-D,
hip ``H(x) = x[0]``):

* ``ade_pose = mean_t || P(p_t) - P(g_t) ||_2`` — the norm of the whole 48-D
  pose error per frame, as DLow's code and the thesis tables (not the
  per-joint mean).
* ``fde_pose = || P(p_T) - P(g_T) ||_2``.
* ``ade_traj = mean_t || H(p_t) - H(g_t) ||_2``, ``fde_traj`` at ``t = T``.
* ``mpjpe = mean_t mean_j || p_tj - g_tj ||_2`` over the 16 hip-relative
  joints (``root_relative=True``, the usual pose-prediction MPJPE) or all
  17 world joints (``root_relative=False``).
* best-of-N: the per-window minimum over the N samples, then the mean.
* ``apd = mean_{i != j} || vec(P(s_i)) - vec(P(s_j)) ||_2`` over the N
  flattened pose sequences of one window (DLow's APD), averaged over windows.
* MADE / MFDE: for each window the best-of-N ADE / FDE against every future
  in its multimodal ground-truth set, averaged over that set, then over
  windows.  The set holds the futures of all windows whose last observed
  pose lies within ``threshold`` (48-D Euclidean, 0.5) of this window's.

Every function returns the mean over all leading axes unless
``reduce=False``, which returns one value per window (``(...,)``).
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from jaxfollow import skeleton

#: Horizons (seconds) reported in per-horizon tables at 10 Hz.
HORIZONS_S: tuple[float, ...] = (0.1, 0.2, 0.4, 0.5, 0.8, 1.0, 1.5, 2.0)


def _xp(x: Any):
    return skeleton._namespace(x)


def _check_pair(pred: Any, true: Any) -> None:
    if pred.shape[-2:] != (skeleton.NUM_JOINTS, 3) or true.shape[-2:] != (skeleton.NUM_JOINTS, 3):
        raise ValueError(
            f"expected (..., T, {skeleton.NUM_JOINTS}, 3) joints, got {tuple(pred.shape)} and {tuple(true.shape)}"
        )
    if pred.shape[-3] != true.shape[-3]:
        raise ValueError(f"prediction has {pred.shape[-3]} frames, ground truth {true.shape[-3]}")


def _pose_flat(x: Any) -> Any:
    _, pose = skeleton.split_hip(x)
    return pose.reshape(pose.shape[:-2] + (skeleton.POSE_DIM,))


def _reduce(values: Any, reduce: bool) -> Any:
    xp = _xp(values)
    return xp.mean(values) if reduce else values


def pose_error_per_frame(pred: Any, true: Any) -> Any:
    """``|| P(pred_t) - P(true_t) ||`` per frame, ``(..., T)`` metres."""
    _check_pair(pred, true)
    xp = _xp(pred)
    return xp.linalg.norm(_pose_flat(pred) - _pose_flat(true), axis=-1)


def traj_error_per_frame(pred: Any, true: Any) -> Any:
    """Hip Euclidean error per frame, ``(..., T)`` metres."""
    _check_pair(pred, true)
    xp = _xp(pred)
    return xp.linalg.norm(pred[..., skeleton.ROOT, :] - true[..., skeleton.ROOT, :], axis=-1)


def ade_pose(pred: Any, true: Any, reduce: bool = True) -> Any:
    """Average pose displacement error (DLow/thesis form), metres."""
    return _reduce(pose_error_per_frame(pred, true).mean(-1), reduce)


def fde_pose(pred: Any, true: Any, reduce: bool = True) -> Any:
    """Final pose displacement error (DLow/thesis form), metres."""
    return _reduce(pose_error_per_frame(pred, true)[..., -1], reduce)


def ade_traj(pred: Any, true: Any, reduce: bool = True) -> Any:
    """Average hip-trajectory displacement error, metres."""
    return _reduce(traj_error_per_frame(pred, true).mean(-1), reduce)


def fde_traj(pred: Any, true: Any, reduce: bool = True) -> Any:
    """Final hip-trajectory displacement error, metres."""
    return _reduce(traj_error_per_frame(pred, true)[..., -1], reduce)


def mpjpe(pred: Any, true: Any, root_relative: bool = True, reduce: bool = True) -> Any:
    """Mean per-joint position error, metres (see module docstring)."""
    _check_pair(pred, true)
    xp = _xp(pred)
    if root_relative:
        _, a = skeleton.split_hip(pred)
        _, b = skeleton.split_hip(true)
    else:
        a, b = pred, true
    return _reduce(xp.linalg.norm(a - b, axis=-1).mean((-1, -2)), reduce)


def best_of_n(
    samples: Any,
    true: Any,
    metric: Callable[..., Any] = ade_pose,
    select: Callable[..., Any] | None = None,
    reduce: bool = True,
) -> Any:
    """Best-of-N: per window the ``metric`` of the best of the N samples.

    Args:
      samples: ``(..., N, T, 17, 3)``.
      true: ``(..., T, 17, 3)``.
      metric: one of the per-window metrics above (called with ``reduce=False``).
      select: the metric that picks the best sample.  ``None`` (default) takes
        the minimum of ``metric`` itself (DLow); thesis §2.2.3 picks the
        sample by pose error and reports the trajectory error of that same
        sample: ``best_of_n(s, g, ade_traj, select=ade_pose)``.
    """
    if samples.ndim != true.ndim + 1:
        raise ValueError(
            f"samples need one more (sample) axis than the ground truth: {tuple(samples.shape)} vs {tuple(true.shape)}"
        )
    per = metric(samples, true[..., None, :, :, :], reduce=False)  # (..., N)
    if select is None:
        return _reduce(per.min(-1), reduce)
    xp = _xp(per)
    best = xp.argmin(select(samples, true[..., None, :, :, :], reduce=False), axis=-1)
    return _reduce(xp.take_along_axis(per, best[..., None], axis=-1)[..., 0], reduce)


def apd(samples: Any, reduce: bool = True) -> Any:
    """Average pairwise distance between N sample pose sequences, metres.

    ``samples`` ``(..., N, T, 17, 3)``, N >= 2.
    """
    n = samples.shape[-4]
    if n < 2:
        raise ValueError(f"APD needs at least 2 samples, got {n}")
    xp = _xp(samples)
    flat = _pose_flat(samples)  # (..., N, T, 48)
    flat = flat.reshape(flat.shape[:-2] + (-1,))  # (..., N, T*48)
    diff = flat[..., :, None, :] - flat[..., None, :, :]
    dist = xp.linalg.norm(diff, axis=-1)  # (..., N, N); diagonal is 0
    per = dist.sum((-1, -2)) / (n * (n - 1))
    return _reduce(per, reduce)


def multimodal_ground_truth(past: Any, threshold: float = 0.5) -> list[np.ndarray]:
    """Indices of the windows whose last observed pose is within ``threshold`` of each window's.

    Args:
      past: ``(W, P, 17, 3)`` observed joints of the test windows.
      threshold: 48-D Euclidean distance on the hip-relative last pose, metres.
    Returns:
      a list of W index arrays (each contains the window itself).
    """
    last = np.asarray(_pose_flat(np.asarray(past)[:, -1]))  # (W, 48)
    sq = (last**2).sum(-1)
    d2 = np.maximum(sq[:, None] + sq[None, :] - 2.0 * last @ last.T, 0.0)
    close = d2 <= threshold**2
    np.fill_diagonal(close, True)
    return [np.nonzero(row)[0] for row in close]


def _multimodal(samples: Any, future: Any, groups: list[np.ndarray], final: bool) -> float:
    samples = np.asarray(samples)
    future = np.asarray(future)
    if samples.shape[0] != future.shape[0] or len(groups) != future.shape[0]:
        raise ValueError("samples, future and groups must cover the same windows")
    err = []
    for w, idx in enumerate(groups):
        per_frame = pose_error_per_frame(samples[w][None], future[idx][:, None])  # (G, N, T)
        val = per_frame[..., -1] if final else per_frame.mean(-1)
        err.append(val.min(-1).mean())
    return float(np.mean(err))


def made(samples: Any, future: Any, groups: list[np.ndarray]) -> float:
    """Multimodal ADE: ``samples`` ``(W, N, T, 17, 3)``, test futures ``(W, T, 17, 3)``."""
    return _multimodal(samples, future, groups, final=False)


def mfde(samples: Any, future: Any, groups: list[np.ndarray]) -> float:
    """Multimodal FDE (see :func:`made`)."""
    return _multimodal(samples, future, groups, final=True)


def per_horizon(pred: Any, true: Any, kind: str = "pose", fps: float = 10.0,
                horizons_s: tuple[float, ...] = HORIZONS_S) -> dict[float, float]:
    """Mean error at each horizon (seconds after the last observed frame).

    ``kind`` ``"pose"`` (48-D norm) or ``"traj"`` (hip).  Horizons beyond the
    predicted length are left out.
    """
    if kind == "pose":
        per = pose_error_per_frame(pred, true)
    elif kind == "traj":
        per = traj_error_per_frame(pred, true)
    else:
        raise ValueError(f"kind must be 'pose' or 'traj', got {kind!r}")
    per = np.asarray(per).reshape(-1, per.shape[-1]).mean(0)
    out = {}
    for h in horizons_s:
        i = int(round(h * fps)) - 1
        if 0 <= i < per.shape[0]:
            out[h] = float(per[i])
    return out


def summary(pred: Any, true: Any) -> dict[str, float]:
    """The Table 2.3 columns (ADE/FDE pose and trajectory) plus MPJPE, as floats."""
    return {
        "ade_pose": float(ade_pose(pred, true)),
        "fde_pose": float(fde_pose(pred, true)),
        "ade_traj": float(ade_traj(pred, true)),
        "fde_traj": float(fde_traj(pred, true)),
        "mpjpe": float(mpjpe(pred, true)),
    }


# --------------------------------------------------------------------------- steady walkers

#: Steady-walker windows (:func:`steady_walker_windows`): a person walking on at a walking pace, the case a
#: follow-ahead robot must lead.  0.6 m/s mean future speed is the slow end of a normal walk (people walk
#: 1.0-1.5 m/s; below 0.6 m/s a window is mostly a start, a stop or a shuffle).
STEADY_MIN_SPEED: float = 0.6
#: ... and at least 1 m from the last observed hip to the last future one (in a 2 s future), so a window
#: that walks fast but comes back, or sways in place, is not counted.
STEADY_MIN_DISPLACEMENT: float = 1.0
#: ... and the future heading (last observed hip -> last future hip) within 20 degrees of the observed one
#: (first -> last observed hip): a straight walk, not a turn, and a direction a predictor can read off the past.
STEADY_MAX_TURN_DEG: float = 20.0
#: The observed hip must move at least 5 cm over the history for its heading to be defined (below, the sway
#: of a standing person's hip sets the direction): such windows (starts from standing) are not steady.
STEADY_MIN_OBSERVED: float = 0.05


def _ground(x: Any) -> np.ndarray:
    """Horizontal (x, y) hip positions ``(..., T, 2)`` of world joints ``(..., T, 17, 3)`` (z is up)."""
    x = np.asarray(x, dtype=np.float64)
    return x[..., skeleton.ROOT, :2]


def steady_walker_windows(past: Any, future: Any, fps: float = 10.0) -> np.ndarray:
    """Which windows show a steady straight walker, from the true hip path; ``(W,)`` bool.

    Args:
      past: ``(W, P, 17, 3)`` observed world joints, metres, z up, P >= 2.
      future: ``(W, F, 17, 3)`` true future joints at ``fps``.
    A window is steady when all hold (the named constants give the reasons):

    * mean horizontal hip speed over the future (path length from the last
      observed hip through the F future hips, over ``F / fps`` s) >= :data:`STEADY_MIN_SPEED`;
    * horizontal displacement last observed -> last future hip >= :data:`STEADY_MIN_DISPLACEMENT`;
    * that displacement's heading within :data:`STEADY_MAX_TURN_DEG` of the observed
      heading (first -> last observed hip, which must move >= :data:`STEADY_MIN_OBSERVED`).
    """
    past, future = np.asarray(past), np.asarray(future)
    if past.ndim != 4 or future.ndim != 4 or past.shape[0] != future.shape[0]:
        raise ValueError(f"expected past (W, P, 17, 3) and future (W, F, 17, 3), got {past.shape} and {future.shape}")
    if past.shape[1] < 2:
        raise ValueError(f"the observed heading needs at least 2 past frames, got {past.shape[1]}")
    hp, hf = _ground(past), _ground(future)
    last = hp[:, -1]
    path = np.concatenate([last[:, None], hf], axis=1)
    speed = np.linalg.norm(np.diff(path, axis=1), axis=-1).sum(-1) / (hf.shape[1] / fps)
    disp = hf[:, -1] - last
    seen = last - hp[:, 0]
    dist, seen_dist = np.linalg.norm(disp, axis=-1), np.linalg.norm(seen, axis=-1)
    cos = (disp * seen).sum(-1) / np.maximum(dist * seen_dist, 1e-12)
    straight = cos >= np.cos(np.radians(STEADY_MAX_TURN_DEG))
    return ((speed >= STEADY_MIN_SPEED) & (dist >= STEADY_MIN_DISPLACEMENT)
            & (seen_dist >= STEADY_MIN_OBSERVED) & straight)


def displacement_ratio(pred: Any, past: Any, future: Any, select: Any | None = None) -> dict[str, Any]:
    """Predicted over true horizontal hip displacement at the last future frame.

    ``|H(pred_F) - H(past_P)| / |H(future_F) - H(past_P)|`` (horizontal) per
    window: 1 is the right distance, 0.5 half of it.

    Args:
      pred, future: ``(W, F, 17, 3)``; past: ``(W, P, 17, 3)``; world, metres, z up.
      select: ``(W,)`` bool, the windows to count (default
        :func:`steady_walker_windows`); windows that do not move (true
        displacement under 1 mm) are never counted.
    Returns:
      ``{"median": float | None, "mean": float | None, "windows": int}`` over
      the counted windows (None when there are none).
    """
    _check_pair(np.asarray(pred), np.asarray(future))
    if select is None:
        select = steady_walker_windows(past, future)
    last = _ground(past)[:, -1]
    true = np.linalg.norm(_ground(future)[:, -1] - last, axis=-1)
    guess = np.linalg.norm(_ground(pred)[:, -1] - last, axis=-1)
    keep = np.asarray(select, bool) & (true > 1e-3)
    if not keep.any():
        return {"median": None, "mean": None, "windows": 0}
    r = guess[keep] / true[keep]
    return {"median": float(np.median(r)), "mean": float(np.mean(r)), "windows": int(keep.sum())}
