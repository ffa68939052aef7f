"""Tables 2.1/2.2 of the diverse predictors (jaxfollow.eval.diverse): metrics on hand-made samples, markdown."""

from __future__ import annotations

import numpy as np
import pytest

from jaxfollow import metrics, skeleton
from jaxfollow.eval import diverse as D

from conftest import walking_joints


def _windows(w=6, seed=0):
    """``w`` windows of a walk (past (w, 5, 17, 3), future (w, 20, 17, 3)) and noisy samples (w, 4, 20, 17, 3)."""
    walk = walking_joints(3 * w + 30)
    past = np.stack([walk[3 * i:3 * i + 5] for i in range(w)])
    future = np.stack([walk[3 * i + 5:3 * i + 25] for i in range(w)])
    rng = np.random.default_rng(seed)
    samples = future[:, None] + 0.05 * rng.normal(size=(w, 4) + future.shape[1:])
    return past, future, samples.astype(np.float32)


def test_multimodal_pose_part_is_metrics_made():
    past, future, samples = _windows()
    groups = metrics.multimodal_ground_truth(past)
    got = D.multimodal_errors(samples, past, future, groups)
    assert got["made_pose"] == pytest.approx(metrics.made(samples, future, groups), rel=1e-5)
    assert got["mfde_pose"] == pytest.approx(metrics.mfde(samples, future, groups), rel=1e-5)


def test_multimodal_trajectory_is_relative_to_each_window():
    past, future, samples = _windows(w=2)
    groups = [np.array([0, 1]), np.array([0, 1])]
    base = D.multimodal_errors(samples, past, future, groups)
    moved_p, moved_f, moved_s = past.copy(), future.copy(), samples.copy()
    shift = np.array([5.0, -3.0, 0.0], np.float32)  # window 1 somewhere else on the floor
    moved_p[1] += shift
    moved_f[1] += shift
    moved_s[1] += shift
    got = D.multimodal_errors(moved_s, moved_p, moved_f, groups)
    for k in base:
        assert got[k] == pytest.approx(base[k], rel=1e-4, abs=1e-6), k  # displacements, not places


def test_diverse_metrics_hand_made():
    past, future, _ = _windows(w=1)
    # sample 0: pose off by 0.1 per coordinate, hip exact; sample 1: pose exact, hip off by (1, 0, 0)
    s0 = future.copy()
    s0[..., 1:, :] += 0.1
    s1 = future.copy()
    s1[..., :, 0] += 1.0  # the whole body moves: hip off by 1 m, pose (hip-relative) exact
    samples = np.stack([s0, s1], axis=1)
    row = D.diverse_metrics(samples, past, future, [np.array([0])])
    assert row["samples"] == 2
    assert row["ade_pose"] == pytest.approx(0.0, abs=1e-5)  # best by pose: sample 1 ...
    assert row["ade_traj"] == pytest.approx(1.0, rel=1e-5)  # ... and its hip error, not the better hip of sample 0
    assert row["made_pose"] == pytest.approx(0.0, abs=1e-5) and row["made_traj"] == pytest.approx(1.0, rel=1e-5)
    assert row["apd"] == pytest.approx(0.1 * np.sqrt(48 * 20), rel=1e-4)  # the two pose sequences differ by 0.1 x 960 coords
    # FDE and MFDE: the final frame's errors, as ADE here (constant offsets): sample 1 by pose, its hip 1 m off
    assert row["fde_pose"] == pytest.approx(0.0, abs=1e-5) and row["fde_traj"] == pytest.approx(1.0, rel=1e-5)
    assert row["mfde_pose"] == pytest.approx(0.0, abs=1e-5) and row["mfde_traj"] == pytest.approx(1.0, rel=1e-5)
    one = D.diverse_metrics(samples[:, :1], past, future)
    assert one["apd"] is None and one["ade_pose"] == pytest.approx(0.1 * np.sqrt(48), rel=1e-4)
    with pytest.raises(ValueError, match="samples must be"):
        D.diverse_metrics(future, past, future)


class _Fake:
    """A predictor stand-in: ``max_samples`` and a ``predict`` that offsets the constant-velocity future."""

    def __init__(self, max_samples):
        self.max_samples = max_samples
        self.keys = []

    def predict(self, history, n_samples=None, key=None):
        from types import SimpleNamespace

        from jaxfollow.models.baselines import constant_velocity

        self.keys.append(key)
        cv = constant_velocity(history, 20)
        return SimpleNamespace(joints=np.stack([cv + 0.01 * k for k in range(n_samples)], axis=1))


def test_sample_methods_and_tables():
    past, future, _ = _windows()
    det, div = _Fake(1), _Fake(3)
    methods = D.sample_methods({"STPOTR": det, "DMMGAN": div}, 20, n_samples=10)
    assert list(methods) == ["STPOTR", "DMMGAN", *D.BASELINES]
    shapes = {k: fn(past).shape for k, fn in methods.items()}
    assert shapes["STPOTR"] == (6, 1, 20, 17, 3) and shapes["DMMGAN"] == (6, 3, 20, 17, 3)  # capped at max_samples
    assert shapes["zero-velocity"] == (6, 1, 20, 17, 3)
    methods["DMMGAN"](past)
    assert not np.array_equal(np.asarray(div.keys[0]), np.asarray(div.keys[1]))  # a new key per call
    seen = {}
    res = D.evaluate_diverse(methods, {"walk": (past, future, 1)}, batch=4,
                             on_set=lambda name, p, f, s, e: seen.update({name: {k: v.shape for k, v in s.items()}}))
    t = res["walk"]["table"]
    assert seen["walk"]["DMMGAN"] == (6, 3, 20, 17, 3) and res["walk"]["windows"] == 6
    assert t["STPOTR"]["apd"] is None and t["DMMGAN"]["apd"] > 0
    assert t["DMMGAN"]["ade_pose"] <= t["constant-velocity"]["ade_pose"] + 1e-6  # sample 0 is constant velocity
    md = D.tables_markdown({"n_samples": 10, "sets": res})
    assert "Table 2.1 form (3D pose): walk" in md and "Table 2.2 form (full 3D motion): walk" in md
    assert "| STPOTR | 1 | NA |" in md and "MADE traj" in md
    assert md.count("| DMMGAN | 3 |") == 2
