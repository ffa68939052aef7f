"""Tests of the shared training infrastructure (jaxfollow.training).

Most tests use a tiny stand-in Task defined here (an MLP from the observed
window to the future, with dropout) so they test the loop, not a model; the real
STPOTR trained, resumed and evaluated at tiny size is tests/test_predict.py's end-to-end test.

The file doubles as a worker script for the subprocess tests:
``python tests/test_training.py worker OUT STEPS [key=value ...]``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from jaxfollow import skeleton
from jaxfollow.data.clip import MotionClip
from jaxfollow.follow import world
from jaxfollow.training.preprocess import Preprocessor
from jaxfollow.models import train
from jaxfollow.training import (
    MotionPipeline,
    NonFiniteLossError,
    apply_overrides,
    load_config,
    load_data,
    make_optimizer,
    parse_data_specs,

    with_defaults,
)
from jaxfollow.training import datasets as ds
from jaxfollow.training.checkpoint import RunCheckpoints, abstract_like
from jaxfollow.training.logging import read_metrics_csv

ROOT = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve()

# ----------------------------------------------------------------------------- stand-ins


class _MLP(nn.Module):
    hidden: int
    out: int
    dropout: float

    @nn.compact
    def __call__(self, x, train: bool):
        x = nn.relu(nn.Dense(self.hidden)(x))
        x = nn.Dropout(self.dropout, deterministic=not train)(x)
        return nn.Dense(self.out)(x)


from jaxfollow.training.task import TrainState


class StandInTask:
    """Tiny Task obeying the models.task protocol: flat past -> flat future.

    ``model.nan_after``: the loss turns NaN from that optimiser step on
    (to test the NaN guard without depending on a particular blow-up).
    """

    def __init__(self, config):
        self.config = config
        m = config.get("model", {})
        d = config["data"]
        self.P, self.F = d["past"], d["future"]
        self.net = _MLP(int(m.get("hidden", 32)), self.F * 17 * 3, float(m.get("dropout", 0.1)))
        self.nan_after = m.get("nan_after")

    def _flat(self, traj, pose):
        return jnp.concatenate([traj[..., None, :], pose], axis=-2).reshape(traj.shape[0], -1)

    def _split(self, y):
        y = y.reshape(y.shape[0], self.F, 17, 3)
        return y[:, :, 0], y[:, :, 1:]

    max_samples = 1

    def init(self, key, example):
        params = self.net.init(key, self._flat(example.traj_past, example.pose_past), train=False)["params"]
        tx = make_optimizer(self.config["optim"], int(self.config["train"]["steps"]))
        return TrainState.create(apply_fn=self.net.apply, params=params, tx=tx, batch_stats={})

    def _loss(self, params, batch, key, train):
        y = self.net.apply({"params": params}, self._flat(batch.traj_past, batch.pose_past), train=train,
                           rngs={"dropout": key} if train else {})
        traj, pose = self._split(y)
        return jnp.mean((traj - batch.traj_future) ** 2) + jnp.mean((pose - batch.pose_future) ** 2)

    def train_step(self, state, batch, key):
        loss, grads = jax.value_and_grad(self._loss)(state.params, batch, key, True)
        if self.nan_after is not None:
            loss = jnp.where(state.step >= self.nan_after, jnp.nan, loss)
        return state.apply_gradients(grads=grads), {"loss": loss}

    def eval_step(self, state, batch, key):
        return {"loss": self._loss(state.params, batch, key, False)}

    def inference_params(self, state):
        return {"params": state.params}

    def infer(self, variables, traj_past, pose_past, key, n_samples):
        traj, pose = self.predict(variables["params"], None, traj_past, pose_past)
        return traj[:, None], pose[:, None]

    def predict(self, params, batch_stats, traj_past, pose_past):
        return self._split(self.net.apply({"params": params}, self._flat(traj_past, pose_past), train=False))


def make_clips(n=6, frames=60, seed=0, prefix="walk"):
    """Walking-like clips: a body moving along a random heading with swinging limbs, metres."""
    rng = np.random.default_rng(seed)
    base = np.zeros((17, 3), np.float32)
    base[:, 2] = 0.9
    offs = {1: (0, -0.1, 0), 2: (0, -0.1, -0.4), 3: (0, -0.1, -0.8), 4: (0, 0.1, 0), 5: (0, 0.1, -0.4),
            6: (0, 0.1, -0.8), 7: (0, 0, 0.25), 8: (0, 0, 0.5), 9: (0.05, 0, 0.6), 10: (0.05, 0, 0.7),
            11: (0, 0.18, 0.5), 12: (0, 0.2, 0.25), 13: (0, 0.2, 0.0), 14: (0, -0.18, 0.5),
            15: (0, -0.2, 0.25), 16: (0, -0.2, 0.0)}
    for j, o in offs.items():
        base[j] += o
    clips = []
    t = np.arange(frames) / 10.0
    for i in range(n):
        speed, head, ph = rng.uniform(0.5, 1.5), rng.uniform(-np.pi, np.pi), rng.uniform(0, 6)
        hip = np.stack([speed * t * np.cos(head), speed * t * np.sin(head), 0 * t], -1)
        swing = 0.15 * np.sin(2 * np.pi * 1.0 * t + ph)
        j = np.broadcast_to(base, (frames, 17, 3)).copy()
        for k, s in ((2, 1), (3, 1), (5, -1), (6, -1), (12, -1), (13, -1), (15, 1), (16, 1)):
            j[:, k, 0] += s * swing
        j = skeleton.rotate_yaw(j, np.full((frames, 1), head)) + hip[:, None, :]
        clips.append(MotionClip(j.astype(np.float32), 10.0, f"{prefix}{i}", f"{prefix}_s{i}", "walk"))
    return clips


def tiny_config(**over):
    cfg = with_defaults({"model": {"name": "standin", "hidden": 16, "dropout": 0.1}})
    cfg = apply_overrides(cfg, [
        "train.batch_size=4", "train.steps=12", "train.log_every=1", "train.eval_every=4",
        "train.checkpoint_every=4", "train.keep=2", "optim.warmup_steps=2", "optim.lr=1e-3",
        "train.val_windows=8", "train.input_noise_std=0.01",
    ] + [f"{k}={v}" for k, v in over.items()])
    return cfg


def _params_flat(state):
    return np.concatenate([np.ravel(np.asarray(x)) for x in jax.tree.leaves(state.params)])


def _worker(out, steps, overrides):
    """Subprocess entry: train the stand-in into ``out`` and save the result.

    ``WORKER_PAUSE_AT=s`` stops the run before host batch ``s`` (after
    touching ``out/paused_at_s``) so a test can kill it there;
    ``WORKER_CHECK_ODD_BATCH=1`` first checks that an
    indivisible batch size is refused with a clear message.
    """
    cfg = apply_overrides(tiny_config(), overrides)
    clips = make_clips(6, 60)
    if os.environ.get("WORKER_CHECK_ODD_BATCH"):
        odd = apply_overrides(cfg, [f"train.batch_size={2 * len(jax.devices()) + 1}"])
        try:
            train(odd, clips[:5], clips[5:], Path(out) / "odd", steps=2, progress=False, task=StandInTask(odd))
        except ValueError as e:
            print("ODD_BATCH_ERROR:", e)
    pause = os.environ.get("WORKER_PAUSE_AT")
    if pause:
        orig = ds.MotionPipeline.host_batch

        def host_batch(self, step):
            if step >= int(pause):
                (Path(out) / f"paused_at_{pause}").touch()
                while True:  # until killed
                    time.sleep(1)
            return orig(self, step)

        ds.MotionPipeline.host_batch = host_batch
    res = train(cfg, clips[:5], clips[5:], out, steps=steps, progress=False, task=StandInTask(cfg))
    np.savez(Path(out) / f"result_{len(jax.devices())}dev.npz", params=_params_flat(res.state), losses=res.losses,
             start=res.start_step, best_step=res.best_step, best_metric=res.best_metric)


def _run_worker(out, steps, overrides=(), devices=1, wait=True, extra_env=None):
    env = world.host_device_env(devices)
    env["JAX_PLATFORMS"] = "cpu"
    env.update(extra_env or {})
    cmd = [sys.executable, str(HERE), "worker", str(out), str(steps), *overrides]
    if wait:
        return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    """One uninterrupted 12-step stand-in run (with input noise), shared by several tests."""
    cfg = tiny_config()
    clips = make_clips(6, 60)
    out = tmp_path_factory.mktemp("full") / "run"
    return train(cfg, clips[:5], clips[5:], out, progress=False, task=StandInTask(cfg)), out


# ----------------------------------------------------------------------------- config


def test_load_config_yaml_and_typed_overrides(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("model: {name: standin, hidden: 8}\ntrain: {batch_size: 16}\n")
    cfg = load_config(p, ["train.batch_size=32", "optim.lr=3e-4", "train.augment.yaw=false",
                          "model.hidden=64", "train.early_stop_patience=null", "data.reference=first"])
    assert cfg["train"]["batch_size"] == 32 and isinstance(cfg["train"]["batch_size"], int)
    assert cfg["optim"]["lr"] == pytest.approx(3e-4) and isinstance(cfg["optim"]["lr"], float)
    assert cfg["train"]["augment"] == {"yaw": False, "mirror": True, "jitter_m": 0.0, "missing": 0.0,
                                       "rig_joint_m": 0.0, "rig_root_m": 0.0}
    assert cfg["model"] == {"name": "standin", "hidden": 64}
    assert cfg["train"]["early_stop_patience"] is None
    assert cfg["data"]["reference"] == "first"
    assert cfg["optim"]["clip_norm"] == 0.1 and cfg["optim"]["weight_decay"] == 1e-5  # defaults filled


@pytest.mark.parametrize("bad,match", [
    ("train.batchsize=3", "unknown config key 'train.batchsize'.*batch_size"),
    ("model.nope=1", "unknown config key 'model.nope'"),
    ("train.augment=1", "is a section"),
    ("train.batch_size", "key.sub=value"),
    ("train.batch_size.x=1", "is a value"),
])
def test_override_errors(tmp_path, bad, match):
    p = tmp_path / "c.yaml"
    p.write_text("model: {name: standin}\n")
    with pytest.raises(ValueError, match=match):
        load_config(p, [bad])


def test_load_config_missing_file(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        load_config(tmp_path / "nope.yaml")


def test_repo_configs_load():
    for name in ("stpotr", "stpotr_small"):
        cfg = load_config(name, ["train.steps=3"])  # the shipped configs
        assert cfg["model"]["name"] == "stpotr" and cfg["train"]["steps"] == 3
        assert load_config(ROOT / "configs" / f"{name}.yaml", ["train.steps=3"]) == cfg


# ----------------------------------------------------------------------------- optimiser


def test_optimizer_warmup_clip_and_decay():
    tx = make_optimizer({"lr": 1e-2, "weight_decay": 0.0, "warmup_steps": 4, "clip_norm": 0.1})
    params = {"w": jnp.zeros(3)}
    st = tx.init(params)
    sizes = []
    for _ in range(6):
        upd, st = tx.update({"w": jnp.array([1e3, -1e3, 1e3])}, st, params)
        sizes.append(float(jnp.abs(upd["w"]).max()))
    assert sizes[0] == 0.0  # warm-up starts at lr 0
    assert 0 < sizes[1] < sizes[2] < sizes[3]  # linear ramp
    assert sizes[4] == pytest.approx(1e-2, rel=1e-3) and sizes[5] == pytest.approx(1e-2, rel=1e-3)  # then constant lr
    # clipping: adam normalises a single gradient, so clipping shows in the second step after a huge first one
    def two_updates(clip_norm):
        tx = make_optimizer({"lr": 1.0, "weight_decay": 0.0, "warmup_steps": 0, "clip_norm": clip_norm})
        p = {"w": jnp.zeros(2)}
        st = tx.init(p)
        _, st = tx.update({"w": jnp.array([300.0, 400.0])}, st, p)
        return tx.update({"w": jnp.array([0.3, 0.4])}, st, p)[0]["w"]

    ref = optax.chain(optax.clip_by_global_norm(0.1), optax.adamw(1.0, weight_decay=0.0))
    st = ref.init({"w": jnp.zeros(2)})
    _, st = ref.update({"w": jnp.array([300.0, 400.0])}, st, {"w": jnp.zeros(2)})
    want = ref.update({"w": jnp.array([0.3, 0.4])}, st, {"w": jnp.zeros(2)})[0]["w"]
    np.testing.assert_allclose(two_updates(0.1), want, rtol=1e-6)
    assert not np.allclose(two_updates(None), want, rtol=1e-2)  # without the clip the step differs
    # weight decay: zero gradient still shrinks weights by lr * wd * w
    tx = make_optimizer({"lr": 0.1, "weight_decay": 0.5, "warmup_steps": 0, "clip_norm": 0.1})
    p = {"w": jnp.ones(2)}
    upd, _ = tx.update({"w": jnp.zeros(2)}, tx.init(p), p)
    np.testing.assert_allclose(upd["w"], -0.05, rtol=1e-5)


def test_optimizer_defaults_and_errors():
    cfg = with_defaults({})["optim"]
    assert cfg["lr"] == 1e-4 and cfg["weight_decay"] == 1e-5 and cfg["clip_norm"] == 0.1
    assert with_defaults({})["train"]["batch_size"] == 16
    with pytest.raises(ValueError, match="lr"):
        make_optimizer({"lr": -1})
    with pytest.raises(ValueError, match="schedule"):
        make_optimizer({"schedule": "bogus"})


# ----------------------------------------------------------------------------- data specs


def test_parse_data_specs():
    assert parse_data_specs("synthetic") == [("synthetic", None)]
    assert parse_data_specs(["synthetic:8,cmu", "bvh:/x/y"]) == [("synthetic", "8"), ("cmu", None), ("bvh", "/x/y")]
    assert parse_data_specs("h36m:/d/h36m.npz") == [("h36m", "/d/h36m.npz")]
    for bad, match in [("mnist", "unknown data source"), ("h36m", "needs a path"), ("synthetic:x", "integer"),
                       ("synthetic:0", ">= 1"), ("cmu:3", "no argument"), ("", "no data source"),
                       ("paths", "unknown data source")]:  # the ETH/UCY walkers left the data sources
        with pytest.raises(ValueError, match=match):
            parse_data_specs(bad)


def test_load_data_splits(monkeypatch):
    h36m = []
    for s in ("S1", "S5", "S6", "S7", "S8", "S9", "S11"):
        for c in make_clips(2, 30, seed=hash(s) % 100, prefix=s):
            h36m.append(c.replace(subject=s, name=f"{s}/{c.name}"))
    monkeypatch.setattr(ds.jdata, "load_h36m", lambda path, subjects: [c for c in h36m if c.subject in subjects])
    monkeypatch.setattr(ds.jdata, "synthetic", lambda n_clips, seconds, seed, style, off_axis: make_clips(n_clips, 40, seed, "syn"))
    cfg = with_defaults({})
    splits = load_data(["h36m:/fake.npz", "synthetic:10"], cfg)
    htr, hva, hte = splits.sources["h36m:/fake.npz"]
    assert {c.subject for c in hte} == {"S9", "S11"}
    assert {c.subject for c in htr + hva} <= {"S1", "S5", "S6", "S7", "S8"} and hva
    names = [c.name for c in splits.train + splits.val + splits.test]
    assert len(names) == len(set(names)) == len(h36m) + 10  # disjoint and complete
    str_, sva, ste = splits.sources["synthetic:10"]
    assert len(ste) == 2 and len(sva) == 1 and len(str_) == 7
    again = load_data("h36m:/fake.npz,synthetic:10", cfg)
    assert [c.name for c in again.test] == [c.name for c in splits.test]  # deterministic


# ----------------------------------------------------------------------------- pipeline


def test_norm_stats_from_training_windows_only():
    cfg = tiny_config(**{"train.augment.yaw": "false", "train.augment.mirror": "false"})
    clips = make_clips(6, 60)
    far = [c.replace(joints=c.joints * 1.5 + 3.0) for c in make_clips(2, 60, seed=9)]
    a = MotionPipeline(cfg, clips[:4], clips[4:]).norm_stats
    b = MotionPipeline(cfg, clips[:4], far).norm_stats
    c = MotionPipeline(cfg, clips[:3], clips[4:]).norm_stats
    np.testing.assert_array_equal(a.pose_std, b.pose_std)  # validation data does not enter
    assert not np.allclose(a.pose_std, c.pose_std)  # training data does


def test_pipeline_noise_on_past_only_and_augment():
    clips = make_clips(4, 60)
    cfg0 = tiny_config(**{"train.augment.yaw": "false", "train.augment.mirror": "false", "train.input_noise_std": 0})
    cfgn = tiny_config(**{"train.augment.yaw": "false", "train.augment.mirror": "false", "train.input_noise_std": 0.05})
    p0 = MotionPipeline(cfg0, clips)
    pn = MotionPipeline(cfgn, clips, norm_stats=p0.norm_stats)
    hb = p0.host_batch(0)
    key = jax.random.PRNGKey(1)
    b0, bn = jax.jit(p0.prepare)(hb, key), jax.jit(pn.prepare)(hb, key)
    np.testing.assert_allclose(b0.pose_future, jax.jit(p0.prepare_eval)(hb).pose_future, atol=1e-6)
    assert float(jnp.abs(bn.pose_past - b0.pose_past).max()) > 1e-3  # noise on the observed joints
    # in metres the pose noise is the difference of two N(0, 0.05^2) joints
    d = p0.norm_stats.denormalize_pose(bn.pose_past) - p0.norm_stats.denormalize_pose(b0.pose_past)
    assert 0.04 < float(jnp.std(d)) / np.sqrt(2) < 0.06
    # augmentation: changes the batch, keeps body size; deterministic in the key
    pa = MotionPipeline(tiny_config(**{"train.input_noise_std": 0}), clips, norm_stats=p0.norm_stats)
    prep = jax.jit(pa.prepare)
    ba = prep(hb, key)
    assert not np.allclose(ba.pose_past, b0.pose_past)
    np.testing.assert_array_equal(prep(hb, key).pose_past, ba.pose_past)
    denorm = lambda b: p0.norm_stats.denormalize_pose(b.pose_past)
    np.testing.assert_allclose(jnp.linalg.norm(denorm(ba), axis=-1), jnp.linalg.norm(denorm(b0), axis=-1), atol=1e-4)


# ----------------------------------------------------------------------------- the loop


def test_train_layout_best_latest_and_logs(full_run):
    res, out = full_run
    assert res.step == 12 and res.start_step == 0 and res.losses.shape == (12,)
    assert np.isfinite(res.losses).all() and res.losses[-3:].mean() < res.losses[:3].mean()
    assert load_config(out / "config.yaml") == tiny_config()  # the run's full config, defaults included
    pre = Preprocessor.load(out, tiny_config())
    assert pre.norm.pose_std.shape == (16, 3) and (pre.reference, pre.canonical) == ("last", "none")
    steps = sorted(int(p.name) for p in (out / "checkpoints").iterdir() if p.name.isdigit())
    assert steps == [8, 12]  # every 4 steps, keep 2
    best = [int(p.name) for p in (out / "best").iterdir() if p.name.isdigit()]
    assert best == [res.best_step] and res.best_metric is not None
    rows = read_metrics_csv(out / "metrics.csv")
    val = {r["step"]: r["value"] for r in rows if r["split"] == "val" and r["metric"] == "loss"}
    assert sorted(val) == [4, 8, 12] and res.best_step == min(val, key=val.get)
    assert res.best_metric == pytest.approx(min(val.values()))
    train_loss = [r for r in rows if r["split"] == "train" and r["metric"] == "loss"]
    np.testing.assert_allclose([r["value"] for r in train_loss], res.losses, rtol=1e-6)
    assert any(r["metric"] == "samples_per_s" and r["value"] > 0 for r in rows)
    assert list((out / "tb").glob("events.out.tfevents.*"))
    # the best checkpoint restores to the state of that step, with its meta
    with RunCheckpoints(out, read_only=True) as ck:
        st, meta = ck.restore(abstract_like(res.state), which="best")
        assert meta["step"] == res.best_step and meta["best_metric"] == pytest.approx(res.best_metric)
        st, meta = ck.restore(abstract_like(res.state))
        np.testing.assert_array_equal(_params_flat(st), _params_flat(res.state))
    assert res.samples_per_s > 0


def test_resume_in_process_matches_uninterrupted(tmp_path, full_run):
    full, _ = full_run
    cfg = tiny_config()
    clips = make_clips(6, 60)
    half = train(cfg, clips[:5], clips[5:], tmp_path / "b", steps=8, progress=False, task=StandInTask(cfg))
    assert half.step == 8
    rest = train(cfg, clips[:5], clips[5:], tmp_path / "b", progress=False, task=StandInTask(cfg))
    assert rest.start_step == 8 and rest.step == 12
    np.testing.assert_allclose(np.concatenate([half.losses, rest.losses]), full.losses, rtol=1e-6)
    np.testing.assert_allclose(_params_flat(rest.state), _params_flat(full.state), rtol=1e-6, atol=1e-7)
    assert rest.best_step == full.best_step
    rows = read_metrics_csv(tmp_path / "b" / "metrics.csv")
    assert [r["step"] for r in rows if r["split"] == "train" and r["metric"] == "loss"] == list(range(1, 13))
    # a different config in the same directory is refused
    other = apply_overrides(cfg, ["optim.lr=0.5"])
    with pytest.raises(ValueError, match="optim.lr"):
        train(other, clips[:5], clips[5:], tmp_path / "b", steps=14, progress=False, task=StandInTask(other))


def test_nan_loss_stops_and_keeps_last_good_checkpoint(tmp_path):
    cfg = apply_overrides(tiny_config(), [])
    cfg["model"]["nan_after"] = 6  # optimiser step 6 -> the 7th loss is NaN
    clips = make_clips(6, 60)
    out = tmp_path / "run"
    with pytest.raises(NonFiniteLossError, match=r"loss is nan at step 7.*last good checkpoint is step 4"):
        train(cfg, clips[:5], clips[5:], out, progress=False, task=StandInTask(cfg))
    steps = sorted(int(p.name) for p in (out / "checkpoints").iterdir() if p.name.isdigit())
    assert steps == [4]
    with RunCheckpoints(out, read_only=True) as ck:
        pipe = MotionPipeline(cfg, clips[:5])
        ex = pipe.prepare_eval(pipe.example())
        st, _ = ck.restore(abstract_like(StandInTask(cfg).init(jax.random.PRNGKey(0), ex)))
        assert np.isfinite(_params_flat(st)).all()


def test_nan_found_at_a_later_sync_names_the_steps_and_saves_nothing_after(tmp_path):
    # losses are read back only at log/eval/checkpoint steps (here every 4): the NaN of step 7 shows at step 8
    cfg = tiny_config(**{"train.log_every": 100, "train.eval_every": 4, "train.checkpoint_every": 4})
    cfg["model"]["nan_after"] = 6
    clips = make_clips(6, 60)
    out = tmp_path / "run"
    with pytest.raises(NonFiniteLossError, match=r"loss is nan at step 7 \(the first non-finite loss of steps 5-8.*last good checkpoint is step 4"):
        train(cfg, clips[:5], clips[5:], out, progress=False, task=StandInTask(cfg))
    assert sorted(int(p.name) for p in (out / "checkpoints").iterdir() if p.name.isdigit()) == [4]
    assert [int(p.name) for p in (out / "best").iterdir() if p.name.isdigit()] == [4]
    rows = read_metrics_csv(out / "metrics.csv")
    assert max(r["step"] for r in rows if r["split"] == "val") == 4


def test_resume_restores_best_step_and_metric(tmp_path):
    # lr 1e-12 leaves the float32 weights unchanged: every evaluation ties the first, which stays the best
    cfg = tiny_config(**{"optim.lr": 1e-12, "optim.warmup_steps": 0, "train.eval_every": 4})
    clips = make_clips(6, 60)
    full = train(cfg, clips[:5], clips[5:], tmp_path / "a", progress=False, task=StandInTask(cfg))
    assert full.best_step == 4
    train(cfg, clips[:5], clips[5:], tmp_path / "b", steps=8, progress=False, task=StandInTask(cfg))
    rest = train(cfg, clips[:5], clips[5:], tmp_path / "b", progress=False, task=StandInTask(cfg))
    assert rest.start_step == 8
    assert (rest.best_step, rest.best_metric) == (full.best_step, full.best_metric)
    assert [int(p.name) for p in (tmp_path / "b" / "best").iterdir() if p.name.isdigit()] == [4]


@pytest.mark.slow
def test_nan_from_exploding_lr(tmp_path):
    cfg = tiny_config(**{"optim.lr": 1e30, "optim.warmup_steps": 0, "optim.clip_norm": "null",
                         "train.steps": 30, "train.checkpoint_every": 1})
    clips = make_clips(6, 60)
    with pytest.raises(NonFiniteLossError, match="training stopped: loss is (nan|inf)"):
        train(cfg, clips[:5], clips[5:], tmp_path / "run", progress=False, task=StandInTask(cfg))


def test_batch_size_must_divide_devices_message():
    from jaxfollow.training.sharding import check_batch_size, make_mesh

    mesh = make_mesh()
    check_batch_size(4 * mesh.devices.size, mesh)
    with pytest.raises(ValueError, match="multiple of the .* devices"):
        check_batch_size(0, mesh)


# ----------------------------------------------------------------------------- subprocess tests


def test_data_parallel_two_devices_matches_one(tmp_path, full_run):
    one, _ = full_run  # the same config and data on this process's single device
    assert len(jax.devices()) == 1
    r = _run_worker(tmp_path / "two", 12, devices=2, extra_env={"WORKER_CHECK_ODD_BATCH": "1"})
    assert r.returncode == 0, r.stderr[-3000:]
    assert "ODD_BATCH_ERROR: train.batch_size=5 must be a positive multiple of the 2 devices" in r.stdout
    two = np.load(tmp_path / "two" / "result_2dev.npz")  # written by a process that saw 2 devices
    np.testing.assert_allclose(two["losses"], one.losses, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(two["params"], _params_flat(one.state), rtol=1e-3, atol=1e-5)


#: how long the kill test waits for its worker to reach the pause (a 50-step tiny run takes seconds)
WORKER_PAUSE_TIMEOUT_S = 240


def test_kill_9_then_rerun_matches_uninterrupted(tmp_path):
    steps, pause = 120, 50
    over = ["train.checkpoint_every=20", "train.eval_every=50", "train.log_every=10", "train.keep=2"]
    cfg = apply_overrides(tiny_config(), over)
    clips = make_clips(6, 60)
    ref = train(cfg, clips[:5], clips[5:], tmp_path / "ref", steps=steps, progress=False, task=StandInTask(cfg))
    out = tmp_path / "killed"
    # the worker stops before batch `pause` and says so: it is killed past checkpoint 40, mid-run
    proc = _run_worker(out, steps, over, wait=False, extra_env={"WORKER_PAUSE_AT": str(pause)})
    paused = out / f"paused_at_{pause}"
    deadline = time.monotonic() + WORKER_PAUSE_TIMEOUT_S
    try:
        while proc.poll() is None and not paused.exists():
            if time.monotonic() > deadline:
                pytest.fail(f"the worker neither paused at batch {pause} nor ended within {WORKER_PAUSE_TIMEOUT_S} s "
                            f"(no {paused.name} under {out})")
            time.sleep(0.05)  # waits on the worker's progress; the loop ends when it pauses or dies
        assert proc.poll() is None, "worker ended before it could be killed: " + (proc.stderr.read()[-2000:] if proc.stderr else "")
        assert sorted(int(p.name) for p in (out / "checkpoints").iterdir() if p.name.isdigit()) == [20, 40]
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "result_1dev.npz").exists()
    again = _run_worker(out, steps, over)  # the same command again
    assert again.returncode == 0, again.stderr[-3000:]
    b = np.load(out / "result_1dev.npz")
    assert int(b["start"]) == 40  # it resumed from the last checkpoint, not from scratch
    np.testing.assert_allclose(b["losses"], ref.losses[40:], rtol=1e-6)
    np.testing.assert_allclose(b["params"], _params_flat(ref.state), rtol=1e-6, atol=1e-7)
    assert (int(b["best_step"]), float(b["best_metric"])) == (ref.best_step, pytest.approx(ref.best_metric))
    rows = read_metrics_csv(out / "metrics.csv")
    assert [r["step"] for r in rows if r["split"] == "train" and r["metric"] == "loss"] == list(range(10, steps + 1, 10))


if __name__ == "__main__" and len(sys.argv) > 1 and sys.argv[1] == "worker":
    _worker(sys.argv[2], int(sys.argv[3]), sys.argv[4:])


def test_early_stopping_and_rerun_stays_stopped(tmp_path):
    # lr 1e-12 leaves the float32 weights unchanged, so validation never improves after the first evaluation
    cfg = tiny_config(**{"optim.lr": 1e-12, "optim.warmup_steps": 0, "train.eval_every": 2,
                         "train.early_stop_patience": 2, "train.steps": 20, "train.checkpoint_every": 100})
    clips = make_clips(6, 60)
    res = train(cfg, clips[:5], clips[5:], tmp_path / "run", progress=False, task=StandInTask(cfg))
    assert res.stopped_early and res.step == 6 and res.best_step == 2
    again = train(cfg, clips[:5], clips[5:], tmp_path / "run", progress=False, task=StandInTask(cfg))
    assert again.stopped_early and again.step == 6 and again.start_step == 6 and len(again.losses) == 0
