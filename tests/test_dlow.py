"""The adapted DLow baseline (thesis Tables 2.1/2.2): shapes, the diversity loss, the two stages, training.

One module-scoped run trains the tiny config for 4 steps (2 CVAE steps, then
2 mapping steps) through ``scripts/train_dmmgan.py --variant dlow``; the
stage, training and ``load_predictor`` tests read it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfollow
from jaxfollow.models import build_task
from jaxfollow.models.dlow import DLowTask, diversity_loss, from_frames, to_frames
from jaxfollow.training import load_config
from jaxfollow.training.logging import read_metrics_csv

from test_dmmgan import _batch, _counts, _flat, _history, _states, _train, _train_rows

N = 3
TINY = ["model.n_samples=3", "model.nz=4", "model.hidden=8", "model.mlp=8", "model.cvae_steps=2",
        "train.batch_size=4", "train.steps=4", "train.log_every=1", "train.eval_every=2", "train.checkpoint_every=2",
        "train.val_windows=8"]
RUN = ["data.synthetic_seconds=4"]


def tiny_config(*extra):
    return load_config("dlow_small", TINY + list(extra))


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("dlow") / "run"
    summary = _train(out, "dlow", "dlow_small", TINY + RUN)
    return out, summary, _states(tiny_config(*RUN), out)


@pytest.fixture(scope="module")
def model(trained):
    """The run's task (built by the registry) and its final state."""
    return build_task(tiny_config(*RUN)), trained[2][4], _batch()


def test_frames_put_the_hip_first():
    b = _batch()
    y = to_frames(b.traj_future, b.pose_future)
    assert y.shape == (2, 20, 51)
    t, p = from_frames(y)
    np.testing.assert_array_equal(t, b.traj_future)
    np.testing.assert_array_equal(p, b.pose_future)


def test_infer_shapes_samples_differ_and_key(model):
    task, state, batch = model
    assert isinstance(task, DLowTask)
    v = task.inference_params(state)
    infer = jax.jit(task.infer, static_argnums=4)
    traj, pose = infer(v, batch.traj_past, batch.pose_past, jax.random.PRNGKey(1), N)
    assert traj.shape == (2, N, 20, 3) and pose.shape == (2, N, 20, 16, 3)
    assert all(np.abs(np.asarray(pose[:, i] - pose[:, j])).max() > 1e-5 for i in range(N) for j in range(i))
    again, _ = infer(v, batch.traj_past, batch.pose_past, jax.random.PRNGKey(1), 2)
    np.testing.assert_allclose(again, traj[:, :2], rtol=1e-5, atol=1e-6)  # the first n codes, same ε
    other, _ = infer(v, batch.traj_past, batch.pose_past, jax.random.PRNGKey(2), 2)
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


def test_stages_update_one_part_each(trained):
    out, _, states = trained
    s2, s4 = states[2], states[4]
    # steps 0, 1 < cvae_steps: the CVAE alone (the mapping's optimiser has seen no gradient) ...
    assert _counts(s2.cvae_opt) and set(_counts(s2.cvae_opt)) == {2} and set(_counts(s2.mapping_opt)) == {0}
    assert not _flat(s2.mapping_opt).any()  # Adam moments still zero
    # ... steps 2, 3: the mapping alone, the CVAE frozen
    assert np.array_equal(_flat(s4.cvae), _flat(s2.cvae)) and not np.allclose(_flat(s4.mapping), _flat(s2.mapping))
    assert set(_counts(s4.cvae_opt)) == {2} and set(_counts(s4.mapping_opt)) == {2}
    train = _train_rows(out)
    assert [train[s]["stage"] for s in (1, 2, 3, 4)] == [1, 1, 2, 2]
    assert train[1]["diversity"] == 0 and train[3]["diversity"] > 0 and train[4]["diversity"] > 0


def test_fit_trains_both_stages(trained):
    out, summary, _ = trained
    assert summary["step"] == 4 and all(np.isfinite(m["loss"]) for m in _train_rows(out).values())
    rows = read_metrics_csv(out / "metrics.csv")
    ade = {r["step"]: r["value"] for r in rows if r["split"] == "val" and r["metric"] == "ade_n"}
    assert ade[2] == float("inf") and np.isfinite(ade[4]) and summary["best_step"] == 4  # selected after the mapping trained


def test_trained_run_and_small_config_predict(trained):
    out, _, states = trained
    p = jaxfollow.load_predictor(out)
    assert p.step == 4 and p.max_samples == N
    np.testing.assert_array_equal(_flat(p.variables["mapping"]), _flat(states[4].mapping))
    res = jaxfollow.predict(_history(), model=p, n_samples=N, key=jax.random.PRNGKey(0))
    assert res.joints.shape == (2, N, 20, 17, 3) and np.isfinite(res.joints).all()
    with pytest.raises(ValueError, match="at most 3"):
        jaxfollow.predict(_history(), model=p, n_samples=N + 1)
    small = jaxfollow.load_predictor(config="dlow_small.yaml", random_init=True)
    res = jaxfollow.predict(_history(), model=small, n_samples=10, key=jax.random.PRNGKey(1))
    assert res.joints.shape == (2, 10, 20, 17, 3) and np.isfinite(res.joints).all()
    with pytest.raises(ValueError, match="at most 10"):
        jaxfollow.predict(_history(), model=small, n_samples=11)
