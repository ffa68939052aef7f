"""The adapted DLow baseline (thesis Tables 2.1/2.2): shapes, the diversity loss, the two stages, training."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfollow.models.dlow import DLowTask, diversity_loss, from_frames, to_frames
from jaxfollow.training import MotionPipeline, fit, load_config
from jaxfollow.training.logging import read_metrics_csv

from test_dmmgan import _batch, _flat
from test_training import make_clips

N = 3
TINY = ["model.n_samples=3", "model.nz=4", "model.hidden=8", "model.mlp=8", "model.cvae_steps=2",
        "train.batch_size=4", "train.steps=4", "train.log_every=1", "train.eval_every=2", "train.checkpoint_every=2",
        "train.val_windows=8"]


def tiny_config(*extra):
    return load_config("dlow_small", TINY + list(extra))


@pytest.fixture(scope="module")
def model():
    task = DLowTask(tiny_config())
    batch = _batch()
    return task, jax.jit(task.init)(jax.random.PRNGKey(0), batch), batch


def test_frames_put_the_hip_first():
    b = _batch()
    y = to_frames(b.traj_future, b.pose_future)
    assert y.shape == (2, 20, 51)
    t, p = from_frames(y)
    np.testing.assert_array_equal(t, b.traj_future)
    np.testing.assert_array_equal(p, b.pose_future)


def test_infer_shapes_samples_differ_and_key(model):
    task, state, batch = model
    v = task.inference_params(state)
    traj, pose = task.infer(v, batch.traj_past, batch.pose_past, jax.random.PRNGKey(1), N)
    assert traj.shape == (2, N, 20, 3) and pose.shape == (2, N, 20, 16, 3)
    assert all(np.abs(np.asarray(pose[:, i] - pose[:, j])).max() > 1e-5 for i in range(N) for j in range(i))
    again, _ = task.infer(v, batch.traj_past, batch.pose_past, jax.random.PRNGKey(1), 2)
    np.testing.assert_allclose(again, traj[:, :2], rtol=1e-5, atol=1e-6)  # the first n codes, same ε
    other, _ = task.infer(v, batch.traj_past, batch.pose_past, jax.random.PRNGKey(2), 2)
    assert not np.allclose(other, traj[:, :2])
    with pytest.raises(ValueError, match="at most 3"):
        task.infer(v, batch.traj_past, batch.pose_past, jax.random.PRNGKey(1), 4)
    with pytest.raises(ValueError, match="unknown DLow model option"):
        DLowTask({"model": {"name": "dlow", "bogus": 1}})


def test_diversity_loss_on_hand_made_samples():
    y = np.zeros((1, 3, 2, 4), np.float32)
    y[0, 1, 0, 0] = 2.0  # |Y0-Y1|^2 = 4
    y[0, 2, 1, 3] = 1.0  # |Y0-Y2|^2 = 1, |Y1-Y2|^2 = 5
    want = np.mean(np.exp(-np.array([4.0, 1.0, 5.0]) / 10.0))
    assert float(diversity_loss(jnp.asarray(y), 10.0)) == pytest.approx(want, rel=1e-6)
    with pytest.raises(ValueError, match="at least 2"):
        diversity_loss(jnp.asarray(y[:, :1]), 10.0)


def test_stages_update_one_part_each(model):
    task, state, batch = model
    step = jax.jit(task.train_step)
    s1, m1 = step(state, batch, jax.random.PRNGKey(0))  # step 0 < cvae_steps: the CVAE
    assert float(m1["stage"]) == 1 and int(s1.step) == 1
    assert not np.allclose(_flat(s1.cvae), _flat(state.cvae)) and np.array_equal(_flat(s1.mapping), _flat(state.mapping))
    s2, m2 = step(s1.replace(step=jnp.asarray(2, jnp.int32)), batch, jax.random.PRNGKey(0))  # the mapping
    assert float(m2["stage"]) == 2 and float(m2["diversity"]) > 0
    assert np.array_equal(_flat(s2.cvae), _flat(s1.cvae)) and not np.allclose(_flat(s2.mapping), _flat(s1.mapping))


def test_fit_trains_both_stages(tmp_path):
    cfg = tiny_config()
    clips = make_clips(6, 40)
    task = DLowTask(cfg)
    res = fit(task, MotionPipeline(cfg, clips[:5], clips[5:]), cfg, tmp_path / "run", progress=False)
    assert res.step == 4 and np.isfinite(res.losses).all()
    assert int(res.state.cvae_opt[1][0].count) == 2 and int(res.state.mapping_opt[1][0].count) == 2
    rows = read_metrics_csv(tmp_path / "run" / "metrics.csv")
    ade = {r["step"]: r["value"] for r in rows if r["split"] == "val" and r["metric"] == "ade_n"}
    assert ade[2] == float("inf") and np.isfinite(ade[4]) and res.best_step == 4  # selected after the mapping trained
