"""DMMGAN refining a trained STPOTR (``model.base``): the samples start at the base's prediction, training
moves the generators and leaves the base as it was, the checkpoint carries it, and the base's model frame
and statistics are the run's.

One module-scoped tiny task (``test_dmmgan``'s sizes, N = 3) over a tiny random STPOTR, two compiled
train steps; the end-to-end test trains two steps on top of the shipped ``stpotr-small``.
"""

from __future__ import annotations

import types

import jax
import numpy as np
import pytest

import jaxfollow
from jaxfollow.eval.diverse_stage import base_run
from jaxfollow.models import train_diverse
from jaxfollow.models.dmmgan import DMMGANConfig, DMMGANTask
from jaxfollow.models.stpotr import STPOTRTask
from jaxfollow.models.trainer import _with_base
from jaxfollow.training import load_config
from jaxfollow.training.config import with_defaults
from jaxfollow.training.datasets import load_data
from jaxfollow.training.preprocess import Preprocessor
from jaxfollow import shipped

from test_dmmgan import N, _batch, _flat, _history, _infer, tiny_config

STPOTR_TINY = ["model.d_pose=16", "model.d_traj=8", "model.gcn_hidden=8", "model.layers=1", "model.heads=2",
               "model.ffn=16"]


def _refine_config(base_cfg: dict, *extra) -> dict:
    cfg = tiny_config("model.joint_weight=0", "optim.schedule=constant", *extra)
    cfg["model"]["base"] = {"model": base_cfg["model"], "data": base_cfg["data"]}
    return cfg


@pytest.fixture(scope="module")
def refine():
    """``(task, base task, base variables, batch, initial state, state after 2 steps, jitted infer)``."""
    base_cfg = load_config("stpotr_small", STPOTR_TINY)
    base_task = STPOTRTask(base_cfg)
    batch = _batch(b=4, seed=3)
    base_vars = jax.jit(lambda k: base_task.inference_params(base_task.init(k, batch)))(jax.random.PRNGKey(1))
    task = DMMGANTask(_refine_config(base_cfg), base_variables=base_vars)
    state = jax.jit(task.init)(jax.random.PRNGKey(0), batch)  # one program, not an eager dispatch per operation
    step = jax.jit(task.train_step)
    s = state
    for i in range(2):
        s, _ = step(s, batch, jax.random.PRNGKey(10 + i))
    return task, base_task, base_vars, batch, state, s, _infer(task)


def _base_prediction(base_task, base_vars, batch):
    traj, pose = base_task.infer(base_vars, batch.traj_past, batch.pose_past)
    return np.asarray(traj[:, 0]), np.asarray(pose[:, 0])


def test_samples_start_at_the_base_prediction(refine):
    """The offset heads start at zero: every one of the N samples is the base's prediction, hips and pose."""
    task, base_task, base_vars, batch, state, _, infer = refine
    traj, pose = infer(task.inference_params(state), batch.traj_past, batch.pose_past, None, N)
    bt, bp = _base_prediction(base_task, base_vars, batch)
    assert np.abs(bt).max() > 0.1 and np.abs(bp).max() > 0.1  # a base that predicts something
    np.testing.assert_allclose(np.asarray(traj), np.broadcast_to(bt[:, None], traj.shape), atol=1e-5)
    np.testing.assert_allclose(np.asarray(pose), np.broadcast_to(bp[:, None], pose.shape), atol=1e-5)


def test_training_moves_the_generators_and_not_the_base(refine):
    task, base_task, base_vars, batch, state, trained, infer = refine
    np.testing.assert_array_equal(_flat(trained.base), _flat(base_vars))
    assert not np.allclose(_flat(trained.gen), _flat(state.gen))
    traj, pose = infer(task.inference_params(trained), batch.traj_past, batch.pose_past, None, N)
    bt, bp = _base_prediction(base_task, base_vars, batch)
    assert np.abs(np.asarray(pose) - bp[:, None]).max() > 1e-4  # the samples have left the base ...
    assert np.abs(np.asarray(pose[:, 0]) - np.asarray(pose[:, 1])).max() > 1e-5  # ... each its own way
    assert np.abs(np.asarray(traj) - bt[:, None]).max() > 1e-4


def test_inference_params_carry_the_base_and_the_per_layer_layout_agrees(refine):
    task, _, base_vars, batch, _, trained, infer = refine
    v = task.inference_params(trained)
    assert sorted(v) == ["base", "gen"]
    np.testing.assert_array_equal(_flat(v["base"]), _flat(base_vars))
    a = infer(v, batch.traj_past, batch.pose_past, None, N)
    b = infer(task.inference_layout(v), batch.traj_past, batch.pose_past, None, N)
    for x, y in zip(a, b):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), atol=1e-5)


def test_centred_samples_have_the_base_prediction_as_their_mean(refine):
    """``model.centre``: the trained generators' N samples shifted so that their mean is the base's
    prediction, the pose samples' spread about their mean unchanged (no parameters of its own)."""
    task, base_task, base_vars, batch, _, trained, infer = refine
    centred = DMMGANTask(_refine_config(load_config("stpotr_small", STPOTR_TINY), "model.centre=true"),
                         base_variables=base_vars)
    v = task.inference_params(trained)
    traj, pose = (np.asarray(x) for x in infer(v, batch.traj_past, batch.pose_past, None, N))
    ct, cp = (np.asarray(x) for x in _infer(centred)(v, batch.traj_past, batch.pose_past, None, N))
    bt, bp = _base_prediction(base_task, base_vars, batch)
    assert np.abs(traj.mean(1) - bt).max() > 1e-4 and np.abs(pose.mean(1) - bp).max() > 1e-4  # not so uncentred
    np.testing.assert_allclose(ct.mean(1), bt, atol=1e-5)
    np.testing.assert_allclose(cp.mean(1), bp, atol=1e-5)
    np.testing.assert_allclose(cp - cp.mean(1, keepdims=True), pose - pose.mean(1, keepdims=True), atol=1e-5)


def test_base_config_is_checked():
    base_cfg = load_config("stpotr_small", STPOTR_TINY)
    DMMGANConfig.from_config(_refine_config(base_cfg))
    other = {**base_cfg, "model": {**base_cfg["model"], "name": "dmmgan"}}
    with pytest.raises(ValueError, match="STPOTR run's config"):
        DMMGANConfig.from_config(_refine_config(other))
    shorter = {**base_cfg, "data": {**base_cfg["data"], "future": 10}}
    with pytest.raises(ValueError, match="predicts 5 -> 10 frames"):
        DMMGANConfig.from_config(_refine_config(shorter))
    with pytest.raises(ValueError, match="model.base is null"):
        DMMGANTask(tiny_config(), base_variables={"params": {}})


def test_a_base_gives_its_frame_and_statistics():
    """``train_diverse(..., base=)``: the shipped STPOTR's frame keys replace the DMMGAN config's, its
    preprocessor is the run's; DLow and a base that is not STPOTR are refused."""
    cfg = with_defaults(tiny_config())
    assert cfg["data"]["body_scale"] == "none" and cfg["data"]["canonical"] == "none"
    out, pre, variables = _with_base(cfg, "stpotr-small")
    shipped_pre = Preprocessor.load(shipped.resolve("stpotr-small", "predictor"))
    assert out["data"]["body_scale"] == shipped_pre.body_scale == "legs"
    assert out["data"]["canonical"] == shipped_pre.canonical == "facing"
    assert out["model"]["base"]["model"]["name"] == "stpotr" and out["model"]["name"] == "dmmgan"
    np.testing.assert_array_equal(np.asarray(pre.norm.pose_std), np.asarray(shipped_pre.norm.pose_std))
    assert "params" in variables
    with pytest.raises(ValueError, match="for the DMMGAN variants"):
        _with_base(with_defaults(load_config("dlow_small")), "stpotr-small")
    with pytest.raises(ValueError, match="must be an STPOTR run"):
        _with_base(cfg, "dmmgan-small")


def test_train_on_the_shipped_stpotr_saves_and_loads_the_base(tmp_path):
    """Two steps on top of ``stpotr-small``: the run's checkpoint holds the shipped weights unchanged, and
    the predictor it loads gives N samples of world joints."""
    cfg = tiny_config("train.steps=2", "train.eval_every=2", "train.checkpoint_every=2", "data.synthetic_seconds=4")
    splits = load_data(["synthetic:4"], cfg)
    res = train_diverse(cfg, splits.train, splits.val, tmp_path / "run", progress=False, base="stpotr-small")
    assert res.step == 2
    p = jaxfollow.load_predictor(tmp_path / "run")
    base = jaxfollow.load_predictor("stpotr-small")
    np.testing.assert_array_equal(_flat(p.variables["base"]), _flat(base.variables))
    assert p.preprocess.body_scale == "legs"
    r = jaxfollow.predict(_history(), model=p, n_samples=N)
    assert r.joints.shape == (2, N, 20, 17, 3) and np.isfinite(r.joints).all()


def test_demo_base_folder(tmp_path):
    ctx = types.SimpleNamespace(out=tmp_path)
    s = {"base": "stpotr"}
    with pytest.raises(RuntimeError, match="run the stpotr stage first"):
        base_run(ctx, s, "dmmgan")
    assert base_run(ctx, s, "dlow") is None and base_run(ctx, {"base": None}, "mmgan") is None
    (tmp_path / "stpotr").mkdir()
    (tmp_path / "stpotr" / "config.yaml").write_text("model: {name: stpotr}\n")
    assert base_run(ctx, s, "hiponly") == tmp_path / "stpotr"
