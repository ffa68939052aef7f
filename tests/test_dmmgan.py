"""DMMGAN / MMGAN / HipOnly (thesis §2.2): shapes, separate generators, losses on hand-made inputs, training.

The model tests use a tiny version of ``configs/dmmgan_small.yaml`` (N = 3).
One module-scoped run trains it for 4 steps through ``scripts/train_dmmgan.py``
(``models.train``, the model registry, checkpoints at steps 2 and 4); the
training, similarity-gate, resume and ``load_predictor`` tests read that run.
The tests that need no run (hip residuals, init, weight average, L_sim without M,
the losses on hand-made inputs, the script's variant options) are in ``test_dmmgan_parts.py``,
a file of its own so that the two halves run side by side under ``pytest -n 2``.
"""

from __future__ import annotations

import contextlib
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
from jaxfollow.data.windows import WindowBatch
from jaxfollow import models
from jaxfollow.models import build_task
from jaxfollow.models.dmmgan import DMMGANConfig, DMMGANTask
from jaxfollow.training import load_config
from jaxfollow.training.checkpoint import RunCheckpoints, abstract_like
from jaxfollow.training.logging import read_metrics_csv

from conftest import walking_joints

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
    """The task of the run, its step-2 state (2 steps from the init: the generators are still apart), a batch
    and the task's jitted ``infer``."""
    cfg, _, _, states = trained
    task = build_task(cfg)
    return task, states[2], _batch(), _infer(task)  # one jitted infer: each n / layout compiles once for the file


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
    task, state, batch, infer = model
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

    task, state, batch, infer = model
    stacked = task.inference_params(state)
    split = task.inference_layout(stacked)
    assert not L.is_per_layer(stacked) and L.is_per_layer(split)
    assert "layers_0" in split["gen"]["pose"]["encoder"] and "layers_0" in split["gen"]["hip"]["hip_encoder"]
    for a, b in zip(infer(stacked, batch.traj_past, batch.pose_past, None, N),
                    infer(split, batch.traj_past, batch.pose_past, None, N)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)


def test_generators_have_separate_parameters(model):
    _, state, _, _ = model
    leaves = jax.tree.leaves(state.gen["pose"]["generators"])
    assert leaves and all(x.shape[0] == N for x in leaves)  # one leading N axis: one vmapped module
    kernels = [np.asarray(x) for x in leaves if x.ndim == 3]  # (N, in, out) kernels; biases start at zero
    # initialised apart: two Adam steps of lr 1e-3 move a weight by at most ~2e-3
    assert kernels and all(np.abs(x[i] - x[j]).max() > 0.05 for x in kernels for i in range(N) for j in range(i))


def test_variants(model):
    task, state, batch, _ = model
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
    from jaxfollow.training.preprocess import Preprocessor
    from jaxfollow.training import load_data

    cfg, out, _, _ = trained
    clips = load_data(["synthetic:6"], cfg).train
    saved = Preprocessor.load(out, cfg).norm
    for resume in (True, False):  # the saved file / a new pipeline on the same clips
        got = models.training_norm(cfg, clips, out, resume=resume)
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

