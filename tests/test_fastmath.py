"""fastmath: the world's library-call-free trigonometry against jax.numpy."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxfollow.follow import fastmath as fm
from jaxfollow.follow.geometry import wrap_angle


def test_sincos_matches_numpy_over_a_wide_range():
    x = np.concatenate([np.linspace(-1000.0, 1000.0, 400_001), [0.0, -0.0, np.pi / 4, np.pi / 2, np.pi, -np.pi]])
    x = x.astype(np.float32)
    s, c = jax.jit(fm.sincos)(x)
    x64 = x.astype(np.float64)
    assert np.abs(np.asarray(s) - np.sin(x64)).max() < 2e-7
    assert np.abs(np.asarray(c) - np.cos(x64)).max() < 2e-7
    assert s.dtype == jnp.float32 and s.shape == x.shape


def test_arctan2_matches_numpy_including_axes_and_origin():
    k1, k2 = jax.random.split(jax.random.PRNGKey(0))
    y = np.asarray(jax.random.normal(k1, (200_000,)) * 3)
    x = np.asarray(jax.random.normal(k2, (200_000,)) * 3)
    special_y = np.array([0.0, 0.0, -0.0, 1.0, -1.0, 0.0, 2.0, -2.0, 1e-30], np.float32)
    special_x = np.array([0.0, -1.0, -1.0, 0.0, 0.0, 1.0, 2.0, -2.0, 1.0], np.float32)
    y, x = np.concatenate([y, special_y]).astype(np.float32), np.concatenate([x, special_x]).astype(np.float32)
    got = np.asarray(jax.jit(fm.arctan2)(y, x))
    assert np.abs(got - np.arctan2(y.astype(np.float64), x.astype(np.float64))).max() < 3e-7
    np.testing.assert_allclose(got[-9:], np.asarray(jnp.arctan2(special_y, special_x)), atol=3e-7)


def test_wrap_angle_interval_and_values():
    a = np.linspace(-50.0, 50.0, 100_001).astype(np.float32)
    w = np.asarray(jax.jit(wrap_angle)(a))
    assert w.min() >= -np.pi and w.max() < np.pi
    ref = np.mod(a.astype(np.float64) + np.pi, 2 * np.pi) - np.pi
    d = np.abs(w - ref)
    assert np.minimum(d, np.abs(d - 2 * np.pi)).max() < 5e-6  # equal up to the wrap point


def test_derivatives_match_the_true_functions():
    xs = jnp.linspace(-7.0, 7.0, 57)
    ds = jax.vmap(jax.grad(lambda t: fm.sincos(t)[0]))(xs)
    dc = jax.vmap(jax.grad(lambda t: fm.sincos(t)[1]))(xs)
    np.testing.assert_allclose(ds, np.cos(xs), atol=1e-6)
    np.testing.assert_allclose(dc, -np.sin(xs), atol=1e-6)
    gy, gx = jax.grad(fm.arctan2, argnums=(0, 1))(1.0, 2.0)
    np.testing.assert_allclose([gy, gx], [2 / 5, -1 / 5], atol=1e-6)
