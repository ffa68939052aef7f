"""Tests of jaxfollow.predict / load_predictor (trained with the stand-in Task of test_training)."""

from __future__ import annotations

import json
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfollow
from jaxfollow import skeleton
from jaxfollow.data.windows import to_model_frame, windows
from jaxfollow.predictor import Predictor, check_history, load_predictor, predict
from jaxfollow.training.preprocess import Preprocessor
from jaxfollow.models import train
from jaxfollow.training import MotionPipeline
from jaxfollow.training.checkpoint import RunCheckpoints, abstract_like
from jaxfollow.training.logging import read_metrics_csv

from conftest import walking_joints
from test_training import ROOT, StandInTask, make_clips, tiny_config


class EarliestTask(StandInTask):
    """The stand-in with a select metric of its own: ``neg_loss`` (lower is better) keeps the
    *worst* validation loss, so with a falling loss the best checkpoint is the first one."""

    select_metric = "neg_loss"

    def eval_step(self, state, batch, key):
        loss = self._loss(state.params, batch, key, False)
        return {"loss": loss, "neg_loss": -loss}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    cfg = tiny_config(**{"train.steps": 8})
    clips = make_clips(6, 60)
    out = tmp_path_factory.mktemp("pred") / "run"
    res = train(cfg, clips[:5], clips[5:], out, progress=False, task=EarliestTask(cfg))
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


def _flat(tree):
    return np.concatenate([np.ravel(np.asarray(x)) for x in jax.tree.leaves(tree)])


def test_best_vs_latest_and_the_tasks_select_metric(run):
    out, res, cfg, past, _ = run
    rows = [r for r in read_metrics_csv(out / "metrics.csv") if r["split"] == "val" and r["metric"] == "loss"]
    assert [r["step"] for r in rows] == [4, 8] and rows[1]["value"] < rows[0]["value"]  # the loss fell
    assert res.best_step == 4 and res.best_metric == pytest.approx(-rows[0]["value"])  # neg_loss selected
    latest = load_predictor(out, which="latest", task=StandInTask(cfg))
    assert latest.step == 8
    np.testing.assert_array_equal(_flat(latest.params), _flat(res.state.params))
    best = load_predictor(out, which="best", task=StandInTask(cfg))
    assert best.step == 4
    with RunCheckpoints(out, read_only=True) as ck:
        st, _ = ck.restore(abstract_like(res.state), which="best")
    np.testing.assert_array_equal(_flat(best.params), _flat(st.params))
    assert not np.allclose(best.predict(past[:2]).joints, latest.predict(past[:2]).joints)
    assert load_predictor(out, task=StandInTask(cfg)).step == 4  # best by default


def test_compiled_once_per_shape_cached_on_predictor(run):
    out, _, cfg, past, _ = run
    p = load_predictor(out, task=StandInTask(cfg))
    p.predict(past[:2])
    p.predict(past[2:4] + 0.1)
    p.predict(past[2:4], n_samples=1)  # the same compiled function (one sample), another output shape
    assert list(p._compiled) == [((2, 5, 17, 3), 1)]
    p.predict(past[0])
    assert sorted(p._compiled) == [((1, 5, 17, 3), 1), ((2, 5, 17, 3), 1)]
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
    shutil.copy(out / "preprocess.json", d)
    with pytest.raises(ValueError, match="no latest checkpoint"):
        load_predictor(d, task=task)
    # corrupt or missing preprocessor
    d = tmp_path / "badnorm"
    shutil.copytree(out, d)
    (d / "preprocess.json").write_text("{not json")
    with pytest.raises(ValueError, match="corrupt preprocessor"):
        load_predictor(d, task=task)
    (d / "preprocess.json").write_text(json.dumps({"version": 1, "reference": "last"}))
    with pytest.raises(ValueError, match="preprocessor is malformed"):
        load_predictor(d, task=task)
    (d / "preprocess.json").unlink()
    with pytest.raises(ValueError, match="no preprocess.json.*not a complete checkpoint directory"):
        load_predictor(d, task=task)
    # a preprocessor that disagrees with the run's config
    d = tmp_path / "otherframe"
    shutil.copytree(out, d)
    pre = json.loads((d / "preprocess.json").read_text())
    (d / "preprocess.json").write_text(json.dumps({**pre, "canonical": "velocity"}))
    with pytest.raises(ValueError, match="disagree.*data.canonical"):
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


def test_n_samples_contract(run):
    out, _, cfg, past, _ = run
    p = load_predictor(out, task=StandInTask(cfg))
    plain = jaxfollow.predict(past[:3], model=p)
    one = jaxfollow.predict(past[:3], model=p, n_samples=1, key=jax.random.PRNGKey(3))
    assert plain.joints.shape == (3, 20, 17, 3)
    assert one.joints.shape == (3, 1, 20, 17, 3) and one.trajectory.shape == (3, 1, 20, 3) and one.pose.shape == (3, 1, 20, 16, 3)
    np.testing.assert_array_equal(one.joints[:, 0], plain.joints)
    assert p.max_samples == 1
    with pytest.raises(ValueError, match="deterministic: it draws at most 1 sample.*n_samples=2"):
        jaxfollow.predict(past[:3], model=p, n_samples=2)
    with pytest.raises(ValueError, match="positive integer"):
        p.predict(past[:3], n_samples=0)
    # the baselines keep the same contract
    from jaxfollow.models.baselines import BaselinePredictor

    cv = BaselinePredictor("constant_velocity")
    assert jaxfollow.predict(past[:3], model=cv, n_samples=1).joints.shape == (3, 1, 20, 17, 3)
    with pytest.raises(ValueError, match="at most 1 sample"):
        jaxfollow.predict(past[:3], model=cv, n_samples=4)


class AheadTask(StandInTask):
    """No learning: in the model frame the hip moves on along +x at 1 m/s, the last pose held."""

    def init(self, key, example):
        return {"params": {"unused": jnp.zeros(1)}}

    def inference_params(self, state):
        return state

    def infer(self, variables, traj_past, pose_past, key, n_samples):
        k = jnp.arange(1, self.F + 1, dtype=traj_past.dtype)[None, :, None]
        traj = traj_past[:, -1:] + k * 0.1 * jnp.asarray([1.0, 0.0, 0.0])
        pose = jnp.broadcast_to(pose_past[:, -1:], (pose_past.shape[0], self.F) + pose_past.shape[2:])
        return traj[:, None], pose[:, None]


@pytest.mark.parametrize("canonical", ["velocity", "facing"])
def test_canonical_frame_prediction_comes_back_to_the_world(canonical):
    """A person walking along +y: the model frame turns that to +x, predict turns it back."""
    walk = skeleton.rotate_yaw(walking_joints(10, speed=1.0), np.full((10, 1), np.pi / 2)) + np.float32([2.0, -1.0, 0.0])
    hist = walk[:5]
    cfg = tiny_config(**{"data.canonical": canonical})
    out = load_predictor(config=cfg, random_init=True, task=AheadTask(cfg)).predict(hist)
    step = np.diff(np.concatenate([hist[-1:, 0], out.trajectory[0]]), axis=0)  # (20, 3) per frame
    np.testing.assert_allclose(step, np.broadcast_to([0.0, 0.1, 0.0], step.shape), atol=2e-3)  # along +y, 1 m/s
    # the world-frame model (canonical none) keeps the model's +x
    cfg0 = tiny_config(**{"data.canonical": "none"})
    out0 = load_predictor(config=cfg0, random_init=True, task=AheadTask(cfg0)).predict(hist)
    np.testing.assert_allclose(out0.trajectory[0, -1] - hist[-1, 0], [2.0, 0.0, 0.0], atol=1e-5)


def test_predict_uses_the_training_preprocessor(tmp_path):
    cfg = tiny_config(**{"train.steps": 2, "train.eval_every": 2, "train.checkpoint_every": 2,
                         "data.canonical": "velocity", "data.reference": "first"})
    clips = make_clips(6, 60)
    out = tmp_path / "run"
    train(cfg, clips[:5], clips[5:], out, progress=False, task=StandInTask(cfg))
    assert (out / "preprocess.json").exists() and not (out / "norm_stats.json").exists()
    p = load_predictor(out, task=StandInTask(cfg))
    pipe = MotionPipeline(cfg, clips[:5], clips[5:])  # the statistics training computed
    assert (p.preprocess.reference, p.preprocess.canonical) == ("first", "velocity")
    np.testing.assert_array_equal(p.norm_stats.pose_std, pipe.norm_stats.pose_std)
    past, future = pipe.val_batches()[0]
    a = jax.jit(pipe.prepare_eval)((past, future))
    b = jax.jit(p.preprocess.to_model)(past)
    np.testing.assert_array_equal(a.traj_past, b.traj_past)
    np.testing.assert_array_equal(a.pose_past, b.pose_past)
    np.testing.assert_array_equal(a.yaw, b.yaw)


def test_run_directory_of_older_layout_still_loads(run, tmp_path):
    """Runs written before preprocess.json and the inference item: norm_stats.json + the state."""
    out, _, cfg, past, _ = run
    old = tmp_path / "old"
    shutil.copytree(out, old)
    pre = Preprocessor.load(old)
    (old / "preprocess.json").unlink()
    pre.norm.save(old)  # norm_stats.json
    for d in list(old.glob("*/*/inference")):
        shutil.rmtree(d)
    task = StandInTask(cfg)
    with RunCheckpoints(old, read_only=True) as ck:
        assert not ck.has_inference(4, "best") and not ck.has_inference(8)
    for which in ("best", "latest"):
        a = load_predictor(old, which=which, task=task).predict(past[:3]).joints
        b = load_predictor(out, which=which, task=task).predict(past[:3]).joints
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="older run.*pass config="):
        Preprocessor.load(old)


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
    return ROOT / "configs" / "stpotr_small.yaml"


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


def test_per_layer_weights_give_the_same_predictions():
    from jaxfollow.models import layers as L
    from jaxfollow.training import load_config

    cfg = load_config(_stpotr_small(), ["model.d_pose=16", "model.d_traj=8", "model.ffn=16", "model.layers=2",
                                        "model.heads=2", "model.gcn_hidden=16"])
    fast = load_predictor(config=cfg, random_init=True, seed=0)
    stacked = load_predictor(config=cfg, random_init=True, seed=0, options={"per_layer_weights": False})
    assert not L.is_per_layer(fast.variables) and L.is_per_layer(fast.inference_variables)  # the checkpoint's tree stays
    enc = fast.inference_variables["params"]["pose_encoder"]
    assert {"layers_0", "layers_1"} <= set(enc) and "layers" not in enc
    np.testing.assert_array_equal(  # layer 1 of the stack is layers_1
        np.asarray(jax.tree.leaves(enc["layers_1"])[0]), np.asarray(jax.tree.leaves(fast.variables["params"]["pose_encoder"]["layers"])[0][1]))
    assert stacked.inference_variables is stacked.variables
    past, _ = windows(make_clips(1, 30), 5, 20, stride=10)
    np.testing.assert_allclose(fast.predict(past).joints, stacked.predict(past).joints, rtol=1e-5, atol=1e-6)
    # joints_fn takes either layout
    h = jnp.asarray(past[:2])
    np.testing.assert_allclose(np.asarray(fast.joints_fn(fast.variables, h)), np.asarray(fast.joints_fn(fast.inference_variables, h)),
                               rtol=1e-5, atol=1e-6)


TINY = ["model.d_pose=16", "model.d_traj=8", "model.ffn=16", "model.layers=1", "model.heads=2",
        "model.gcn_hidden=16", "train.batch_size=4", "train.eval_every=2", "train.checkpoint_every=2",
        "train.log_every=1", "train.val_windows=8", "data.stride=4",
        "optim.warmup_steps=1", "optim.schedule=constant"]
# a constant rate after warm-up: a call's schedule spans that call's steps (models.train), so a 2-step call
# then a resumed 4-step one must not depend on the total for "2 + 2 equals 4" to test resuming and nothing else


def _script(name):
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_real_stpotr_train_script_resume_predict_and_evaluate(tmp_path, capsys, monkeypatch):
    """End to end at tiny size: scripts/train_stpotr.py for 2 steps, then resumed to 4, equals 4 steps in one go
    (losses, validation, weights); load_predictor + predict; scripts/evaluate_motion.py."""
    from jaxfollow.training.logging import read_metrics_csv

    cfg_path = _stpotr_small()
    out, full = tmp_path / "stpotr", tmp_path / "full"

    def argv_for(where, steps):
        argv = ["--config", str(cfg_path), "--data", "synthetic:6", "--steps", str(steps), "--out", str(where), "--no-progress"]
        for s in TINY:
            argv += ["--set", s]
        return argv

    argv = argv_for(out, 4)
    assert _script("train_stpotr").main(argv_for(out, 2)) == 0
    assert sorted(int(p.name) for p in (out / "checkpoints").iterdir() if p.name.isdigit()) == [2]
    assert _script("train_stpotr").main(argv) == 0  # resumes at 2
    assert _script("train_stpotr").main(argv_for(full, 4)) == 0
    assert (out / "config.yaml").exists() and (out / "preprocess.json").exists() and (out / "best").is_dir()
    assert sorted(int(p.name) for p in (out / "checkpoints").iterdir() if p.name.isdigit()) == [2, 4]

    def curve(where, split):
        rows = read_metrics_csv(where / "metrics.csv")
        return {r["step"]: r["value"] for r in rows if r["split"] == split and r["metric"] == "loss"}

    resumed, once = curve(out, "train"), curve(full, "train")
    assert sorted(once) == [1, 2, 3, 4] and sorted(resumed) == [1, 2, 3, 4] and np.isfinite(list(once.values())).all()
    np.testing.assert_allclose([resumed[k] for k in once], list(once.values()), rtol=1e-5)
    np.testing.assert_allclose(list(curve(out, "val").values()), list(curve(full, "val").values()), rtol=1e-5)
    a, b = (jaxfollow.load_predictor(d, which="latest").variables for d in (out, full))
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)
    assert sorted(p.name for p in (out / "best").iterdir() if p.name.isdigit()) == \
        sorted(p.name for p in (full / "best").iterdir() if p.name.isdigit())
    pred = jaxfollow.load_predictor(out)
    assert pred.config["model"]["d_pose"] == 16
    clips = make_clips(1, 30)
    past, _ = windows(clips, 5, 20, stride=10)
    res = jaxfollow.predict(past, model=pred)
    assert res.joints.shape == (past.shape[0], 20, 17, 3) and np.isfinite(res.joints).all()
    # the same command again: already done, resumes at 4 and does nothing
    assert _script("train_stpotr").main(argv) == 0
    # unknown override key -> exit code 2 with the message
    assert _script("train_stpotr").main(argv + ["--set", "train.nope=1"]) == 2
    assert "unknown config key 'train.nope'" in capsys.readouterr().err
    ev = tmp_path / "eval"
    rc = _script("evaluate_motion").main(["--checkpoint", f"{out}=Ours", "--checkpoint", f"{out}=Again",
                                          "--data", "synthetic:6", "--max-windows", "8", "--batch", "4",
                                          "--repeats", "2", "--out", str(ev)])
    assert rc == 0
    import json

    table = json.loads((ev / "motion_table.json").read_text())
    rows = table["sets"]["synthetic:6"]["table"]
    assert set(rows) == {"Ours", "Again", "zero-velocity", "constant-velocity", "smoothed-constant-velocity"}
    assert rows["Ours"]["ade_pose"] == pytest.approx(rows["Again"]["ade_pose"])
    assert all(rows[m]["ade_traj"] > 0 and rows[m]["inference_ms"] > 0 for m in rows)
    assert (ev / "ablation_table.md").exists() and (ev / "motion_table.md").read_text().count("|") > 20
    assert (ev / "predictions_synthetic_6.png").stat().st_size > 1000
    assert (ev / "horizon_synthetic_6.png").stat().st_size > 1000
    # the `jaxfollow predict` command on a skeleton file: the same prediction as predict() on its last 5 frames
    from jaxfollow.cli import main as cli

    body = tmp_path / "body.npz"
    np.savez(body, joints=clips[0].joints[:12], fps=10.0)
    assert cli(["predict", str(body), "--model", str(out), "--out", str(tmp_path / "p.json")]) == 0
    got = json.loads((tmp_path / "p.json").read_text())
    assert got["time"] == pytest.approx(1.1)
    np.testing.assert_allclose(got["joints"], pred.predict(clips[0].joints[7:12]).joints[0], atol=1e-5)
    assert cli(["predict", str(body), "--model", str(out), "--at", "0.6", "--out", str(tmp_path / "p.npz")]) == 0
    with np.load(tmp_path / "p.npz") as f:
        np.testing.assert_allclose(f["history"], clips[0].joints[2:7])
        assert f["trajectory"].shape == (20, 3)
    # a release of a run holding this model: no optimiser state, a model card, loadable by name
    from jaxfollow import shipped

    run_dir = tmp_path / "run"
    (run_dir / "results").mkdir(parents=True)
    (run_dir / "results" / "data.json").write_text(json.dumps({"rows": [{"source": "synthetic:6", "split": "train"}]}))
    table = {"STPOTR": {"ade_pose": 0.4, "ade_traj": 0.2}, "zero-velocity": {"ade_pose": 0.5, "ade_traj": 1.0},
             "constant-velocity": {"ade_pose": 2.0, "ade_traj": 0.4},
             "smoothed-constant-velocity": {"ade_pose": 0.5, "ade_traj": 0.25}}
    (run_dir / "results" / "loso.json").write_text(json.dumps({"bandai1": {"sets": {"bandai1": {"windows": 10, "table": table}}}}))
    import shutil

    shutil.copytree(out, run_dir / "stpotr")
    assert cli(["release", "--from", str(run_dir), "--out", str(tmp_path / "models")]) == 0
    rel = tmp_path / "models" / "stpotr-small"
    assert not list(rel.rglob("state")) and "Trained on: synthetic." in (rel / "MODEL_CARD.md").read_text()
    # pose against zero velocity, 0.4 / 0.5; trajectory against the better velocity baseline, 0.2 / 0.25 (not 0.2 / 0.4)
    assert "| bandai1 | 10 | 0.800 | 0.800 | 0.400 | 0.200 |" in (rel / "MODEL_CARD.md").read_text()
    assert not (tmp_path / "models" / "lbgp").exists()  # the run has no lbgp/: skipped
    shipped_pred = jaxfollow.load_predictor(rel)
    np.testing.assert_allclose(shipped_pred.predict(past).joints, res.joints, atol=1e-5)
    monkeypatch.setattr(shipped, "shipped_dir", lambda name: tmp_path / "models" / name)
    assert jaxfollow.load_predictor("stpotr-small").step == pred.step
    assert cli(["release", "--from", str(run_dir), "--out", str(tmp_path / "m2"), "--max-mb", "0.0001"]) == 2
    assert "over --max-mb" in capsys.readouterr().err
    before = sorted(p.relative_to(rel) for p in rel.rglob("*"))
    assert cli(["release", "--from", str(run_dir), "--out", str(tmp_path / "models"), "--max-mb", "0.0001"]) == 2
    assert sorted(p.relative_to(rel) for p in rel.rglob("*")) == before  # a refused release replaces nothing
    assert not list((tmp_path / "models").glob(".*.tmp"))
    assert jaxfollow.load_predictor(rel).step == pred.step
    # too early for 5 frames of history, a missing file: exit 2 naming the problem
    assert cli(["predict", str(body), "--model", str(out), "--at", "0.2"]) == 2
    assert "needs 5 frames" in capsys.readouterr().err
    assert cli(["predict", str(tmp_path / "nope.npz"), "--model", str(out)]) == 2
    assert "no such file" in capsys.readouterr().err


def _stpotr_tiny(**over):
    from jaxfollow.training import load_config

    return load_config(_stpotr_small(), ["model.d_pose=16", "model.d_traj=8", "model.ffn=16", "model.layers=1",
                                         "model.heads=2", "model.gcn_hidden=16"] + [f"{k}={v}" for k, v in over.items()])


def test_joints_fn_is_traceable_inside_a_callers_jit(run):
    """The control step's path: Predictor.joints_fn with the weights as an argument, inside the caller's jit."""
    out, _, cfg, past, _ = run
    p = load_predictor(out, task=StandInTask(cfg))

    @jax.jit
    def hip_path(variables, history):  # e.g. what a planner takes: the hip path on the ground, (B, F, 2)
        return p.joints_fn(variables, history)[:, 0, :, 0, :2]

    got = hip_path(p.variables, jnp.asarray(past[:3]))
    np.testing.assert_allclose(np.asarray(got), p.predict(past[:3]).trajectory[..., :2], atol=1e-6)
    exe = p.compiled((3, 5, 17, 3))
    np.testing.assert_allclose(np.asarray(exe(p.variables, past[:3], jax.random.PRNGKey(0)))[:, 0],
                               p.predict(past[:3]).joints, atol=1e-6)


def test_predictor_options_and_compile_cache_dir(tmp_path):
    from jaxfollow.predictor import PREDICTOR_DEFAULTS, predictor_options, use_compile_cache

    assert predictor_options({}) == PREDICTOR_DEFAULTS == {"compile_cache_dir": None, "per_layer_weights": True}
    with pytest.raises(ValueError, match="per_layer_weights must be true or false"):
        predictor_options({}, {"per_layer_weights": "yes"})
    folder = str(tmp_path / "xla_cache")
    assert predictor_options({"predictor": {"compile_cache_dir": folder}})["compile_cache_dir"] == folder
    assert predictor_options({"predictor": {"compile_cache_dir": folder}}, {"compile_cache_dir": None})["compile_cache_dir"] is None
    with pytest.raises(ValueError, match="compile_cache_dir must be a folder path or null"):
        predictor_options({"predictor": {"compile_cache_dir": 3}})
    with pytest.raises(ValueError, match="unknown predictor option"):
        predictor_options({}, {"compile_cache": folder})
    with pytest.raises(ValueError, match="must be a mapping"):
        predictor_options({"predictor": ["compile_cache_dir"]})
    # the option points JAX's (process-wide) persistent cache at the folder, created; restored before any compile
    before = jax.config.jax_compilation_cache_dir
    try:
        use_compile_cache(None)
        assert jax.config.jax_compilation_cache_dir == before
        use_compile_cache(folder)
        assert jax.config.jax_compilation_cache_dir == folder and (tmp_path / "xla_cache").is_dir()
    finally:
        jax.config.update("jax_compilation_cache_dir", before)
    cfg = _stpotr_tiny()
    with pytest.raises(ValueError, match="unknown predictor option"):  # load_predictor validates the section
        load_predictor(config={**cfg, "predictor": {"compile_cache": folder}}, random_init=True, seed=0)
    p = load_predictor(config=cfg, random_init=True, seed=0)
    assert p.options == PREDICTOR_DEFAULTS
    assert {str(x.dtype) for x in jax.tree.leaves(p.variables)} == {"float32"}


def test_random_init_follows_its_scheme():
    """random_init draws values with numpy on eval_shape's shapes (its build speed is measured by
    jaxfollow/benchmarks/predict_speed.py, not here)."""
    from jaxfollow.predictor import random_variables

    cfg = _stpotr_tiny()
    p = load_predictor(config=cfg, random_init=True, seed=3)
    leaves = jax.tree_util.tree_leaves_with_path(p.variables)
    names = {str(path[-1].key): leaf for path, leaf in leaves}
    assert float(jnp.abs(names["bias"]).max()) == 0.0 and float(names["scale"].min()) == 1.0
    kernels = np.concatenate([np.ravel(x) for path, x in leaves if path[-1].key == "kernel"])
    assert 0.015 < kernels.std() < 0.025
    same = load_predictor(config=cfg, random_init=True, seed=3)
    np.testing.assert_array_equal(_flat(same.variables), _flat(p.variables))
    abstract = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), p.variables)
    np.testing.assert_array_equal(_flat(random_variables(abstract, 3)), _flat(p.variables))
