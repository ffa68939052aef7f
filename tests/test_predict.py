"""Tests of jaxfollow.predict / load_predictor (trained with the stand-in Task of test_training)."""

from __future__ import annotations

import shutil
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfollow
from jaxfollow import skeleton
from jaxfollow.data.windows import to_model_frame, windows
from jaxfollow.predictor import Predictor, check_history, load_predictor, predict
from jaxfollow.training import train

from test_training import ROOT, StandInTask, make_clips, tiny_config


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    cfg = tiny_config(**{"train.steps": 8})
    clips = make_clips(6, 60)
    out = tmp_path_factory.mktemp("pred") / "run"
    res = train(cfg, clips[:5], clips[5:], out, progress=False, task=StandInTask(cfg))
    past, future = windows(clips[5:], 5, 20, stride=7)
    return out, res, cfg, past, future


def test_load_and_predict_shapes_frames(run):
    out, res, cfg, past, _ = run
    p = load_predictor(out, task=StandInTask(cfg))
    assert isinstance(p, Predictor) and p.which == "best" and p.step == res.best_step
    one = p.predict(past[0])
    assert one.joints.shape == (1, 20, 17, 3) and one.trajectory.shape == (1, 20, 3) and one.pose.shape == (1, 20, 16, 3)
    many = jaxfollow.predict(past[:3], model=p)
    assert many.joints.shape == (3, 20, 17, 3)
    np.testing.assert_allclose(many.joints[:1], one.joints, atol=1e-5)
    np.testing.assert_allclose(many.trajectory, many.joints[:, :, 0])
    np.testing.assert_allclose(many.pose, many.joints[:, :, 1:] - many.joints[:, :, :1], atol=1e-6)
    # world frame: moving the person on the ground moves the prediction with them
    shift = np.array([3.0, -2.0, 0.0], np.float32)
    moved = p.predict(past[:3] + shift)
    np.testing.assert_allclose(moved.joints, many.joints + shift, atol=1e-4)
    # the same as running the task by hand: model frame, normalise, predict, undo
    b = p.norm_stats.normalize(to_model_frame(jnp.asarray(past[:3]), None, "last"))
    t, q = StandInTask(cfg).predict(p.params, p.batch_stats, b.traj_past, b.pose_past)
    traj = p.norm_stats.denormalize_traj(t) + b.origin[:, None]
    np.testing.assert_allclose(many.trajectory, traj, atol=1e-4)


def test_best_vs_latest_and_path_model(run):
    out, res, cfg, past, _ = run
    latest = load_predictor(out, which="latest", task=StandInTask(cfg))
    assert latest.step == 8
    np.testing.assert_allclose(
        np.concatenate([np.ravel(x) for x in jax.tree.leaves(latest.params)]),
        np.concatenate([np.ravel(np.asarray(x)) for x in jax.tree.leaves(res.state.params)]))
    best = load_predictor(out, which="best", task=StandInTask(cfg))
    if res.best_step != 8:
        assert not np.allclose(best.predict(past[:2]).joints, latest.predict(past[:2]).joints)


def test_compiled_once_per_shape_cached_on_predictor(run):
    out, _, cfg, past, _ = run
    p = load_predictor(out, task=StandInTask(cfg))
    p.predict(past[:2])
    p.predict(past[2:4] + 0.1)
    assert list(p._compiled) == [(2, 5, 17, 3)]
    p.predict(past[0])
    assert sorted(p._compiled) == [(1, 5, 17, 3), (2, 5, 17, 3)]
    q = load_predictor(out, task=StandInTask(cfg))
    assert q._compiled == {}  # not a global cache


@pytest.mark.parametrize("make,match", [
    (lambda h: h[:, :16], "16 joints per frame, expected 17"),
    (lambda h: np.concatenate([h, h[:1]]), "6 frames, the model observes 5"),
    (lambda h: h[..., :2], "must have shape"),
    (lambda h: h[0], "must have shape"),
    (lambda h: np.where(np.arange(17)[None, :, None] == 3, np.nan, h), "NaN/inf"),
    (lambda h: np.where(np.arange(17)[None, :, None] == 3, np.inf, h), "NaN/inf"),
    (lambda h: h * 1000.0, "millimetres"),
    (lambda h: (h - h[:1, :1]) * 20.0, "median bone length"),
    (lambda h: np.zeros((0,) + h.shape, h.dtype), "batch is empty"),
])
def test_history_errors(run, make, match):
    _, _, _, past, _ = run
    with pytest.raises(ValueError, match=match):
        check_history(make(past[0]), 5)


def test_bad_directories(run, tmp_path):
    out, _, cfg, past, _ = run
    task = StandInTask(cfg)
    with pytest.raises(ValueError, match="does not exist"):
        load_predictor(tmp_path / "nope", task=task)
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no config.yaml"):
        load_predictor(tmp_path / "empty", task=task)
    with pytest.raises(ValueError, match="does not exist"):
        jaxfollow.predict(past[0], model=tmp_path / "nope")
    # no checkpoints at all
    d = tmp_path / "nockpt"
    d.mkdir()
    shutil.copy(out / "config.yaml", d)
    shutil.copy(out / "norm_stats.json", d)
    with pytest.raises(ValueError, match="no latest checkpoint"):
        load_predictor(d, task=task)
    # corrupt normalisation statistics
    d = tmp_path / "badnorm"
    shutil.copytree(out, d)
    (d / "norm_stats.json").write_text("{not json")
    with pytest.raises(ValueError, match="corrupt normalisation"):
        load_predictor(d, task=task)
    (d / "norm_stats.json").unlink()
    with pytest.raises(ValueError, match="norm_stats.json"):
        load_predictor(d, task=task)


def test_corrupt_checkpoint_files(run, tmp_path):
    out, _, cfg, _, _ = run
    d = tmp_path / "corrupt"
    shutil.copytree(out, d)
    # load_predictor reads the inference item alone
    files = [f for f in (d / "best").rglob("*") if f.is_file() and "inference" in f.relative_to(d).parts]
    assert files
    for f in files:
        f.write_bytes(b"garbage" * 10)
    with pytest.raises(ValueError, match="corrupt"):
        load_predictor(d, which="best", task=StandInTask(cfg))
    # the latest checkpoints are untouched and still load
    assert load_predictor(d, which="latest", task=StandInTask(cfg)).step == 8
    # a checkpoint from another model shape
    other = tiny_config(**{"model.hidden": 7})
    with pytest.raises(ValueError, match="corrupt or does not match"):
        load_predictor(out, which="latest", task=StandInTask(other))


def test_random_init_predictor(run):
    _, _, cfg, past, _ = run
    p = load_predictor(config=cfg, random_init=True, seed=0, task=StandInTask(cfg))
    q = load_predictor(config=cfg, random_init=True, seed=1, task=StandInTask(cfg))
    assert p.path is None and p.which == "random"
    a, b = p.predict(past[:2]).joints, q.predict(past[:2]).joints
    assert a.shape == (2, 20, 17, 3) and np.isfinite(a).all() and not np.allclose(a, b)
    with pytest.raises(ValueError, match="config"):
        load_predictor(random_init=True)
    with pytest.raises(ValueError, match="predict needs model"):
        predict(past[0])


def _stpotr_small():
    p = ROOT / "configs" / "stpotr_small.yaml"
    if not p.exists():
        pytest.skip("configs/stpotr_small.yaml not written yet")
    try:
        import jaxfollow.models.stpotr  # noqa: F401
    except Exception as e:  # pragma: no cover
        pytest.skip(f"STPOTR not importable yet: {e}")
    return p


def test_random_init_real_stpotr_small():
    p = _stpotr_small()
    from jaxfollow.training import load_config

    cfg = load_config(p, ["model.d_pose=16", "model.d_traj=8", "model.ffn=16", "model.layers=1", "model.heads=2",
                          "model.gcn_hidden=16"])
    pred = load_predictor(config=cfg, random_init=True, seed=0)
    clips = make_clips(1, 30)
    past, _ = windows(clips, 5, 20, stride=10)
    out = jaxfollow.predict(past, model=pred)
    assert out.joints.shape == (past.shape[0], 20, 17, 3) and np.isfinite(out.joints).all()


TINY = ["model.d_pose=16", "model.d_traj=8", "model.ffn=16", "model.layers=1", "model.heads=2",
        "model.gcn_hidden=16", "train.batch_size=8", "train.eval_every=4", "train.checkpoint_every=4",
        "train.log_every=2", "data.stride=4"]


def _script(name):
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_real_stpotr_train_script_predict_and_evaluate(tmp_path, capsys):
    cfg_path = _stpotr_small()
    out = tmp_path / "stpotr"
    argv = ["--config", str(cfg_path), "--data", "synthetic:6", "--steps", "8", "--out", str(out), "--no-progress"]
    for s in TINY:
        argv += ["--set", s]
    assert _script("train_stpotr").main(argv) == 0
    assert (out / "config.yaml").exists() and (out / "norm_stats.json").exists() and (out / "best").is_dir()
    assert sorted(int(p.name) for p in (out / "checkpoints").iterdir() if p.name.isdigit()) == [4, 8]
    pred = jaxfollow.load_predictor(out)
    assert pred.config["model"]["d_pose"] == 16
    clips = make_clips(1, 30)
    past, _ = windows(clips, 5, 20, stride=10)
    res = jaxfollow.predict(past, model=pred)
    assert res.joints.shape == (past.shape[0], 20, 17, 3) and np.isfinite(res.joints).all()
    # the same command again: already done, resumes at 8 and does nothing
    assert _script("train_stpotr").main(argv) == 0
    # unknown override key -> exit code 2 with the message
    assert _script("train_stpotr").main(argv + ["--set", "train.nope=1"]) == 2
    assert "unknown config key 'train.nope'" in capsys.readouterr().err
    ev = tmp_path / "eval"
    rc = _script("evaluate_motion").main(["--checkpoint", f"{out}=Ours", "--checkpoint", f"{out}=Again",
                                          "--data", "synthetic:6", "--max-windows", "16", "--batch", "8",
                                          "--repeats", "2", "--out", str(ev)])
    assert rc == 0
    import json

    table = json.loads((ev / "motion_table.json").read_text())
    rows = table["sets"]["synthetic:6"]["table"]
    assert set(rows) == {"Ours", "Again", "zero-velocity", "constant-velocity"}
    assert rows["Ours"]["ade_pose"] == pytest.approx(rows["Again"]["ade_pose"])
    assert all(rows[m]["ade_traj"] > 0 and rows[m]["inference_ms"] > 0 for m in rows)
    assert (ev / "ablation_table.md").exists() and (ev / "motion_table.md").read_text().count("|") > 20
    assert (ev / "predictions_synthetic_6.png").stat().st_size > 1000
    assert (ev / "horizon_synthetic_6.png").stat().st_size > 1000
