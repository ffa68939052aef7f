"""Extended Kalman filter on a unicycle person model (HC baseline, thesis §3.2.3).

The HC baseline "exploits EKF to predict the position of the user and then
navigates to a point ahead of the predicted position" (§3.2.3; the cited
method uses a unicycle human model, an EKF on position and the heading from
the velocity, follow-notes.md).  State ``(x, y, heading, v, w)`` in the world
frame (m, m, rad, m/s, rad/s).

Process model over ``dt``: ``x += v cos(h) dt``, ``y += v sin(h) dt``,
``h += w dt``, ``v`` a random walk, ``w`` a random walk decaying towards 0
(time constant ``w_tau``).  Measurements: position ``(x, y)``, optionally
heading (wrapped innovation, gated).

Heading smoothing (follow-notes.md: real walkers' heading flips when they slow
down or stop): ``v`` is kept >= 0 so the filter can never explain a slow
backward drift by turning the heading around; the heading's coupling to the
position innovations fades with the speed (it is carried by the covariance
through ``v``), and a heading measurement whose innovation exceeds
``heading_gate`` (a flip) is ignored; below ``heading_lock_speed`` the heading change that
position updates would cause is scaled down with the speed (held when
stopped).  Pure, jit/vmap-able; single track.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxfollow.follow.geometry import wrap_angle_trig as _wrap

__all__ = ["EKFParams", "EKFState", "ekf_init", "ekf_predict", "ekf_update", "ekf_step", "ekf_observe", "predict_ahead"]


@struct.dataclass
class EKFParams:
    """Noise settings.

    Attributes:
      sigma_acc: std of the linear acceleration driving ``v``, m/s².
      sigma_alpha: std of the angular acceleration driving ``w``, rad/s².
      sigma_pos_proc: extra position process noise, m/sqrt(s).
      w_tau: decay time constant of ``w`` towards 0, s.
      meas_pos: position measurement std, m (the world's observation noise, 0.1 m).
      meas_heading: heading measurement std, rad (0.2 rad).
      use_heading: also fuse the measured heading (static).
      heading_gate: heading innovations larger than this are outliers (flips), rad.
      min_heading_speed: no heading-measurement update while the estimated
        speed is below this, m/s (0: always, flips are caught by the gate).
      heading_lock_speed: below this estimated speed the heading change from
        position updates is scaled down linearly (held at 0 m/s), m/s.
      max_v: cap on the estimated speed, m/s.
      max_w: cap on the estimated turn rate, rad/s.
      init_pos_std, init_heading_std, init_v_std, init_w_std: initial stds.
    """

    sigma_acc: float = 0.3
    sigma_alpha: float = 0.3
    sigma_pos_proc: float = 0.02
    w_tau: float = 10.0
    meas_pos: float = 0.1
    meas_heading: float = 0.2
    use_heading: bool = struct.field(pytree_node=False, default=True)
    heading_gate: float = 1.2
    min_heading_speed: float = 0.0
    heading_lock_speed: float = 0.4
    max_v: float = 2.5
    max_w: float = 2.0
    init_pos_std: float = 0.1
    init_heading_std: float = 0.5
    init_v_std: float = 0.5
    init_w_std: float = 0.5


@struct.dataclass
class EKFState:
    """Filter state: ``mean`` ``(5,)`` (x m, y m, heading rad, v m/s, w rad/s), ``cov`` ``(5, 5)``."""

    mean: jax.Array
    cov: jax.Array


def ekf_init(xy, heading=0.0, params: EKFParams = EKFParams(), v=0.0) -> EKFState:
    """Filter at ``xy`` ``(2,)`` m with ``heading`` rad and speed ``v`` m/s, turn rate 0."""
    xy = jnp.asarray(xy, jnp.float32)
    if xy.shape != (2,):
        raise ValueError(f"ekf_init: xy must have shape (2,), got {xy.shape}")
    mean = jnp.concatenate([xy, jnp.stack([jnp.asarray(heading, jnp.float32), jnp.asarray(v, jnp.float32), jnp.zeros((), jnp.float32)])])
    std = jnp.stack(
        [
            jnp.asarray(params.init_pos_std, jnp.float32),
            jnp.asarray(params.init_pos_std, jnp.float32),
            jnp.asarray(params.init_heading_std, jnp.float32),
            jnp.asarray(params.init_v_std, jnp.float32),
            jnp.asarray(params.init_w_std, jnp.float32),
        ]
    )
    return EKFState(mean=mean, cov=jnp.diag(std**2))


def _f(m, dt, params):
    x, y, h, v, w = m
    decay = jnp.exp(-dt / params.w_tau)
    return jnp.stack([x + v * jnp.cos(h) * dt, y + v * jnp.sin(h) * dt, h + w * dt, v, w * decay])


def ekf_predict(state: EKFState, dt, params: EKFParams = EKFParams()) -> EKFState:
    """Propagate the state ``dt`` seconds with the unicycle model."""
    m = state.mean
    F = jax.jacfwd(_f)(m, dt, params)
    new = _f(m, dt, params)
    q_pos = params.sigma_pos_proc**2 * dt
    qv = params.sigma_acc**2 * dt
    qw = params.sigma_alpha**2 * dt
    # v / w noise enters the position / heading through half a step
    G = jnp.array([[0.5 * dt * jnp.cos(m[2]), 0.0], [0.5 * dt * jnp.sin(m[2]), 0.0], [0.0, 0.5 * dt], [1.0, 0.0], [0.0, 1.0]])
    Q = G @ jnp.diag(jnp.stack([qv, qw])) @ G.T + jnp.diag(jnp.stack([q_pos, q_pos, 0.0 * q_pos, 0.0 * q_pos, 0.0 * q_pos]))
    P = F @ state.cov @ F.T + Q
    new = new.at[2].set(_wrap(new[2]))
    return EKFState(mean=new, cov=0.5 * (P + P.T))


def _kalman(mean, cov, innov, H, Rm):
    S = H @ cov @ H.T + Rm
    K = jnp.linalg.solve(S, H @ cov).T
    mean = mean + K @ innov
    I_KH = jnp.eye(mean.shape[0], dtype=mean.dtype) - K @ H
    cov = I_KH @ cov @ I_KH.T + K @ Rm @ K.T  # Joseph form
    return mean, 0.5 * (cov + cov.T)


def _constrain(mean, params):
    v = jnp.clip(mean[3], 0.0, params.max_v)
    w = jnp.clip(mean[4], -params.max_w, params.max_w)
    return jnp.stack([mean[0], mean[1], _wrap(mean[2]), v, w])


def ekf_update(state: EKFState, z_xy, params: EKFParams = EKFParams(), z_heading=None) -> EKFState:
    """Fuse a position measurement ``z_xy`` ``(2,)`` m (and optionally ``z_heading`` rad)."""
    z_xy = jnp.asarray(z_xy, state.mean.dtype)
    if z_xy.shape != (2,):
        raise ValueError(f"ekf_update: z_xy must have shape (2,), got {z_xy.shape}")
    H = jnp.zeros((2, 5), state.mean.dtype).at[0, 0].set(1.0).at[1, 1].set(1.0)
    Rm = jnp.eye(2, dtype=state.mean.dtype) * params.meas_pos**2
    prior = state.mean
    mean, cov = _kalman(prior, state.cov, z_xy - prior[:2], H, Rm)
    mean = _constrain(mean, params)
    # heading lock at low speed: position noise around a (nearly) standing
    # person must not turn the heading (follow-notes.md); the heading (and
    # turn-rate) change from a position update is scaled by v / lock speed
    lock = jnp.clip(jnp.maximum(prior[3], mean[3]) / params.heading_lock_speed, 0.0, 1.0)
    mean = mean.at[2].set(_wrap(prior[2] + lock * _wrap(mean[2] - prior[2])))
    mean = mean.at[4].set(prior[4] + lock * (mean[4] - prior[4]))
    # a standing person does not keep turning: the turn rate fades with the speed
    mean = mean.at[4].multiply(jnp.clip(mean[3] / params.heading_lock_speed, 0.0, 1.0))
    if params.use_heading and z_heading is not None:
        innov = _wrap(jnp.asarray(z_heading, mean.dtype) - mean[2])
        Hh = jnp.zeros((1, 5), mean.dtype).at[0, 2].set(1.0)
        Rh = jnp.eye(1, dtype=mean.dtype) * params.meas_heading**2
        m2, c2 = _kalman(mean, cov, innov[None], Hh, Rh)
        use = (jnp.abs(innov) < params.heading_gate) & (mean[3] >= params.min_heading_speed)
        mean = jnp.where(use, _constrain(m2, params), mean)
        cov = jnp.where(use, c2, cov)
    return EKFState(mean=mean, cov=cov)


def ekf_step(state: EKFState, z_xy, dt, params: EKFParams = EKFParams(), z_heading=None) -> EKFState:
    """:func:`ekf_predict` by ``dt`` s, then :func:`ekf_update` with the measurements."""
    return ekf_update(ekf_predict(state, dt, params), z_xy, params, z_heading)


def ekf_observe(state: EKFState, z_xy, dt, params: EKFParams = EKFParams(), z_heading=None, lost=False) -> EKFState:
    """:func:`ekf_step`, or only :func:`ekf_predict` where ``lost`` (a tracker's repeated detection is no measurement)."""
    pred = ekf_predict(state, dt, params)
    seen = ekf_update(pred, z_xy, params, z_heading)
    return jax.tree_util.tree_map(lambda a, b: jnp.where(lost, b, a), seen, pred)


def predict_ahead(state: EKFState, steps: int, dt: float) -> jax.Array:
    """Mean poses ``(steps, 3)`` (x, y m; heading rad) at ``dt, 2 dt, ..., steps dt`` s ahead.

    Constant ``(v, w)`` unicycle roll-out of the mean (no decay of ``w``:
    the prediction the cited HC method uses).
    """
    x, y, h, v, w = state.mean
    t = dt * jnp.arange(1, steps + 1, dtype=state.mean.dtype)
    hs = h + w * t
    # exact arcs: integral of (cos, sin)(h + w s) ds
    small = jnp.abs(w) < 1e-4
    w_safe = jnp.where(small, 1.0, w)
    xs = jnp.where(small, x + v * t * jnp.cos(h + 0.5 * w * t), x + v / w_safe * (jnp.sin(hs) - jnp.sin(h)))
    ys = jnp.where(small, y + v * t * jnp.sin(h + 0.5 * w * t), y - v / w_safe * (jnp.cos(hs) - jnp.cos(h)))
    return jnp.stack([xs, ys, _wrap(hs)], axis=-1)
