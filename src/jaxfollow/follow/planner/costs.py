"""The optimiser's cost: weighted residuals of a band (TEB's g2o edges, thesis §3.2.2; follow-notes.md).

``cost = sum(residuals ** 2)`` per lane; each residual is ``sqrt(weight) * e``
of one TEB edge (velocity / acceleration limits, kinematics, forward drive,
time, person distance now and predicted, goal).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxfollow.follow.planner.band import _Ctx, _person_at, _wrap
from jaxfollow.follow.planner.params import PlannerParams


def _hinge_interval(x, lo, hi):
    return jnp.maximum(0.0, x - hi) + jnp.maximum(0.0, lo - x)


def _segment_vel(X, Y, TH, DT, cth=None, sth=None):
    """Signed linear (|ds| / dt with the sign of the projection on the start
    heading, as TEB) and angular velocity per segment, ``(K - 1, N)`` each."""
    if cth is None:
        cth, sth = jnp.cos(TH), jnp.sin(TH)
    dx, dy = X[1:] - X[:-1], Y[1:] - Y[:-1]
    proj = dx * cth[:-1] + dy * sth[:-1]
    dist = jnp.sqrt(dx**2 + dy**2 + 1e-9)
    v = jnp.tanh(proj / 1e-3) * dist / DT
    w = _wrap(TH[1:] - TH[:-1]) / DT
    return v, w, proj


def _residuals(X, Y, TH, DT, c: _Ctx, params: PlannerParams, T=None):
    """All weighted residuals ``(R, N)``; the cost is their squared sum per lane.

    ``X, Y, TH`` ``(K, N)`` (row 0 = the current robot pose), ``DT``
    ``(K - 1, N)``.  ``T`` ``(K - 1, N)``: the pose times ``t_1..t_{K-1}`` (s),
    by default ``cumsum(DT)``; passing them separately makes every residual
    depend on at most a few neighbouring variables (:func:`_jac_structure`).
    Row layout: kinematics, forward, time, v, w (K - 1 each), linear and
    angular acceleration (K each, K - 1 with ``free_goal_vel``), distance to
    the predicted and to the current person (2 (K - 1) each: poses 1..K-1,
    then the segment midpoints), goal position (2), goal heading (1).
    """
    if T is None:
        T = jnp.cumsum(DT, axis=0)
    sq = np.sqrt
    eps = params.penalty_eps
    cth, sth = jnp.cos(TH), jnp.sin(TH)
    v, w, proj = _segment_vel(X, Y, TH, DT, cth, sth)
    dx, dy = X[1:] - X[:-1], Y[1:] - Y[:-1]
    r_kin = sq(params.w_kinematics) * ((cth[:-1] + cth[1:]) * dy - (sth[:-1] + sth[1:]) * dx)
    r_fwd = sq(params.w_forward) * jnp.maximum(0.0, -proj)
    r_time = sq(params.w_time) * DT
    r_v = sq(params.w_v) * _hinge_interval(v, params.min_v * (1 - eps), params.max_v * (1 - eps))
    r_w = sq(params.w_w) * _hinge_interval(w, -params.max_w * (1 - eps), params.max_w * (1 - eps))
    # accelerations: start (from the measured velocity), interior, goal; the
    # goal moves with the person (follow-ahead goals live in the person's
    # frame): at the band's end time it has moved by the person's predicted
    # displacement, and the band should end at the goal's speed
    t_end = T[-1]
    if params.goal_follows_person:
        ex, ey = _person_at(jnp.stack([t_end, t_end + 0.1]), c, params.ref_dt)
        gx, gy = c.gx + ex[0] - c.px, c.gy + ey[0] - c.py
        v_goal = ((ex[1] - ex[0]) * cth[-1] + (ey[1] - ey[0]) * sth[-1]) / 0.1
    else:
        gx, gy = c.gx, c.gy
        v_goal = jnp.zeros_like(t_end)
    vv = jnp.concatenate([c.v0[None], v, v_goal[None]])
    ww = jnp.concatenate([c.w0[None], w, jnp.zeros_like(w[:1])])
    tt = jnp.concatenate([DT[:1], 0.5 * (DT[1:] + DT[:-1]), DT[-1:]])
    if params.free_goal_vel:
        vv, ww, tt = vv[:-1], ww[:-1], tt[:-1]
    a = (vv[1:] - vv[:-1]) / tt
    al = (ww[1:] - ww[:-1]) / tt
    amax, almax = params.max_acc * (1 - eps), params.max_ang_acc * (1 - eps)
    r_acc = sq(params.w_acc) * _hinge_interval(a, -amax, amax)
    r_alp = sq(params.w_ang_acc) * _hinge_interval(al, -almax, almax)
    # distance to the person at the poses 1..K-1 and the segment midpoints
    t = jnp.concatenate([jnp.zeros_like(T[:1]), T])
    qx = jnp.concatenate([X[1:], 0.5 * (X[1:] + X[:-1])])
    qy = jnp.concatenate([Y[1:], 0.5 * (Y[1:] + Y[:-1])])
    qt = jnp.concatenate([t[1:], 0.5 * (t[1:] + t[:-1])])
    ppx, ppy = _person_at(qt, c, params.ref_dt)
    dist_pred = jnp.sqrt((qx - ppx) ** 2 + (qy - ppy) ** 2 + 1e-6)
    dist_now = jnp.sqrt((qx - c.px) ** 2 + (qy - c.py) ** 2 + 1e-6)
    dmin, dinf = params.min_person_dist, params.inflation_dist
    r_pp = jnp.sqrt(
        params.w_person * jnp.maximum(0.0, dmin - dist_pred) ** 2
        + params.w_person_inflation * jnp.maximum(0.0, dinf - dist_pred) ** 2
        + 1e-12
    )
    r_pn = jnp.sqrt(
        params.w_person_now * jnp.maximum(0.0, dmin - dist_now) ** 2
        + params.w_person_now_inflation * jnp.maximum(0.0, dinf - dist_now) ** 2
        + 1e-12
    )
    r_goal = sq(params.w_goal) * jnp.stack([X[-1] - gx, Y[-1] - gy])
    r_gth = sq(params.w_goal_theta) * _wrap(TH[-1] - c.gth)[None]
    return jnp.concatenate([r_kin, r_fwd, r_time, r_v, r_w, r_acc, r_alp, r_pp, r_pn, r_goal, r_gth])


def _unpack(xv, x0, y0, th0, K):
    """Packed variables ``(4 (K-1), N)`` = ``[x_1.., y_1.., theta_1.., dt..]`` -> ``(X, Y, TH, DT)``."""
    S = K - 1
    X = jnp.concatenate([x0[None], xv[:S]])
    Y = jnp.concatenate([y0[None], xv[S : 2 * S]])
    TH = jnp.concatenate([th0[None], xv[2 * S : 3 * S]])
    return X, Y, TH, xv[3 * S :]


def _pack(X, Y, TH, DT):
    return jnp.concatenate([X[1:], Y[1:], TH[1:], DT])


def _plan_cost_lanes(X, Y, TH, DT, c: _Ctx, params: PlannerParams):
    return jnp.sum(_residuals(X, Y, TH, DT, c, params) ** 2, axis=0)
