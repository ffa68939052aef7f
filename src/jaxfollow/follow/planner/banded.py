"""Solve of a symmetric positive definite block-banded system given by its band, on lanes.

The matrix is given by its upper blocks ``H`` ``(P + 1, b, b, S, N)``:
``H[du, :, :, k]`` is the ``b x b`` block of block row ``k`` and block column
``k + du`` (``P`` blocks off the diagonal, ``S`` block rows), for each of the
``N`` lanes (episodes, the trailing axis).  One gather lays the band out as
``N`` dense ``(S b, S b)`` matrices, solved by the batched LAPACK Cholesky and
two triangular solves.  A block Cholesky written element-wise over the lanes
ran the world's goal mode 1.3× / 1.1× / 1.8× faster at 64 / 256 / 4096
episodes but compiled 1.6–1.8× longer in every function holding the optimiser
(docs/experiments.md, "The optimiser in closed form on lanes").
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np


@functools.lru_cache(maxsize=None)
def _gather_index(P: int, b: int, S: int) -> np.ndarray:
    """``(n * n,)`` indices into the rows of ``H`` flattened over ``(P + 1, b, b, S)`` plus a zero row (the last):
    entry ``(i, j)`` of the ``n = S b`` square symmetric matrix (row-major), the zero row outside the band."""
    n = S * b
    idx = np.full((n, n), (P + 1) * b * b * S, np.int32)
    for i in range(n):
        for j in range(n):
            (ki, a), (kj, c) = divmod(i, b), divmod(j, b)
            if 0 <= kj - ki <= P:  # upper block (ki, kj): H[kj - ki, a, c, ki]
                idx[i, j] = np.ravel_multi_index((kj - ki, a, c, ki), (P + 1, b, b, S))
            elif 0 < ki - kj <= P:  # lower block: the transpose of upper block (kj, ki)
                idx[i, j] = np.ravel_multi_index((ki - kj, c, a, kj), (P + 1, b, b, S))
    return idx.reshape(-1)


def dense_from_band(H):
    """The ``(N, n, n)`` symmetric matrices (``n = S b``, unknown ``(k, a)`` at row ``k b + a``) of the band ``H``."""
    P1, b, _, S, N = H.shape
    flat = jnp.concatenate([H.reshape(-1, N), jnp.zeros((1, N), H.dtype)]).T  # (N, rows + 1)
    return jnp.take(flat, jnp.asarray(_gather_index(P1 - 1, b, S)), axis=1).reshape(N, S * b, S * b)


def solve_banded(H, rhs):
    """Solve ``A x = rhs`` for the SPD block-banded ``A`` of upper blocks ``H`` ``(P + 1, b, b, S, N)``.

    ``rhs`` ``(b, S, N)``; returns ``x`` ``(b, S, N)`` (NaN where ``A`` is not
    positive definite, as the Cholesky gives).  Reads the lower triangle of
    each diagonal block and the blocks with ``k + du < S``.
    """
    _, b, _, S, N = H.shape
    L = jax.lax.linalg.cholesky(dense_from_band(H), symmetrize_input=False)
    y = jnp.transpose(rhs, (2, 1, 0)).reshape(N, S * b, 1)
    z = jax.scipy.linalg.solve_triangular(L, y, lower=True)
    x = jax.scipy.linalg.solve_triangular(jnp.swapaxes(L, 1, 2), z, lower=False)[..., 0]
    return jnp.transpose(x.reshape(N, S, b), (2, 1, 0))
