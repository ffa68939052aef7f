"""DMMGAN / MMGAN / HipOnly (thesis §2.2) without a training run: hip residuals, init, the generator
weight average, the losses on hand-made inputs and ``scripts/train_dmmgan.py``'s variant options.

The tests of the trained tiny run are in ``test_dmmgan.py`` (the same ``TINY`` sizes, N = 3).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfollow import skeleton
from jaxfollow.data.windows import NormStats
from jaxfollow.models import diverse
from jaxfollow.models.dmmgan import DMMGANConfig, DMMGANTask

from conftest import standing_pose
from test_dmmgan import N, _batch, _flat, _infer, _random_like, _script, tiny_config

def test_hip_velocity_residual_extrapolates_the_observed_velocity():
    """``hip_residual: mixed_velocity``: with the hip GRU's output layer at zero the hips are the
    last observed hip plus k times the equal-weight mix of the observed ground velocities (height held)."""
    task = DMMGANTask(tiny_config("model.hip_residual=mixed_velocity"))
    batch = _batch(b=2, seed=4)
    params = _random_like(jax.eval_shape(task.init, jax.random.PRNGKey(0), batch).gen)
    out = params["hip"]["rollout"]["step"]["out"]
    params["hip"]["rollout"]["step"]["out"] = jax.tree.map(jnp.zeros_like, out)
    params["hip"]["velocity_mix"] = jnp.zeros_like(params["hip"]["velocity_mix"])
    traj, _ = _infer(task)({"gen": params}, batch.traj_past, batch.pose_past, None, N)
    tp = np.asarray(batch.traj_past)
    vel = np.mean([(tp[:, -1] - tp[:, -1 - k]) / k for k in range(1, tp.shape[1])], axis=0) * [1, 1, 0]
    want = tp[:, None, -1] + np.arange(1, 21)[None, :, None] * vel[:, None]  # (B, F, 3)
    np.testing.assert_allclose(np.asarray(traj), np.broadcast_to(want[:, None], traj.shape), rtol=1e-5, atol=1e-5)
    # last (the thesis's form) holds the last hip under the same zero output layer
    task0 = DMMGANTask(tiny_config("model.hip_residual=last"))
    params0 = _random_like(jax.eval_shape(task0.init, jax.random.PRNGKey(0), batch).gen)
    params0["hip"]["rollout"]["step"]["out"] = jax.tree.map(jnp.zeros_like, params0["hip"]["rollout"]["step"]["out"])
    traj0, _ = _infer(task0)({"gen": params0}, batch.traj_past, batch.pose_past, None, N)
    np.testing.assert_allclose(np.asarray(traj0), np.broadcast_to(tp[:, None, None, -1], traj0.shape), atol=1e-6)
    with pytest.raises(ValueError, match="hip_residual"):
        DMMGANConfig.from_config(tiny_config("model.hip_residual=spline"))



#: the init, weight-average and similarity-gate tests share one tiny task (the weight average on, a constant
#: learning rate, L_sim on every step: ``sim_steps: null``; ε = 0 counts every joint, so L_sim != 0), one
#: compiled init and one compiled train step (DMMGAN's step is the slow compile of these files)
STEPPED = ["train.ema=0.9", "optim.schedule=constant", "model.sim_steps=null", "model.sim_threshold=0.0",
           "model.sim_weight=0.01"]
LATE = 5  #: a step past the M = 2 of test_dmmgan's run: L_sim counts there only because M is null


@pytest.fixture(scope="module")
def stepped():
    """The task (with training statistics: the joint loss is on), its batch, ``jax.jit(init)``'s lowered text,
    the initial state, and ``train_step`` from it and from the same state at step ``LATE``: ``(state, metrics)``."""
    rng = np.random.default_rng(7)
    norm = NormStats(pose_mean=jnp.asarray(0.1 * rng.normal(size=(16, 3)), jnp.float32),
                     pose_std=jnp.full((16, 3), 0.3, jnp.float32), traj_mean=jnp.zeros(3), traj_std=jnp.ones(3))
    task = DMMGANTask(tiny_config(*STEPPED), norm=norm)
    batch = _batch(b=2, seed=5)
    lowered = jax.jit(task.init).lower(jax.random.PRNGKey(0), batch)
    state = lowered.compile()(jax.random.PRNGKey(0), batch)
    step = jax.jit(task.train_step)  # one compile for both calls: the same shapes
    first = step(state, batch, jax.random.PRNGKey(1))
    late = step(state.replace(step=jnp.asarray(LATE, jnp.int32)), batch, jax.random.PRNGKey(1))
    return task, batch, lowered.as_text(), state, first, late


def test_init_has_no_lapack_call_and_orthogonal_recurrent_kernels(stepped):
    """The GRU banks' recurrent kernels are orthogonal without a LAPACK QR (batched QRs in one
    jitted init deadlock XLA:CPU's 2-thread pool, see ``layers.orthogonal``)."""
    task, _, text, state, _, _ = stepped
    assert "lapack" not in text and "geqrf" not in text
    h = task.model_config.gru_hidden
    gru = state.gen["pose"]["generators"]["rollout"]["step"]["gru"]
    for gate in ("hr", "hz", "hn"):
        w = np.asarray(gru[gate]["kernel"])  # (N, H, H): one per generator
        assert w.shape == (N, h, h)
        for q in w:
            np.testing.assert_allclose(q.T @ q, np.eye(h), atol=1e-4)
        assert np.abs(w[0] - w[1]).max() > 0.1  # the generators start apart
    with pytest.raises(ValueError, match="2-D"):
        from jaxfollow.models import layers

        layers.orthogonal()(jax.random.PRNGKey(0), (2, 3, 4))


def test_generator_weight_average(stepped):
    """``train.ema``: the state carries a Polyak average of the generator that inference reads."""
    task, batch, _, state, (new, _), _ = stepped
    assert task.ema == 0.9 and task.config["optim"]["schedule"] == "constant"  # lr > 0 at step 0
    off = jax.eval_shape(DMMGANTask(tiny_config("train.ema=0")).init, jax.random.PRNGKey(0), batch)
    assert off.gen_ema is None and state.gen_ema is not None  # off / on
    d = min(0.9, 2.0 / 11.0)  # the warm-up decay after one update
    want = jax.tree.map(lambda e, p: d * e + (1 - d) * p, state.gen, new.gen)
    np.testing.assert_allclose(_flat(new.gen_ema), _flat(want), rtol=1e-5, atol=1e-7)
    assert np.abs(_flat(new.gen_ema) - _flat(new.gen)).max() > 0
    np.testing.assert_array_equal(_flat(task.inference_params(new)["gen"]), _flat(new.gen_ema))
    with pytest.raises(ValueError, match="train.ema"):
        DMMGANTask(tiny_config("train.ema=1.5"))


def test_similarity_loss_every_step_without_m(stepped):
    """``sim_steps: null``: L_sim is in the total at a step past any M (the run's M = 2 gate is
    ``test_dmmgan.test_similarity_loss_only_for_the_first_m_steps``)."""
    task, _, _, _, _, (late, m) = stepped
    c = task.model_config
    assert c.sim_steps is None and int(late.step) == LATE + 1 and c.joint_weight > 0
    rest = (c.adv_weight * m["adversarial"] + c.best_weight * m["best"] + c.tf_weight * m["teacher_forcing"]
            + c.joint_weight * m["joint"])
    sim = c.sim_weight * m["similarity"]
    assert abs(float(sim)) > 1e-3 * abs(float(m["loss"]))
    assert float(m["loss"] - rest) == pytest.approx(float(sim), abs=1e-5 * abs(float(m["loss"])))
    with pytest.raises(ValueError, match="sim_steps"):
        DMMGANConfig.from_config(tiny_config("model.sim_steps=-1"))


def test_gradient_penalty_of_a_linear_critic():
    w = jnp.asarray(np.random.default_rng(0).normal(size=(4, 6)), jnp.float32)
    critic = lambda x: jnp.sum(x * w, axis=(1, 2))  # f(x) = <w, x>: gradient norm |w| everywhere
    real = jax.random.normal(jax.random.PRNGKey(0), (5, 4, 6))
    fake = jax.random.normal(jax.random.PRNGKey(1), (5, 4, 6))
    want = (float(jnp.linalg.norm(w)) - 1.0) ** 2
    assert float(diverse.gradient_penalty(critic, real, fake, jax.random.PRNGKey(2))) == pytest.approx(want, rel=1e-5)
    unit = lambda x: jnp.sum(x * w / jnp.linalg.norm(w), axis=(1, 2))
    assert float(diverse.gradient_penalty(unit, real, fake, jax.random.PRNGKey(2))) == pytest.approx(0.0, abs=1e-6)
    quad = lambda x: jnp.sum(x**2, axis=(1, 2))  # the gradient 2x̄ depends on the interpolate
    x_bar_norms = []
    for k in range(2):
        x_bar_norms.append(float(diverse.gradient_penalty(quad, real, fake, jax.random.PRNGKey(k))))
    assert x_bar_norms[0] != pytest.approx(x_bar_norms[1])  # ε is drawn from the key
    assert float(diverse.critic_loss(jnp.array([1.0, 3.0]), jnp.array([0.5]), jnp.asarray(0.2), 10.0)) == pytest.approx(3.5)



def test_best_of_n_picks_the_closest_pose_sample():
    pose_true = jnp.zeros((2, 20, 16, 3))
    traj_true = jnp.zeros((2, 20, 3))
    offs = jnp.asarray([[0.5, 0.1, 0.3], [0.2, 0.4, -0.05]])  # per window and sample
    pose = jnp.broadcast_to(offs[:, :, None, None, None], (2, 3, 20, 16, 3))
    traj = jnp.broadcast_to(jnp.asarray([[0.0, 9.0, 0.0], [1.0, 1.0, 2.0]])[:, :, None, None], (2, 3, 20, 3))
    out = diverse.best_of_n_mse(pose, traj, pose_true, traj_true, traj_weight=0.5)
    np.testing.assert_array_equal(out["index"], [1, 2])  # by pose distance, whatever the hip error
    # float32 means over 960 / 60 entries: a sequential sum is good to about 1e-4 relative
    assert float(out["pose"]) == pytest.approx((0.1**2 + 0.05**2) / 2, rel=1e-4)
    assert float(out["traj"]) == pytest.approx((81.0 + 4.0) / 2, rel=1e-4)
    assert float(out["loss"]) == pytest.approx(float(out["pose"]) + 0.5 * float(out["traj"]), rel=1e-6)
    # relaxed: (1 - e) of the winner's loss plus e of the mean over every sample
    relaxed = diverse.best_of_n_mse(pose, traj, pose_true, traj_true, traj_weight=0.5, relax=0.2)
    every = float(np.mean(np.asarray(offs) ** 2)) + 0.5 * np.mean(np.asarray([0.0, 81.0, 0.0, 1.0, 1.0, 4.0]))
    assert float(relaxed["loss"]) == pytest.approx(0.8 * float(out["loss"]) + 0.2 * every, rel=1e-5)
    assert float(relaxed["pose"]) == pytest.approx(float(out["pose"]), rel=1e-6)  # the winner's MSEs, as reported
    with pytest.raises(ValueError, match="best_relax"):
        DMMGANConfig.from_config(tiny_config("model.best_relax=1.0"))
    # the hip term as the mean distance (model.traj_loss: euclidean): winners 9 and 2 on every axis
    eu = diverse.best_of_n_mse(pose, traj, pose_true, traj_true, traj_weight=0.5, traj_loss="euclidean")
    np.testing.assert_array_equal(eu["index"], [1, 2])
    assert float(eu["traj"]) == pytest.approx(5.5 * np.sqrt(3.0), rel=1e-4)
    assert float(eu["pose"]) == pytest.approx(float(out["pose"]), rel=1e-6)
    with pytest.raises(ValueError, match="traj_loss"):
        DMMGANConfig.from_config(tiny_config("model.traj_loss=l1"))



def test_similarity_loss_formula():
    f, d = 20, 0.1
    pose = np.zeros((1, 3, f, 16, 3), np.float32)
    pose[0, 1, :, 3, 0] = d  # samples 0 and 1: the closest pair, apart at joint 3 only
    pose[0, 1, :, 7, 2] = 0.2 * d  # and a little at joint 7
    pose[0, 2] = 1.0  # sample 2 far from both
    dist3, dist7 = f * d, f * 0.2 * d  # eq. 2.9
    got = float(diverse.similarity_loss(jnp.asarray(pose), threshold=1.0))  # joint 7 (0.4) is under ε, joint 3 (2.0) over
    assert got == pytest.approx(-(dist3**2) / 16, rel=1e-4)
    got = float(diverse.similarity_loss(jnp.asarray(pose), threshold=0.1))
    assert got == pytest.approx(-(dist3**2 + dist7**2) / 16, rel=1e-4)
    assert float(diverse.similarity_loss(jnp.asarray(pose), threshold=3.0)) == 0.0
    g = jax.grad(lambda p: diverse.similarity_loss(p, 1.0))(jnp.asarray(pose))
    assert np.isfinite(np.asarray(g)).all() and np.abs(np.asarray(g[0, 2])).max() == 0.0  # only the chosen pair
    with pytest.raises(ValueError, match="at least 2"):
        diverse.similarity_loss(jnp.asarray(pose[:, :1]), 1.0)



def test_similarity_loss_cap_bounds_it():
    f, d = 20, 0.1
    pose = np.zeros((1, 3, f, 16, 3), np.float32)
    pose[0, 1, :, 3, 0] = d  # closest pair 0/1: joint 3 apart by f·d = 2.0, joint 7 by 0.4
    pose[0, 1, :, 7, 2] = 0.2 * d
    pose[0, 2] = 1.0
    p = jnp.asarray(pose)
    # a cap above every distance changes nothing; one between clips joint 3 only
    assert float(diverse.similarity_loss(p, 0.1, cap=5.0)) == pytest.approx(float(diverse.similarity_loss(p, 0.1)))
    assert float(diverse.similarity_loss(p, 0.1, cap=1.0)) == pytest.approx(-(1.0**2 + 0.4**2) / 16, rel=1e-4)
    g = np.asarray(jax.grad(lambda q: diverse.similarity_loss(q, 0.1, cap=1.0))(p))
    assert np.abs(g[0, :, :, 3]).max() == 0.0  # a joint past the cap gets no push
    assert np.abs(g[0, :, :, 7]).max() > 0.0  # one under it still does
    with pytest.raises(ValueError, match="sim_cap"):
        DMMGANConfig.from_config(tiny_config("model.sim_cap=0.2"))  # not above sim_threshold 0.5



def test_joint_loss_is_zero_for_correct_bones():
    j = standing_pose()
    frames = np.stack([skeleton.rotate_yaw(j, a, center=j[0]) for a in np.linspace(0, 1.5, 20)])  # (20, 17, 3)
    _, true = skeleton.split_hip(frames)
    _, turned = skeleton.split_hip(skeleton.rotate_yaw(frames, 0.7, center=frames[:, :1]))
    pred = np.stack([true, turned, true * 1.5])[None]  # (1, 3, 20, 16, 3): right, right (turned), stretched
    bones = skeleton.bone_lengths(j)
    assert float(diverse.joint_loss(jnp.asarray(pred[:, :2]), jnp.asarray(true[None]))) == pytest.approx(0.0, abs=1e-9)
    want = float(np.sum((0.5 * bones) ** 2))  # every bone 1.5x: (0.5 L)^2 summed over bones, for one sample
    assert float(diverse.joint_loss(jnp.asarray(pred), jnp.asarray(true[None]))) == pytest.approx(want, rel=1e-4)



def test_task_joint_loss_is_in_metres():
    """The task's joint loss denormalises first: per-axis statistics would otherwise change bone lengths."""
    from jaxfollow.data.windows import NormStats

    j = standing_pose()
    frames = np.stack([skeleton.rotate_yaw(j, a, center=j[0]) for a in np.linspace(0, 1.5, 20)])
    _, true = skeleton.split_hip(frames)  # (20, 16, 3) metres
    _, turned = skeleton.split_hip(skeleton.rotate_yaw(frames, 1.2, center=frames[:, :1]))  # same bones, turned
    rng = np.random.default_rng(3)
    norm = NormStats(pose_mean=jnp.asarray(rng.normal(size=(16, 3)) * 0.2, jnp.float32),
                     pose_std=jnp.asarray(np.tile([0.1, 0.25, 0.6], (16, 1)), jnp.float32),  # per axis
                     traj_mean=jnp.zeros(3), traj_std=jnp.ones(3))
    to_norm = lambda x: (jnp.asarray(x, jnp.float32) - norm.pose_mean) / norm.pose_std
    task = DMMGANTask(tiny_config(), norm=norm)
    pred = to_norm(np.stack([true, turned])[None])  # (1, 2, 20, 16, 3) normalised
    assert float(task.joint_loss(pred, to_norm(true[None]))) == pytest.approx(0.0, abs=1e-8)
    # the same loss on the normalised numbers is not zero for the turned sample: not an equivalent form
    assert float(diverse.joint_loss(pred, to_norm(true[None]))) > 1e-2
    stretched = to_norm((1.5 * true)[None, None])
    want = float(np.sum((0.5 * skeleton.bone_lengths(j)) ** 2))  # every bone 1.5x, metres²
    assert float(task.joint_loss(stretched, to_norm(true[None]))) == pytest.approx(want, rel=1e-4)
    with pytest.raises(ValueError, match="training statistics"):
        DMMGANTask(tiny_config()).joint_loss(pred, to_norm(true[None]))



def test_sample_metrics_on_hand_made_samples():
    pose_true = jnp.zeros((1, 20, 16, 3))
    traj_true = jnp.zeros((1, 20, 3))
    pose = jnp.stack([jnp.full((20, 16, 3), 0.5), jnp.full((20, 16, 3), 0.1)])[None]
    traj = jnp.stack([jnp.zeros((20, 3)), jnp.ones((20, 3))])[None]
    m = diverse.sample_metrics(traj, pose, traj_true, pose_true)
    assert float(m["ade_pose_n"]) == pytest.approx(0.1 * np.sqrt(48), rel=1e-5)  # the better sample by pose
    assert float(m["ade_traj_n"]) == pytest.approx(np.sqrt(3), rel=1e-5)  # ... and that sample's hip
    assert float(m["apd_n"]) == pytest.approx(0.4 * np.sqrt(48 * 20), rel=1e-5)
    assert float(m["ade_n"]) == pytest.approx(float(m["ade_pose_n"] + m["ade_traj_n"]))



def test_train_script_variants():
    variant_overrides = _script().variant_overrides
    assert variant_overrides("mmgan", None, ["a.b=1"]) == ("dmmgan", ["model.name=mmgan", "a.b=1"])
    assert variant_overrides(None, "dlow_small", []) == ("dlow_small", [])
    assert variant_overrides("dlow", None, []) == ("dlow", ["model.name=dlow"])
    with pytest.raises(ValueError, match="dlow config"):
        variant_overrides("dlow", "dmmgan_small", [])
    with pytest.raises(ValueError, match="disagrees"):
        variant_overrides("hiponly", "dmmgan_small", ["model.name=mmgan"])
    assert _script().main(["--variant", "dmmgan", "--config", "dlow_small", "--out", "unused"]) == 2
