"""DMMGAN / MMGAN / HipOnly (thesis §2.2): shapes, separate generators, losses on hand-made inputs, training.

The model tests use a tiny version of ``configs/dmmgan_small.yaml`` (N = 3);
one module-scoped run trains it through :func:`jaxfollow.training.fit` and
another is interrupted and resumed.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfollow import skeleton
from jaxfollow.data.windows import WindowBatch
from jaxfollow.models import diverse
from jaxfollow.models.dmmgan import DMMGANConfig, DMMGANTask
from jaxfollow.training import MotionPipeline, apply_overrides, fit, load_config
from jaxfollow.training.logging import read_metrics_csv

from conftest import standing_pose
from test_training import make_clips

N = 3
TINY = ["model.n_samples=3", "model.d_model=8", "model.latent=8", "model.z_dim=4", "model.gru_hidden=8",
        "model.hip_d=4", "model.hip_ffn=8", "model.hip_gru_hidden=8", "model.critic_d=8", "model.critic_ffn=8",
        "model.ffn=16", "train.batch_size=4", "train.steps=4", "train.log_every=1", "train.eval_every=2",
        "train.checkpoint_every=2", "train.val_windows=8", "optim.warmup_steps=0"]


def tiny_config(*extra):
    return load_config("dmmgan_small", TINY + list(extra))


def _batch(b=2, seed=0):
    ks = jax.random.split(jax.random.PRNGKey(seed), 4)
    return WindowBatch(0.3 * jax.random.normal(ks[0], (b, 5, 3)), 0.3 * jax.random.normal(ks[1], (b, 5, 16, 3)),
                       0.3 * jax.random.normal(ks[2], (b, 20, 3)), 0.3 * jax.random.normal(ks[3], (b, 20, 16, 3)),
                       jnp.zeros((b, 3)))


@pytest.fixture(scope="module")
def model():
    task = DMMGANTask(tiny_config())
    batch = _batch()
    return task, jax.jit(task.init)(jax.random.PRNGKey(0), batch), batch


def _flat(tree):
    return np.concatenate([np.ravel(np.asarray(x)) for x in jax.tree.leaves(tree)])


# ----------------------------------------------------------------------------- model


def test_infer_shapes_and_samples_differ(model):
    task, state, batch = model
    traj, pose = task.infer(task.inference_params(state), batch.traj_past, batch.pose_past, jax.random.PRNGKey(1), N)
    assert traj.shape == (2, N, 20, 3) and pose.shape == (2, N, 20, 16, 3)
    assert np.isfinite(np.asarray(pose)).all() and np.isfinite(np.asarray(traj)).all()
    for i in range(N):
        for j in range(i):
            assert np.abs(np.asarray(pose[:, i] - pose[:, j])).max() > 1e-4  # every pair of samples differs
            assert np.abs(np.asarray(traj[:, i] - traj[:, j])).max() > 1e-6
    t2, p2 = task.infer(task.inference_params(state), batch.traj_past, batch.pose_past, None, 2)
    np.testing.assert_allclose(p2, pose[:, :2], rtol=1e-5, atol=1e-6)  # the first n generators
    assert task.max_samples == N
    with pytest.raises(ValueError, match="at most 3"):
        task.infer(task.inference_params(state), batch.traj_past, batch.pose_past, None, 4)


def test_generators_have_separate_parameters(model):
    _, state, _ = model
    leaves = jax.tree.leaves(state.gen["pose"]["generators"])
    assert leaves and all(x.shape[0] == N for x in leaves)  # one leading N axis: one vmapped module
    kernels = [x for x in leaves if x.ndim == 3]  # (N, in, out) kernels; biases start at zero
    assert kernels and all(not np.allclose(x[i], x[j]) for x in kernels for i in range(N) for j in range(i))


def test_variants(model):
    task, state, batch = model
    hip_only = DMMGANTask(tiny_config("model.name=hiponly"))
    st = hip_only.init(jax.random.PRNGKey(0), batch)
    assert "pose_encoder" in state.gen["hip"] and "pose_encoder" not in st.gen["hip"]
    traj, _ = hip_only.infer(hip_only.inference_params(st), batch.traj_past, batch.pose_past, None, N)
    np.testing.assert_allclose(traj[:, 0], traj[:, 1], rtol=1e-5, atol=1e-6)  # no pose input: one hip path
    assert DMMGANConfig.from_config(tiny_config()).use_similarity
    assert not DMMGANConfig.from_config(tiny_config("model.name=mmgan")).use_similarity  # MMGAN: no L_sim
    with pytest.raises(ValueError, match="variant"):
        DMMGANTask(tiny_config("model.name=ganx"))
    with pytest.raises(ValueError, match="unknown DMMGAN model option"):
        DMMGANConfig.from_config({"model": {"name": "dmmgan", "bogus": 1}})
    with pytest.raises(ValueError, match="traj_past"):
        task.infer(task.inference_params(state), batch.traj_past[..., :2], batch.pose_past, None, 1)


# ----------------------------------------------------------------------------- losses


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
    assert float(out["pose"]) == pytest.approx((0.1**2 + 0.05**2) / 2, rel=1e-5)
    assert float(out["traj"]) == pytest.approx((81.0 + 4.0) / 2, rel=1e-5)
    assert float(out["loss"]) == pytest.approx(float(out["pose"]) + 0.5 * float(out["traj"]), rel=1e-6)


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


def test_similarity_loss_only_for_the_first_m_steps(model):
    task, state, batch = model
    c = task.model_config
    step = jax.jit(task.train_step)

    def sim_part(at):
        _, m = step(state.replace(step=jnp.asarray(at, jnp.int32)), batch, jax.random.PRNGKey(0))
        rest = (c.adv_weight * m["adversarial"] + c.best_weight * m["best"] + c.tf_weight * m["teacher_forcing"]
                + c.joint_weight * m["joint"])
        return float(m["loss"] - rest), float(c.sim_weight * m["similarity"])

    early, sim = sim_part(c.sim_steps - 1)
    assert sim != 0 and early == pytest.approx(sim, rel=1e-3, abs=1e-6)  # L_sim counts before step M
    late, sim = sim_part(c.sim_steps)
    assert sim != 0 and late == pytest.approx(0.0, abs=1e-5)  # ... and not from step M on


# ----------------------------------------------------------------------------- training


def _run(cfg, out, steps=None):
    clips = make_clips(6, 40)
    task = DMMGANTask(cfg)
    pipe = MotionPipeline(cfg, clips[:5], clips[5:])
    return task, pipe, fit(task, pipe, cfg, out, steps=steps, progress=False)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    cfg = tiny_config()
    out = tmp_path_factory.mktemp("dmmgan") / "run"
    task, pipe, res = _run(cfg, out)
    init_key = jax.random.split(jax.random.PRNGKey(0), 3)[0]  # the loop's init key for train.seed 0
    state0 = task.init(init_key, pipe.prepare_eval(pipe.example()))
    return cfg, out, res, state0


def test_fit_trains_both_optimisers(trained):
    cfg, out, res, state0 = trained
    assert res.step == 4 and np.isfinite(res.losses).all() and np.ptp(res.losses) > 0
    assert not np.allclose(_flat(res.state.gen), _flat(state0.gen))
    assert not np.allclose(_flat(res.state.critic), _flat(state0.critic))
    assert int(res.state.step) == 4 and int(res.state.critic_updates) == 4 * cfg["model"]["critic_steps"]
    rows = read_metrics_csv(out / "metrics.csv")
    names = {r["metric"] for r in rows if r["split"] == "train"}
    assert {"critic_loss", "gradient_penalty", "adversarial", "best", "teacher_forcing", "similarity", "joint"} <= names
    ade = {r["step"]: r["value"] for r in rows if r["split"] == "val" and r["metric"] == "ade_n"}
    assert sorted(ade) == [2, 4] and res.best_step == min(ade, key=ade.get)  # selected by best-of-N ADE
    assert {"ade_pose_n", "ade_traj_n", "apd_n"} <= set(res.val_metrics)


def test_resume_matches_uninterrupted(trained, tmp_path):
    cfg, _, full, _ = trained
    _, _, half = _run(cfg, tmp_path / "b", steps=2)
    _, _, rest = _run(cfg, tmp_path / "b")
    assert rest.start_step == 2 and rest.step == 4
    np.testing.assert_allclose(np.concatenate([half.losses, rest.losses]), full.losses, rtol=1e-5)
    np.testing.assert_allclose(_flat(rest.state.gen), _flat(full.state.gen), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(_flat(rest.state.critic), _flat(full.state.critic), rtol=1e-5, atol=1e-6)
