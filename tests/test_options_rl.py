"""What each RL training option changes: TrainConfig (trainer construction, one noise step, one tiny iteration)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from jaxfollow.rl.config import TrainConfig
from jaxfollow.rl.networks import support_bound
from jaxfollow.rl.trainers import make_train

#: a tiny velocity-mode (no optimiser) trainer; each test changes one option
TINY = dict(variant="e2e", num_envs=4, unroll=2, n_step=1, batch_size=4, min_replay=4, buffer_size=64, hidden=(8,),
            updates_per_iter=1, env={"episode_steps": 4}, curriculum={"mode": "none"})


def _trainer(**kw):
    return make_train(TrainConfig(**{**TINY, **kw}))


def test_unroll_sets_the_steps_collected_per_iteration(monkeypatch):
    """An iteration asks the collector for ``unroll`` steps of every episode (traced only: compiling a whole
    iteration takes over a minute here; its env-step count is ``num_envs * unroll`` by the same number)."""
    t = _trainer(unroll=3)
    rs = jax.eval_shape(t.init, jax.random.PRNGKey(0))
    seen = []
    real = t.collector.unroll

    def spy(cs, act_fn, key, steps, probs):
        seen.append(steps)
        out = real(cs, act_fn, key, steps, probs)
        assert out[1]["obs"].shape[:2] == (4, steps)  # (B, steps, D) transitions
        return out

    monkeypatch.setattr(t.collector, "unroll", spy)
    jax.eval_shape(t.iteration, rs)
    assert seen == [3]


@pytest.mark.parametrize("max_norm", [0.0, 1.0])
def test_max_grad_norm_clips_the_global_gradient_norm(max_norm):
    """Two Adam steps, gradients of norm 10 then 0.5: with max_grad_norm 1 the first is scaled to norm 1 before Adam
    (the second is under the bound); with 0 Adam sees the raw gradients."""
    t = _trainer(max_grad_norm=max_norm)
    p = {"w": jnp.zeros(2)}
    gs = [{"w": jnp.array([6.0, 8.0])}, {"w": jnp.array([0.3, -0.4])}]
    want_gs = [{"w": g["w"] / 10.0} for g in gs[:1]] + gs[1:] if max_norm else gs
    for tx in (t.actor_tx, t.critic_tx):
        ref = optax.adam(t.config.actor_lr if tx is t.actor_tx else t.config.critic_lr)
        s, rs_ = tx.init(p), ref.init(p)
        for g, wg in zip(gs, want_gs):
            u, s = tx.update(g, s, p)
            ur, rs_ = ref.update(wg, rs_, p)
        np.testing.assert_allclose(np.asarray(u["w"]), np.asarray(ur["w"]), rtol=1e-5)


@pytest.mark.parametrize("layer_norm", [False, True])
def test_layer_norm_adds_layer_norms_to_actor_and_critic(layer_norm):
    t = _trainer(layer_norm=layer_norm)
    obs, act = jnp.zeros((1, t.obs_dim)), jnp.zeros((1, 2))
    k = jax.random.PRNGKey(0)
    for params in (jax.eval_shape(t.actor.init, k, obs), jax.eval_shape(t.critic.init, k, obs, act)):
        names = [jax.tree_util.keystr(p) for p, _ in jax.tree_util.tree_flatten_with_path(params)[0]]
        assert any("['ln_0']" in n for n in names) == layer_norm


@pytest.mark.parametrize("v_max,bound", [(7.0, 7.0), (0.0, (1 - 0.99**4) / (1 - 0.99))])
def test_v_max_sets_the_critic_support(v_max, bound):
    """``v_max > 0``: atoms on [-v_max, v_max]; 0: the largest discounted return of a 4-step episode."""
    t = _trainer(v_max=v_max, num_atoms=5)
    np.testing.assert_allclose(np.asarray(t.support), np.linspace(-bound, bound, 5), rtol=1e-6)
    if v_max == 0.0:
        assert support_bound(1.0, 0.99, 4) == pytest.approx(bound)


@pytest.mark.parametrize("theta", [0.15, 0.5])
def test_ou_theta_is_the_mean_reversion_of_one_ou_step(theta):
    """``n' = n - theta * n + sigma_i * eps``, ``eps = normal(key, (B, 2))``; the first (exploiting) episode has sigma 0."""
    t = _trainer(noise="ou", ou_theta=theta, sigma=0.2, exploit_fraction=0.25)
    key = jax.random.PRNGKey(1)
    noise = jnp.full((4, 2), 0.4)
    a, n = t.collector._explore(jnp.zeros((4, 2)), noise, key)
    eps = np.asarray(jax.random.normal(key, (4, 2)))
    sig = np.array([0.0, 0.2, 0.2, 0.2])[:, None]
    want = (1 - theta) * 0.4 + sig * eps
    np.testing.assert_allclose(np.asarray(n), want, atol=1e-6)
    np.testing.assert_allclose(np.asarray(a), np.clip(want, -1, 1), atol=1e-6)


@pytest.mark.parametrize("fraction,n", [(0.0, 0), (0.1, 1), (0.5, 2)])
def test_exploit_fraction_sets_the_noise_free_episodes(fraction, n):
    """``round(fraction * num_envs)`` of 4 episodes (at least 1 when > 0) run the policy without noise."""
    t = _trainer(exploit_fraction=fraction)
    assert t.collector.n_exploit == n
    a = jnp.full((4, 2), 0.1)
    out, _ = t.collector._explore(a, jnp.zeros((4, 2)), jax.random.PRNGKey(0))
    same = np.all(np.asarray(out) == np.asarray(a), axis=1)
    assert same.tolist() == [True] * n + [False] * (4 - n)


def _eth_ucy(path, lengths):
    """An ETH/UCY file (rows ``frame person x y``, frames 10 apart = 0.4 s) with one straight track per length."""
    rows = [(10 * k, pid, 0.4 * k, float(pid)) for pid, n in enumerate(lengths) for k in range(n)]
    np.savetxt(path, np.asarray(rows, np.float64), fmt="%.3f")
    return str(path)


@pytest.mark.parametrize("per_file,left", [(1, [48, 42]), (2, [42])])
def test_real_paths_and_eval_paths_per_file(tmp_path, per_file, left):
    """Tracks of 30, 25 and 22 samples (11.6, 9.6, 8.4 s = 58, 48, 42 steps at 0.2 s) in ``real_paths``: the
    ``eval_paths_per_file`` longest are left out of the training bank."""
    f = _eth_ucy(tmp_path / "walks.txt", [30, 25, 22])
    t = _trainer(real_paths=[f], eval_paths_per_file=per_file, env={"episode_steps": 80},
                 curriculum={"mode": "none", "levels": [[0, 0, 0, 0, 1]]})
    _, lengths = t.sampler.real
    assert sorted(np.asarray(lengths).tolist(), reverse=True) == left
