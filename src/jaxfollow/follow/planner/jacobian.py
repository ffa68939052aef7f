"""Structure of the residual Jacobian: colouring and compressed forward mode.

Each residual touches only neighbouring poses / intervals once the pose times
are separate variables (:func:`_jac_structure`), so a few coloured ``jvp``
directions give the whole Jacobian (:func:`_jacobian`).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxfollow.follow.planner.band import _Ctx
from jaxfollow.follow.planner.costs import _residuals, _unpack
from jaxfollow.follow.planner.params import PlannerParams


@functools.lru_cache(maxsize=None)
def _jac_structure(K: int, free_goal_vel: bool, goal_follows_person: bool):
    """Static sparsity pattern and column colouring of the residual Jacobian (numpy).

    The Jacobian is taken with respect to ``z = [x_1..x_S, y_1..y_S,
    theta_1..theta_S, dt_1..dt_S, t_1..t_S]`` (``S = K - 1``) where the pose
    times ``t`` are treated as independent variables; then each residual
    touches at most three neighbouring poses, two neighbouring intervals and
    two neighbouring times, so columns ``i`` and ``i + 3`` (poses, per
    component) or ``i + 2`` (intervals, times) never share a row and can
    share one ``jvp`` direction (a colouring: 9 + 2 + 2 = 13 directions
    instead of 5 S).

    Returns ``(pattern (R, 5 S) bool, colour (5 S,) int, n_colours)``; row
    layout: that of :func:`_residuals`.
    """
    S = K - 1
    n_acc = S if free_goal_vel else S + 1
    sizes = [("kin", S), ("fwd", S), ("time", S), ("v", S), ("w", S), ("acc", n_acc), ("alp", n_acc),
             ("pp", 2 * S), ("pn", 2 * S), ("goal", 2), ("gth", 1)]
    off, o = {}, 0
    for name, n in sizes:
        off[name] = o
        o += n
    R = o
    nz = 5 * S
    pat = np.zeros((R, nz), bool)
    colour = np.zeros((nz,), np.int64)

    def rows(name, idx):
        n = dict(sizes)[name]
        return [off[name] + i for i in idx if 0 <= i < n]

    for i in range(1, K):  # pose i (pose 0 is fixed)
        segs = [i - 1, i] if i <= K - 2 else [i - 1]
        r = []
        for nm in ("kin", "fwd", "v", "w"):
            r += rows(nm, segs)
        r += rows("acc", [i - 1, i, i + 1]) + rows("alp", [i - 1, i, i + 1])
        for nm in ("pp", "pn"):
            r += rows(nm, [i - 1]) + rows(nm, [S + s for s in segs])
        if i == K - 1:
            r += rows("goal", [0, 1]) + rows("gth", [0])
        for comp in range(3):
            col = comp * S + (i - 1)
            pat[r, col] = True
            colour[col] = 3 * comp + (i - 1) % 3
    for j in range(S):  # interval j, times fixed
        r = rows("time", [j]) + rows("v", [j]) + rows("w", [j]) + rows("acc", [j, j + 1]) + rows("alp", [j, j + 1])
        col = 3 * S + j
        pat[r, col] = True
        colour[col] = 9 + j % 2
    for k in range(1, K):  # time of pose k
        segs = [k - 1, k] if k <= K - 2 else [k - 1]
        r = []
        for nm in ("pp", "pn"):
            r += rows(nm, [k - 1]) + rows(nm, [S + s for s in segs])
        if k == K - 1 and goal_follows_person:
            r += rows("goal", [0, 1]) + (rows("acc", [S]) if not free_goal_vel else [])
        col = 4 * S + k - 1
        pat[r, col] = True
        colour[col] = 11 + (k - 1) % 2
    n_colours = 13
    for cc in range(n_colours):  # the colouring must be valid
        assert pat[:, colour == cc].sum(1).max() <= 1, "planner: invalid Jacobian colouring"
    return pat, colour, n_colours


def _compressed_jvp(xv, x0, y0, th0, c: _Ctx, params: PlannerParams):
    """Residuals ``r`` ``(R, N)`` and the coloured directional derivatives ``jv`` ``(C, R, N)``.

    Forward mode over ``z = (poses, dts, times)`` (:func:`_jac_structure`):
    ``jv[k, r] = d r_r / d z_i`` for the one column ``i`` of colour ``k``
    that row ``r`` touches (0 when it touches none).
    """
    K = params.n_poses
    S = K - 1
    _, colour, n_c = _jac_structure(K, params.free_goal_vel, params.goal_follows_person)
    z = jnp.concatenate([xv, jnp.cumsum(xv[3 * S :], axis=0)])  # (5 S, N)

    def f(z):
        X, Y, TH, DT = _unpack(z[: 4 * S], x0, y0, th0, K)
        return _residuals(X, Y, TH, DT, c, params, T=z[4 * S :])

    # the colours' directions batched with vmap (the primal is computed once)
    seeds = (colour[None, :] == np.arange(n_c)[:, None]).astype(np.float32)  # (C, 5S)
    tangents = jnp.broadcast_to(jnp.asarray(seeds, z.dtype)[:, :, None], seeds.shape + z.shape[-1:])
    return jax.vmap(lambda t: jax.jvp(f, (z,), (t,)), out_axes=(None, 0))(tangents)  # (R, N), (C, R, N)


def _jacobian(xv, x0, y0, th0, c: _Ctx, params: PlannerParams):
    """Residuals and their dense Jacobian at the packed band ``xv`` ``(n, N)``, ``n = 4 (K - 1)``.

    :func:`_compressed_jvp` decompressed with the static pattern and the chain
    rule ``times = cumsum(dts)`` (a reverse cumulative sum over the time
    columns gives the interval columns).  Returns ``r`` ``(R, N)`` and ``J``
    batch-major ``(N, n, R)`` (``J[b, i, r] = d r_r / d x_i`` of episode
    ``b``).  Equal to ``jax.jacfwd`` (tested).
    """
    S = params.n_poses - 1
    pat, colour, _ = _jac_structure(params.n_poses, params.free_goal_vel, params.goal_follows_person)
    r, jv = _compressed_jvp(xv, x0, y0, th0, c, params)
    jvT = jnp.transpose(jv, (2, 0, 1))  # (N, C, R)
    Jz = jnp.take(jvT, jnp.asarray(colour), axis=1) * jnp.asarray(pat.T, jv.dtype)[None]  # (N, 5 S, R)
    J = jnp.concatenate([Jz[:, : 3 * S], Jz[:, 3 * S : 4 * S] + _rev_cumsum(Jz[:, 4 * S :], 1)], axis=1)
    return r, J


def _rev_cumsum(a, axis):
    """``out[j] = sum_{k >= j} a[k]`` along ``axis``."""
    return jnp.flip(jnp.cumsum(jnp.flip(a, axis), axis), axis)
