"""Cholesky solve of a symmetric positive definite block-banded system on lanes.

The matrix is given by its upper blocks ``H`` ``(P + 1, b, b, S, N)``:
``H[du, :, :, k]`` is the ``b x b`` block of block row ``k`` and block column
``k + du`` (``P`` blocks off the diagonal, ``S`` block rows), for each of the
``N`` lanes (episodes, the trailing axis).  Every step is an element-wise
operation over the lanes (no batched LAPACK call on tiny matrices): the
factorisation costs ``O(S P^2 b^3)`` multiply-adds per lane.
"""

from __future__ import annotations

import jax.numpy as jnp


def _mm_t(A, B):
    """``A @ B^T`` for lanes of blocks ``(b, b, N)``."""
    return jnp.sum(A[:, None] * B[None], axis=2)


def _chol(A):
    """Lower Cholesky factor of one lane-block ``(b, b, N)`` and the inverse of its diagonal ``(b, N)``."""
    b = A.shape[0]
    L = [[jnp.zeros_like(A[0, 0]) for _ in range(b)] for _ in range(b)]
    inv = []
    for j in range(b):
        d = jnp.sqrt(A[j, j] - sum((L[j][k] ** 2 for k in range(j)), jnp.zeros_like(A[0, 0])))
        inv.append(1.0 / d)
        L[j][j] = d
        for i in range(j + 1, b):
            L[i][j] = (A[i, j] - sum((L[i][k] * L[j][k] for k in range(j)), jnp.zeros_like(A[0, 0]))) * inv[j]
    return jnp.stack([jnp.stack(row) for row in L]), jnp.stack(inv)


def _lower_solve(L, inv, y):
    """``L z = y`` for a lower-triangular lane-block ``L`` ``(b, b, N)``; ``y`` ``(b, ...)``."""
    z = []
    for j in range(L.shape[0]):
        acc = y[j]
        for k in range(j):
            acc = acc - L[j, k] * z[k]
        z.append(acc * inv[j])
    return jnp.stack(z)


def _upper_solve(L, inv, y):
    """``L^T x = y`` for a lower-triangular lane-block ``L``; ``y`` ``(b, N)``."""
    b = L.shape[0]
    x = [None] * b
    for j in reversed(range(b)):
        acc = y[j]
        for k in range(j + 1, b):
            acc = acc - L[k, j] * x[k]
        x[j] = acc * inv[j]
    return jnp.stack(x)


def solve_banded(H, rhs):
    """Solve ``A x = rhs`` for the SPD block-banded ``A`` of upper blocks ``H`` ``(P + 1, b, b, S, N)``.

    ``rhs`` ``(b, S, N)``; returns ``x`` ``(b, S, N)`` (NaN where ``A`` is not
    positive definite, as a Cholesky would give).  Unrolled over the ``S``
    block rows (a ``lax.scan`` over them compiles smaller but ran at half the
    speed of the world's goal-mode step).
    """
    P, S = H.shape[0] - 1, H.shape[3]
    L, inv = {}, {}
    for k in range(S):
        A = H[0, :, :, k]
        for m in range(max(0, k - P), k):
            A = A - _mm_t(L[k, m], L[k, m])
        L[k, k], inv[k] = _chol(A)
        for i in range(k + 1, min(S, k + P + 1)):
            B = jnp.swapaxes(H[i - k, :, :, k], 0, 1)  # block (i, k) = block (k, i)^T
            for m in range(max(0, i - P), k):
                B = B - _mm_t(L[i, m], L[k, m])
            # L[i, k] L[k, k]^T = B: the rows of L[i, k] solve L[k, k] z = row
            L[i, k] = jnp.swapaxes(_lower_solve(L[k, k], inv[k], jnp.swapaxes(B, 0, 1)), 0, 1)
    z = []
    for k in range(S):
        y = rhs[:, k]
        for m in range(max(0, k - P), k):
            y = y - jnp.sum(L[k, m] * z[m][None], axis=1)
        z.append(_lower_solve(L[k, k], inv[k], y))
    x = [None] * S
    for k in reversed(range(S)):
        y = z[k]
        for i in range(k + 1, min(S, k + P + 1)):
            y = y - jnp.sum(L[i, k] * x[i][:, None], axis=0)
        x[k] = _upper_solve(L[k, k], inv[k], y)
    return jnp.stack(x, axis=1)
