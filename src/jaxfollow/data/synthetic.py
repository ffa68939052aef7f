"""Procedural 3D human motion: the embedded default dataset (needs no files).

What it is
----------
A kinematic model of one person, driven by a few smooth control signals, that
produces :class:`~jaxfollow.data.clip.MotionClip` s in the project's format
(17 Human3.6M joints, metres, z-up, 10 Hz).  It exists so that every part of
jaxfollow -- training STPOTR/DMMGAN (thesis §2.2, §2.3), the follow-ahead
world and its curriculum (§3.2.2.4), the prediction-driven following of §3.3
-- runs and can be tested on a fresh machine.

* **Representation (§2.1.2 "human motion laws" and §2.1.2.1: joint angles,
  joint trajectories, the skeleton as a kinematic tree).**  The
  body is built from bone lengths (a stature ``H`` drawn per clip, 1.62-1.95 m,
  segment proportions after the usual anthropometric fractions of ``H``, each
  group varied by a few percent) and forward kinematics with simple joint
  angles in the body frame (pelvis yaw, trunk pitch/roll/twist, head yaw and
  pitch, shoulder flexion and abduction, elbow flexion); the legs are solved
  with two-link inverse kinematics from foot positions, so that thigh and
  shank keep their lengths exactly.  The body frame is then rotated by the
  heading (yaw) and translated along the ground path.  Bone lengths are
  constant within a clip.
* **Paths (§3.2.2.4 curriculum, and more).**  Ground-plane paths come from
  speed ``v(t)`` and yaw rate ``omega(t)`` integrated at an internal rate of
  at least 50 Hz: ``straight``, ``circle`` (radius 1.2-5 m, |omega| <= 0.8
  rad/s as in the thesis' "Circles" level), ``s_curve``, ``u_turn``,
  ``random_curve`` (smoothed random curvature, the "Smoothed curves" level),
  ``start_stop`` (smooth deceleration, standing, walking again),
  ``speed_change`` (speed varying smoothly within 0.35-1.75 m/s, a slow
  oscillation of period 5-10 s plus noise).  Start
  position and heading are random per clip; walking speeds lie in 0.3-1.8
  m/s.
* **Gait.**  The gait phase advances with cadence ``c(v)`` consistent with
  speed: step length ``L = 0.55 m * (H / 1.72) * v^0.7`` (times a per-clip style
  factor 0.93-1.07) and cadence
  ``v / L`` (about 1.3 steps/s at 0.3 m/s, 1.8 at 1.0 m/s, 2.2 at 1.8 m/s; steps
  0.24, 0.55 and 0.83 m for a 1.72 m person).
  Each foot is *fixed in the world* during stance (planted at touchdown a
  little ahead of the body), then swings to its next touchdown with a
  smooth (cubic) profile and a lift; the heel rises in late stance.  Feet
  therefore do not slide, also in turns and speed changes.  The pelvis bobs
  twice per stride (lowest at heel strike), sways laterally over the stance
  leg and rotates a little; the thorax counter-rotates; arms swing opposite to
  the legs with amplitude growing with speed; the trunk leans forward slightly
  with speed.  When the speed goes to zero the current step is completed and
  the gait fades into standing.
* **Standing (``stand``).**  Small smooth movements: postural sway, lateral
  weight shifts, trunk twist, head turns, arm movements.  The same signals,
  weighted by how slowly the person moves, play when a walker stops.
* **Sit-to-stand and stand-to-sit (§3.3, Fig. 3.12).**  A chair of seat
  height 0.42-0.48 m behind the feet: seated (thighs near horizontal, hands on
  the thighs), the trunk leans forward (up to 25-40 degrees), the hip moves
  forward over the feet and rises while the knees extend, and the trunk comes
  back upright (stand-to-sit is the same movement in reverse order).

What it is not
--------------
Not motion capture and not physics: no dynamics, no ground reaction forces,
no foot roll (the ``foot`` joint is the ankle, 0.039 H above the ground when
planted), no running, no interaction with other people or obstacles, and only
the motion types listed above.  Results on it say that code works, not how
a model does on real people (use Human3.6M or the CMU clips for that).

Sampling
--------
Paths, speeds and the gait phase are integrated at ``k * fps`` (``k =
ceil(50 / fps)``, so 50 Hz for the 10 Hz output) and the output keeps every
``k``-th sample, as the Human3.6M pipeline keeps every 5th frame of 50 Hz
capture (§2.3.2.1).  The body model is evaluated only at the kept instants,
which gives exactly the frames of the internal simulation decimated (a clip
made at 50 Hz, every 5th frame taken, equals the one made at 10 Hz).  The
body moves at under 1.1 strides/s, so the gait is resolved at 10 Hz; only a
swinging foot (0.25-0.4 s per swing) is sampled coarsely, as in real 10 Hz
data.  Generation is vectorised over time and over clips (in chunks of 128):
the body model runs once per chunk.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from jaxfollow import skeleton as sk
from jaxfollow.data.clip import TARGET_FPS, MotionClip

#: Every motion kind the generator knows, in the order of the default mix.
KINDS: tuple[str, ...] = (
    "straight",
    "circle",
    "s_curve",
    "u_turn",
    "random_curve",
    "start_stop",
    "speed_change",
    "stand",
    "sit_to_stand",
    "stand_to_sit",
)

#: Kinds in which the person walks (most of the time).
WALKING_KINDS: tuple[str, ...] = tuple(k for k in KINDS if k not in ("stand", "sit_to_stand", "stand_to_sit"))

#: Walking speed range, m/s.
SPEED_RANGE: tuple[float, float] = (0.3, 1.8)

_MIN_SIM_RATE = 50.0  # Hz: the internal integration rate is at least this
_PAD_S = 3.0  # s simulated before and after the clip (gait settles, steps complete)
_STEP_COEF = 0.55  # step length L = _STEP_COEF * (H / 1.72) * v**0.7 (m, v in m/s)
_MIN_SWING_RATE = 0.45  # strides/s: a started step completes even when stopping
_CHUNK = 128  # clips simulated together


# --------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------


def synthetic(
    n_clips: int = 64,
    seconds: float = 20.0,
    seed: int = 0,
    kinds: Sequence[str] | str | None = None,
    fps: float = TARGET_FPS,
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

    Returns:
      ``list[MotionClip]``: joints ``(T, 17, 3)`` float32 metres z-up, ``fps``,
      ``name=f"synthetic_{i:04d}_{kind}"``, ``subject=f"synthetic_{i:04d}"``,
      ``action=kind``.
    """
    clips, _ = synthetic_with_info(n_clips=n_clips, seconds=seconds, seed=seed, kinds=kinds, fps=fps)
    return clips


def synthetic_with_info(
    n_clips: int = 64,
    seconds: float = 20.0,
    seed: int = 0,
    kinds: Sequence[str] | str | None = None,
    fps: float = TARGET_FPS,
) -> tuple[list[MotionClip], list[dict]]:
    """:func:`synthetic`, also returning what was drawn for each clip.

    Returns:
      ``(clips, info)``; ``info[i]`` is a dict with ``kind``, ``height`` (m,
      stature), ``speed`` (the requested walking speed in m/s; for
      ``speed_change`` the centre of its oscillation; 0 for stand/sit kinds),
      ``chair_height`` (m), ``start_xy`` (m) and ``start_heading`` (rad).
    """
    n_clips, n_frames, seed, kind_list, fps = _validate(n_clips, seconds, seed, kinds, fps)
    k = max(1, int(math.ceil(_MIN_SIM_RATE / fps - 1e-9)))
    dt = 1.0 / (fps * k)
    n_pre = int(round(_PAD_S / dt))
    n_int = n_pre + (n_frames - 1) * k + 1 + n_pre
    duration = n_frames / fps  # the clip covers [0, duration)
    t_int = (np.arange(n_int) - n_pre) * dt  # internal time, 0 at the first output frame
    out_idx = n_pre + k * np.arange(n_frames)

    clip_kinds = [kind_list[i % len(kind_list)] for i in range(n_clips)]
    controls, fidgets, bodies, info = [], [], [], []
    for i, kind in enumerate(clip_kinds):
        rng = np.random.default_rng([seed, i, KINDS.index(kind)])
        body = _draw_body(rng)
        ctrl = _CONTROLS[kind](rng, t_int, duration)
        fidget = _fidget(rng, t_int[out_idx])  # at the output frames only
        ctrl["start_xy"] = rng.uniform(-5.0, 5.0, size=2)
        ctrl["start_heading"] = rng.uniform(-np.pi, np.pi)
        ctrl["phase0"] = rng.uniform(0.0, 1.0)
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
            )
        )

    joints = np.empty((n_clips, n_frames, sk.NUM_JOINTS, 3), dtype=np.float32)
    for lo in range(0, n_clips, _CHUNK):  # bounded memory, still vectorised over clips
        sl = slice(lo, lo + _CHUNK)
        body = {key: np.array([b[key] for b in bodies[sl]], dtype=np.float64) for key in bodies[0]}
        joints[sl] = _simulate(controls[sl], fidgets[sl], body, dt, n_pre, out_idx)  # (n, T, 17, 3)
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
    k = max(1, int(math.ceil(_MIN_SIM_RATE / fps - 1e-9)))
    dt = 1.0 / (fps * k)
    n_pre = int(round(_PAD_S / dt))
    n_int = n_pre + (n_frames - 1) * k + 1 + n_pre
    duration = n_frames / fps
    t_int = (np.arange(n_int) - n_pre) * dt
    out_idx = n_pre + k * np.arange(n_frames)
    piece_len = int(math.ceil(duration * path_fps)) + 1  # path samples covering one clip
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
        c = _path_controls(piece, path_fps, t_int, smooth_s)
        c["phase0"] = rng.uniform(0.0, 1.0)
        controls.append(c)
        bodies.append(_draw_body(rng))
        fidgets.append(_fidget(rng, t_int[out_idx]))
        names.append((i, j))
    joints = np.empty((len(pieces), n_frames, sk.NUM_JOINTS, 3), dtype=np.float32)
    for lo in range(0, len(pieces), _CHUNK):
        sl = slice(lo, lo + _CHUNK)
        body = {key: np.array([b[key] for b in bodies[sl]], dtype=np.float64) for key in bodies[0]}
        joints[sl] = _simulate(controls[sl], fidgets[sl], body, dt, n_pre, out_idx)
    return [
        MotionClip(joints=joints[q], fps=float(fps), name=f"path_{i:04d}_{j:02d}", subject=f"path_{i:04d}", action="path")
        for q, (i, j) in enumerate(names)
    ]


def _path_controls(piece: np.ndarray, path_fps: float, t: np.ndarray, smooth_s: float) -> dict:
    """Speed and yaw rate at internal times ``t`` (s, 0 = first clip frame) following ``piece (n, 2)``.

    Times outside the piece hold its end velocities (the padding simulated
    before and after a clip).
    """
    from scipy.interpolate import CubicSpline
    from scipy.ndimage import gaussian_filter1d

    tp = np.arange(piece.shape[0]) / path_fps
    spline = CubicSpline(tp, piece, axis=0)
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    tc = np.clip(t, 0.0, tp[-1])
    vel = spline(tc, 1)  # (Ti, 2) m/s
    if smooth_s > 0:
        vel = gaussian_filter1d(vel, smooth_s / dt, axis=0, mode="nearest")
    speed = np.hypot(vel[:, 0], vel[:, 1])
    psi = np.unwrap(np.arctan2(vel[:, 1], vel[:, 0]))
    moving = _smoothstep(speed / 0.3)
    omega = np.clip(np.gradient(psi, dt) * moving, -1.5, 1.5)
    c = _base(t)
    c["v"] = np.clip(speed, 0.0, SPEED_RANGE[1])
    c["omega"] = omega
    i0 = int(np.argmin(np.abs(t)))
    c["start_xy"] = piece[0].copy()
    c["start_heading"] = float(psi[i0])
    return c


# --------------------------------------------------------------------------
# argument checks
# --------------------------------------------------------------------------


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


# --------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _smooth_noise(rng, t, timescale, n_waves=16):
    """Smooth zero-mean noise with unit variance over time ``t`` ``(n,) -> (n,)``.

    Random Fourier features of a squared-exponential process with length
    ``timescale`` seconds (cheap, vectorised, no filtering); evaluated on a
    grid of ``timescale / 12`` and interpolated linearly when ``t`` is finer.
    """
    w = rng.normal(0.0, 1.0 / timescale, size=n_waves)
    ph = rng.uniform(0.0, 2.0 * np.pi, size=n_waves)
    t = np.asarray(t, dtype=np.float64)
    h = timescale / 12.0
    if t.size > 2 and (t[-1] - t[0]) / h + 2 < t.size:
        grid = np.arange(t[0], t[-1] + h, h)
        vals = np.sqrt(2.0 / n_waves) * np.cos(np.outer(grid, w) + ph).sum(axis=1)
        return np.interp(t, grid, vals)
    return np.sqrt(2.0 / n_waves) * np.cos(np.outer(t, w) + ph).sum(axis=1)


def _rot_x(a):
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def _rot_y(a):
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def _rot_z(a):
    return sk.yaw_matrix(np.asarray(a, dtype=np.float64))


def _apply(rot, vec):
    """``rot (..., 3, 3)`` times ``vec (..., 3)`` (vec broadcast)."""
    rot, vec = np.asarray(rot), np.asarray(vec)
    return np.matmul(rot, vec[..., None])[..., 0]


def _vec(x, y, z):
    """Stack broadcastable components into ``(..., 3)``."""
    x, y, z = np.broadcast_arrays(x, y, z)
    return np.stack([x, y, z], axis=-1)


# --------------------------------------------------------------------------
# the body (per clip, metres)
# --------------------------------------------------------------------------


def _draw_body(rng) -> dict:
    """Stature and segment lengths of one person (fractions of stature ``H``).

    Proportions follow the usual anthropometric fractions of stature (ankle
    0.039 H, knee 0.285 H, hip joint 0.53 H, shoulder 0.82 H), scaled per
    group (legs, trunk, arms, widths) by a few percent.
    """
    H = float(np.clip(rng.normal(1.73, 0.09), 1.62, 1.95))
    g = np.clip(1.0 + 0.03 * rng.standard_normal(5), 0.94, 1.06)  # legs, trunk, arms, widths, head
    return dict(
        H=H,
        ankle_h=0.039 * H,
        shank=0.246 * H * g[0],
        thigh=0.245 * H * g[0] * (1.0 + 0.01 * rng.standard_normal()),
        hip_w=0.058 * H * g[3],  # root -> hip joint, lateral
        hip_d=0.020 * H,  # root above the hip joints
        spine=0.130 * H * g[1],
        chest=0.160 * H * g[1],
        neck_f=0.030 * H * g[4],  # thorax -> neck/nose: forward, up
        neck_u=0.075 * H * g[4],
        head_f=-0.030 * H * g[4],  # neck/nose -> head top: forward, up
        head_u=0.088 * H * g[4],
        sho_w=0.095 * H * g[3],  # thorax -> shoulder: lateral, down
        sho_d=0.020 * H,
        upper=0.170 * H * g[2],
        fore=0.145 * H * g[2],
        foot_w=0.045 * H * g[3] * rng.uniform(0.85, 1.15),  # half step width
        step_scale=rng.uniform(0.93, 1.07),
        sway=rng.uniform(0.018, 0.032),
        arm_gain=rng.uniform(0.8, 1.2),
        lean0=rng.uniform(0.0, 0.06),
        chair_h=rng.uniform(0.42, 0.48),
        stagger_r=rng.uniform(-0.04, 0.06),
        stagger_l=rng.uniform(-0.04, 0.06),
    )


# --------------------------------------------------------------------------
# control signals per kind, at the internal rate
# --------------------------------------------------------------------------
# Each returns a dict of arrays over t (internal time, seconds, 0 = first output
# frame, covering the padding): v (m/s), omega (rad/s), sx/sz (1 = seated:
# horizontal and vertical hip blend), lean (extra trunk pitch, rad), reach (arm
# reach during a transfer, 0..1), and speed_req (float).


def _base(t):
    z = np.zeros_like(t)
    return dict(v=z.copy(), omega=z.copy(), sx=z.copy(), sz=z.copy(), lean=z.copy(), reach=z.copy())


def _walk_speed(rng, t, v0, rel=0.03):
    v = v0 * (1.0 + rel * _smooth_noise(rng, t, 2.0))
    return np.clip(v, *SPEED_RANGE)


def _wander(rng, t, v, kappa=0.04):
    """Yaw rate of a gently wandering walker: curvature noise times speed."""
    return v * kappa * _smooth_noise(rng, t, 2.5)


def _straight(rng, t, duration):
    c = _base(t)
    v0 = rng.uniform(*SPEED_RANGE)
    c["v"] = _walk_speed(rng, t, v0)
    c["omega"] = _wander(rng, t, c["v"], 0.02)
    c["speed_req"] = v0
    return c


def _circle(rng, t, duration):
    c = _base(t)
    v0 = rng.uniform(0.3, 1.3)
    radius = rng.uniform(max(1.2, v0 / 0.8), 5.0)
    c["v"] = _walk_speed(rng, t, v0)
    c["omega"] = rng.choice([-1.0, 1.0]) * c["v"] / radius
    c["speed_req"] = v0
    return c


def _s_curve(rng, t, duration):
    c = _base(t)
    v0 = rng.uniform(0.4, 1.6)
    kmax = rng.uniform(0.15, 0.5)  # 1/m: tightest radius 2-6.7 m
    period = rng.uniform(6.0, 12.0)
    c["v"] = _walk_speed(rng, t, v0)
    c["omega"] = c["v"] * kmax * np.sin(2.0 * np.pi * t / period + rng.uniform(0, 2 * np.pi))
    c["speed_req"] = v0
    return c


def _u_turn(rng, t, duration):
    c = _base(t)
    v0 = rng.uniform(0.4, 1.5)
    v_turn = min(v0, rng.uniform(0.4, 0.9))
    radius = rng.uniform(0.6, 1.5)
    t_turn = float(np.clip(2.0 * np.pi * radius / v_turn, 2.0, 8.0))
    t0 = rng.uniform(0.25, 0.55) * max(duration - t_turn, 0.0)
    u = (t - t0) / t_turn
    inside = (u >= 0) & (u <= 1)
    # raised-cosine yaw rate, integral = pi (half a turn)
    omega = np.where(inside, (np.pi / t_turn) * (1.0 - np.cos(2.0 * np.pi * u)), 0.0)
    slow = np.clip(1.0 - np.abs(2.0 * (t - t0 - 0.5 * t_turn) / (t_turn + 2.0)), 0.0, 1.0)
    v = _walk_speed(rng, t, v0) - (v0 - v_turn) * _smoothstep(slow * 1.5)
    c["v"] = np.clip(v, *SPEED_RANGE)
    c["omega"] = rng.choice([-1.0, 1.0]) * omega
    c["speed_req"] = v0
    return c


def _random_curve(rng, t, duration):
    c = _base(t)
    v0 = rng.uniform(0.3, 1.6)
    kappa = rng.uniform(0.15, 0.4) * _smooth_noise(rng, t, rng.uniform(0.8, 1.5))
    c["v"] = _walk_speed(rng, t, v0, rel=0.05)
    c["omega"] = np.clip(c["v"] * kappa, -1.0, 1.0)
    c["speed_req"] = v0
    return c


def _start_stop(rng, t, duration):
    c = _base(t)
    v0 = rng.uniform(0.6, 1.6)
    n_stops = 1 if duration < 14.0 else 2
    seg = max(duration, 1e-3) / n_stops
    m = np.ones_like(t)
    for s in range(n_stops):
        td, ts, ta = rng.uniform(0.8, 1.5), rng.uniform(1.5, 3.5), rng.uniform(0.8, 1.5)
        w = td + ts + ta
        if w > 0.8 * seg:  # short clips: squeeze the stop into its segment
            f = 0.8 * seg / w
            td, ts, ta, w = td * f, ts * f, ta * f, 0.8 * seg
        a = s * seg + rng.uniform(0.05, 0.2) * seg
        a = min(a, s * seg + seg - w)
        stop = _smoothstep((t - a) / td) * (1.0 - _smoothstep((t - a - td - ts) / ta))
        m *= 1.0 - stop
    v = _walk_speed(rng, t, v0) * m
    c["v"] = v
    c["omega"] = _wander(rng, t, v, 0.08)
    c["speed_req"] = v0
    return c


def _speed_change(rng, t, duration):
    c = _base(t)
    mid, amp = rng.uniform(0.9, 1.2), rng.uniform(0.35, 0.65)
    period = rng.uniform(5.0, 10.0)
    v = mid + amp * np.sin(2.0 * np.pi * t / period + rng.uniform(0, 2 * np.pi))
    v = v + 0.12 * _smooth_noise(rng, t, 1.5)
    c["v"] = np.clip(v, 0.35, 1.75)
    c["omega"] = _wander(rng, t, c["v"], 0.08)
    c["speed_req"] = mid
    return c


def _stand(rng, t, duration):
    c = _base(t)
    c["speed_req"] = 0.0
    return c


def _transfer(rng, t, duration, to_stand: bool):
    """Sit-to-stand (``to_stand``) or stand-to-sit: seat blend and trunk lean (§3.3)."""
    c = _base(t)
    t_tr = min(rng.uniform(1.8, 3.0), 0.8 * max(duration, 1e-3))
    t0 = rng.uniform(0.15, 0.5) * max(duration - t_tr, 0.0)
    u = np.clip((t - t0) / max(t_tr, 1e-3), 0.0, 1.0)  # 0 seated .. 1 standing
    if not to_stand:
        u = 1.0 - u
    c["sx"] = 1.0 - _smoothstep((u - 0.08) / 0.55)  # hip goes forward over the feet first
    c["sz"] = 1.0 - _smoothstep((u - 0.28) / 0.62)  # then up (seat-off), knees extend
    bump = np.sin(np.pi * np.clip(u / 0.78, 0.0, 1.0)) ** 2  # trunk forward, then up
    c["lean"] = rng.uniform(0.45, 0.7) * bump
    c["reach"] = bump
    c["speed_req"] = 0.0
    return c


_CONTROLS = {
    "straight": _straight,
    "circle": _circle,
    "s_curve": _s_curve,
    "u_turn": _u_turn,
    "random_curve": _random_curve,
    "start_stop": _start_stop,
    "speed_change": _speed_change,
    "stand": _stand,
    "sit_to_stand": lambda rng, t, d: _transfer(rng, t, d, True),
    "stand_to_sit": lambda rng, t, d: _transfer(rng, t, d, False),
}


def _fidget(rng, t) -> dict:
    """Small standing movements (unit-scale smooth noise, weighted later)."""
    names = ("f_sway_y", "f_sway_x", "f_rho", "f_twist", "f_head_yaw", "f_head_pitch",
             "f_arm_r", "f_arm_l", "f_elb_r", "f_elb_l", "f_roll")
    scales = (3.0, 2.5, 3.0, 2.5, 1.8, 2.0, 2.0, 2.0, 1.5, 1.5, 3.0)
    out = {n: _smooth_noise(rng, t, s) for n, s in zip(names, scales)}
    out["f_amp"] = rng.uniform(0.6, 1.4)
    return out


# --------------------------------------------------------------------------
# simulation: paths, gait phase, feet, then the body at the output frames
# --------------------------------------------------------------------------


def _step_length(v, step_scale, H):
    """Step length (m) for speed ``v`` (m/s): ``0.55 (H/1.72) v^0.7`` times a style factor."""
    return _STEP_COEF * step_scale * (H / 1.72) * np.maximum(v, 0.0) ** 0.7


def _stance_fraction(v):
    return np.clip(0.64 - 0.04 * v, 0.56, 0.64)


def _simulate(controls, fidgets, body, dt, n_pre, out_idx) -> np.ndarray:
    """All clips at once: ``(N, T, 17, 3)`` world joints.

    ``controls``: per clip, arrays at the internal rate; ``fidgets``: per clip,
    standing-movement signals at the output frames.
    """
    n = len(controls)
    stack = lambda key: np.stack([c[key] for c in controls])  # noqa: E731
    v = stack("v")  # (N, Ti)
    omega = stack("omega")
    col = lambda key: body[key][:, None]  # noqa: E731  (N, 1)

    # heading and ground point, integrated at the internal rate, 0 at the first frame
    psi = np.cumsum(omega, axis=1) * dt
    psi = psi - psi[:, n_pre : n_pre + 1] + np.array([c["start_heading"] for c in controls])[:, None]
    step = v * dt
    gx = np.cumsum(step * np.cos(psi), axis=1)
    gy = np.cumsum(step * np.sin(psi), axis=1)
    start = np.array([c["start_xy"] for c in controls])
    gx += start[:, :1] - gx[:, n_pre : n_pre + 1]
    gy += start[:, 1:] - gy[:, n_pre : n_pre + 1]

    # gait phase (strides): rate = cadence / 2 = v / (2 L(v)); a step that has
    # begun is completed even when the walker stops (minimum swing rate)
    H = col("H")
    L = _step_length(v, col("step_scale"), H)
    rate = np.where(v > 1e-6, v / np.maximum(2.0 * L, 1e-9), 0.0)
    beta_int = _stance_fraction(v)
    phase = np.empty_like(v)
    p = np.array([c["phase0"] for c in controls], dtype=np.float64)
    for i in range(v.shape[1]):  # sequential in time, vectorised over clips
        phase[:, i] = p
        b = beta_int[:, i]
        swinging = ((p % 1.0) >= b) | (((p + 0.5) % 1.0) >= b)
        r = np.where(swinging, np.maximum(rate[:, i], _MIN_SWING_RATE), rate[:, i])
        p = p + r * dt

    # touchdown points, world frame: foot planted ahead of the ground point by
    # 0.42 * (stance distance) at the instant its stride begins
    D = 2.0 * L
    a_int = _smoothstep(v / 0.25)  # how much the person walks, 0..1
    x_td = 0.42 * beta_int * D

    o = out_idx
    ph = phase[:, o]
    beta = beta_int[:, o]
    feet = {}
    for side, offset, sign, stag in (("r", 0.0, -1.0, "stagger_r"), ("l", 0.5, 1.0, "stagger_l")):
        phl = ph + offset
        kk = np.floor(phl)
        q = phl - kk
        idx0 = np.empty(kk.shape, dtype=np.int64)
        idx1 = np.empty(kk.shape, dtype=np.int64)
        for c in range(n):  # phase is non-decreasing: find each stride's start
            pc = phase[c] + offset
            idx0[c] = np.searchsorted(pc, kk[c], side="left")
            idx1[c] = np.searchsorted(pc, kk[c] + 1.0, side="left")
        last = v.shape[1] - 1
        idx0 = np.clip(idx0, 0, last)
        idx1 = np.clip(idx1, 0, last)

        def touchdown(idx):
            rows = np.arange(n)[:, None]
            fwd = x_td[rows, idx] + body[stag][:, None] * (1.0 - a_int[rows, idx])
            lat = sign * body["foot_w"][:, None] * np.ones_like(fwd)
            ps = psi[rows, idx]
            x = gx[rows, idx] + np.cos(ps) * fwd - np.sin(ps) * lat
            y = gy[rows, idx] + np.sin(ps) * fwd + np.cos(ps) * lat
            return x, y

        x0, y0 = touchdown(idx0)
        x1, y1 = touchdown(idx1)
        a_o = a_int[:, o]
        hr = (0.05 + 0.04 * v[:, o]) * a_o  # heel rise at the end of stance (ankle lift, m)
        in_stance = q < beta
        s = np.clip((q - beta) / np.maximum(1.0 - beta, 1e-6), 0.0, 1.0)
        m = 0.65 * _smoothstep(s) + 0.35 * s  # foot leaves and lands moving; peak 1.3x its mean speed
        dist = np.hypot(x1 - x0, y1 - y0)
        clearance = (0.045 + 0.01 * v[:, o]) * np.minimum(1.0, dist / 0.4) + 0.01 * (dist > 1e-3)
        lift_stance = hr * np.clip((q - 0.55 * beta) / np.maximum(0.45 * beta, 1e-6), 0.0, 1.0) ** 3
        lift_swing = hr * (1.0 - _smoothstep(s / 0.6)) + clearance * (27.0 / 4.0) * s * (1.0 - s) ** 2
        fx = np.where(in_stance, x0, x0 + m * (x1 - x0))
        fy = np.where(in_stance, y0, y0 + m * (y1 - y0))
        fz = col("ankle_h") + np.where(in_stance, lift_stance, lift_swing)
        feet[side] = (fx, fy, fz)

    sig = {key: stack(key)[:, o] for key in ("sx", "sz", "lean", "reach")}
    for key in fidgets[0]:
        sig[key] = np.stack([np.broadcast_to(f[key], ph.shape[1:]) for f in fidgets])
    return _body_model(
        body=body,
        gx=gx[:, o], gy=gy[:, o], psi=psi[:, o], phase=ph, v=v[:, o], D=D[:, o], beta=beta,
        a=a_int[:, o], feet=feet, sig=sig,
    )


def _leg_ik(hip, ankle, thigh, shank, forward):
    """Two-link leg: knee and (reachable) ankle from hip and ankle target, body frame.

    An out-of-reach ankle is raised (heel lift) -- or, if even that cannot
    help, pulled along the hip-ankle line -- to 0.9995 of full extension.
    The knee bends towards ``forward``.  Thigh and shank lengths are exact.
    """
    reach = 0.9995 * (thigh + shank)[..., None]
    d = ankle - hip
    horiz = np.linalg.norm(d[..., :2], axis=-1, keepdims=True)
    dist = np.linalg.norm(d, axis=-1, keepdims=True)
    raised_z = -np.sqrt(np.maximum(reach**2 - horiz**2, 0.0))
    too_far = dist > reach
    d = np.where(too_far & (horiz < reach), np.concatenate([d[..., :2], raised_z], -1), d)
    dist = np.linalg.norm(d, axis=-1, keepdims=True)
    d = np.where(dist > reach, d * (reach / np.maximum(dist, 1e-9)), d)
    lo = (np.abs(thigh - shank) + 0.05 * shank)[..., None]
    dist = np.linalg.norm(d, axis=-1, keepdims=True)
    d = np.where(dist < lo, d * (lo / np.maximum(dist, 1e-9)), d)
    dist = np.linalg.norm(d, axis=-1, keepdims=True)
    u = d / dist
    l1, l2 = thigh[..., None], shank[..., None]
    cos_a = np.clip((l1**2 + dist**2 - l2**2) / (2.0 * l1 * dist), -1.0, 1.0)
    nrm = forward - np.sum(forward * u, -1, keepdims=True) * u
    nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=-1, keepdims=True), 1e-9)
    knee = hip + l1 * (cos_a * u + np.sqrt(1.0 - cos_a**2) * nrm)
    return knee, hip + d


def _body_model(body, gx, gy, psi, phase, v, D, beta, a, feet, sig) -> np.ndarray:
    """Forward kinematics for all clips and output frames: ``(N, T, 17, 3)``.

    Angles (radians) in the body frame (x forward, y left, z up, origin on
    the ground below the walker); the result is rotated by the heading
    ``psi`` and moved to the ground point ``(gx, gy)``.
    """
    col = lambda key: body[key][:, None]  # noqa: E731
    H = col("H")
    two_pi_p = 2.0 * np.pi * phase
    cos_p, sin_p = np.cos(two_pi_p), np.sin(two_pi_p)
    seat_z, seat_x = sig["sz"], sig["sx"]
    upright = 1.0 - seat_z
    # standing fidget weight: not walking and not seated
    w_still = (1.0 - a) * upright * sig["f_amp"]
    w_head = (1.0 - 0.7 * a) * sig["f_amp"]

    # ---- pelvis (root) in the body frame
    leg = col("thigh") + col("shank")
    x_front = 0.42 * beta * D
    z_mid = (0.985 * a + 0.997 * (1.0 - a)) * leg
    z_hs = np.sqrt(np.maximum((0.9995 * leg) ** 2 - x_front**2, 0.0))
    bob = np.clip(z_mid - z_hs, 0.012, 0.06) * a
    hip_joint_z = col("ankle_h") + z_mid - bob * (0.5 + 0.5 * np.cos(2.0 * two_pi_p))
    sway_y = -col("sway") * a * sin_p + 0.035 * w_still * sig["f_sway_y"]
    hip_joint_z = hip_joint_z - 0.15 * np.abs(0.035 * w_still * sig["f_sway_y"])
    sway_x = 0.012 * w_still * sig["f_sway_x"]
    # seated: hip behind the feet on the chair
    chair_hip_z = col("chair_h") + 0.05 * H
    knee_x = 0.04 * H
    knee_z = col("ankle_h") + np.sqrt(col("shank") ** 2 - knee_x**2)
    dzk = np.minimum(np.abs(chair_hip_z - knee_z), 0.9 * col("thigh"))
    seat_hip_x = knee_x - np.sqrt(col("thigh") ** 2 - dzk**2)
    pel_x = sway_x * (1.0 - seat_x) + seat_hip_x * seat_x
    pel_y = sway_y * upright
    pel_z = hip_joint_z * (1.0 - seat_z) + chair_hip_z * seat_z + col("hip_d")
    root = _vec(pel_x, pel_y, pel_z)

    # ---- angles
    rho = (0.06 + 0.04 * v) * a * cos_p + 0.08 * w_still * sig["f_rho"]  # pelvis yaw
    twist = -(0.10 + 0.05 * v) * a * cos_p + 0.12 * w_still * sig["f_twist"]  # thorax vs pelvis
    lean = (0.03 + 0.035 * v) * a + col("lean0") + sig["lean"] - 0.06 * seat_z * (1.0 - sig["reach"])
    roll = 0.03 * a * sin_p + 0.03 * w_still * sig["f_roll"]
    head_yaw = 0.45 * w_head * sig["f_head_yaw"]
    head_pitch = -0.6 * lean + 0.05 + 0.08 * w_head * sig["f_head_pitch"]
    arm_amp = (0.12 + 0.22 * v) * a * col("arm_gain")
    seated_arm = seat_z * (1.0 - sig["reach"])
    arm_rest = 0.04 + 0.12 * w_still * np.array([sig["f_arm_r"], sig["f_arm_l"]])
    arm_flex_r = -arm_amp * cos_p + arm_rest[0] + 0.6 * seated_arm + 0.5 * sig["reach"]
    arm_flex_l = arm_amp * cos_p + arm_rest[1] + 0.6 * seated_arm + 0.5 * sig["reach"]
    base_elb = 0.15 + 0.15 * v * a
    gesture = 0.25 * w_still * np.abs(np.array([sig["f_elb_r"], sig["f_elb_l"]]))
    elb_r = base_elb + 0.25 * np.maximum(arm_flex_r, 0.0) + gesture[0] + 0.5 * seated_arm
    elb_l = base_elb + 0.25 * np.maximum(arm_flex_l, 0.0) + gesture[1] + 0.5 * seated_arm
    abd = 0.10 + 0.04 * seated_arm

    # ---- rotations
    r_pelvis = _rot_z(rho)
    r_low = _rot_z(rho + 0.5 * twist) @ _rot_y(0.5 * lean) @ _rot_x(0.5 * roll)
    r_up = _rot_z(rho + twist) @ _rot_y(lean) @ _rot_x(roll)
    r_head = r_up @ _rot_z(head_yaw) @ _rot_y(head_pitch)

    zeros = np.zeros_like(H)
    j = {}
    j[sk.HIP] = root
    j[sk.RIGHT_HIP] = root + _apply(r_pelvis, _vec(zeros, -col("hip_w"), -col("hip_d")))
    j[sk.LEFT_HIP] = root + _apply(r_pelvis, _vec(zeros, col("hip_w"), -col("hip_d")))
    j[sk.SPINE] = root + _apply(r_low, _vec(zeros, zeros, col("spine")))
    j[sk.THORAX] = j[sk.SPINE] + _apply(r_up, _vec(zeros, zeros, col("chest")))
    j[sk.NECK] = j[sk.THORAX] + _apply(r_head, _vec(col("neck_f"), zeros, col("neck_u")))
    j[sk.HEAD] = j[sk.NECK] + _apply(r_head, _vec(col("head_f"), zeros, col("head_u")))
    for sign, sh, el, wr, flex, elb in (
        (1.0, sk.LEFT_SHOULDER, sk.LEFT_ELBOW, sk.LEFT_WRIST, arm_flex_l, elb_l),
        (-1.0, sk.RIGHT_SHOULDER, sk.RIGHT_ELBOW, sk.RIGHT_WRIST, arm_flex_r, elb_r),
    ):
        j[sh] = j[sk.THORAX] + _apply(r_up, _vec(zeros, sign * col("sho_w"), -col("sho_d")))
        r_ua = r_up @ _rot_x(sign * abd) @ _rot_y(-flex)
        j[el] = j[sh] + _apply(r_ua, _vec(zeros, zeros, -col("upper")))
        r_fa = r_ua @ _rot_y(-elb)
        j[wr] = j[el] + _apply(r_fa, _vec(zeros, zeros, -col("fore")))

    # ---- legs: feet from world to body frame, then IK
    c, s = np.cos(psi), np.sin(psi)
    forward = _vec(np.cos(rho), np.sin(rho), zeros)
    for hip_j, knee_j, foot_j, side in (
        (sk.RIGHT_HIP, sk.RIGHT_KNEE, sk.RIGHT_FOOT, "r"),
        (sk.LEFT_HIP, sk.LEFT_KNEE, sk.LEFT_FOOT, "l"),
    ):
        fx, fy, fz = feet[side]
        dx, dy = fx - gx, fy - gy
        target = _vec(c * dx + s * dy, -s * dx + c * dy, fz)
        knee, ankle = _leg_ik(j[hip_j], target, col("thigh") * np.ones_like(fz), col("shank") * np.ones_like(fz), forward)
        j[knee_j], j[foot_j] = knee, ankle

    local = np.stack([j[i] for i in range(sk.NUM_JOINTS)], axis=-2)  # (N, T, 17, 3)
    c, s = c[..., None], s[..., None]  # heading rotation about z, then the ground point
    lx, ly = local[..., 0], local[..., 1]
    return np.stack([c * lx - s * ly + gx[..., None], s * lx + c * ly + gy[..., None], local[..., 2]], -1)
