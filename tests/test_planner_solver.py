"""The optimiser's closed-form normal equations and banded solve (follow.planner.jacobian / banded / solver)."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfollow.follow import planner as pl
from jaxfollow.follow.planner import Plan, PlannerParams, plan_init_batch, plan_step, plan_step_batch
from jaxfollow.follow.planner.banded import solve_banded
from jaxfollow.follow.planner.jacobian import normal_equations
from jaxfollow.follow.planner.solver import _lm_direction

SETTINGS = [dict(), dict(free_goal_vel=True), dict(goal_follows_person=False), dict(n_poses=5)]


def _state(i, p, N=3, dtype=jnp.float32):
    """Random bands and contexts (hinges active): lanes ``(X, Y, TH, DT)`` and the context."""
    K = p.n_poses
    ks = jax.random.split(jax.random.PRNGKey(i), 7)
    poses = jax.random.normal(ks[0], (N, K, 3)) * jnp.array([1.5, 1.5, 2.0])
    dts = jax.random.uniform(ks[1], (N, K - 1), minval=0.05, maxval=0.6)
    pred = jax.random.normal(ks[6], (N, 6, 2)) if i % 2 else None
    c = pl._ctx_lanes(jax.random.normal(ks[2], (N, 2)), 2 * jax.random.normal(ks[3], (N, 3)),
                      jax.random.normal(ks[4], (N, 2)), jax.random.normal(ks[5], (N, 2)), pred, dtype)
    return pl._band_lanes(Plan(poses=jnp.asarray(poses, dtype), dts=jnp.asarray(dts, dtype)), dtype), c


def _dense_banded(H, S):
    """Upper blocks ``(P + 1, 4, 4, S)`` of one lane -> the dense symmetric ``(4 S, 4 S)`` matrix."""
    A = np.zeros((4 * S, 4 * S))
    for du in range(H.shape[0]):
        for k in range(S - du):
            A[4 * k:4 * k + 4, 4 * (k + du):4 * (k + du) + 4] = H[du, :, :, k]
            A[4 * (k + du):4 * (k + du) + 4, 4 * k:4 * k + 4] = H[du, :, :, k].T
    return A


def _residuals_y(yv, X0, Y0, TH0, cb, p):
    """Residuals of one lane as a function of the time-variable blocks ``yv`` ``(S, 4)``."""
    X = jnp.concatenate([X0, yv[:, 0]])[:, None]
    Y = jnp.concatenate([Y0, yv[:, 1]])[:, None]
    TH = jnp.concatenate([TH0, yv[:, 2]])[:, None]
    t = jnp.concatenate([jnp.zeros(1, yv.dtype), yv[:, 3]])
    return pl._residuals(X, Y, TH, jnp.diff(t)[:, None], cb, p)[:, 0]


_jac_y = jax.jit(jax.jacfwd(_residuals_y), static_argnames=("p",))


@functools.partial(jax.jit, static_argnames=("p",))
def _parts(band, c, p):
    X, Y, TH, DT = band
    r, H, g = normal_equations(X, Y, TH, jnp.cumsum(DT, 0), c, p)
    return r, H, g, pl._residuals(X, Y, TH, DT, c, p)


@pytest.mark.parametrize("kw", SETTINGS)
def test_normal_equations_match_jacfwd(kw):
    """Banded J^T J and J^T r equal those of jax.jacfwd of the residuals in time variables (float64); r equals
    _residuals (and in float32 too, default setting)."""
    p = PlannerParams(**kw)
    S = p.n_poses - 1
    if not kw:
        band32, c32 = _state(1, p)
        r32, _, _, r32_0 = _parts(band32, c32, p)
        np.testing.assert_allclose(np.asarray(r32), np.asarray(r32_0), rtol=1e-5, atol=1e-5 * (1 + float(jnp.abs(r32_0).max())))
    for i in range(2):  # without (i = 0) and with a prediction
        with jax.enable_x64(True):
            band, c = _state(i, p, dtype=jnp.float64)
            r, H, g, r0 = _parts(band, c, p)
            np.testing.assert_allclose(np.asarray(r), np.asarray(r0), rtol=1e-10, atol=1e-10)
            X, Y, TH, DT = band
            T = jnp.cumsum(DT, 0)
            for b in range(X.shape[1]):
                cb = jax.tree_util.tree_map(lambda a: a[..., b:b + 1], c)
                yv = jnp.stack([X[1:, b], Y[1:, b], TH[1:, b], T[:, b]], 1)
                J = np.asarray(_jac_y(yv, X[:1, b], Y[:1, b], TH[:1, b], cb, p=p)).reshape(r0.shape[0], -1)
                Hd, gd = J.T @ J, J.T @ np.asarray(r0[:, b])
                assert np.abs(Hd).max() > 1.0  # hinges active: not trivially zero
                np.testing.assert_allclose(_dense_banded(np.asarray(H[..., b]), S), Hd, rtol=1e-8,
                                           atol=1e-10 * np.abs(Hd).max())
                np.testing.assert_allclose(np.asarray(g[..., b]).T.reshape(-1), gd, rtol=1e-8,
                                           atol=1e-10 * np.abs(gd).max())


def test_normal_equations_match_finite_differences():
    """J from central differences (float64) gives the same J^T r and diagonal of J^T J."""
    p = PlannerParams()
    with jax.enable_x64(True):
        band, c = _state(1, p, N=1, dtype=jnp.float64)
        X, Y, TH, DT = band
        T = jnp.cumsum(DT, 0)
        r, H, g = normal_equations(X, Y, TH, T, c, p)
        yv = np.stack([X[1:, 0], Y[1:, 0], TH[1:, 0], T[:, 0]], 1)
        f = jax.jit(lambda y: _residuals_y(y, X[:1, 0], Y[:1, 0], TH[:1, 0], c, p))
        eps = 1e-6
        cols = []
        for j in range(yv.size):
            e = np.zeros(yv.size)
            e[j] = eps
            cols.append((np.asarray(f(yv + e.reshape(yv.shape))) - np.asarray(f(yv - e.reshape(yv.shape)))) / (2 * eps))
        J = np.stack(cols, 1)
        gd = J.T @ np.asarray(r[:, 0])
        np.testing.assert_allclose(np.asarray(g[..., 0]).T.reshape(-1), gd, rtol=1e-5, atol=1e-6 * np.abs(gd).max())
        Hb = _dense_banded(np.asarray(H[..., 0]), p.n_poses - 1)
        np.testing.assert_allclose(np.diag(Hb), np.diag(J.T @ J), rtol=1e-5, atol=1e-6 * np.abs(Hb).max())


@pytest.mark.parametrize("kw", [dict(n_poses=5, free_goal_vel=True)])
def test_lm_direction_equals_the_dense_interval_step(kw):
    """The banded step in time variables is the Marquardt step (J^T J + lam D) dx = -J^T r of the intervals (float64)."""
    p = PlannerParams(**kw)
    K = p.n_poses
    with jax.enable_x64(True):
        band, c = _state(2, p, N=3, dtype=jnp.float64)
        X, Y, TH, DT = band
        xv = pl._pack(X, Y, TH, DT)
        lam = jnp.array([1e-3, 0.3, 10.0])
        dx = np.asarray(_lm_direction(xv, lam, X[0], Y[0], TH[0], c, p))
        for b in range(3):
            cb = jax.tree_util.tree_map(lambda a: a[..., b:b + 1], c)

            def f(x):
                return pl._residuals(*pl._unpack(x[:, None], X[0, b:b + 1], Y[0, b:b + 1], TH[0, b:b + 1], K), cb, p)[:, 0]

            J = np.asarray(jax.jacfwd(f)(xv[:, b]))
            Hx = J.T @ J
            ref = np.linalg.solve(Hx + float(lam[b]) * np.diag(np.diag(Hx) + 1e-3), -J.T @ np.asarray(f(xv[:, b])))
            np.testing.assert_allclose(dx[:, b], ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())


def test_solve_banded_matches_a_dense_solve():
    rng = np.random.default_rng(0)
    P, b, S, N = 2, 4, 6, 5
    # a random symmetric block-banded matrix per lane, diagonally dominant (so positive definite)
    H = np.zeros((P + 1, b, b, S, N))
    dense = []
    for n in range(N):
        A = np.zeros((b * S, b * S))
        for du in range(P + 1):
            for k in range(S - du):
                blk = rng.normal(size=(b, b))
                if du == 0:
                    blk = blk @ blk.T + 8 * b * np.eye(b)
                A[b * k:b * k + b, b * (k + du):b * (k + du) + b] = blk
                A[b * (k + du):b * (k + du) + b, b * k:b * k + b] = blk.T
        dense.append(A)
        for du in range(P + 1):
            for k in range(S - du):
                H[du, :, :, k, n] = A[b * k:b * k + b, b * (k + du):b * (k + du) + b]
    rhs = rng.normal(size=(b, S, N))
    x = np.asarray(solve_banded(jnp.asarray(H), jnp.asarray(rhs)))
    for n in range(N):
        ref = np.linalg.solve(dense[n], rhs[:, :, n].T.reshape(-1))
        np.testing.assert_allclose(x[:, :, n].T.reshape(-1), ref, rtol=1e-4, atol=1e-5)
    # not positive definite: NaN, not a wrong answer
    H_bad = H.copy()
    H_bad[0, 0, 0, 2, 1] = -50.0
    x_bad = np.asarray(solve_banded(jnp.asarray(H_bad), jnp.asarray(rhs)))
    assert np.isnan(x_bad[..., 1]).any() and np.isfinite(x_bad[..., 0]).all()


def _episodes(B, p):
    ks = jax.random.split(jax.random.PRNGKey(4), 5)
    pose = jnp.concatenate([jax.random.normal(ks[0], (B, 2)), jax.random.uniform(ks[1], (B, 1), minval=-2, maxval=2)], 1)
    goal = pose + jnp.array([2.0, 0.5, 0.0])
    person = pose[:, :2] + jax.random.normal(ks[2], (B, 2))
    pv = 0.5 * jax.random.normal(ks[3], (B, 2))
    vel = jnp.zeros((B, 2))
    return plan_init_batch(pose, goal, p, person, pv), pose, vel, goal, person, pv


def test_vmapped_plan_step_runs_as_the_batch_and_differentiates():
    """vmap(plan_step) is plan_step_batch (to the bit); its reverse-mode gradient is the batch's,
    for a batched argument and for one the episodes share (summed over them)."""
    p = PlannerParams(n_poses=3, iterations=1, line_search=1)
    plan, pose, vel, goal, person, pv = _episodes(4, p)
    vm = jax.jit(jax.vmap(lambda *a: plan_step(*a, p)))(plan, pose, vel, goal, person, pv)
    bt = jax.jit(lambda *a: plan_step_batch(*a, p))(plan, pose, vel, goal, person, pv)
    np.testing.assert_array_equal(np.asarray(vm[0]), np.asarray(bt[0]))

    def loss_vmap(g, q):
        return jnp.sum(jax.vmap(lambda pl_, x, gg: plan_step(pl_, x, vel[0], gg, q, pv[0], p))(plan, pose, g)[0] ** 2)

    def loss_batch(g, q):
        B = g.shape[0]
        return jnp.sum(plan_step_batch(plan, pose, jnp.broadcast_to(vel[0], (B, 2)), g, jnp.broadcast_to(q, (B, 2)),
                                       jnp.broadcast_to(pv[0], (B, 2)), p)[0] ** 2)

    gv = jax.jit(jax.grad(loss_vmap, argnums=(0, 1)))(goal, person[0])
    gb = jax.jit(jax.grad(loss_batch, argnums=(0, 1)))(goal, person[0])
    assert float(jnp.abs(gb[1]).max()) > 0.01 and gv[1].shape == (2,)
    for a, b in zip(gv, gb):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-4, atol=1e-5)
