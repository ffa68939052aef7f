"""DMMGAN / MMGAN / HipOnly (thesis §2.2): shapes, separate generators, losses on hand-made inputs, training.

The model tests use a tiny version of ``configs/dmmgan_small.yaml`` (N = 3).
One module-scoped run trains it for 4 steps through ``scripts/train_dmmgan.py``
(``training.train``, the model registry, checkpoints at steps 2 and 4); the
training, similarity-gate, resume and ``load_predictor`` tests read that run.
"""

from __future__ import annotations

import contextlib
import copy
import importlib.util
import io
import json
import shutil
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfollow
from jaxfollow import skeleton
from jaxfollow.data.windows import WindowBatch
from jaxfollow.models import build_task, diverse
from jaxfollow.models.dmmgan import DMMGANConfig, DMMGANTask
from jaxfollow.training import load_config
from jaxfollow.training.checkpoint import RunCheckpoints, abstract_like
from jaxfollow.training.logging import read_metrics_csv

from conftest import standing_pose, walking_joints

N = 3
TINY = ["model.n_samples=3", "model.d_model=8", "model.latent=8", "model.z_dim=4", "model.gru_hidden=8",
        "model.hip_d=4", "model.hip_ffn=8", "model.hip_gru_hidden=8", "model.critic_d=8", "model.critic_ffn=8",
        "model.ffn=16", "train.batch_size=4", "train.steps=4", "train.log_every=1", "train.eval_every=2",
        "train.checkpoint_every=2", "train.val_windows=8", "optim.warmup_steps=0"]


def tiny_config(*extra):
    return load_config("dmmgan_small", TINY + list(extra))


def _batch(b=2, seed=0):
    """A random normalised :class:`WindowBatch` of ``b`` windows (numpy draws: nothing to compile)."""
    rng = np.random.default_rng(seed)
    r = lambda *shape: jnp.asarray(0.3 * rng.normal(size=(b,) + shape), jnp.float32)
    return WindowBatch(r(5, 3), r(5, 16, 3), r(20, 3), r(20, 16, 3), jnp.zeros((b, 3)))


@pytest.fixture(scope="module")
def model(trained):
    """The task of the run and its step-2 state (2 steps from the init: the generators are still apart)."""
    cfg, _, _, states = trained
    return build_task(cfg), states[2], _batch()


def _random_like(tree, seed=0):
    """Normal draws of ``tree``'s shapes (``ShapeDtypeStruct`` leaves), scale 0.3."""
    rng = np.random.default_rng(seed)
    return jax.tree.map(lambda s: jnp.asarray(0.3 * rng.normal(size=s.shape), s.dtype), tree)


def _infer(task):
    """``task.infer`` jitted (``n_samples`` static)."""
    return jax.jit(task.infer, static_argnums=4)


def _flat(tree):
    return np.concatenate([np.ravel(np.asarray(x)) for x in jax.tree.leaves(tree)])


# ----------------------------------------------------------------------------- model


def test_infer_shapes_and_samples_differ(model):
    task, state, batch = model
    infer = _infer(task)
    traj, pose = infer(task.inference_params(state), batch.traj_past, batch.pose_past, jax.random.PRNGKey(1), N)
    assert traj.shape == (2, N, 20, 3) and pose.shape == (2, N, 20, 16, 3)
    assert np.isfinite(np.asarray(pose)).all() and np.isfinite(np.asarray(traj)).all()
    for i in range(N):
        for j in range(i):
            assert np.abs(np.asarray(pose[:, i] - pose[:, j])).max() > 1e-4  # every pair of samples differs
            assert np.abs(np.asarray(traj[:, i] - traj[:, j])).max() > 1e-6
    t2, p2 = infer(task.inference_params(state), batch.traj_past, batch.pose_past, None, 2)
    np.testing.assert_allclose(p2, pose[:, :2], rtol=1e-5, atol=1e-6)  # the first n generators
    assert task.max_samples == N
    with pytest.raises(ValueError, match="at most 3"):
        task.infer(task.inference_params(state), batch.traj_past, batch.pose_past, None, 4)


def test_per_layer_inference_layout_gives_the_same_samples(model):
    from jaxfollow.models import layers as L

    task, state, batch = model
    stacked = task.inference_params(state)
    split = task.inference_layout(stacked)
    assert not L.is_per_layer(stacked) and L.is_per_layer(split)
    assert "layers_0" in split["gen"]["pose"]["encoder"] and "layers_0" in split["gen"]["hip"]["hip_encoder"]
    infer = _infer(task)
    for a, b in zip(infer(stacked, batch.traj_past, batch.pose_past, None, N),
                    infer(split, batch.traj_past, batch.pose_past, None, N)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)


def test_generators_have_separate_parameters(model):
    _, state, _ = model
    leaves = jax.tree.leaves(state.gen["pose"]["generators"])
    assert leaves and all(x.shape[0] == N for x in leaves)  # one leading N axis: one vmapped module
    kernels = [np.asarray(x) for x in leaves if x.ndim == 3]  # (N, in, out) kernels; biases start at zero
    # initialised apart: two Adam steps of lr 1e-3 move a weight by at most ~2e-3
    assert kernels and all(np.abs(x[i] - x[j]).max() > 0.05 for x in kernels for i in range(N) for j in range(i))


def test_variants(model):
    task, state, batch = model
    hip_only = build_task(tiny_config("model.name=hiponly"))  # the registry: model.name is the variant
    assert isinstance(hip_only, DMMGANTask) and hip_only.model_config.variant == "hiponly"
    shapes = jax.eval_shape(hip_only.init, jax.random.PRNGKey(0), batch).gen
    assert "pose_encoder" in state.gen["hip"] and "pose_encoder" not in shapes["hip"]
    traj, _ = _infer(hip_only)({"gen": _random_like(shapes)}, batch.traj_past, batch.pose_past, None, N)
    np.testing.assert_allclose(traj[:, 0], traj[:, 1], rtol=1e-5, atol=1e-6)  # no pose input: one hip path
    assert DMMGANConfig.from_config(tiny_config()).use_similarity
    assert not build_task(tiny_config("model.name=mmgan")).model_config.use_similarity  # MMGAN: no L_sim
    with pytest.raises(ValueError, match="variant"):
        DMMGANTask(tiny_config("model.name=ganx"))
    with pytest.raises(ValueError, match="unknown DMMGAN model option"):
        DMMGANConfig.from_config({"model": {"name": "dmmgan", "bogus": 1}})
    with pytest.raises(ValueError, match="traj_past"):
        task.infer(task.inference_params(state), batch.traj_past[..., :2], batch.pose_past, None, 1)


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


def test_init_has_no_lapack_call_and_orthogonal_recurrent_kernels():
    """The GRU banks' recurrent kernels are orthogonal without a LAPACK QR (batched QRs in one
    jitted init deadlock XLA:CPU's 2-thread pool, see ``layers.orthogonal``)."""
    task = DMMGANTask(tiny_config("model.gru_hidden=16"))
    batch = _batch(b=2, seed=6)
    text = jax.jit(task.init).lower(jax.random.PRNGKey(0), batch).as_text()
    assert "lapack" not in text and "geqrf" not in text
    state = jax.jit(task.init)(jax.random.PRNGKey(0), batch)
    gru = state.gen["pose"]["generators"]["rollout"]["step"]["gru"]
    for gate in ("hr", "hz", "hn"):
        w = np.asarray(gru[gate]["kernel"])  # (N, 16, 16): one per generator
        assert w.shape == (N, 16, 16)
        for q in w:
            np.testing.assert_allclose(q.T @ q, np.eye(16), atol=1e-4)
        assert np.abs(w[0] - w[1]).max() > 0.1  # the generators start apart
    with pytest.raises(ValueError, match="2-D"):
        from jaxfollow.models import layers

        layers.orthogonal()(jax.random.PRNGKey(0), (2, 3, 4))


def test_generator_weight_average():
    """``train.ema``: the state carries a Polyak average of the generator that inference reads."""
    task = DMMGANTask(tiny_config("train.ema=0.9", "model.joint_weight=0", "optim.schedule=constant"))  # lr > 0 at step 0
    batch = _batch(b=2, seed=5)
    state = task.init(jax.random.PRNGKey(0), batch)
    assert DMMGANTask(tiny_config("train.ema=0")).init(jax.random.PRNGKey(0), batch).gen_ema is None  # off
    init = state.gen
    new, _ = jax.jit(task.train_step)(state, batch, jax.random.PRNGKey(1))
    d = min(0.9, 2.0 / 11.0)  # the warm-up decay after one update
    want = jax.tree.map(lambda e, p: d * e + (1 - d) * p, init, new.gen)
    np.testing.assert_allclose(_flat(new.gen_ema), _flat(want), rtol=1e-5, atol=1e-7)
    assert np.abs(_flat(new.gen_ema) - _flat(new.gen)).max() > 0
    np.testing.assert_array_equal(_flat(task.inference_params(new)["gen"]), _flat(new.gen_ema))
    with pytest.raises(ValueError, match="train.ema"):
        DMMGANTask(tiny_config("train.ema=1.5"))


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
    # relaxed: (1 - e) of the winner's loss plus e of the mean over every sample
    relaxed = diverse.best_of_n_mse(pose, traj, pose_true, traj_true, traj_weight=0.5, relax=0.2)
    every = float(np.mean(np.asarray(offs) ** 2)) + 0.5 * np.mean(np.asarray([0.0, 81.0, 0.0, 1.0, 1.0, 4.0]))
    assert float(relaxed["loss"]) == pytest.approx(0.8 * float(out["loss"]) + 0.2 * every, rel=1e-5)
    assert float(relaxed["pose"]) == pytest.approx(float(out["pose"]), rel=1e-6)  # the winner's MSEs, as reported
    with pytest.raises(ValueError, match="best_relax"):
        DMMGANConfig.from_config(tiny_config("model.best_relax=1.0"))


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


# ----------------------------------------------------------------------------- training

#: the run: L_sim for its steps 0 and 1 only (M = 2); ε = 0 counts every joint, so L_sim != 0
RUN = ["model.sim_steps=2", "model.sim_weight=0.01", "model.sim_threshold=0.0", "model.critic_steps=2",
       "data.synthetic_seconds=4"]


def _script():
    spec = importlib.util.spec_from_file_location("train_dmmgan", Path(__file__).parents[1] / "scripts" / "train_dmmgan.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _train(out: Path, variant: str = "dmmgan", config: str = "dmmgan_small", sets=TINY + RUN) -> dict:
    """``scripts/train_dmmgan.py --variant V`` on 6 short synthetic clips into ``out``; its summary line."""
    argv = ["--variant", variant, "--config", config, "--data", "synthetic:6", "--out", str(out), "--no-progress"]
    for s in sets:
        argv += ["--set", s]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert _script().main(argv) == 0
    return json.loads(buf.getvalue().strip().splitlines()[-1])


def _states(cfg: dict, out: Path) -> dict:
    """Step -> train state of every checkpoint in ``out/checkpoints``."""
    task = build_task(cfg)
    abstract = abstract_like(jax.eval_shape(lambda k: task.init(k, _batch()), jax.random.PRNGKey(0)))
    with RunCheckpoints(out, read_only=True) as ck:
        return {s: ck.restore(abstract, step=s)[0] for s in ck.latest.all_steps()}


def _counts(opt_state) -> list[int]:
    """The update counters (``count`` leaves) of an optax state."""
    return [int(x) for path, x in jax.tree_util.tree_leaves_with_path(opt_state) if "count" in jax.tree_util.keystr(path)]


def _train_rows(out: Path) -> dict:
    """Step -> {metric: value} of the train rows of ``out/metrics.csv``."""
    rows = {}
    for r in read_metrics_csv(out / "metrics.csv"):
        if r["split"] == "train":
            rows.setdefault(r["step"], {})[r["metric"]] = r["value"]
    return rows


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("dmmgan") / "run"
    summary = _train(out)
    cfg = tiny_config(*RUN)
    return cfg, out, summary, _states(cfg, out)


def test_fit_trains_both_optimisers(trained):
    cfg, out, summary, states = trained
    assert summary["step"] == 4 and summary["resumed_from"] == 0 and sorted(states) == [2, 4]
    s2, s4 = states[2], states[4]
    assert not np.allclose(_flat(s4.gen), _flat(s2.gen))  # both parts still train after step 2
    assert not np.allclose(_flat(s4.critic), _flat(s2.critic))
    k = cfg["model"]["critic_steps"]
    assert int(s4.step) == 4 and int(s4.critic_updates) == 4 * k
    assert set(_counts(s4.gen_opt)) == {4} and set(_counts(s4.critic_opt)) == {4 * k}  # optimiser updates done
    train = _train_rows(out)
    assert sorted(train) == [1, 2, 3, 4] and all(np.isfinite(m["loss"]) for m in train.values())
    assert {"critic_loss", "gradient_penalty", "adversarial", "best", "teacher_forcing", "similarity", "joint"} <= set(train[1])
    rows = read_metrics_csv(out / "metrics.csv")
    ade = {r["step"]: r["value"] for r in rows if r["split"] == "val" and r["metric"] == "ade_n"}
    assert sorted(ade) == [2, 4] and summary["best_step"] == min(ade, key=ade.get)  # selected by best-of-N ADE
    assert {"ade_pose_n", "ade_traj_n", "apd_n"} <= {r["metric"] for r in rows if r["split"] == "val"}


def test_run_trains_with_the_pipeline_statistics(trained):
    """train_diverse gives the task the statistics the run saved (preprocess.json), fresh or resumed."""
    from jaxfollow.models.preprocess import Preprocessor
    from jaxfollow.training import load_data

    cfg, out, _, _ = trained
    clips = load_data(["synthetic:6"], cfg).train
    saved = Preprocessor.load(out, cfg).norm
    for resume in (True, False):  # the saved file / a new pipeline on the same clips
        got = diverse.training_norm(cfg, clips, out, resume=resume)
        np.testing.assert_allclose(got.pose_std, saved.pose_std, rtol=1e-6)
        np.testing.assert_allclose(got.pose_mean, saved.pose_mean, rtol=1e-6, atol=1e-7)


def test_similarity_loss_only_for_the_first_m_steps(trained):
    cfg, out, _, _ = trained
    c = DMMGANConfig.from_config(cfg)
    for done, m in _train_rows(out).items():  # row ``done`` is step done - 1
        rest = (c.adv_weight * m["adversarial"] + c.best_weight * m["best"] + c.tf_weight * m["teacher_forcing"]
                + c.joint_weight * m["joint"])
        sim = c.sim_weight * m["similarity"]
        assert abs(sim) > 1e-3 * abs(m["loss"])  # large enough to be seen in the total
        want = sim if done - 1 < c.sim_steps else 0.0  # L_sim counts before step M, not from M on
        assert m["loss"] - rest == pytest.approx(want, abs=1e-5 * abs(m["loss"])), done


def test_similarity_loss_every_step_without_m(trained, model):
    cfg, out, _, _ = trained
    _, state, batch = model  # the run's step-2 state: past its M = 2
    cfg = copy.deepcopy(cfg)
    cfg["model"]["sim_steps"] = None
    from jaxfollow.models.preprocess import Preprocessor

    task = DMMGANTask(cfg, norm=Preprocessor.load(out, cfg).norm)
    c = task.model_config
    _, m = task.train_step(state, batch, jax.random.PRNGKey(0))
    rest = (c.adv_weight * m["adversarial"] + c.best_weight * m["best"] + c.tf_weight * m["teacher_forcing"]
            + c.joint_weight * m["joint"])
    sim = c.sim_weight * m["similarity"]
    assert abs(float(sim)) > 1e-3 * abs(float(m["loss"]))
    assert float(m["loss"] - rest) == pytest.approx(float(sim), abs=1e-5 * abs(float(m["loss"])))
    with pytest.raises(ValueError, match="sim_steps"):
        DMMGANConfig.from_config(tiny_config("model.sim_steps=-1"))


def test_resume_matches_uninterrupted(trained, tmp_path):
    cfg, out, summary, full = trained
    cut = tmp_path / "b"
    shutil.copytree(out, cut)  # the run as a kill after its step-2 checkpoint leaves it
    shutil.rmtree(cut / "checkpoints" / "4")
    if (cut / "best" / "4").exists():
        shutil.rmtree(cut / "best" / "4")
    rest = _train(cut)  # the same command again
    assert rest["resumed_from"] == 2 and rest["step"] == 4 and rest["best_step"] == summary["best_step"]
    a, b = _train_rows(out), _train_rows(cut)
    assert sorted(b) == [1, 2, 3, 4]
    np.testing.assert_allclose([b[s]["loss"] for s in (3, 4)], [a[s]["loss"] for s in (3, 4)], rtol=1e-5)
    got = _states(cfg, cut)[4]
    for part in ("gen", "critic", "gen_opt", "critic_opt"):
        np.testing.assert_allclose(_flat(getattr(got, part)), _flat(getattr(full[4], part)), rtol=1e-5, atol=1e-6,
                                   err_msg=part)


def _history(b=2):
    """World joints ``(b, 5, 17, 3)``: windows of a walk."""
    walk = walking_joints(20)
    return np.stack([walk[3 * i:3 * i + 5] for i in range(b)])


def test_trained_run_loads_and_predicts(trained):
    _, out, summary, full = trained
    p = jaxfollow.load_predictor(out)
    assert p.which == "best" and p.step == summary["best_step"] and p.max_samples == N
    # the best step's generator weight average (train.ema of dmmgan_small), not its raw weights
    assert full[p.step].gen_ema is not None
    np.testing.assert_array_equal(_flat(p.variables["gen"]), _flat(full[p.step].gen_ema))
    res = jaxfollow.predict(_history(), model=p, n_samples=N, key=jax.random.PRNGKey(0))
    assert res.joints.shape == (2, N, 20, 17, 3) and res.trajectory.shape == (2, N, 20, 3)
    assert np.isfinite(res.joints).all() and np.abs(res.joints[:, 0] - res.joints[:, 1]).max() > 1e-6
    with pytest.raises(ValueError, match="at most 3"):
        jaxfollow.predict(_history(), model=p, n_samples=N + 1)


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
