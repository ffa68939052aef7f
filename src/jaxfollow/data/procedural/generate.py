"""The public generators: the scenario mix (:func:`synthetic`), its draws (:func:`synthetic_with_info`),
and the procedural body along given ground paths (:func:`synthetic_along_paths`)."""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from jaxfollow import skeleton as sk
from jaxfollow.data.clip import TARGET_FPS, MotionClip
from jaxfollow.data.procedural.body import draw_body
from jaxfollow.data.procedural.controls import CONTROLS, KINDS, WALKING_KINDS, off_axis_episode, path_controls
from jaxfollow.data.procedural.gait import simulate
from jaxfollow.data.procedural.signals import fidget_signals

_MIN_SIM_RATE = 50.0  # Hz: the internal integration rate is at least this
_PAD_S = 3.0  # s simulated before and after the clip (gait settles, steps complete)
_CHUNK = 128  # clips simulated together


def synthetic(
    n_clips: int = 64,
    seconds: float = 20.0,
    seed: int = 0,
    kinds: Sequence[str] | str | None = None,
    fps: float = TARGET_FPS,
    style: float = 1.0,
    off_axis: float = 0.0,
) -> list[MotionClip]:
    """Generate ``n_clips`` procedural motion clips (the embedded default dataset).

    Args:
      n_clips: number of clips (>= 1).
      seconds: length of each clip; every clip has ``T = round(seconds * fps)``
        frames (halves rounded up; >= 1).
      seed: non-negative integer; the same seed gives identical arrays.  Clip
        ``i`` depends only on ``(seed, i, its kind, seconds, fps)``.
      kinds: ``None`` for the deterministic mix over all :data:`KINDS` (clip
        ``i`` gets ``KINDS[i % 10]``), or a name / sequence of names to
        restrict to (cycled the same way).
      fps: output frame rate (10 Hz in jaxfollow).
      style: spread of the gait styles about their centres (``draw_body``): 1
        the default bodies; larger, step length, step width, sway, arm swing
        and lean vary more from walker to walker at a given speed.
      off_axis: the probability, per clip of a walking kind, of one episode of
        walking off the body's axis (sideways, diagonally, backwards:
        ``controls.off_axis_episode``); its draws come from a generator of
        their own, so a clip without an episode is the same for every
        ``off_axis`` (0, the default: none has one).

    Returns:
      ``list[MotionClip]``: joints ``(T, 17, 3)`` float32 metres z-up, ``fps``,
      ``name=f"synthetic_{i:04d}_{kind}"``, ``subject=f"synthetic_{i:04d}"``,
      ``action=kind``.
    """
    clips, _ = synthetic_with_info(n_clips=n_clips, seconds=seconds, seed=seed, kinds=kinds, fps=fps, style=style,
                                   off_axis=off_axis)
    return clips


def synthetic_with_info(
    n_clips: int = 64,
    seconds: float = 20.0,
    seed: int = 0,
    kinds: Sequence[str] | str | None = None,
    fps: float = TARGET_FPS,
    style: float = 1.0,
    off_axis: float = 0.0,
) -> tuple[list[MotionClip], list[dict]]:
    """:func:`synthetic`, also returning what was drawn for each clip.

    Returns:
      ``(clips, info)``; ``info[i]`` is a dict with ``kind``, ``height`` (m,
      stature), ``speed`` (the requested walking speed in m/s; for
      ``speed_change`` the centre of its oscillation; 0 for stand/sit kinds),
      ``chair_height`` (m), ``start_xy`` (m), ``start_heading`` (rad) and
      ``off_axis`` (the episode's walking direction in the body frame, rad;
      None without one).
    """
    n_clips, n_frames, seed, kind_list, fps = _validate(n_clips, seconds, seed, kinds, fps)
    if not (0.0 <= float(off_axis) <= 1.0):
        raise ValueError(f"off_axis must be a probability in [0, 1], got {off_axis!r}")
    grid = _time_grid(n_frames, fps)

    clip_kinds = [kind_list[i % len(kind_list)] for i in range(n_clips)]
    controls, fidgets, bodies, info = [], [], [], []
    for i, kind in enumerate(clip_kinds):
        rng = np.random.default_rng([seed, i, KINDS.index(kind)])
        body = draw_body(rng, style)
        ctrl = CONTROLS[kind](rng, grid.t, grid.duration)
        fidget = fidget_signals(rng, grid.t[grid.out_idx])  # at the output frames only
        ctrl["start_xy"] = rng.uniform(-5.0, 5.0, size=2)
        ctrl["start_heading"] = rng.uniform(-np.pi, np.pi)
        ctrl["phase0"] = rng.uniform(0.0, 1.0)
        side = np.random.default_rng([seed, i, KINDS.index(kind), 1])  # the off-axis draws, apart from the rest
        delta0 = None
        if kind in WALKING_KINDS and side.uniform() < off_axis:
            delta0 = off_axis_episode(side, ctrl, grid.t, grid.duration)
        controls.append(ctrl)
        fidgets.append(fidget)
        bodies.append(body)
        info.append(
            dict(
                kind=kind,
                height=float(body["H"]),
                speed=float(ctrl.pop("speed_req")),
                chair_height=float(body["chair_h"]),
                start_xy=tuple(float(x) for x in ctrl["start_xy"]),
                start_heading=float(ctrl["start_heading"]),
                off_axis=delta0,
            )
        )

    joints = _simulate_chunked(controls, fidgets, bodies, grid)
    clips = [
        MotionClip(
            joints=joints[i],
            fps=float(fps),
            name=f"synthetic_{i:04d}_{kind}",
            subject=f"synthetic_{i:04d}",
            action=kind,
        )
        for i, kind in enumerate(clip_kinds)
    ]
    return clips, info


def synthetic_along_paths(
    paths: Sequence[np.ndarray],
    seconds: float = 10.0,
    seed: int = 0,
    path_fps: float = 2.5,
    max_clips: int | None = None,
    fps: float = TARGET_FPS,
    smooth_s: float = 0.4,
) -> list[MotionClip]:
    """The procedural body walking along given ground paths (e.g. real pedestrian tracks).

    Each path is cut into consecutive pieces of ``seconds``; the walker of a
    piece follows the piece's speed ``v(t)`` and heading: the path is
    interpolated (cubic) to the internal rate, its velocity smoothed with a
    Gaussian of ``smooth_s`` seconds (annotation jitter), and ``v`` and the
    yaw rate ``omega`` fed to the same gait simulation as :func:`synthetic`
    (speed clipped to 0-1.8 m/s; the yaw rate fades out below 0.3 m/s, where
    a track's direction is noise, and is clipped to 1.5 rad/s).  So the clip
    has the path's real turns, stops and speed changes with a gait that
    matches them (the path is re-integrated from ``v`` and ``omega``: it
    follows the track's shape, not exactly its points).  Used with the
    ETH/UCY tracks the project carries (thesis §3.2.3).

    Args:
      paths: ground paths ``(T_i, 2)`` metres at ``path_fps`` Hz.
      seconds: length of each clip (pieces shorter than this are dropped).
      seed: body, gait phase and standing movements per clip.
      path_fps: sampling rate of ``paths`` (ETH/UCY annotations: 2.5 Hz).
      max_clips: keep at most this many pieces (evenly spread over all).
      fps: output frame rate.
      smooth_s: standard deviation of the velocity smoothing, seconds.
    Returns:
      ``list[MotionClip]`` named ``path_{i:04d}_{j:02d}`` (path ``i``, piece
      ``j``), ``subject=f"path_{i:04d}"`` (pieces of one track stay in one
      split), ``action="path"``.
    Raises:
      ValueError: bad arguments, a path not ``(T, 2)`` / not finite, or no
        path long enough for one clip.
    """
    _, n_frames, seed, _, fps = _validate(1, seconds, seed, None, fps)
    if not (math.isfinite(float(path_fps)) and path_fps > 0):
        raise ValueError(f"path_fps must be a positive number, got {path_fps!r}")
    if smooth_s < 0:
        raise ValueError(f"smooth_s must be >= 0, got {smooth_s}")
    grid = _time_grid(n_frames, fps)
    piece_len = int(math.ceil(grid.duration * path_fps)) + 1  # path samples covering one clip
    pieces = []
    for i, path in enumerate(paths):
        path = np.asarray(path, dtype=np.float64)
        if path.ndim != 2 or path.shape[1] != 2:
            raise ValueError(f"path {i} must have shape (T, 2), got {path.shape}")
        if not np.isfinite(path).all():
            raise ValueError(f"path {i} contains NaN/inf")
        for j in range((path.shape[0] - 1) // (piece_len - 1)):
            lo = j * (piece_len - 1)
            pieces.append((i, j, path[lo:lo + piece_len]))
    if not pieces:
        raise ValueError(f"no path is long enough for one clip of {seconds} s ({piece_len} samples at {path_fps} Hz)")
    if max_clips is not None:
        if max_clips < 1:
            raise ValueError(f"max_clips must be >= 1, got {max_clips}")
        if len(pieces) > max_clips:
            pieces = [pieces[q] for q in np.linspace(0, len(pieces) - 1, max_clips).astype(int)]
    controls, fidgets, bodies, names = [], [], [], []
    for i, j, piece in pieces:
        rng = np.random.default_rng([seed, i, j, len(KINDS)])
        c = path_controls(piece, path_fps, grid.t, smooth_s)
        c["phase0"] = rng.uniform(0.0, 1.0)
        controls.append(c)
        bodies.append(draw_body(rng))
        fidgets.append(fidget_signals(rng, grid.t[grid.out_idx]))
        names.append((i, j))
    joints = _simulate_chunked(controls, fidgets, bodies, grid)
    return [
        MotionClip(joints=joints[q], fps=float(fps), name=f"path_{i:04d}_{j:02d}", subject=f"path_{i:04d}", action="path")
        for q, (i, j) in enumerate(names)
    ]


def _validate(n_clips, seconds, seed, kinds, fps):
    if isinstance(n_clips, bool) or not isinstance(n_clips, (int, np.integer)):
        raise ValueError(f"n_clips must be an integer >= 1, got {n_clips!r}")
    if n_clips < 1:
        raise ValueError(f"n_clips must be >= 1, got {n_clips}")
    try:
        fps = float(fps)
    except (TypeError, ValueError):
        raise ValueError(f"fps must be a positive number, got {fps!r}") from None
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive finite number, got {fps}")
    try:
        seconds = float(seconds)
    except (TypeError, ValueError):
        raise ValueError(f"seconds must be a number, got {seconds!r}") from None
    if not math.isfinite(seconds):
        raise ValueError(f"seconds must be finite, got {seconds}")
    n_frames = int(math.floor(seconds * fps + 0.5))  # round half up
    if n_frames < 1:
        raise ValueError(
            f"seconds={seconds} at fps={fps} gives {n_frames} frames; need at least one frame "
            f"(seconds >= {0.5 / fps:g})"
        )
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if kinds is None:
        kind_list = KINDS
    else:
        if isinstance(kinds, str):
            kinds = (kinds,)
        kind_list = tuple(kinds)
        if not kind_list:
            raise ValueError(f"kinds is empty; valid kinds: {', '.join(KINDS)}")
        unknown = [k for k in kind_list if k not in KINDS]
        if unknown:
            raise ValueError(
                f"unknown motion kind(s) {', '.join(map(repr, unknown))}; valid kinds: {', '.join(KINDS)}"
            )
    return int(n_clips), n_frames, int(seed), kind_list, fps


class _TimeGrid(NamedTuple):
    """The internal time grid of one clip length (see the sampling notes of :mod:`jaxfollow.data.procedural`)."""

    dt: float  # s between internal samples, 1 / (k fps) with k = ceil(50 Hz / fps)
    n_pre: int  # internal samples of padding before the first output frame (and after the last)
    t: np.ndarray  # (Ti,) internal time, s, 0 at the first output frame
    out_idx: np.ndarray  # (T,) internal sample of each output frame
    duration: float  # s, the clip covers [0, duration)


def _time_grid(n_frames: int, fps: float) -> _TimeGrid:
    k = max(1, int(math.ceil(_MIN_SIM_RATE / fps - 1e-9)))
    dt = 1.0 / (fps * k)
    n_pre = int(round(_PAD_S / dt))
    n_int = n_pre + (n_frames - 1) * k + 1 + n_pre
    t = (np.arange(n_int) - n_pre) * dt
    out_idx = n_pre + k * np.arange(n_frames)
    return _TimeGrid(dt=dt, n_pre=n_pre, t=t, out_idx=out_idx, duration=n_frames / fps)


def _simulate_chunked(controls: list[dict], fidgets: list[dict], bodies: list[dict], grid: _TimeGrid) -> np.ndarray:
    """:func:`~jaxfollow.data.procedural.gait.simulate` over chunks of :data:`_CHUNK` clips
    (bounded memory, still vectorised over clips): ``(N, T, 17, 3)`` float32."""
    joints = np.empty((len(controls), grid.out_idx.size, sk.NUM_JOINTS, 3), dtype=np.float32)
    for lo in range(0, len(controls), _CHUNK):
        sl = slice(lo, lo + _CHUNK)
        body = {key: np.array([b[key] for b in bodies[sl]], dtype=np.float64) for key in bodies[0]}
        joints[sl] = simulate(controls[sl], fidgets[sl], body, grid.dt, grid.n_pre, grid.out_idx)
    return joints
