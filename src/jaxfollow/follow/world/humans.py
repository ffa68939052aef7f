"""Person motion models of the follow-ahead world (thesis §3.2.2.4, §3.2.3; follow-notes.md).

Every model returns the person's whole episode as a state table
``(T + 1, 5)`` of ``[x, y, heading, v, w]`` per control step (world frame;
m, rad, m/s, rad/s), computed once at reset; stepping the world then only
reads row ``t``.  That keeps the step cheap while the models stay closed-loop
where the thesis says so (the PID path tracker): the person does not react
to the robot in any of them.

Models (the curriculum levels of §3.2.2.4):

0. straight: constant random speed.
1. circles: ``v ~ U[0.2, 0.6]`` m/s, ``w ~ U[0.3, 0.8]`` rad/s (random turn sign).
2. smoothed random curves: ``V_l^t = V_l^{t-1} - (V_l^{t-1} - R_1)/3``,
   ``V_a^t = V_a^{t-1} - (V_a^{t-1} - R_2)/3`` with ``R_1 ~ U[0, 1]``,
   ``R_2 ~ U[-1, 1]`` drawn every step, initial values as for circles.
3. drawn paths (a library of 10 hand-shaped paths, ~50 m in all, plus
   their reverses) tracked by a PID from a random start point (angular gains
   0.5/0/0.03, linear 1.0/0/0.05, follow-notes.md).

All functions are pure; ``T`` (number of steps) is static.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxfollow.follow.geometry import wrap_angle
from jaxfollow.follow.world.robot import integrate_arc

LEVELS = ("straight", "circle", "curve", "path")

# PID gains of the published code (follow-notes.md): (P, I, D)
ANGULAR_PID = (0.5, 0.0, 0.03)
LINEAR_PID = (1.0, 0.0, 0.05)


def unicycle_rollout(pose0: jax.Array, v: jax.Array, w: jax.Array, dt: float) -> jax.Array:
    """Person states ``(T + 1, 5)`` from a start pose ``(3,)`` and speeds ``v, w`` ``(T,)``.

    Row ``t`` holds the pose at time ``t dt`` and the speeds applied from
    there (the last row repeats the last speeds).
    """

    def f(pose, vw):
        nxt = integrate_arc(pose, vw[0], vw[1], dt)
        return nxt, nxt

    vw = jnp.stack([v, w], axis=-1).astype(jnp.float32)
    _, poses = jax.lax.scan(f, pose0.astype(jnp.float32), vw)
    poses = jnp.concatenate([pose0[None].astype(jnp.float32), poses], axis=0)
    vw = jnp.concatenate([vw, vw[-1:]], axis=0)
    return jnp.concatenate([poses, vw], axis=-1)


def straight(key: jax.Array, T: int, dt: float, speed_range=(0.2, 1.0), pose0=None) -> jax.Array:
    """Level 0: walk straight at a random constant speed, ``(T + 1, 5)``."""
    k1, k2 = jax.random.split(key)
    pose0 = _random_pose0(k2) if pose0 is None else jnp.asarray(pose0, jnp.float32)
    v = jax.random.uniform(k1, (), minval=speed_range[0], maxval=speed_range[1])
    return unicycle_rollout(pose0, jnp.full((T,), v), jnp.zeros((T,)), dt)


def circle(key: jax.Array, T: int, dt: float, v_range=(0.2, 0.6), w_range=(0.3, 0.8), pose0=None) -> jax.Array:
    """Level 1: a circle, ``v ~ U[0.2, 0.6]``, ``|w| ~ U[0.3, 0.8]`` with a random sign, ``(T + 1, 5)``."""
    k1, k2, k3, k4 = jax.random.split(key, 4)
    pose0 = _random_pose0(k4) if pose0 is None else jnp.asarray(pose0, jnp.float32)
    v = jax.random.uniform(k1, (), minval=v_range[0], maxval=v_range[1])
    w = jax.random.uniform(k2, (), minval=w_range[0], maxval=w_range[1])
    w = jnp.where(jax.random.bernoulli(k3), w, -w)
    return unicycle_rollout(pose0, jnp.full((T,), v), jnp.full((T,), w), dt)


def smoothed_curve(key: jax.Array, T: int, dt: float, v_range=(0.2, 0.6), w_range=(0.3, 0.8), pose0=None) -> jax.Array:
    """Level 2: smoothed random curves, the update rule of §3.2.2.4, ``(T + 1, 5)``."""
    k1, k2, k3, k4, k5 = jax.random.split(key, 5)
    pose0 = _random_pose0(k5) if pose0 is None else jnp.asarray(pose0, jnp.float32)
    v0 = jax.random.uniform(k1, (), minval=v_range[0], maxval=v_range[1])
    w0 = jax.random.uniform(k2, (), minval=w_range[0], maxval=w_range[1])
    w0 = jnp.where(jax.random.bernoulli(k3), w0, -w0)
    r1 = jax.random.uniform(k4, (T, 2), minval=jnp.array([0.0, -1.0]), maxval=jnp.array([1.0, 1.0]))

    def f(vw, r):
        nxt = vw - (vw - r) / 3.0
        return nxt, vw

    _, vw = jax.lax.scan(f, jnp.stack([v0, w0]), r1)
    return unicycle_rollout(pose0, vw[:, 0], vw[:, 1], dt)


def _random_pose0(key: jax.Array) -> jax.Array:
    """Person start at the origin with a uniformly random heading (the world has no obstacles)."""
    return jnp.array([0.0, 0.0, 0.0], jnp.float32).at[2].set(jax.random.uniform(key, (), minval=-jnp.pi, maxval=jnp.pi))


# ----------------------------------------------------------------------------- drawn paths

def catmull_rom(points: np.ndarray, samples_per_segment: int = 20) -> np.ndarray:
    """Uniform Catmull-Rom spline through ``points`` ``(N, 2)`` -> ``(M, 2)`` (numpy, host side)."""
    p = np.asarray(points, np.float64)
    if p.ndim != 2 or p.shape[0] < 2:
        raise ValueError(f"catmull_rom: need (N >= 2, D) points, got {p.shape}")
    ext = np.concatenate([2 * p[:1] - p[1:2], p, 2 * p[-1:] - p[-2:-1]], axis=0)
    u = np.linspace(0.0, 1.0, samples_per_segment, endpoint=False)[:, None]
    out = []
    for i in range(1, len(ext) - 2):
        p0, p1, p2, p3 = ext[i - 1], ext[i], ext[i + 1], ext[i + 2]
        out.append(
            0.5 * ((2 * p1) + (-p0 + p2) * u + (2 * p0 - 5 * p1 + 4 * p2 - p3) * u**2 + (-p0 + 3 * p1 - 3 * p2 + p3) * u**3)
        )
    out.append(p[-1:])
    return np.concatenate(out, axis=0)


def resample_arclength(xy: np.ndarray, spacing: float = 0.05) -> np.ndarray:
    """Points ``(M, 2)`` evenly spaced by ``spacing`` m along the polyline ``xy`` ``(N, 2)``."""
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(np.floor(s[-1] / spacing)) + 1, 2)
    si = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(si, s, xy[:, 0]), np.interp(si, s, xy[:, 1])], axis=-1)


# Ten hand-shaped ("drawn") paths of roughly 5 m each, waypoints in metres.
_DRAWN_WAYPOINTS = (
    [(0, 0), (1.5, 0.2), (3.0, 1.0), (4.2, 2.2)],
    [(0, 0), (1.2, -0.5), (2.5, -0.4), (3.5, 0.5), (4.2, 1.6)],
    [(0, 0), (1.0, 0.8), (2.0, 0.9), (3.0, 0.1), (4.0, -0.6), (4.8, -0.4)],
    [(0, 0), (1.5, 0.0), (2.5, 1.0), (2.5, 2.5), (1.8, 3.2)],
    [(0, 0), (0.8, 0.8), (1.8, 1.2), (3.0, 1.0), (4.0, 1.6), (4.6, 2.6)],
    [(0, 0), (1.3, 0.3), (2.2, -0.6), (3.0, -1.8), (4.2, -2.2)],
    [(0, 0), (1.0, -0.2), (1.8, 0.6), (2.0, 1.8), (3.0, 2.6), (4.0, 2.5)],
    [(0, 0), (2.0, 0.0), (3.0, 0.6), (3.2, 1.6), (2.6, 2.4)],
    [(0, 0), (0.9, 0.6), (1.9, 0.5), (2.8, -0.3), (3.9, -0.3), (4.6, 0.5)],
    [(0, 0), (1.4, -0.8), (2.8, -0.8), (3.6, 0.2), (3.8, 1.5)],
)


def drawn_path_library(spacing: float = 0.05, reverses: bool = True) -> dict:
    """The drawn-path library of §3.2.2.4 as padded arrays (numpy).

    Returns a dict with ``xy`` ``(P, N, 2)`` points every ``spacing`` m
    (padded with the last point), ``s`` ``(P, N)`` arc length (padding keeps
    increasing by 1e-3 m so ``jnp.interp`` stays monotone) and ``length``
    ``(P,)`` total length in m.  ``P = 20`` with reverses (10 without).
    """
    return _pack_paths([np.asarray(w, np.float64) for w in _DRAWN_WAYPOINTS], spacing, reverses)


def _pack_paths(waypoints: list, spacing: float, reverses: bool) -> dict:
    paths = [resample_arclength(catmull_rom(w), spacing) for w in waypoints]
    if reverses:
        paths = paths + [p[::-1].copy() for p in paths]
    n = max(len(p) for p in paths)
    xy = np.zeros((len(paths), n, 2), np.float32)
    s = np.zeros((len(paths), n), np.float32)
    length = np.zeros((len(paths),), np.float32)
    for i, p in enumerate(paths):
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        si = np.concatenate([[0.0], np.cumsum(seg)])
        xy[i, : len(p)] = p
        xy[i, len(p):] = p[-1]
        s[i, : len(p)] = si
        s[i, len(p):] = si[-1] + 1e-3 * np.arange(1, n - len(p) + 1)
        length[i] = si[-1]
    return {"xy": xy, "s": s, "length": length}


def _path_point(xy: jax.Array, s: jax.Array, q: jax.Array) -> jax.Array:
    return jnp.stack([jnp.interp(q, s, xy[:, 0]), jnp.interp(q, s, xy[:, 1])], axis=-1)


def pid_track(
    xy: jax.Array,
    s: jax.Array,
    length: jax.Array,
    start_s: jax.Array,
    T: int,
    dt: float,
    speed: float | jax.Array = 0.6,
    max_v: float = 1.0,
    max_w: float = 1.0,
    angular_pid=ANGULAR_PID,
    linear_pid=LINEAR_PID,
) -> jax.Array:
    """Person tracking a path with PID controllers, ``(T + 1, 5)``.

    A carrot moves along the path (``xy`` ``(N, 2)``, arc length ``s``
    ``(N,)``, total ``length``) at ``speed`` m/s from ``start_s``, and stops at
    the end.  The person, a unicycle starting on the path at ``start_s`` facing
    along it, drives its speed with the linear PID on the distance to the
    carrot and its turn rate with the angular PID on the heading error towards
    it (gains from follow-notes.md), ``v`` clipped to [0, max_v] and ``w`` to
    ±max_w.
    """
    start_s = jnp.minimum(start_s, length - 0.1)
    p0 = _path_point(xy, s, start_s)
    p1 = _path_point(xy, s, start_s + 0.1)
    h0 = jnp.arctan2(p1[1] - p0[1], p1[0] - p0[0])
    pose0 = jnp.stack([p0[0], p0[1], h0])
    kpa, kia, kda = angular_pid
    kpl, kil, kdl = linear_pid

    def f(carry, t):
        pose, ie_a, pe_a, ie_l, pe_l = carry
        cs = jnp.minimum(start_s + speed * (t + 1) * dt, length)
        c = _path_point(xy, s, cs)
        dx, dy = c[0] - pose[0], c[1] - pose[1]
        dist = jnp.sqrt(dx * dx + dy * dy)
        ea = wrap_angle(jnp.arctan2(dy, dx) - pose[2])
        ea = jnp.where(dist < 0.05, 0.0, ea)
        ie_a2, ie_l2 = ie_a + ea * dt, ie_l + dist * dt
        w = jnp.clip(kpa * ea + kia * ie_a2 + kda * (ea - pe_a) / dt, -max_w, max_w)
        # drive only the along-heading part of the error so the walker does not orbit the carrot
        el = dist * jnp.maximum(jnp.cos(ea), 0.0)
        v = jnp.clip(kpl * el + kil * ie_l2 + kdl * (el - pe_l) / dt, 0.0, max_v)
        nxt = integrate_arc(pose, v, w, dt)
        return (nxt, ie_a2, ea, ie_l2, el), jnp.concatenate([pose, jnp.stack([v, w])])

    init = (pose0.astype(jnp.float32), 0.0, 0.0, 0.0, 0.0)
    (last, *_), rows = jax.lax.scan(f, init, jnp.arange(T, dtype=jnp.float32))
    last_row = jnp.concatenate([last, rows[-1, 3:]])
    return jnp.concatenate([rows, last_row[None]], axis=0)


def library_path(key: jax.Array, T: int, dt: float, library: dict, speed_range=(0.4, 0.8)) -> jax.Array:
    """Level 3: a random library path from a random start point, tracked by the PID, ``(T + 1, 5)``."""
    k1, k2, k3 = jax.random.split(key, 3)
    i = jax.random.randint(k1, (), 0, library["xy"].shape[0])
    xy, s, length = jnp.asarray(library["xy"])[i], jnp.asarray(library["s"])[i], jnp.asarray(library["length"])[i]
    start = jax.random.uniform(k2, ()) * 0.5 * length
    speed = jax.random.uniform(k3, (), minval=speed_range[0], maxval=speed_range[1])
    return pid_track(xy, s, length, start, T, dt, speed=speed)


def sample_person(
    key: jax.Array,
    level_probs: jax.Array,
    T: int,
    dt: float,
    library: dict,
    straight_speed=(0.2, 1.0),
) -> jax.Array:
    """A person table ``(T + 1, 5)`` from a level drawn with probabilities ``level_probs`` ``(4,)``.

    Levels follow :data:`LEVELS`.  All four models are computed and one is
    selected (cheap next to the steps, and vmap-friendly).
    """
    kl, k0, k1, k2, k3 = jax.random.split(key, 5)
    level = jax.random.choice(kl, 4, p=jnp.asarray(level_probs, jnp.float32))
    tables = jnp.stack(
        [
            straight(k0, T, dt, straight_speed),
            circle(k1, T, dt),
            smoothed_curve(k2, T, dt),
            library_path(k3, T, dt, library),
        ]
    )
    return tables[level]


def curriculum_probs(episode: int) -> np.ndarray:
    """Level probabilities ``(4,)`` for training episode ``episode`` (the published schedule, follow-notes.md).

    straight (< 510, the slow-straight stage folded in), circle (< 700),
    curves (< 1000, random speed with fixed turn folded into curves), then
    half drawn paths and half a random earlier level.
    """
    if episode < 510:
        return np.array([1.0, 0.0, 0.0, 0.0])
    if episode < 700:
        return np.array([0.0, 1.0, 0.0, 0.0])
    if episode < 1000:
        return np.array([0.0, 0.0, 1.0, 0.0])
    return np.array([1 / 6, 1 / 6, 1 / 6, 0.5])
