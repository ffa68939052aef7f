"""Tests of the heuristic and HC policies (thesis §3.2.3)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfollow.follow.world.actions import action_to_world_goal
from jaxfollow.follow.world.obs import Observation
from jaxfollow.follow.policies import Policy, get_policy, hc_policy, heuristic_policy


def make_obs(xy, heading, t, robot_pose=(0.0, 0.0, 0.0)):
    return Observation(
        vector=jnp.zeros((100,), jnp.float32),
        robot_pose=jnp.asarray(robot_pose, jnp.float32),
        robot_vel=jnp.zeros((2,), jnp.float32),
        person_xy=jnp.asarray(xy, jnp.float32),
        person_heading=jnp.asarray(heading, jnp.float32),
        person_joints=jnp.zeros((17, 3), jnp.float32),
        t=jnp.asarray(t, jnp.float32),
    )


def test_heuristic_goal_ahead_of_heading():
    pol = heuristic_policy(1.5)
    obs = make_obs((1.0, 2.0), 0.5, 0.0)
    st = pol.init_state(jax.random.PRNGKey(0), obs)
    a, st2 = jax.jit(pol.act)(pol.params, st, obs, jax.random.PRNGKey(1))
    assert a.shape == (2,) and np.all(np.abs(np.asarray(a)) <= 1.0)
    g = np.asarray(action_to_world_goal(a, obs))
    np.testing.assert_allclose(g[:2], [1.0 + 1.5 * np.cos(0.5), 2.0 + 1.5 * np.sin(0.5)], atol=1e-5)
    np.testing.assert_allclose(g[2], 0.5, atol=1e-6)
    assert pol.action_type == "goal" and pol.name == "heuristic"


def test_hc_tracks_straight_walk_and_predicts():
    dt, v, h = 0.2, 1.2, 0.3
    d = np.array([np.cos(h), np.sin(h)])
    rng = np.random.default_rng(0)
    pol = hc_policy(distance=1.5, horizon=1.0, pred_steps=10, pred_dt=0.3)
    act = jax.jit(pol.act)
    T = 40
    xy = [np.arange(T)[:, None] * dt * v * d[None]][0]
    obs0 = make_obs(xy[0] + 0.1 * rng.standard_normal(2), h, 0.0)
    st = pol.init_state(jax.random.PRNGKey(0), obs0)
    for k in range(1, T):
        obs = make_obs(xy[k] + 0.1 * rng.standard_normal(2), h + 0.2 * rng.standard_normal(), k * dt)
        a, st = act(pol.params, st, obs, jax.random.PRNGKey(k))
    # goal: 1.5 m ahead of where the person will be in 1 s
    expect = xy[-1] + (1.0 * v + 1.5) * d
    err = np.linalg.norm(np.asarray(st.goal) - expect)
    print("HC goal error on a straight walk:", err)
    assert err < 0.5  # the goal is 2.7 m ahead of a person observed with 0.1 m / 0.2 rad noise
    g = np.asarray(action_to_world_goal(a, obs))
    np.testing.assert_allclose(g[:2], np.asarray(st.goal), atol=1e-4)  # the action encodes that goal
    assert st.pred.shape == (10, 2)
    truth = xy[-1][None] + (np.arange(1, 11) * 0.3)[:, None] * v * d[None]
    perr = np.linalg.norm(np.asarray(st.pred) - truth, axis=1)
    print("HC prediction error at 0.3 s / 1.5 s / 3 s:", perr[0], perr[4], perr[9])
    assert perr[:5].max() < 0.5  # up to 1.5 s ahead
    assert perr.max() < 0.3 * v * 3.0  # within 30 % of the distance walked at 3 s
    assert abs(float(st.ekf.mean[3]) - v) < 0.2


def test_hc_goal_stays_put_when_person_stops():
    # the heading must not flip when the person stops: the goal stays in front
    dt = 0.2
    rng = np.random.default_rng(1)
    pol = hc_policy()
    act = jax.jit(pol.act)
    walk = np.stack([np.arange(20) * dt * 1.0, np.zeros(20)], 1)
    xy = np.concatenate([walk, np.repeat(walk[-1:], 25, 0)])
    st = pol.init_state(None, make_obs(xy[0], 0.0, 0.0))
    for k in range(1, len(xy)):
        hk = 0.0 if k < 20 else (np.pi if rng.random() < 0.5 else 0.0)  # flipping measured heading
        a, st = act(pol.params, st, make_obs(xy[k] + 0.05 * rng.standard_normal(2), hk, k * dt), None)
    rel = np.asarray(st.goal) - xy[-1]
    print("HC goal relative to the stopped person:", rel)
    assert rel[0] > 1.0  # still ahead (in the walking direction)


def test_get_policy_and_vmap():
    assert get_policy("hc").name == "hc"
    assert get_policy("heuristic").name == "heuristic"
    p = heuristic_policy(2.0)
    assert get_policy(p) is p
    with pytest.raises(ValueError, match="unknown policy"):
        get_policy("lbgp-v9")
    with pytest.raises(ValueError, match="distance"):
        heuristic_policy(-1.0)
    pol = get_policy("hc")
    B = 3
    obs = jax.vmap(lambda x: make_obs(x, 0.0, 0.0))(jnp.arange(B * 2.0).reshape(B, 2))
    st = jax.vmap(lambda o: pol.init_state(None, o))(obs)
    obs1 = obs.replace(t=obs.t + 0.2, person_xy=obs.person_xy + jnp.array([0.2, 0.0]))
    a, st1 = jax.jit(jax.vmap(lambda s, o: pol.act(None, s, o, None)))(st, obs1)
    assert a.shape == (B, 2) and st1.pred.shape == (B, 10, 2)
    assert isinstance(pol, Policy)


def test_policies_are_value_equal_for_jit_caching():
    """Fresh policies with the same settings have equal, hashable functions (one compiled rollout)."""
    a, b = get_policy("hc"), get_policy("hc")
    assert a.act == b.act and hash(a.act) == hash(b.act) and a.init_state == b.init_state
    assert hc_policy(distance=2.0).act != a.act
    assert heuristic_policy(1.5).act == get_policy("heuristic").act
    assert heuristic_policy(2.0).act != heuristic_policy(1.5).act
    f = jax.jit(lambda o, act: act(None, (), o, None)[0], static_argnames="act")
    obs = make_obs(np.array([1.0, 0.0]), 0.0, 0.0)
    f(obs, act=heuristic_policy(1.5).act)
    n = f._cache_size()
    f(obs, act=heuristic_policy(1.5).act)  # a fresh but equal policy: no recompilation
    assert f._cache_size() == n
    f(obs, act=heuristic_policy(2.0).act)
    assert f._cache_size() == n + 1
