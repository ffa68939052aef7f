"""Tests of the unicycle EKF person tracker (HC baseline, thesis §3.2.3)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfollow.follow.policies.ekf import EKFParams, ekf_init, ekf_predict, ekf_step, ekf_update, predict_ahead

DT = 0.2
SIG = 0.1


def run_filter(xy_meas, h_meas, params, dt=DT):
    s0 = ekf_init(jnp.asarray(xy_meas[0]), h_meas[0], params)

    def body(s, z):
        s = ekf_step(s, z[0], dt, params, z[1])
        return s, s.mean

    _, means = jax.jit(lambda: jax.lax.scan(body, s0, (jnp.asarray(xy_meas[1:], jnp.float32), jnp.asarray(h_meas[1:], jnp.float32))))()
    return np.asarray(means)


def circle(T, v=0.6, w=0.5):
    t = np.arange(T) * DT
    h = w * t
    return np.stack([v / w * np.sin(h), v / w * (1 - np.cos(h))], 1), h


def wrap(a):
    return np.angle(np.exp(1j * a))


@pytest.mark.parametrize("use_heading", [False, True])
def test_converges_on_noisy_circle(use_heading):
    T = 150
    xy, h = circle(T)
    rng = np.random.default_rng(0)
    zxy = xy + SIG * rng.standard_normal(xy.shape)
    zh = h + 0.2 * rng.standard_normal(T)
    m = run_filter(zxy, zh, EKFParams(use_heading=use_heading))
    burn = 50
    est_err = np.linalg.norm(m[burn:, :2] - xy[burn + 1 :], axis=1)
    meas_err = np.linalg.norm(zxy[burn + 1 :] - xy[burn + 1 :], axis=1)
    h_err = np.abs(wrap(m[burn:, 2] - h[burn + 1 :]))
    print(f"heading={use_heading}: pos rmse {np.sqrt((est_err**2).mean()):.3f} (meas {np.sqrt((meas_err**2).mean()):.3f}), heading mean err {h_err.mean():.3f} rad")
    assert np.sqrt((est_err**2).mean()) < np.sqrt((meas_err**2).mean())
    assert np.sqrt((est_err**2).mean()) < 0.8 * np.sqrt((meas_err**2).mean())
    assert h_err.mean() < (0.15 if use_heading else 0.3)
    assert abs(m[burn:, 3].mean() - 0.6) < 0.1 and abs(m[burn:, 4].mean() - 0.5) < 0.15


def test_predict_ahead_straight():
    T = 60
    v, h0 = 1.2, 0.7
    t = np.arange(T) * DT
    d = np.array([np.cos(h0), np.sin(h0)])
    xy = t[:, None] * v * d[None]
    rng = np.random.default_rng(1)
    zxy = xy + SIG * rng.standard_normal(xy.shape)
    p = EKFParams()
    s = ekf_init(jnp.asarray(zxy[0]), h0 + 0.3, p)
    for k in range(1, T):
        s = ekf_step(s, jnp.asarray(zxy[k]), DT, p, jnp.asarray(h0 + 0.2 * rng.standard_normal()))
    pred = np.asarray(predict_ahead(s, 10, 0.2))  # 2 s ahead
    assert pred.shape == (10, 3)
    truth = xy[-1][None] + (np.arange(1, 11) * 0.2)[:, None] * v * d[None]
    err = np.linalg.norm(pred[:, :2] - truth, axis=1)
    print("straight prediction error at 0.2 s / 2 s:", err[0], err[-1])
    assert err.max() < 0.35
    assert np.abs(wrap(pred[:, 2] - h0)).max() < 0.15


def test_heading_does_not_flip_when_person_stops():
    # walk 4 s at 1.2 m/s heading 0, then stand still for 6 s with position noise
    # and a measured heading that flips (velocity-derived heading of a standing walker)
    rng = np.random.default_rng(2)
    walk = np.stack([np.arange(20) * DT * 1.2, np.zeros(20)], 1)
    stand = np.repeat(walk[-1:], 30, axis=0)
    xy = np.concatenate([walk, stand])
    zxy = xy + SIG * rng.standard_normal(xy.shape)
    zh = np.concatenate([np.zeros(20), np.where(rng.random(30) < 0.5, np.pi, 0.0)]) + 0.2 * rng.standard_normal(50)
    for use_heading in (False, True):
        m = run_filter(zxy, zh, EKFParams(use_heading=use_heading))
        h_err = np.abs(wrap(m[19:, 2]))
        print(f"heading={use_heading}: max heading error while stopped {h_err.max():.3f} rad, final v {m[-1, 3]:.3f}")
        assert h_err.max() < np.pi / 4  # no flip (a flip is ~pi)
        assert m[-1, 3] < 0.4  # it noticed the stop
        assert np.all(m[:, 3] >= 0.0)


def test_wraparound_heading():
    # a person walking along -x (heading ±pi) with noisy headings on both sides of the cut
    rng = np.random.default_rng(3)
    T = 40
    xy = np.stack([-np.arange(T) * DT * 1.0, np.zeros(T)], 1) + SIG * rng.standard_normal((T, 2))
    zh = wrap(np.pi + 0.2 * rng.standard_normal(T))
    m = run_filter(xy, zh, EKFParams())
    assert np.abs(wrap(m[10:, 2] - np.pi)).max() < 0.3
    assert np.all(np.abs(m[:, 2]) <= np.pi + 1e-5)


def test_predict_update_shapes_and_errors():
    p = EKFParams()
    s = ekf_init(jnp.zeros(2), 0.0, p)
    s2 = ekf_predict(s, 0.2, p)
    assert s2.mean.shape == (5,) and s2.cov.shape == (5, 5)
    assert np.all(np.linalg.eigvalsh(np.asarray(s2.cov)) > 0)
    s3 = ekf_update(s2, jnp.array([0.1, 0.0]), p)
    assert float(s3.cov[0, 0]) < float(s2.cov[0, 0])  # a measurement shrinks the uncertainty
    with pytest.raises(ValueError, match="z_xy"):
        ekf_update(s2, jnp.zeros(3), p)
    with pytest.raises(ValueError, match="xy"):
        ekf_init(jnp.zeros(3), 0.0, p)
    # vmap over tracks
    ss = jax.vmap(lambda z: ekf_init(z, 0.0, p))(jnp.zeros((4, 2)))
    out = jax.vmap(lambda s, z: ekf_step(s, z, 0.2, p))(ss, jnp.ones((4, 2)))
    assert out.mean.shape == (4, 5)
