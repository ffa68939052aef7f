"""A DMMGAN-like Task with two optimisers trains through the shared loop (DESIGN.md "Two seams").

The toy is a WGAN on the motion windows: a tiny generator maps the observed
window and a noise vector to the future, a tiny critic scores (past, future)
pairs; ``model.critic_steps`` critic updates (weight clipping) run per
generator update, each with its own optimiser in one state.  Its select
metric is the validation ``ade`` (best-of-1 average displacement), not a loss.
"""

from __future__ import annotations

from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from flax import struct

import jaxfollow
from jaxfollow.models import train
from jaxfollow.training.checkpoint import RunCheckpoints, abstract_like

from test_training import make_clips, tiny_config


from jaxfollow.models.dmmgan import GANState  # noqa: E402  (the generator/critic state the DMMGAN Task uses)


class _MLP(nn.Module):
    hidden: int
    out: int

    @nn.compact
    def __call__(self, x):
        return nn.Dense(self.out)(nn.tanh(nn.Dense(self.hidden)(x)))


class ToyGANTask:
    """Generator (past, z) -> future and a WGAN critic, two optimisers in one state."""

    select_metric = "ade"
    max_samples = None  # any number of samples

    def __init__(self, config):
        self.config = config
        m = config["model"]
        self.P, self.F = config["data"]["past"], config["data"]["future"]
        self.z_dim = int(m.get("z_dim", 4))
        self.critic_steps = int(m["critic_steps"])
        self.clip = float(m.get("critic_clip", 0.05))
        self.gen = _MLP(int(m.get("hidden", 16)), self.F * 17 * 3)
        self.critic = _MLP(int(m.get("hidden", 16)), 1)
        self.lr_g, self.lr_c = float(m["gen_lr"]), float(m["critic_lr"])

    def _flat(self, traj, pose):
        return jnp.concatenate([traj[..., None, :], pose], axis=-2).reshape(traj.shape[0], -1)

    def _generate(self, gen, past_flat, z):
        y = self.gen.apply({"params": gen}, jnp.concatenate([past_flat, z], -1))
        y = y.reshape(y.shape[0], self.F, 17, 3)
        return y[:, :, 0], y[:, :, 1:]

    def _score(self, critic, past_flat, traj, pose):
        return self.critic.apply({"params": critic}, jnp.concatenate([past_flat, self._flat(traj, pose)], -1))[:, 0]

    def init(self, key, example):
        kg, kc = jax.random.split(key)
        past = self._flat(example.traj_past, example.pose_past)
        z = jnp.zeros((past.shape[0], self.z_dim))
        gen = self.gen.init(kg, jnp.concatenate([past, z], -1))["params"]
        fut = self._flat(example.traj_future, example.pose_future)
        critic = self.critic.init(kc, jnp.concatenate([past, fut], -1))["params"]
        gtx, ctx = optax.adam(self.lr_g, b1=0.5), optax.rmsprop(self.lr_c)
        return GANState(jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32), gen, critic, gtx.init(gen), ctx.init(critic), gtx, ctx)

    def train_step(self, state, batch, key):
        past = self._flat(batch.traj_past, batch.pose_past)
        b = past.shape[0]

        def critic_loss(critic, gen, z):
            ft, fp = self._generate(gen, past, z)
            return jnp.mean(self._score(critic, past, ft, fp)) - jnp.mean(self._score(critic, past, batch.traj_future, batch.pose_future))

        critic, copt = state.critic, state.critic_opt
        keys = jax.random.split(jax.random.fold_in(key, state.step), self.critic_steps + 1)
        for i in range(self.critic_steps):  # critic steps per generator step
            lc, g = jax.value_and_grad(critic_loss)(critic, state.gen, jax.random.normal(keys[i], (b, self.z_dim)))
            upd, copt = state.critic_tx.update(g, copt, critic)
            critic = jax.tree.map(lambda w: jnp.clip(w, -self.clip, self.clip), optax.apply_updates(critic, upd))

        def gen_loss(gen):
            ft, fp = self._generate(gen, past, jax.random.normal(keys[-1], (b, self.z_dim)))
            adv = -jnp.mean(self._score(critic, past, ft, fp))
            rec = jnp.mean((ft - batch.traj_future) ** 2) + jnp.mean((fp - batch.pose_future) ** 2)
            return adv + rec, adv

        (lg, adv), g = jax.value_and_grad(gen_loss, has_aux=True)(state.gen)
        upd, gopt = state.gen_tx.update(g, state.gen_opt, state.gen)
        gen = optax.apply_updates(state.gen, upd)
        new = state.replace(step=state.step + 1, critic_updates=state.critic_updates + self.critic_steps,
                            gen=gen, critic=critic, gen_opt=gopt, critic_opt=copt)
        return new, {"loss": lg, "critic_loss": lc, "adversarial": adv}

    def eval_step(self, state, batch, key):
        past = self._flat(batch.traj_past, batch.pose_past)
        ft, fp = self._generate(state.gen, past, jnp.zeros((past.shape[0], self.z_dim)))
        ade = jnp.mean(jnp.linalg.norm(ft - batch.traj_future, axis=-1))
        return {"ade": ade, "loss": -ade}  # a loss that is no quality measure: selecting on it keeps the worst

    def inference_params(self, state):
        return {"gen": state.gen}

    def infer(self, variables, traj_past, pose_past, key, n_samples):
        past = self._flat(traj_past, pose_past)
        b = past.shape[0]
        z = jax.random.normal(key, (n_samples, b, self.z_dim))
        traj, pose = jax.vmap(lambda zi: self._generate(variables["gen"], past, zi))(z)  # (N, B, F, ...)
        return jnp.moveaxis(traj, 0, 1), jnp.moveaxis(pose, 0, 1)


def gan_config(**over):
    cfg = tiny_config(**{"train.steps": 12, "train.eval_every": 4, "train.checkpoint_every": 4,
                         "train.log_every": 4, **over})
    cfg["model"] = {"name": "toygan", "hidden": 16, "z_dim": 4, "critic_steps": 3, "critic_clip": 0.05,
                    "gen_lr": 3e-3, "critic_lr": 1e-3}
    return cfg


def _flat(tree):
    return np.concatenate([np.ravel(np.asarray(x)) for x in jax.tree.leaves(tree)])


@pytest.fixture(scope="module")
def gan_run(tmp_path_factory):
    cfg = gan_config()
    clips = make_clips(6, 60)
    out = tmp_path_factory.mktemp("gan") / "run"
    task = ToyGANTask(cfg)
    from jaxfollow.training import MotionPipeline

    pipe = MotionPipeline(cfg, clips[:5], clips[5:])
    init_key = jax.random.split(jax.random.PRNGKey(0), 3)[0]  # the loop's init key for train.seed 0
    state0 = jax.jit(lambda k, hb: task.init(k, pipe.prepare_eval(hb)))(init_key, pipe.example())
    res = train(cfg, clips[:5], clips[5:], out, progress=False, task=task)
    return cfg, clips, out, res, state0


def test_two_optimisers_train_through_fit(gan_run):
    cfg, _, out, res, state0 = gan_run
    assert res.step == 12 and np.isfinite(res.losses).all()
    assert np.ptp(res.losses) > 0  # the losses change
    assert not np.allclose(_flat(res.state.gen), _flat(state0.gen))  # both parameter sets updated
    assert not np.allclose(_flat(res.state.critic), _flat(state0.critic))
    assert int(res.state.step) == 12 and int(res.state.gen_opt[0].count) == 12
    assert int(res.state.critic_updates) == 12 * 3  # model.critic_steps critic updates per generator update
    assert np.abs(_flat(res.state.critic)).max() <= 0.05 + 1e-7  # WGAN weight clipping held
    # the Task's select metric (ade), not the loss, picked the best checkpoint
    from jaxfollow.training.logging import read_metrics_csv

    rows = read_metrics_csv(out / "metrics.csv")
    ade = {r["step"]: r["value"] for r in rows if r["split"] == "val" and r["metric"] == "ade"}
    assert sorted(ade) == [4, 8, 12] and res.best_step == min(ade, key=ade.get)
    assert res.best_metric == pytest.approx(min(ade.values()))
    with RunCheckpoints(out, read_only=True) as ck:
        _, meta = ck.restore(abstract_like(res.state), which="best")
    assert meta["select_metric"] == "ade"


def test_gan_resume_matches_uninterrupted(gan_run, tmp_path):
    cfg, clips, _, full, _ = gan_run
    half = train(cfg, clips[:5], clips[5:], tmp_path / "b", steps=8, progress=False, task=ToyGANTask(cfg))
    rest = train(cfg, clips[:5], clips[5:], tmp_path / "b", progress=False, task=ToyGANTask(cfg))
    assert rest.start_step == 8 and rest.step == 12
    np.testing.assert_allclose(np.concatenate([half.losses, rest.losses]), full.losses, rtol=1e-6)
    np.testing.assert_allclose(_flat(rest.state.gen), _flat(full.state.gen), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(_flat(rest.state.critic), _flat(full.state.critic), rtol=1e-6, atol=1e-7)
    assert (rest.best_step, rest.best_metric) == (full.best_step, pytest.approx(full.best_metric))


def test_gan_inference_item_loads_and_samples(gan_run):
    cfg, clips, out, res, _ = gan_run
    p = jaxfollow.load_predictor(out, which="latest", task=ToyGANTask(cfg))
    assert set(p.variables) == {"gen"} and p.max_samples is None  # the generator alone, no critic, no optimiser
    np.testing.assert_array_equal(_flat(p.variables["gen"]), _flat(res.state.gen))
    from jaxfollow.data.windows import windows

    past, _ = windows(clips[5:], 5, 20, stride=9)
    out3 = jaxfollow.predict(past[:2], model=p, n_samples=3, key=jax.random.PRNGKey(1))
    assert out3.joints.shape == (2, 3, 20, 17, 3) and out3.trajectory.shape == (2, 3, 20, 3)
    assert not np.allclose(out3.joints[:, 0], out3.joints[:, 1])  # samples differ
    again = jaxfollow.predict(past[:2], model=p, n_samples=3, key=jax.random.PRNGKey(1))
    np.testing.assert_array_equal(again.joints, out3.joints)  # reproducible in the key
    assert jaxfollow.predict(past[:2], model=p).joints.shape == (2, 20, 17, 3)


def test_critic_steps_come_from_the_config(gan_run):
    cfg, clips, _, _, state0 = gan_run
    cfg = {**cfg, "model": {**cfg["model"], "critic_steps": 1}}
    from jaxfollow.training import MotionPipeline

    pipe = MotionPipeline(cfg, clips[:5])
    task = ToyGANTask(cfg)
    new, m = jax.jit(task.train_step)(state0, pipe.prepare_eval(pipe.example()), jax.random.PRNGKey(0))
    assert int(new.critic_updates) == 1 and np.isfinite(float(m["critic_loss"]))
