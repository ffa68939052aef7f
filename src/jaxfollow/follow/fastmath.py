"""Trigonometry as plain arithmetic, for the world's hot loop on XLA:CPU.

XLA's CPU backend lowers ``jnp.sin``, ``jnp.cos`` and ``jnp.arctan2`` of
float32 to scalar calls into the C math library, one call per element, which
keeps the loops around them from being vectorised; and because XLA
re-evaluates fused element-wise work for every element a kernel writes, one
heading's ``cos`` that feeds ten numbers of an observation is ten calls.

The functions here compute the same values from multiplies, adds, rounding
and selects, which XLA vectorises.  Used by the world's step, the
observation and the robot (through :mod:`jaxfollow.follow.geometry`); the
trajectory optimiser and the EKF keep ``jnp``'s functions.

* :func:`sincos`: quadrant reduction (``x = q pi/2 + r``, ``|r| <= pi/4``,
  with pi/2 split in two parts) and least-squares polynomials of ``r``
  (degree 9 and 10, fitted on Chebyshev nodes; truncation error < 3e-12).
  Absolute error below 2e-7 against ``jnp.sin``/``jnp.cos`` for
  ``|x| <= 1e3`` rad (tested), i.e. float32 rounding.
* :func:`arctan2`: octant reduction to ``atan(a)``, ``a`` in [0, 1], and a
  degree-17 odd polynomial (truncation error < 1e-8); absolute error below
  3e-7 (tested), with ``jnp.arctan2``'s values on the axes and at the origin
  (``arctan2(0, 0) = 0``; signed zeros give ``+-pi`` as they do there).
* ``wrap_angle`` is :func:`jaxfollow.follow.geometry.wrap_angle` (``floor``, no ``fmod``).

All are pure, differentiable (the derivatives of the polynomials, accurate
to the same order) and work under ``jit``/``vmap``; float32 in, float32 out.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["sincos", "arctan2", "SIN_COEFFS", "COS_COEFFS", "ATAN_COEFFS"]

# pi/2 = _PIO2_HI + _PIO2_LO, the high part with its last 12 mantissa bits zero,
# so q * _PIO2_HI is exact in float32 for |q| < 4096 (|x| < ~6400 rad)
_PIO2_HI = float((np.array([np.pi / 2], np.float32).view(np.uint32) & np.uint32(0xFFFFF000)).view(np.float32)[0])
_PIO2_LO = float(np.pi / 2 - _PIO2_HI)
_TWO_OVER_PI = float(2.0 / np.pi)
#: sin(r) = r + r^3 (S0 + S1 r^2 + S2 r^4 + S3 r^6), |r| <= pi/4
SIN_COEFFS = (-0.1666666662657209, 0.008333328130150877, -0.00019839018057412114, 2.715820920684445e-06)
#: cos(r) = 1 - r^2/2 + r^4 (C0 + C1 r^2 + C2 r^4 + C3 r^6), |r| <= pi/4
COS_COEFFS = (0.04166666662105097, -0.001388888362735001, 2.4799491647384036e-05, -2.720819024095989e-07)
#: atan(a) = a + a^3 (A0 + A1 a^2 + ... + A7 a^14), a in [0, 1]
ATAN_COEFFS = (-0.3333297907461934, 0.1999020691900182, -0.14184420994656524, 0.10567822669120382,
      -0.07353759843051441, 0.04097022350671762, -0.015040093076670437, 0.002599342967311755)
_PI = float(np.pi)


def _horner(z, coeffs):
    acc = coeffs[-1]
    for c in coeffs[-2::-1]:
        acc = acc * z + c
    return acc


def sincos(x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(sin x, cos x)`` of angles ``x`` (rad, any shape), without library calls."""
    x = jnp.asarray(x)
    q = jnp.round(x * _TWO_OVER_PI)
    r = (x - q * _PIO2_HI) - q * _PIO2_LO  # in [-pi/4, pi/4]
    r2 = r * r
    s = r + r * r2 * _horner(r2, SIN_COEFFS)
    c = 1.0 - 0.5 * r2 + r2 * r2 * _horner(r2, COS_COEFFS)
    k = q.astype(jnp.int32) & 3  # quadrant
    sin = jnp.where(k == 0, s, jnp.where(k == 1, c, jnp.where(k == 2, -s, -c)))
    cos = jnp.where(k == 0, c, jnp.where(k == 1, -s, jnp.where(k == 2, -c, s)))
    return sin, cos


def arctan2(y: jax.Array, x: jax.Array) -> jax.Array:
    """``atan2(y, x)`` in ``[-pi, pi]`` (rad), without library calls."""
    y, x = jnp.asarray(y), jnp.asarray(x)
    ax, ay = jnp.abs(x), jnp.abs(y)
    hi, lo = jnp.maximum(ax, ay), jnp.minimum(ax, ay)
    a = lo / jnp.where(hi > 0, hi, 1.0)
    a2 = a * a
    t = a + a * a2 * _horner(a2, ATAN_COEFFS)  # atan(lo / hi) in [0, pi/4]
    t = jnp.where(ay > ax, 0.5 * _PI - t, t)
    t = jnp.where(jnp.signbit(x), _PI - t, t)
    return jnp.where(jnp.signbit(y), -t, t)
