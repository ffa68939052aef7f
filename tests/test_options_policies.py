"""What each policy option changes: PredictiveSettings, CalmSettings, EKFParams.

Every test sets one option to a non-default value and checks its effect
against a hand-computed expectation (single filter steps, no rollouts).
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest

from jaxfollow.follow.policies import CalmSettings, HCState, _calm_goal, predictive
from jaxfollow.follow.policies import ekf as E

from conftest import standing_pose


# ----------------------------------------------------------------------------- PredictiveSettings


def _future(speed: float, frames: int = 20, dt: float = 0.1):
    """The standing pose (facing +x, hip at x = 0) moving along +x: hip x = speed * dt * k, k = 1..frames."""
    f = np.repeat(standing_pose()[None], frames, 0)
    f[..., 0] += speed * dt * np.arange(1, frames + 1)[:, None]
    return jnp.asarray(f)


@pytest.mark.parametrize("speed,kw,d", [
    (1.0, dict(speed_gain=0.5), 2.0),          # 1.5 + 0.5 * 1 m/s = 2.0 m (default gain 1.0: 2.5 m)
    (0.0, dict(min_distance=2.0), 2.0),        # standing: 1.5 m raised to the 2.0 m floor (default floor 1.0)
    (2.0, dict(max_distance=3.0), 3.0),        # 1.5 + 1.0 * 2 m/s = 3.5 m capped at 3.0 m (default cap 2.5)
])
def test_variable_mode_distance_options(speed, kw, d):
    """``variable``: goal ``clip(distance + speed_gain * v, min_distance, max_distance)`` ahead of frame 19's hip."""
    fut = _future(speed)
    hip_x = float(fut[19, 0, 0])
    goal, _ = predictive.goal_from_future(fut, 19, predictive.PredictiveSettings(mode="variable", **kw))
    np.testing.assert_allclose(np.asarray(goal), [hip_x + d, 0.0], atol=1e-5)
    default, _ = predictive.goal_from_future(fut, 19, predictive.PredictiveSettings(mode="variable"))
    assert abs(float(default[0]) - float(goal[0])) > 0.1


def test_world_dt_and_model_dt_set_the_history_resampling():
    """Kept world frames ``ceil((past - 1) * model_dt / world_dt) + 1`` and the goal frame ``round(horizon / model_dt) - 1``."""
    base = predictive._geometry(5, 20, predictive.PredictiveSettings())
    assert (base.n_frames, base.goal_frame) == (3, 4)  # 0.4 s of history at 0.2 s; 0.5 s at 0.1 s
    fast = predictive._geometry(5, 20, predictive.PredictiveSettings(world_dt=0.1))
    assert fast.n_frames == 5 and fast.goal_frame == 4
    np.testing.assert_allclose(fast.past_w, np.eye(5), atol=1e-6)  # world and model frames coincide
    slow = predictive._geometry(5, 20, predictive.PredictiveSettings(model_dt=0.25))
    assert slow.n_frames == 6 and slow.goal_frame == 1  # 1.0 s of history; 0.5 s = the 2nd frame


# ----------------------------------------------------------------------------- CalmSettings


@pytest.mark.parametrize("heading_std,confident", [(0.35, False), (0.5, True)])
def test_calm_heading_std_gates_confidence(heading_std, confident):
    """EKF heading std 0.4 rad at 1 m/s (above speed_hi): confident only when 0.4 < heading_std.

    Confident: HC's goal, 1 m ahead along the EKF heading 0 -> (1, 0).  Not: the held goal (0, 0) moves
    by goal_gain 0.3 towards 1 m along the reference heading pi/2 -> (0, 0.3).
    """
    e = E.EKFState(mean=jnp.array([0.0, 0.0, 0.0, 1.0, 0.0]), cov=jnp.diag(jnp.array([0.01, 0.01, 0.16, 0.1, 0.1])))
    st = HCState(ekf=e, t_prev=jnp.float32(0.0), pred=jnp.zeros((1, 2)), goal=jnp.zeros(2),
                 heading_ref=jnp.float32(math.pi / 2), confident=jnp.asarray(False))
    g, ref, conf = _calm_goal(e, st, 1.0, 0.0, CalmSettings(heading_std=heading_std))
    assert bool(conf) == confident
    np.testing.assert_allclose(np.asarray(g), [1.0, 0.0] if confident else [0.0, 0.3], atol=1e-6)
    assert abs(float(ref) - (0.0 if confident else math.pi / 2)) < 1e-6


# ----------------------------------------------------------------------------- EKFParams


def _state(mean=(0.0, 0.0, 0.0, 0.0, 0.0), var=(0.01, 0.01, 0.25, 0.25, 0.25), c_yh=0.0):
    cov = np.diag(np.asarray(var, np.float32))
    cov[1, 2] = cov[2, 1] = c_yh
    return E.EKFState(mean=jnp.asarray(mean, jnp.float32), cov=jnp.asarray(cov))


def test_init_stds_set_the_initial_covariance():
    p = E.EKFParams(init_pos_std=0.3, init_heading_std=0.7, init_v_std=0.2, init_w_std=0.9)
    cov = np.asarray(E.ekf_init(jnp.zeros(2), 0.0, p).cov)
    np.testing.assert_allclose(cov, np.diag([0.09, 0.09, 0.49, 0.04, 0.81]), atol=1e-6)


def test_process_noise_settings_set_q():
    """From a certain standing state (cov 0, h = v = w = 0) ``P = Q``: with qv = sa^2 dt, qw = sal^2 dt, qp = sp^2 dt,
    ``Q[0,0] = dt^2/4 qv + qp``, ``Q[1,1] = qp``, ``Q[2,2] = dt^2/4 qw``, ``Q[3,3] = qv``, ``Q[4,4] = qw``,
    ``Q[0,3] = dt/2 qv``, ``Q[2,4] = dt/2 qw``."""
    sa, sal, sp, dt = 0.5, 0.7, 0.1, 0.2
    p = E.EKFParams(sigma_acc=sa, sigma_alpha=sal, sigma_pos_proc=sp)
    P = np.asarray(E.ekf_predict(E.EKFState(mean=jnp.zeros(5), cov=jnp.zeros((5, 5))), dt, p).cov)
    qv, qw, qp = sa**2 * dt, sal**2 * dt, sp**2 * dt
    want = np.zeros((5, 5))
    want[0, 0], want[1, 1], want[2, 2], want[3, 3], want[4, 4] = dt**2 / 4 * qv + qp, qp, dt**2 / 4 * qw, qv, qw
    want[0, 3] = want[3, 0] = dt / 2 * qv
    want[2, 4] = want[4, 2] = dt / 2 * qw
    np.testing.assert_allclose(P, want, atol=1e-7)


@pytest.mark.parametrize("w_tau", [2.0, 10.0])
def test_w_tau_decays_the_turn_rate(w_tau):
    m = E.ekf_predict(_state(mean=(0.0, 0.0, 0.0, 0.0, 1.0)), 0.5, E.EKFParams(w_tau=w_tau)).mean
    assert abs(float(m[4]) - math.exp(-0.5 / w_tau)) < 1e-6
    assert abs(float(m[2]) - 0.5) < 1e-6  # the heading turned by w dt before the decay


@pytest.mark.parametrize("meas_pos,gain", [(0.1, 0.5), (0.2, 0.2)])
def test_meas_pos_sets_the_position_gain(meas_pos, gain):
    """Prior variance 0.01 m^2, measurement 1 m off: ``x = 0.01 / (0.01 + meas_pos^2)``."""
    m = E.ekf_update(_state(), jnp.array([1.0, 0.0]), E.EKFParams(meas_pos=meas_pos)).mean
    assert abs(float(m[0]) - gain) < 1e-5


@pytest.mark.parametrize("meas_heading,h", [(0.2, 0.25 / 0.29 * 0.5), (0.5, 0.25)])
def test_meas_heading_sets_the_heading_gain(meas_heading, h):
    """Prior heading variance 0.25, measured 0.5 rad: ``h = 0.25 / (0.25 + meas_heading^2) * 0.5``."""
    m = E.ekf_update(_state(), jnp.zeros(2), E.EKFParams(meas_heading=meas_heading), jnp.float32(0.5)).mean
    assert abs(float(m[2]) - h) < 1e-5


@pytest.mark.parametrize("gate,h", [(1.2, 0.25 / 0.29), (0.8, 0.0)])
def test_heading_gate_rejects_larger_innovations(gate, h):
    m = E.ekf_update(_state(), jnp.zeros(2), E.EKFParams(heading_gate=gate), jnp.float32(1.0)).mean
    assert abs(float(m[2]) - h) < 1e-5


@pytest.mark.parametrize("min_speed,h", [(0.0, 0.25 / 0.29 * 0.5), (0.5, 0.0)])
def test_min_heading_speed_skips_heading_updates_when_slow(min_speed, h):
    """At 0.3 m/s the heading measurement is fused only when 0.3 >= min_heading_speed."""
    m = E.ekf_update(_state(mean=(0.0, 0.0, 0.0, 0.3, 0.0)), jnp.zeros(2), E.EKFParams(min_heading_speed=min_speed),
                     jnp.float32(0.5)).mean
    assert abs(float(m[2]) - h) < 1e-5


@pytest.mark.parametrize("lock_speed,h", [(0.4, 0.05), (0.1, 0.1)])
def test_heading_lock_speed_scales_heading_changes_from_positions(lock_speed, h):
    """cov(y, h) = 0.02, var(y) = 0.01, meas 0.1 m: gain 0.02 / 0.02 = 1, a 0.1 m y innovation turns the
    heading by 0.1 rad, scaled by ``min(v / heading_lock_speed, 1)`` at v = 0.2 m/s (0.5 at 0.4, 1 at 0.1)."""
    s = _state(mean=(0.0, 0.0, 0.0, 0.2, 0.0), c_yh=0.02)
    m = E.ekf_update(s, jnp.array([0.0, 0.1]), E.EKFParams(heading_lock_speed=lock_speed)).mean
    assert abs(float(m[2]) - h) < 1e-5
