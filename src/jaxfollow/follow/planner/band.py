"""Band geometry of the optimiser: the person and goal over time, fresh and warm-started bands, the command.

All functions work on *lanes* (the package docstring): band quantities
``(K, N)`` / ``(K - 1, N)``, per-episode scalars ``(N,)``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxfollow.follow.geometry import wrap_angle_round as _wrap
from jaxfollow.follow.planner.params import PlannerParams


class _Ctx(NamedTuple):
    """What a band is optimised against, per lane: ``(N,)`` each, ``pred`` ``(H, 2, N)`` or None."""

    v0: Any  # current robot linear velocity, m/s
    w0: Any  # current robot angular velocity, rad/s
    gx: Any  # goal pose, world (m, m, rad)
    gy: Any
    gth: Any
    px: Any  # person position now, m
    py: Any
    pvx: Any  # person velocity now, m/s
    pvy: Any
    pred: Any  # predicted person positions at k * ref_dt, k = 1..H, m; or None


def _move_time(dist, vmax, amax):
    """Duration of a rest-to-rest move over ``dist`` (accelerate, cruise, brake), s."""
    return jnp.where(dist < vmax**2 / amax, 2.0 * jnp.sqrt(dist / amax + 1e-12), dist / vmax + vmax / amax)


def _person_at(times, c: _Ctx, ref_dt):
    """Person position at ``times`` ``(M, N)`` s: constant velocity, or the prediction
    interpolated linearly (held after its last sample).  Returns ``(x, y)``, ``(M, N)`` each."""
    x, y, _, _ = _person_at_rate(times, c, ref_dt)
    return x, y


def _person_at_rate(times, c: _Ctx, ref_dt):
    """:func:`_person_at` and its time derivative: ``(x, y, vx, vy)``, ``(M, N)`` each (m, m/s).

    The rate is the slope of the interpolated segment (0 once the prediction is
    held after its last sample), i.e. the derivative of the position almost everywhere.
    """
    if c.pred is None:
        return (c.px + times * c.pvx, c.py + times * c.pvy,
                jnp.broadcast_to(c.pvx, times.shape), jnp.broadcast_to(c.pvy, times.shape))
    path = jnp.concatenate([jnp.stack([c.px, c.py])[None], c.pred], axis=0)  # (H+1, 2, N)
    H1 = path.shape[0]
    u_raw = times / ref_dt
    u = jnp.clip(u_raw, 0.0, H1 - 1.0)
    i0 = jax.lax.stop_gradient(jnp.clip(jnp.floor(u), 0.0, H1 - 2.0))
    f = (u - i0)[:, None]  # (M, 1, N)
    h = jnp.arange(H1, dtype=times.dtype)[None, :, None]
    lo, hi = h == i0[:, None], h == i0[:, None] + 1.0  # (M, H+1, N)
    w = jnp.where(lo, 1.0 - f, 0.0) + jnp.where(hi, f, 0.0)
    inside = ((u_raw > 0.0) & (u_raw < H1 - 1.0)).astype(times.dtype) / ref_dt
    dw = (jnp.where(hi, 1.0, 0.0) - jnp.where(lo, 1.0, 0.0)) * inside[:, None]
    px, py = path[None, :, 0], path[None, :, 1]
    return (jnp.sum(w * px, axis=1), jnp.sum(w * py, axis=1), jnp.sum(dw * px, axis=1), jnp.sum(dw * py, axis=1))


def _goal_at(t, c: _Ctx, params: PlannerParams):
    """Goal position at time ``t`` ``(N,)`` s: moved with the person's predicted
    displacement if ``params.goal_follows_person``, else fixed.  ``(x, y)``, ``(N,)`` each."""
    if not params.goal_follows_person:
        return c.gx, c.gy
    ex, ey = _person_at(t[None], c, params.ref_dt)
    return c.gx + ex[0] - c.px, c.gy + ey[0] - c.py


def _select(onehot, a):
    """``a[idx]`` along axis 0 for a per-lane index given as a one-hot ``(K, N)`` mask."""
    return jnp.sum(jnp.where(onehot, a, 0.0), axis=0)


def _fresh_band(x0, y0, th0, c: _Ctx, params: PlannerParams):
    """Straight band robot -> goal, bent around the person when it passes close.

    Interior poses are pushed sideways (to the side of the line away from the
    person at their closest approach) by ``max(0, R - dist)`` with ``R`` the
    inflation distance and ``dist`` the smaller of the distances to the
    person now and to their predicted position at the pose's time (constant
    velocity or the prediction), so that a band through the person starts on
    one side of them instead of in a symmetric dead end.  Headings follow the
    direction of travel; the intervals are equal, summing to the duration of
    a rest-to-rest move (accelerate, cruise, brake) over the band's length
    and turning.  Lanes: ``x0, y0, th0`` ``(N,)``; returns ``(X, Y, TH, DT)``.
    """
    K = params.n_poses
    dtype = x0.dtype
    s = jnp.linspace(0.0, 1.0, K, dtype=dtype)[:, None]  # (K, 1)
    # duration of the move (two fixed-point steps when the goal moves with the
    # person) and the goal at the band's end
    ex, ey = c.gx, c.gy
    T0 = None
    for _ in range(2 if params.goal_follows_person else 1):
        L = jnp.sqrt((ex - x0) ** 2 + (ey - y0) ** 2 + 1e-12)
        T0 = _move_time(L, params.max_v, params.max_acc)
        ex, ey = _goal_at(T0, c, params)
    dx, dy = ex - x0, ey - y0
    L = jnp.sqrt(dx**2 + dy**2 + 1e-12)
    nx, ny = -dy / L, dx / L  # left normal
    lx, ly = x0 + s * dx, y0 + s * dy  # (K, N)
    ppx, ppy = _person_at(s * T0, c, params.ref_dt)
    R = params.inflation_dist
    d_now = jnp.sqrt((lx - c.px) ** 2 + (ly - c.py) ** 2 + 1e-12)
    d_pred = jnp.sqrt((lx - ppx) ** 2 + (ly - ppy) ** 2 + 1e-12)
    k = jnp.arange(K)[:, None]
    closest = k == jnp.argmin(d_pred, axis=0)[None]
    use_pred = jnp.min(d_pred, 0) < jnp.min(d_now, 0)
    cx = jnp.where(use_pred, _select(closest, ppx), c.px)
    cy = jnp.where(use_pred, _select(closest, ppy), c.py)
    side = dx * (cy - y0) - dy * (cx - x0)  # > 0: person to the left
    sgn = jnp.where(side > 0, -1.0, 1.0)
    push = jnp.maximum(0.0, R - jnp.minimum(d_now, d_pred)) * ((k > 0) & (k < K - 1))
    X = lx + sgn * push * nx
    Y = ly + sgn * push * ny
    sx, sy = X[1:] - X[:-1], Y[1:] - Y[:-1]
    seg_len = jnp.sqrt(sx**2 + sy**2 + 1e-12)
    travel = jnp.arctan2(sy, sx)  # (K-1, N)
    # headings continuous with the start heading (unwrapped band)
    travel_th = th0 + jnp.cumsum(_wrap(jnp.diff(jnp.concatenate([th0[None], travel]), axis=0)), axis=0)
    interp_th = th0 + s * _wrap(c.gth - th0)
    th_int = jnp.where(L > 0.2, travel_th[:-1], interp_th[1:-1])  # (K-2, N)
    th_end = th0 + _wrap(c.gth - th0)
    if K > 2:
        th_end = th_int[-1] + _wrap(th_end - th_int[-1])
    TH = jnp.concatenate([th0[None], th_int, th_end[None]])
    # time of a rest-to-rest move over the band, linear and angular, spread
    # uniformly over the intervals
    T = jnp.maximum(
        _move_time(jnp.sum(seg_len, 0), params.max_v, params.max_acc),
        _move_time(jnp.sum(jnp.abs(jnp.diff(TH, axis=0)), 0), params.max_w, params.max_ang_acc),
    )
    DT = jnp.clip(jnp.broadcast_to(T / (K - 1), (K - 1,) + T.shape), params.min_dt, params.max_dt)
    return X, Y, TH, DT



def _shift(X, Y, TH, DT, x0, y0, th0, c: _Ctx, params: PlannerParams):
    """Warm start: the old band advanced in time by ``cmd_dt``.

    The old band is resampled at ``K`` equally spaced times from ``cmd_dt``
    (what the robot should have driven since) to its end, so the velocity
    profile carries over; then its first pose is replaced by the current robot
    pose and its last by the (possibly moved) goal.  Headings are unwrapped
    relative to the current robot heading so that the band stays continuous.
    """
    K = params.n_poses
    t = jnp.concatenate([jnp.zeros_like(DT[:1]), jnp.cumsum(DT, axis=0)])  # (K, N)
    T_old = t[-1]
    s0 = jnp.minimum(params.cmd_dt, 0.5 * T_old)
    tau = s0 + jnp.arange(K, dtype=t.dtype)[:, None] * (T_old - s0) / (K - 1)  # (K, N)
    # piecewise-linear interpolation of each component at tau (t is increasing)
    seg = jnp.clip(jnp.sum(t[None, 1:-1] <= tau[:, None], axis=1), 0, K - 2)  # (K, N)
    k = jnp.arange(K)[None, :, None]
    oh0, oh1 = k == seg[:, None], k == seg[:, None] + 1  # (K, K, N)
    t0, t1 = _select_rows(oh0, t), _select_rows(oh1, t)
    f = jnp.clip((tau - t0) / jnp.maximum(t1 - t0, 1e-9), 0.0, 1.0)

    def interp(a):
        return _select_rows(oh0, a) * (1.0 - f) + _select_rows(oh1, a) * f

    Xn, Yn, THn = interp(X), interp(Y), interp(TH)
    DTn = jnp.broadcast_to((T_old - s0) / (K - 1), DT.shape)
    THn = THn + (th0 + _wrap(THn[1] - th0) - THn[1])
    g_th = THn[-2] + _wrap(c.gth - THn[-2])
    gx, gy = _goal_at(T_old - s0, c, params)
    Xn = jnp.concatenate([x0[None], Xn[1:-1], gx[None]])
    Yn = jnp.concatenate([y0[None], Yn[1:-1], gy[None]])
    THn = jnp.concatenate([th0[None], THn[1:-1], g_th[None]])
    return Xn, Yn, THn, jnp.clip(DTn, params.min_dt, params.max_dt)


def _select_rows(onehot, a):
    """``out[m] = a[idx[m]]`` per lane for a one-hot ``(M, K, N)`` and ``a`` ``(K, N)``."""
    return jnp.sum(jnp.where(onehot, a[None], 0.0), axis=1)


def _command(X, Y, TH, DT, params: PlannerParams):
    """Mean (v, w) along the band over its first ``cmd_dt`` seconds, ``(N,)`` each.

    The band pose at ``t = cmd_dt`` is interpolated linearly in time (held at
    the band's end); ``v`` is the displacement projected on the mean heading,
    ``w`` the heading change, both divided by ``cmd_dt``.
    """
    K = X.shape[0]
    t = jnp.concatenate([jnp.zeros_like(DT[:1]), jnp.cumsum(DT, axis=0)])
    T = params.cmd_dt
    i = jnp.clip(jnp.sum(t[1:-1] <= T, axis=0), 0, K - 2)
    k = jnp.arange(K)[:, None]
    oh0, oh1 = k == i[None], k == i[None] + 1
    f = jnp.clip((T - _select(oh0, t)) / _select(oh0[:-1], DT), 0.0, 1.0)
    x0, y0, th0 = _select(oh0, X), _select(oh0, Y), _select(oh0, TH)
    x1, y1, th1 = _select(oh1, X), _select(oh1, Y), _select(oh1, TH)
    px = x0 + f * (x1 - x0)
    py = y0 + f * (y1 - y0)
    pth = th0 + f * _wrap(th1 - th0)
    dth = pth - TH[0]
    mid = TH[0] + 0.5 * dth
    v = ((px - X[0]) * jnp.cos(mid) + (py - Y[0]) * jnp.sin(mid)) / T
    return v, dth / T
