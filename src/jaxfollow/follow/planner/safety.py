"""Safety filter on the optimiser's command (lanes): brake, and yield when braking is not enough."""

from __future__ import annotations

import jax.numpy as jnp

from jaxfollow.follow.planner.band import _Ctx, _person_at
from jaxfollow.follow.planner.params import PlannerParams


def _brake_cap(v, w, rx, ry, rth, v_now, c: _Ctx, params: PlannerParams):
    """Cap ``v`` so the closing speed to the person stays brakeable (lanes ``(N,)``).

    With ``d`` the distance to the person and ``u`` the unit vector to them,
    the robot's closing speed ``v (cos th, sin th) . u - person_vel . u`` must
    not exceed ``sqrt(2 max_acc (d - safety_dist - v_now cmd_dt))`` (zero
    inside the safety distance; one control period of reaction).  Only
    forward (towards the person) commands are capped; the cap may become a
    reverse command, clipped at ``min_v``.
    """
    relx, rely = c.px - rx, c.py - ry
    d = jnp.sqrt(relx**2 + rely**2 + 1e-9)
    ux, uy = relx / d, rely / d
    ch, sh = jnp.cos(rth), jnp.sin(rth)
    cosang = ch * ux + sh * uy  # heading . u
    gap = d - params.safety_dist - jnp.maximum(v_now, 0.0) * params.cmd_dt
    allowed = jnp.sqrt(2.0 * params.max_acc * jnp.maximum(gap, 0.0) + 1e-9)
    vmax_dir = (allowed + c.pvx * ux + c.pvy * uy) / jnp.maximum(cosang, 1e-3)
    capped = jnp.clip(jnp.minimum(v, vmax_dir), params.min_v, params.max_v)
    # only when, at the commanded velocity, the closest approach within the
    # horizon comes inside the safety distance
    vrx, vry = c.pvx - v * ch, c.pvy - v * sh
    t_cpa = jnp.clip(-(relx * vrx + rely * vry) / (vrx**2 + vry**2 + 1e-6), 0.0, params.safety_horizon)
    miss = jnp.sqrt((relx + vrx * t_cpa) ** 2 + (rely + vry * t_cpa) ** 2 + 1e-9)
    return jnp.where((cosang > 0.05) & (miss < params.safety_dist), capped, v)


def _clearance(v, w, rx, ry, rth, c: _Ctx, params: PlannerParams):
    """Smallest predicted robot-person distance over ``yield_horizon`` for held commands.

    ``v``, ``w``: ``(K, N)`` commands (K candidates per lane), held for the
    horizon; the robot's velocity moves towards them under ``max_acc`` /
    ``max_ang_acc`` from its current ``(c.v0, c.w0)`` (as the world's robot
    does), the pose integrated in ``yield_steps`` steps.  The person follows the
    prediction ``c.pred`` and, as a second hypothesis, their current velocity;
    the smaller clearance counts.  Returns ``(K, N)`` m.
    """
    n = params.yield_steps
    dt = params.yield_horizon / n
    times = dt * jnp.arange(1, n + 1, dtype=jnp.result_type(rx))[:, None] * jnp.ones_like(rx)[None]  # (n, N)
    hyps = [_person_at(times, c._replace(pred=None), params.ref_dt)]  # (n, N) each
    if c.pred is not None:
        hyps.append(_person_at(times, c, params.ref_dt))
    x, y, th = rx[None], ry[None], rth[None]
    vk, wk = c.v0[None] * jnp.ones_like(v), c.w0[None] * jnp.ones_like(w)
    dmin = jnp.full(v.shape, jnp.inf, v.dtype)
    for k in range(n):  # a few fused elementwise steps over (K, N)
        vk = vk + jnp.clip(v - vk, -params.max_acc * dt, params.max_acc * dt)
        wk = wk + jnp.clip(w - wk, -params.max_ang_acc * dt, params.max_ang_acc * dt)
        mid = th + 0.5 * wk * dt
        x, y, th = x + vk * dt * jnp.cos(mid), y + vk * dt * jnp.sin(mid), th + wk * dt
        for px, py in hyps:
            dmin = jnp.minimum(dmin, jnp.sqrt((x - px[k]) ** 2 + (y - py[k]) ** 2 + 1e-12))
    return dmin


def _yield(v, w, rx, ry, rth, c: _Ctx, params: PlannerParams):
    """Replace a command whose predicted clearance falls under ``safety_dist`` (lanes ``(N,)``).

    Candidates: the command itself and a ``yield_grid`` grid of ``(v, w)``
    over the robot's limits.  A command that keeps ``safety_dist`` over the
    horizon (:func:`_clearance`) stays; otherwise the nearest candidate (velocity
    differences scaled by the limits' ranges) that keeps ``safety_dist +
    yield_margin`` (a replacement chosen at the bare limit is lost to the
    next prediction error), or, when none does, the one with the largest clearance: the robot steps out of the
    person's predicted path or lets them pass instead of holding its course
    (a walker faster than the robot, a person turning into it).
    """
    nv, nw = params.yield_grid
    gv = jnp.linspace(params.min_v, params.max_v, nv, dtype=v.dtype)
    gw = jnp.linspace(-params.max_w, params.max_w, nw, dtype=v.dtype)
    cv = jnp.concatenate([v[None], jnp.repeat(gv, nw)[:, None] * jnp.ones_like(v)[None]])  # (1 + nv nw, N)
    cw = jnp.concatenate([w[None], jnp.tile(gw, nv)[:, None] * jnp.ones_like(w)[None]])
    clear = _clearance(cv, cw, rx, ry, rth, c, params)
    need = params.safety_dist + jnp.where(jnp.arange(cv.shape[0]) == 0, 0.0, params.yield_margin)[:, None]
    safe = clear >= need
    dev = ((cv - v[None]) / (params.max_v - params.min_v)) ** 2 + ((cw - w[None]) / (2.0 * params.max_w)) ** 2
    score = jnp.where(safe, -dev, clear - 10.0)  # any safe candidate beats every unsafe one
    best = jnp.argmax(score, axis=0)
    pick = lambda a: jnp.take_along_axis(a, best[None], axis=0)[0]
    return pick(cv), pick(cw)


def _safety_filter(v, w, rx, ry, rth, v_now, c: _Ctx, params: PlannerParams):
    """The command after the safety filter (lanes ``(N,)``): ``(v, w)``.

    The brake cap (:func:`_brake_cap`) always; with ``params.safety_yield``
    the yield step (:func:`_yield`) on the capped command.
    """
    v = _brake_cap(v, w, rx, ry, rth, v_now, c, params)
    if params.safety_yield:
        v, w = _yield(v, w, rx, ry, rth, c, params)
    return v, w
