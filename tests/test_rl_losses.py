"""D4PG pieces: n-step targets against hand-computed values, the categorical projection and TD loss
against rlax and a hand-written projection, the support bound, soft targets."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import rlax

from jaxfollow.rl import losses
from jaxfollow.rl.networks import Actor, Critic, make_support, support_bound


def _steps(reward, done, terminal, D=2):
    L = len(reward)
    return {
        "obs": jnp.arange(L * D, dtype=jnp.float32).reshape(L, D),
        "action": jnp.zeros((L, 2)),
        "reward": jnp.asarray(reward, jnp.float32),
        "done": jnp.asarray(done, jnp.float32),
        "terminal": jnp.asarray(terminal, jnp.float32),
        "next_obs": 100 + jnp.arange(L * D, dtype=jnp.float32).reshape(L, D),
        "valid": jnp.ones(L),
    }


def test_nstep_without_episode_end():
    tr = losses.nstep_transitions(_steps([1, 2, 3, 4, 5], [0] * 5, [0] * 5), gamma=0.5, n=3)
    # R_t = r_t + .5 r_t+1 + .25 r_t+2; bootstrap gamma^3 = 0.125 from next_obs of step t+2
    np.testing.assert_allclose(tr["reward"], [1 + 1 + 0.75, 2 + 1.5 + 1.0, 3 + 2 + 1.25])
    np.testing.assert_allclose(tr["discount"], [0.125] * 3)
    np.testing.assert_array_equal(tr["next_obs"][:, 0], [104, 106, 108])
    np.testing.assert_array_equal(tr["obs"][:, 0], [0, 2, 4])


def test_nstep_terminated_inside_the_window():
    tr = losses.nstep_transitions(_steps([1, 2, 3, 4, 5], [0, 1, 0, 0, 0], [0, 1, 0, 0, 0]), gamma=0.5, n=3)
    np.testing.assert_allclose(tr["reward"], [1 + 0.5 * 2, 2, 3 + 2 + 1.25])
    np.testing.assert_allclose(tr["discount"], [0.0, 0.0, 0.125])  # no bootstrap past a termination
    np.testing.assert_array_equal(tr["next_obs"][:, 0], [102, 102, 108])


def test_nstep_time_out_bootstraps_with_gamma_to_the_m():
    tr = losses.nstep_transitions(_steps([1, 2, 3, 4, 5], [0, 0, 1, 0, 0], [0, 0, 0, 0, 0]), gamma=0.5, n=3)
    np.testing.assert_allclose(tr["reward"], [2.75, 3.5, 3.0])
    np.testing.assert_allclose(tr["discount"], [0.125, 0.25, 0.5])  # gamma^m, m steps before the time-out
    np.testing.assert_array_equal(tr["next_obs"][:, 0], [104, 104, 104])  # the last observation of the episode


def test_nstep_rejects_n_longer_than_the_sequence():
    with pytest.raises(ValueError, match="n=4"):
        losses.nstep_transitions(_steps([1, 2, 3], [0] * 3, [0] * 3), 0.9, 4)


def _l2_project_np(z_p, p, z_q):
    """C51's projection of atoms z_p with probabilities p onto the support z_q (hand-written)."""
    z_p = np.clip(z_p, z_q[0], z_q[-1])
    dz = z_q[1] - z_q[0]
    out = np.zeros_like(z_q)
    for zi, pi in zip(z_p, p):
        b = (zi - z_q[0]) / dz
        lo, hi = int(np.floor(b)), int(np.ceil(b))
        if lo == hi:
            out[lo] += pi
        else:
            out[lo] += pi * (hi - b)
            out[hi] += pi * (b - lo)
    return out


def test_projection_matches_rlax_and_hand_values():
    z = np.linspace(-10, 10, 11)
    p = np.asarray(jax.nn.softmax(jnp.linspace(-1, 2, 11)))
    for r, d in [(0.0, 1.0), (1.0, 0.9), (-3.3, 0.5), (25.0, 0.99)]:  # the last one clips at the support's end
        ours = _l2_project_np(r + d * z, p, z)
        theirs = np.asarray(rlax.categorical_l2_project(jnp.asarray(r + d * z, jnp.float32), jnp.asarray(p), jnp.asarray(z, jnp.float32)))
        np.testing.assert_allclose(theirs, ours, atol=1e-5)
    # one atom halfway between two support atoms splits its mass equally
    half = _l2_project_np(np.array([1.0]), np.array([1.0]), z)
    np.testing.assert_allclose(half[5:7], [0.5, 0.5])


def test_critic_loss_is_the_cross_entropy_to_the_projected_n_step_target():
    key = jax.random.PRNGKey(0)
    actor, critic = Actor(hidden=(8,)), Critic(hidden=(8,), num_atoms=11, final_init=0.5)
    z = make_support(10.0, 11)
    B, D = 4, 3
    obs, nobs = jax.random.normal(key, (B, D)), jax.random.normal(jax.random.PRNGKey(1), (B, D))
    pa = actor.init(key, obs)
    pc = critic.init(jax.random.PRNGKey(2), obs, jnp.zeros((B, 2)))
    pt = critic.init(jax.random.PRNGKey(3), obs, jnp.zeros((B, 2)))
    batch = {"obs": obs, "action": jnp.full((B, 2), 0.3), "reward": jnp.array([0.0, 1.0, -2.0, 5.0]),
             "discount": jnp.array([0.9, 0.0, 0.5, 0.99 ** 5]), "next_obs": nobs}
    loss = losses.critic_loss(pc, pt, pa, batch, critic, actor, z)
    logits = np.asarray(critic.apply(pc, obs, batch["action"]))
    p_next = np.asarray(jax.nn.softmax(critic.apply(pt, nobs, actor.apply(pa, nobs))))
    ce = []
    for i in range(B):
        target = _l2_project_np(float(batch["reward"][i]) + float(batch["discount"][i]) * np.asarray(z), p_next[i], np.asarray(z))
        logp = logits[i] - np.log(np.exp(logits[i]).sum())
        ce.append(-(target * logp).sum())
    np.testing.assert_allclose(float(loss), np.mean(ce), rtol=1e-5)


def test_support_from_the_reward_scale():
    assert support_bound(1.0, 0.99, 80) == pytest.approx((1 - 0.99 ** 80) / 0.01)
    assert support_bound(2.0, 1.0, 10) == 20.0
    z = make_support(support_bound(1.0, 0.99, 80), 51)
    assert z.shape == (51,) and float(z[0]) == pytest.approx(-55.25, abs=0.01) and abs(float(z[25])) < 1e-5
    with pytest.raises(ValueError, match="num_atoms"):
        make_support(1.0, 1)


def test_soft_update_and_actor_range():
    t = {"w": jnp.zeros(3)}
    o = {"w": jnp.ones(3)}
    np.testing.assert_allclose(losses.soft_update(t, o, 0.1)["w"], 0.1)
    actor = Actor(hidden=(4,), final_init=10.0)
    p = actor.init(jax.random.PRNGKey(0), jnp.zeros((1, 3)))
    a = actor.apply(p, 100 * jax.random.normal(jax.random.PRNGKey(1), (50, 3)))
    assert a.shape == (50, 2) and float(jnp.abs(a).max()) <= 1.0
