"""Closed-form Jacobian of the band residuals and the block-banded normal equations.

The solver works in *time variables*: per pose ``k = 1..S`` (``S = K - 1``;
pose 0 is the fixed robot pose at time 0) the block ``(x_k, y_k, theta_k,
t_k)`` with ``t_k`` the time of pose ``k`` and the intervals ``dt_j = t_{j+1}
- t_j``.  Every residual of :func:`~jaxfollow.follow.planner.costs._residuals`
then depends on at most three consecutive poses (an acceleration: two
segments), so ``J^T J`` is block-banded (4 x 4 blocks, two blocks off the
diagonal) and its entries are sums of products of a few closed-form partial
derivatives per row (TEB's g2o edges with analytic Jacobians; thesis
§3.2.2).  :func:`normal_equations` returns them in that banded form, lanes
(episodes) as the trailing axis; the solver (:mod:`.solver`) maps the
Levenberg–Marquardt step back to the intervals.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxfollow.follow.planner.band import _Ctx, _person_at_rate, _wrap
from jaxfollow.follow.planner.costs import _hinge_interval as _hinge
from jaxfollow.follow.planner.params import PlannerParams

X_, Y_, TH_, T_ = 0, 1, 2, 3  # components of a pose block
BLOCK = 4
BAND = 2  # blocks off the diagonal


class _Normal:
    """Accumulates ``J^T J`` (block band) and ``J^T r`` from groups of residual rows.

    A group is ``M`` rows (``M, N``) whose row ``m`` depends on pose
    ``start + m + off`` through each partial ``(off, comp, d (M, N))``;
    partials on pose 0 or beyond pose ``S`` are dropped (fixed / absent).
    Each group's partials are laid out as a dense window ``(4 W, M, N)`` over
    its ``W`` consecutive poses; groups of the same window and rows are
    summed together, so the products are a few large element-wise kernels.
    """

    def __init__(self, S: int):
        self.S = S
        self.rows: list = []
        self.buckets: dict = {}  # (start, first offset, W, M) -> [(window (4 W, M, N), r (M, N))]

    def add(self, r, start: int, parts):
        self.rows.append(r)
        offs = [o for o, _, _ in parts]
        o0, W = min(offs), max(offs) - min(offs) + 1
        M, N = r.shape
        win = [None] * (BLOCK * W)
        for off, comp, d in parts:
            i = BLOCK * (off - o0) + comp
            win[i] = d if win[i] is None else win[i] + d
        zero = jnp.zeros((M, N), r.dtype)
        win = jnp.stack([zero if d is None else d for d in win])
        self.buckets.setdefault((start, o0, W, M), []).append((win, r))

    def _place(self, vals, start, oa, ob):
        """Rows of ``vals`` ``(..., M, N)`` for poses ``p_a = start + m + oa <= p_b = start + m + ob``, both in
        ``1..S``, padded into block rows ``p_a - 1`` of an ``(..., S, N)`` array (None when no row is valid)."""
        M = vals.shape[-2]
        lo, hi = max(0, 1 - start - oa), min(M, self.S - start - ob + 1)
        if hi <= lo:
            return None
        b0 = start + lo + oa - 1
        pad = [(0, 0)] * (vals.ndim - 2) + [(b0, self.S - b0 - (hi - lo)), (0, 0)]
        return jnp.pad(vals[..., lo:hi, :], pad)

    def result(self, n_lanes, dtype):
        """``r`` ``(R, N)``, ``H`` ``(BAND + 1, 4, 4, S, N)`` with ``H[du, a, b, k] = (J^T J)[(k, a), (k + du, b)]``
        (blocks past the last pose are zero), ``g`` ``(4, S, N)``."""
        H = [[] for _ in range(BAND + 1)]
        g = []
        for (start, o0, W, M), items in self.buckets.items():
            wins = [w for w, _ in items]
            G = sum(w * r[None] for w, r in items)  # (4 W, M, N)
            for ia in range(W):
                a = slice(BLOCK * ia, BLOCK * ia + BLOCK)
                piece = self._place(G[a], start, o0 + ia, o0 + ia)
                if piece is not None:
                    g.append(piece)
                for ib in range(ia, W):
                    b = slice(BLOCK * ib, BLOCK * ib + BLOCK)
                    block = sum(w[a][:, None] * w[b][None] for w in wins)  # (4, 4, M, N)
                    piece = self._place(block, start, o0 + ia, o0 + ib)
                    if piece is not None:
                        H[ib - ia].append(piece)
        zero = jnp.zeros((BLOCK, BLOCK, self.S, n_lanes), dtype)
        H = jnp.stack([sum(h, zero) for h in H])
        return jnp.concatenate(self.rows), H, sum(g, jnp.zeros((BLOCK, self.S, n_lanes), dtype))


def _hinge_slope(x, lo, hi):
    """Derivative of ``max(0, x - hi) + max(0, lo - x)``: +1 above, -1 below, 0 inside."""
    return (x > hi).astype(x.dtype) - (x < lo).astype(x.dtype)


def _pad_rows(a, before: int, after: int):
    return jnp.pad(a, ((before, after), (0, 0)))


def normal_equations(X, Y, TH, T, c: _Ctx, params: PlannerParams):
    """Residuals and the block-banded Gauss–Newton system in time variables.

    ``X, Y, TH`` ``(K, N)`` (row 0 = the robot pose), ``T`` ``(K - 1, N)``:
    the times of poses ``1..K-1`` (s).  Returns ``r`` ``(R, N)`` (equal to
    ``_residuals(X, Y, TH, diff(T), c, params)``), ``H`` and ``g``
    (:meth:`_Normal.result`): ``J^T J`` and ``J^T r`` with ``J = dr / dy``,
    ``y`` the per-pose blocks ``(x_k, y_k, theta_k, t_k)``.  Row order,
    weights and formulas: those of ``_residuals`` (tested against
    ``jax.jacfwd`` and finite differences).
    """
    K = params.n_poses
    S = K - 1
    N = X.shape[-1]
    dtype = X.dtype
    sq = np.sqrt
    eps = params.penalty_eps
    acc = _Normal(S)
    t = jnp.concatenate([jnp.zeros_like(T[:1]), T])  # (K, N), t_0 = 0
    DT = t[1:] - t[:-1]
    cth, sth = jnp.cos(TH), jnp.sin(TH)
    c0, s0, c1, s1 = cth[:-1], sth[:-1], cth[1:], sth[1:]
    dx, dy = X[1:] - X[:-1], Y[1:] - Y[:-1]
    # segments j = 0..S-1: poses j (off 0) and j + 1 (off 1)
    a = sq(params.w_kinematics)
    csum, ssum = c0 + c1, s0 + s1
    acc.add(a * (csum * dy - ssum * dx), 0, [
        (0, X_, a * ssum), (1, X_, -a * ssum), (0, Y_, -a * csum), (1, Y_, a * csum),
        (0, TH_, -a * (s0 * dy + c0 * dx)), (1, TH_, -a * (s1 * dy + c1 * dx))])
    proj = dx * c0 + dy * s0
    dproj_dth = dy * c0 - dx * s0
    b = sq(params.w_forward)
    kf = -b * (proj < 0).astype(dtype)
    acc.add(b * jnp.maximum(0.0, -proj), 0, [
        (1, X_, kf * c0), (0, X_, -kf * c0), (1, Y_, kf * s0), (0, Y_, -kf * s0), (0, TH_, kf * dproj_dth)])
    e = sq(params.w_time)
    acc.add(e * DT, 0, [(1, T_, jnp.full_like(DT, e)), (0, T_, jnp.full_like(DT, -e))])
    # linear velocity v = tanh(proj / 1e-3) |d| / dt and its partials (per segment)
    dist = jnp.sqrt(dx**2 + dy**2 + 1e-9)
    sg = jnp.tanh(proj / 1e-3)
    v = sg * dist / DT
    dv_proj = (1.0 - sg * sg) / 1e-3 * dist / DT
    dv_x1 = dv_proj * c0 + sg / DT * dx / dist
    dv_y1 = dv_proj * s0 + sg / DT * dy / dist
    dv = {(0, X_): -dv_x1, (1, X_): dv_x1, (0, Y_): -dv_y1, (1, Y_): dv_y1,
          (0, TH_): dv_proj * dproj_dth, (1, T_): -v / DT, (0, T_): v / DT}
    w = _wrap(TH[1:] - TH[:-1]) / DT
    dw = {(1, TH_): 1.0 / DT, (0, TH_): -1.0 / DT, (1, T_): -w / DT, (0, T_): w / DT}
    kv = sq(params.w_v) * _hinge_slope(v, params.min_v * (1 - eps), params.max_v * (1 - eps))
    acc.add(sq(params.w_v) * _hinge(v, params.min_v * (1 - eps), params.max_v * (1 - eps)), 0,
            [(o, cc, kv * d) for (o, cc), d in dv.items()])
    kw = sq(params.w_w) * _hinge_slope(w, -params.max_w * (1 - eps), params.max_w * (1 - eps))
    acc.add(sq(params.w_w) * _hinge(w, -params.max_w * (1 - eps), params.max_w * (1 - eps)), 0,
            [(o, cc, kw * d) for (o, cc), d in dw.items()])
    # accelerations: rows m = 0..S (0..S-1 with free_goal_vel); row m compares
    # segment m - 1 (poses m - 1, m: offsets -1, 0) with segment m (0, 1)
    # over tt_m; the last row ends at the goal's speed
    t_end = t[-1]
    if params.goal_follows_person:
        ex, ey, evx, evy = _person_at_rate(jnp.stack([t_end, t_end + 0.1]), c, params.ref_dt)
        gx, gy = c.gx + ex[0] - c.px, c.gy + ey[0] - c.py
        v_goal = ((ex[1] - ex[0]) * cth[-1] + (ey[1] - ey[0]) * sth[-1]) / 0.1
        dvg = {(0, TH_): ((ey[1] - ey[0]) * cth[-1] - (ex[1] - ex[0]) * sth[-1]) / 0.1,
               (0, T_): ((evx[1] - evx[0]) * cth[-1] + (evy[1] - evy[0]) * sth[-1]) / 0.1}
    else:
        gx, gy = c.gx, c.gy
        v_goal = jnp.zeros_like(t_end)
        dvg = {}
    free = params.free_goal_vel
    M = S if free else S + 1
    tt = jnp.concatenate([DT[:1], 0.5 * (DT[1:] + DT[:-1]), DT[-1:]])[:M]

    def const_rows(vals):
        return jnp.broadcast_to(jnp.asarray(np.asarray(vals, np.float32), dtype)[:, None], (M, N))

    # d tt_m / d t: tt_0 = t_1; tt_m = (t_{m+1} - t_{m-1}) / 2; tt_S = t_S - t_{S-1}
    last = [] if free else [1.0]
    dtt = {(1, T_): const_rows([1.0] + [0.5] * (S - 1) + [0.0] * len(last)),
           (-1, T_): const_rows([0.0] + [-0.5] * (S - 1) + [-v for v in last])}
    if not free:
        dtt[(0, T_)] = const_rows([0.0] * S + [1.0])

    def rate_rows(vel, d_seg, end_val, d_end, w_lim, lim):
        """Acceleration-type rows: ``(vel_{m} - vel_{m-1}) / tt_m`` with the start / end values."""
        vv = jnp.concatenate([vel[0][None], vel[1], end_val[None]])[: M + 1]
        val = (vv[1:] - vv[:-1]) / tt
        parts = {}
        for (o, cc), d in d_seg.items():  # segment m (next; rows 0..S-1) and segment m - 1 (previous; rows 1..S)
            nxt = _pad_rows(d, 0, M - S)
            prv = _pad_rows(-d[: M - 1], 1, 0)
            parts[(o, cc)] = parts.get((o, cc), 0.0) + nxt
            parts[(o - 1, cc)] = parts.get((o - 1, cc), 0.0) + prv
        if not free:
            for key, d in d_end.items():
                parts[key] = parts.get(key, 0.0) + _pad_rows(d[None], S, 0)
        parts = {k: p / tt for k, p in parts.items()}
        for k, d in dtt.items():
            parts[k] = parts.get(k, 0.0) - val / tt * d
        kk = sq(w_lim) * _hinge_slope(val, -lim * (1 - eps), lim * (1 - eps))
        acc.add(sq(w_lim) * _hinge(val, -lim * (1 - eps), lim * (1 - eps)), 0,
                [(o, cc, kk * p) for (o, cc), p in parts.items()])

    rate_rows((c.v0, v), dv, v_goal, dvg, params.w_acc, params.max_acc)
    rate_rows((c.w0, w), dw, jnp.zeros_like(t_end), {}, params.w_ang_acc, params.max_ang_acc)
    # distance to the person (predicted, then now) at poses 1..S and at the segment midpoints
    qx = jnp.concatenate([X[1:], 0.5 * (X[1:] + X[:-1])])
    qy = jnp.concatenate([Y[1:], 0.5 * (Y[1:] + Y[:-1])])
    qt = jnp.concatenate([t[1:], 0.5 * (t[1:] + t[:-1])])
    ppx, ppy, pvx, pvy = _person_at_rate(qt, c, params.ref_dt)
    dmin, dinf = params.min_person_dist, params.inflation_dist
    for wa, wb, (hx, hy), moving in ((params.w_person, params.w_person_inflation, (ppx, ppy), True),
                                    (params.w_person_now, params.w_person_now_inflation, (c.px, c.py), False)):
        ux, uy = qx - hx, qy - hy
        d = jnp.sqrt(ux**2 + uy**2 + 1e-6)
        ha, hb = jnp.maximum(0.0, dmin - d), jnp.maximum(0.0, dinf - d)
        r = jnp.sqrt(wa * ha**2 + wb * hb**2 + 1e-12)
        k = -(wa * ha + wb * hb) / r / d  # dr / d(q - person) = k (ux, uy)
        dqx, dqy = k * ux, k * uy
        dqt = -k * (ux * pvx + uy * pvy) if moving else None
        for sl, start, offs, f in ((slice(0, S), 1, (0,), 1.0), (slice(S, 2 * S), 0, (0, 1), 0.5)):
            parts = []
            for o in offs:
                parts += [(o, X_, f * dqx[sl]), (o, Y_, f * dqy[sl])]
                if moving:
                    parts.append((o, T_, f * dqt[sl]))
            acc.add(r[sl], start, parts)
    # goal position (moving with the person) and heading at pose S
    wg = sq(params.w_goal)
    for val, comp, vel in ((X[-1] - gx, X_, evx[0] if params.goal_follows_person else None),
                           (Y[-1] - gy, Y_, evy[0] if params.goal_follows_person else None)):
        parts = [(0, comp, jnp.full((1, N), wg, dtype))]
        if vel is not None:
            parts.append((0, T_, -wg * vel[None]))
        acc.add(wg * val[None], S, parts)
    wt = sq(params.w_goal_theta)
    acc.add(wt * _wrap(TH[-1] - c.gth)[None], S, [(0, TH_, jnp.full((1, N), wt, dtype))])
    return acc.result(N, dtype)
