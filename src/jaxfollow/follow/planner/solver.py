"""Levenberg-Marquardt solver and one planning cycle on lanes (warm start, iterations, command, filter)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxfollow.follow.planner.band import _Ctx, _command, _fresh_band, _shift
from jaxfollow.follow.planner.costs import _pack, _plan_cost_lanes, _residuals, _unpack
from jaxfollow.follow.planner.banded import solve_banded
from jaxfollow.follow.planner.jacobian import T_, TH_, X_, Y_, normal_equations
from jaxfollow.follow.planner.params import PlannerParams
from jaxfollow.follow.planner.safety import _safety_filter


def _lm_direction(xv, lam, x0, y0, th0, c: _Ctx, params: PlannerParams):
    """The Levenberg–Marquardt step ``(n, N)``: ``(J^T J + lam D) dx = -J^T r``, ``D = diag(J^T J) + 1e-3``.

    ``J`` is the Jacobian with respect to the packed band (poses and
    intervals).  The system is solved in time variables
    (:mod:`.jacobian`): with ``y = M x`` (the intervals replaced by the pose
    times ``t = cumsum(dt)``) it reads ``(J_y^T J_y + lam M^-T D M^-1) dy =
    -J_y^T r`` — the same step, ``dx = M^-1 dy`` — and both matrices are
    block-banded: ``M^-T D M^-1`` is ``D`` on the poses and ``Delta^T D_dt
    Delta`` (tridiagonal) on the times.  Solved by the Cholesky
    of :mod:`.banded`.
    """
    K = params.n_poses
    X, Y, TH, DT = _unpack(xv, x0, y0, th0, K)
    _, H, g = normal_equations(X, Y, TH, jnp.cumsum(DT, axis=0), c, params)
    # D of the interval form: poses as they are; the interval dt_j moves the
    # times t_{j+1}..t_S together, so D_dt[j] = sum of H's time block over k, l >= j
    e = H[0, T_, T_] + 2.0 * (H[1, T_, T_] + H[2, T_, T_])
    d_dt = jnp.flip(jnp.cumsum(jnp.flip(e, 0), 0), 0) + 1e-3  # (S, N)
    d_next = jnp.concatenate([d_dt[1:], jnp.zeros_like(d_dt[:1])])
    diag = jnp.concatenate([jnp.stack([H[0, a, a] for a in (X_, Y_, TH_)]) + 1e-3, (d_dt + d_next)[None]])
    b = H.shape[1]
    eye = jnp.asarray(np.eye(b), H.dtype)[:, :, None, None]
    e_tt = jnp.asarray(np.eye(b)[T_][:, None] * np.eye(b)[T_][None], H.dtype)[:, :, None, None]
    H = jnp.concatenate([(H[0] + eye * (lam * diag)[:, None])[None], (H[1] - e_tt * (lam * d_next))[None], H[2:]])
    dy = solve_banded(H, -g)  # (4, S, N)
    dT = dy[T_]
    return jnp.concatenate([dy[X_], dy[Y_], dy[TH_], dT - jnp.concatenate([jnp.zeros_like(dT[:1]), dT[:-1]])])


_ALPHAS = (1.0, 0.5, 0.25, 0.1)


def _lm(xv, x0, y0, th0, c: _Ctx, params: PlannerParams):
    """``params.iterations`` Levenberg–Marquardt steps from the packed band ``xv`` ``(n, N)``."""
    K = params.n_poses
    S = K - 1
    n = 4 * S
    is_dt = (np.arange(n) >= 3 * S)[:, None]

    def project(x):
        return jnp.where(is_dt, jnp.clip(x, params.min_dt, params.max_dt), x)

    def cost(x):
        X, Y, TH, DT = _unpack(x, x0, y0, th0, K)
        return jnp.sum(_residuals(X, Y, TH, DT, c, params) ** 2, axis=0)

    alphas = _ALPHAS[: params.line_search]

    def body(carry, _):
        x, lam, cst = carry
        dx = _lm_direction(x, lam, x0, y0, th0, c, params)
        # a short backtracking search along the LM step: hinge penalties make
        # the full Gauss-Newton step overshoot often; residual evaluations are
        # cheap next to the Jacobian
        cands = [project(x + a * dx) for a in alphas]
        costs = jnp.stack([cost(xc) for xc in cands])  # (A, N)
        costs = jnp.where(jnp.isfinite(costs), costs, jnp.inf)
        best = jnp.argmin(costs, axis=0)
        c_new = jnp.min(costs, axis=0)
        x_new = cands[0]
        for i in range(1, len(cands)):
            x_new = jnp.where(best == i, cands[i], x_new)
        ok = c_new < cst
        x = jnp.where(ok, x_new, x)
        cst = jnp.where(ok, c_new, cst)
        lam = jnp.where(ok, jnp.where(best == 0, lam * 0.3, lam), lam * 10.0)
        lam = jnp.clip(lam, 1e-6, 1e6)
        return (x, lam, cst), None

    x = project(xv)
    lam = jnp.full(x.shape[-1:], params.lm_lambda, x.dtype)
    (x, _, _), _ = jax.lax.scan(body, (x, lam, cost(x)), None, length=params.iterations)
    return x


def _plan_step_lanes(band, robot, c: _Ctx, params: PlannerParams):
    """One planning cycle on lanes: ``band = (X, Y, TH, DT)``, ``robot = (x, y, th)``
    ``(N,)`` each.  Returns ``((v, w), band)``."""
    X, Y, TH, DT = band
    rx, ry, rth = robot
    K = params.n_poses
    # warm start vs. fresh band (sanity reset)
    warm = _shift(X, Y, TH, DT, rx, ry, rth, c, params)
    fresh = _fresh_band(rx, ry, rth, c, params)
    finite = jnp.all(jnp.isfinite(jnp.concatenate(warm)), axis=0)
    warm = tuple(jnp.where(finite, a, b) for a, b in zip(warm, fresh))
    near_start = jnp.sqrt((X[1] - rx) ** 2 + (Y[1] - ry) ** 2) < params.reset_start_dist
    near_goal = jnp.sqrt((X[-1] - c.gx) ** 2 + (Y[-1] - c.gy) ** 2) < params.reset_goal_dist
    use_warm = finite & near_start & near_goal & (_plan_cost_lanes(*warm, c, params) <= _plan_cost_lanes(*fresh, c, params))
    init = tuple(jnp.where(use_warm, a, b) for a, b in zip(warm, fresh))
    xv = _lm(_pack(*init), rx, ry, rth, c, params)
    new = _unpack(xv, rx, ry, rth, K)
    v, w = _command(*new, params)
    v = jnp.clip(v, params.min_v, params.max_v)
    w = jnp.clip(w, -params.max_w, params.max_w)
    # goal tolerance (PlannerParams.goal_tolerance; 0 leaves the command as is)
    hold = (jnp.sqrt((rx - c.gx) ** 2 + (ry - c.gy) ** 2) < params.goal_tolerance) & (
        c.pvx * c.pvx + c.pvy * c.pvy < params.hold_speed * params.hold_speed)
    v, w = jnp.where(hold, 0.0, v), jnp.where(hold, 0.0, w)
    # command filter (PlannerParams.cmd_smoothing / cmd_smoothing_w; 1 leaves
    # the command exactly as is)
    v = jnp.where(params.cmd_smoothing < 1.0, c.v0 + params.cmd_smoothing * (v - c.v0), v)
    w = jnp.where(params.cmd_smoothing_w < 1.0, c.w0 + params.cmd_smoothing_w * (w - c.w0), w)
    if params.safety_filter:
        v, w = _safety_filter(v, w, rx, ry, rth, c.v0, c, params)
    ok = jnp.isfinite(v) & jnp.isfinite(w) & jnp.all(jnp.isfinite(xv), axis=0)
    v, w = jnp.where(ok, v, 0.0), jnp.where(ok, w, 0.0)
    new = tuple(jnp.where(ok, a, b) for a, b in zip(new, fresh))
    return (v, w), new
