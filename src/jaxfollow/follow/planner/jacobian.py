"""Structure of the residual Jacobian: colouring, compressed forward mode, normal equations.

Each residual touches only neighbouring poses / intervals once the pose times
are separate variables (:func:`_jac_structure`), so a few coloured ``jvp``
directions give the whole Jacobian (:func:`_jacobian`, dense) or, without
forming it, the Gauss-Newton matrix and gradient (:func:`_normal_equations`).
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
    ``b``).  Equal to ``jax.jacfwd`` (tested); the solver uses it for one
    lane, and :func:`_normal_equations` (which never forms ``J``) for many.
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


def _padded_sums(groups: list[np.ndarray], pad: int):
    """Static index tables that sum variable-length groups of items by padded gathers.

    ``groups[e]`` lists the item indices summed into output ``e``.  Groups are
    bucketed by length (padding each bucket to its longest; the padding points
    at item ``pad``, which must be zero), so the gathered size stays close to
    the number of items.  Returns ``(buckets, order)``: ``buckets`` a list of
    ``(n_e, width)`` index arrays, and ``order`` with ``out[order] =
    concat(bucket sums)``.
    """
    lengths = np.array([len(g) for g in groups])
    buckets, members = [], []
    lo = 0
    for hi in (1, 2, 3, 4, 7, 10, 15, 20, 30, 1 << 30):
        es = np.nonzero((lengths > lo) & (lengths <= hi))[0]
        lo = hi
        if len(es) == 0:
            continue
        width = int(lengths[es].max())
        idx = np.full((len(es), width), pad, np.int32)
        for k, e in enumerate(es):
            idx[k, : lengths[e]] = groups[e]
        buckets.append(idx)
        members.append(es)
    order = np.concatenate(members) if members else np.zeros((0,), np.int64)
    return buckets, order


@functools.lru_cache(maxsize=None)
def _normal_structure(K: int, free_goal_vel: bool, goal_follows_person: bool):
    """Static tables for ``J^T J`` and ``J^T r`` from the compressed derivatives (numpy).

    In ``z`` (:func:`_jac_structure`) each row touches few columns, so entry
    ``(i, j)`` of ``Jz^T Jz`` is a sum over the few rows both touch of
    ``jv[colour_i, r] jv[colour_j, r]``: ``pa``/``pb`` index those factors in
    ``jv`` flattened ``(C R, N)``, one pair per (entry, row), and
    :func:`_padded_sums` tables add them per entry; ``sym`` ``(5S, 5S)``
    places the upper-triangle entries (index ``E``: zero).  ``ga``/``gr`` do
    the same for ``Jz^T r`` (one item per nonzero of the pattern).
    """
    pat, colour, _ = _jac_structure(K, free_goal_vel, goal_follows_person)
    R, nz = pat.shape
    pa, pb, groups, ent = [], [], [], []
    for i in range(nz):
        for j in range(i, nz):
            rows = np.nonzero(pat[:, i] & pat[:, j])[0]
            if len(rows) == 0:
                continue
            groups.append(np.arange(len(pa), len(pa) + len(rows)))
            pa += list(colour[i] * R + rows)
            pb += list(colour[j] * R + rows)
            ent.append((i, j))
    h_buckets, h_order = _padded_sums(groups, pad=len(pa))
    E = len(ent)
    slot = np.empty(E, np.int64)
    slot[h_order] = np.arange(E)  # entry e sits at row slot[e] of the concatenated bucket sums
    sym = np.full((nz, nz), E, np.int32)
    for e, (i, j) in enumerate(ent):
        sym[i, j] = sym[j, i] = slot[e]
    ga, gr, ggroups = [], [], []
    for i in range(nz):
        rows = np.nonzero(pat[:, i])[0]
        ggroups.append(np.arange(len(ga), len(ga) + len(rows)))
        ga += list(colour[i] * R + rows)
        gr += list(rows)
    assert all(len(gg) for gg in ggroups), "planner: a variable no residual depends on"
    g_buckets, g_order = _padded_sums(ggroups, pad=len(ga))
    g_slot = np.empty(nz, np.int64)
    g_slot[g_order] = np.arange(nz)
    as_i32 = lambda v: np.asarray(v, np.int32)  # noqa: E731
    return (as_i32(pa), as_i32(pb), tuple(h_buckets), sym, as_i32(ga), as_i32(gr), tuple(g_buckets), as_i32(g_slot))


def _normal_equations(xv, x0, y0, th0, c: _Ctx, params: PlannerParams):
    """Residuals ``r`` ``(R, N)``, Gauss–Newton matrix ``H = J^T J`` ``(n, n, N)`` and gradient ``g = J^T r`` ``(n, N)`` (lanes).

    Built from :func:`_compressed_jvp` without forming ``J``: only the
    products of derivatives that share a row (:func:`_normal_structure`;
    ~2 k at K = 8 against the 64 k multiply-adds of a dense ``J J^T``), then
    the chain rule ``times = cumsum(dts)`` applied to ``H_z`` and ``g_z``
    (reverse cumulative sums over the time block).  Equal to the dense
    ``J J^T`` / ``J r`` of :func:`_jacobian` to float rounding (tested).
    """
    K = params.n_poses
    S = K - 1
    pa, pb, h_buckets, sym, ga, gr, g_buckets, g_slot = _normal_structure(
        K, params.free_goal_vel, params.goal_follows_person)
    r, jv = _compressed_jvp(xv, x0, y0, th0, c, params)
    N = r.shape[-1]
    flat = jv.reshape(-1, N)
    zero = jnp.zeros((1, N), r.dtype)
    prod = jnp.concatenate([flat[pa] * flat[pb], zero])
    sums = jnp.concatenate([prod[idx].sum(1) for idx in h_buckets] + [zero])
    Hz = sums[sym.reshape(-1)].reshape(5 * S, 5 * S, N)
    gitems = jnp.concatenate([flat[ga] * r[gr], zero])
    gz = jnp.concatenate([gitems[idx].sum(1) for idx in g_buckets])[g_slot]  # (5 S, N)
    # chain rule: column (and row) dt_j of the x-space matrix = dt_j + sum_{k >= j} t_k of z-space
    Hc = jnp.concatenate([Hz[:, : 3 * S], Hz[:, 3 * S : 4 * S] + _rev_cumsum(Hz[:, 4 * S :], 1)], axis=1)
    H = jnp.concatenate([Hc[: 3 * S], Hc[3 * S : 4 * S] + _rev_cumsum(Hc[4 * S :], 0)], axis=0)  # (n, n, N)
    g = jnp.concatenate([gz[: 3 * S], gz[3 * S : 4 * S] + _rev_cumsum(gz[4 * S :], 0)], axis=0)  # (n, N)
    return r, H, g
