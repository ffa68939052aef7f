import jax
import numpy as np
import pytest

from jaxfollow import skeleton as sk
from jaxfollow.data import MotionClip, resample
from jaxfollow.data.splits import split_clips
from jaxfollow.data.windows import (CANONICAL, NormStats, WindowIterator, augment, canonical_yaw, from_model_frame,
                                    to_model_frame, windows)
from conftest import walking_joints


def clip(frames=40, name="c", subject="s", speed=1.0):
    return MotionClip(walking_joints(frames, speed), name=name, subject=subject)


def test_windows_count_stride_and_content():
    c = clip(40)
    past, fut = windows([c], past=5, future=20, stride=3)
    assert past.shape == (6, 5, 17, 3) and fut.shape == (6, 20, 17, 3)  # starts 0,3,...,15
    np.testing.assert_array_equal(past[2], c.joints[6:11])
    np.testing.assert_array_equal(fut[2], c.joints[11:31])


def test_windows_too_short_clip_is_named():
    with pytest.raises(ValueError, match="'short'.*too short"):
        windows([clip(24, name="short")])
    past, _ = windows([clip(24, name="short"), clip(25)], skip_short=True)
    assert past.shape[0] == 1


def test_model_frame_last_and_first_reference_roundtrip():
    past, fut = windows([clip(40)], stride=5)
    b = to_model_frame(past, fut)
    np.testing.assert_allclose(b.traj_past[:, -1], 0, atol=1e-6)
    np.testing.assert_allclose(b.origin, past[:, -1, 0])
    # the person walks +x at 1 m/s: 2 s after the last observed frame the hip is 2 m ahead
    np.testing.assert_allclose(b.traj_future[:, -1, 0], 2.0, atol=1e-5)
    np.testing.assert_allclose(from_model_frame(b.traj_future, b.pose_future, b.origin), fut, atol=1e-5)
    bf = to_model_frame(past, fut, reference="first")
    np.testing.assert_allclose(bf.traj_past[:, 0], 0, atol=1e-6)
    with pytest.raises(ValueError, match="reference"):
        to_model_frame(past, fut, reference="middle")


def _turning_windows(seed=0, n=12):
    """Windows of a walker on a curve, randomly placed, yawed and mirrored (not axis-aligned)."""
    past, fut = windows([MotionClip(walking_joints(60, 1.2), name="w", subject="w")], stride=3)
    k = jax.random.key(seed)
    past, fut = augment(past, fut, k)
    # a gentle left turn over the future, so the trajectory is not a straight line
    t = np.arange(fut.shape[1])[None, :, None]
    fut = np.asarray(fut).copy()
    fut[..., 1] += 0.01 * t**2 / 20 * np.cos(np.arange(fut.shape[0]))[:, None, None]
    return np.asarray(past)[:n] + np.array([3.0, -2.0, 0.0], np.float32), fut[:n] + np.array([3.0, -2.0, 0.0], np.float32)


@pytest.mark.parametrize("canonical", CANONICAL)
def test_canonical_frame_roundtrips(canonical):
    past, fut = _turning_windows()
    for xp_past, xp_fut in ((past, fut), (jax.numpy.asarray(past), jax.numpy.asarray(fut))):
        b = to_model_frame(xp_past, xp_fut, canonical=canonical)
        back = from_model_frame(b.traj_future, b.pose_future, b.origin, b.yaw)
        np.testing.assert_allclose(np.asarray(back), fut, atol=2e-5)
        back_p = from_model_frame(b.traj_past, b.pose_past, b.origin, b.yaw)
        np.testing.assert_allclose(np.asarray(back_p), past, atol=2e-5)
        np.testing.assert_allclose(np.asarray(b.traj_past[:, -1]), 0, atol=1e-6)


@pytest.mark.parametrize("canonical", ["facing", "velocity"])
def test_canonical_frame_is_rotation_invariant_and_faces_plus_x(canonical):
    past, fut = _turning_windows(seed=1)
    b = to_model_frame(past, fut, canonical=canonical)
    angle = np.linspace(-3.0, 3.0, past.shape[0]).astype(np.float32)[:, None, None]
    pivot = np.array([-1.0, 4.0, 0.0], np.float32)
    rp = sk.rotate_yaw(past - pivot, angle) + pivot
    rf = sk.rotate_yaw(fut - pivot, angle) + pivot
    r = to_model_frame(rp, rf, canonical=canonical)
    # the same windows seen from any direction give the same model-frame input and target
    for a, c in ((b.traj_past, r.traj_past), (b.pose_past, r.pose_past), (b.traj_future, r.traj_future),
                 (b.pose_future, r.pose_future)):
        np.testing.assert_allclose(np.asarray(c), np.asarray(a), atol=2e-5)
    d = np.angle(np.exp(1j * (np.asarray(r.yaw) - np.asarray(b.yaw) - angle[:, 0, 0])))
    np.testing.assert_allclose(d, 0, atol=1e-5)
    # in the canonical frame the person faces / walks along +x
    if canonical == "facing":
        last = sk.merge_hip(np.zeros((past.shape[0], 3), np.float32), np.asarray(b.pose_past[:, -1]))
        np.testing.assert_allclose(sk.facing_yaw(last), 0, atol=1e-5)
    else:
        disp = b.traj_past[:, -1] - b.traj_past[:, 0]
        assert np.all(disp[:, 0] > 0.3) and np.all(np.abs(disp[:, 1]) < 1e-4)
    # without a canonical frame the world axes stay (the model input rotates with the person)
    n0 = to_model_frame(past, fut)
    n1 = to_model_frame(rp, rf)
    assert np.abs(np.asarray(n1.traj_future) - np.asarray(n0.traj_future)).max() > 0.1
    np.testing.assert_array_equal(np.asarray(n0.yaw), 0)


def test_canonical_velocity_falls_back_to_facing_when_standing():
    past, fut = _turning_windows(seed=2)
    still = np.repeat(past[:, -1:], past.shape[1], axis=1)  # no hip motion at all
    np.testing.assert_allclose(canonical_yaw(still, "velocity"), canonical_yaw(still, "facing"), atol=1e-5)
    with pytest.raises(ValueError, match="canonical"):
        canonical_yaw(past, "heading")
    with pytest.raises(ValueError, match="canonical"):
        to_model_frame(past, fut, canonical="north")


def test_augment_keeps_reference_hip_bones_and_relative_motion():
    past, fut = windows([clip(60)], stride=4)
    p2, f2 = augment(past, fut, jax.random.key(0))
    p2, f2 = np.asarray(p2), np.asarray(f2)
    np.testing.assert_allclose(p2[:, -1, 0], past[:, -1, 0], atol=1e-5)  # pivot stays
    np.testing.assert_allclose(sk.bone_lengths(f2), sk.bone_lengths(fut), atol=1e-5)
    # walking distance is preserved, its direction is not (random yaw)
    d0 = np.linalg.norm(fut[:, -1, 0, :2] - past[:, -1, 0, :2], axis=-1)
    d2 = np.linalg.norm(f2[:, -1, 0, :2] - p2[:, -1, 0, :2], axis=-1)
    np.testing.assert_allclose(d2, d0, atol=1e-5)
    heading = np.arctan2(f2[:, -1, 0, 1] - p2[:, -1, 0, 1], f2[:, -1, 0, 0] - p2[:, -1, 0, 0])
    assert np.ptp(heading) > 0.5
    # mirror only: each window is either unchanged or the explicit mirror about its pivot hip
    p3, _ = augment(past, fut, jax.random.key(1), yaw=False)
    p3 = np.asarray(p3)
    pivot = past[:, -1:, :1, :]
    explicit = sk.mirror(past - pivot) + pivot
    same = np.all(np.isclose(p3, past, atol=1e-5), axis=(1, 2, 3))
    mirrored = np.all(np.isclose(p3, explicit, atol=1e-5), axis=(1, 2, 3))
    assert np.all(same | mirrored) and same.any() and mirrored.any()


def test_norm_stats_train_only_roundtrip_and_errors(tmp_path):
    past, fut = windows([clip(60)], stride=2)
    b = to_model_frame(past, fut)
    s = NormStats.from_batch(b)
    n = s.normalize(b)
    allp = np.concatenate([np.asarray(n.pose_past).reshape(-1, 16, 3), np.asarray(n.pose_future).reshape(-1, 16, 3)])
    np.testing.assert_allclose(allp.mean(0), 0, atol=1e-2)  # constant dims: std floored at 1 mm
    np.testing.assert_allclose(np.asarray(s.denormalize_traj(n.traj_future)), b.traj_future, atol=1e-5)
    s.save(tmp_path)
    s2 = NormStats.load(tmp_path)
    np.testing.assert_allclose(s2.pose_std, s.pose_std)
    (tmp_path / NormStats.FILENAME).write_text("{not json")
    with pytest.raises(ValueError, match="corrupt"):
        NormStats.load(tmp_path)
    with pytest.raises(FileNotFoundError):
        NormStats.load(tmp_path / "nowhere")


def test_split_clips_disjoint_subjects():
    clips = [clip(30, name=f"c{i}", subject=f"s{i // 2}") for i in range(20)]
    tr, va, te = split_clips(clips, 0.1, 0.2, seed=0)
    subj = lambda cs: {c.subject for c in cs}
    assert not (subj(tr) & subj(te)) and not (subj(tr) & subj(va)) and not (subj(va) & subj(te))
    assert len(tr) + len(va) + len(te) == 20 and te and va
    assert [c.name for c in split_clips(clips, 0.1, 0.2, seed=0)[2]] == [c.name for c in te]
    with pytest.raises(ValueError, match="too few"):
        split_clips(clips[:2], 0.3, 0.3)


def test_iterator_is_deterministic_in_step_and_covers_epoch():
    past, fut = windows([clip(60)], stride=1)  # 36 windows
    it = WindowIterator(past, fut, batch_size=8, key=jax.random.key(3))
    assert it.steps_per_epoch == 4
    seen = np.concatenate([it.indices(i) for i in range(4)])
    assert len(set(seen.tolist())) == 32
    again = WindowIterator(past, fut, batch_size=8, key=jax.random.key(3))
    np.testing.assert_array_equal(again.batch(6)[0], it.batch(6)[0])  # resume at step 6 sees the same batch
    assert not np.array_equal(it.indices(0), it.indices(4))  # a new permutation each epoch
    with pytest.raises(ValueError, match="fewer than one batch"):
        WindowIterator(past[:3], fut[:3], batch_size=8, key=jax.random.key(0))


def test_resample_integer_and_fractional():
    x = np.arange(11, dtype=np.float32)[:, None]
    np.testing.assert_array_equal(resample(x, 50, 10)[:, 0], [0, 5, 10])
    y = resample(np.arange(13, dtype=np.float32)[:, None], 12, 10)  # 1 s at 12 Hz -> 11 frames at 10 Hz
    np.testing.assert_allclose(y[:, 0], np.arange(11) * 1.2, atol=1e-5)


def test_clip_validation_messages():
    j = walking_joints(30)
    with pytest.raises(ValueError, match="shape"):
        MotionClip(j[:, :16])
    bad = j.copy(); bad[3, 2, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        MotionClip(bad, name="x")
    with pytest.raises(ValueError, match="millimetres"):
        MotionClip(j * 1000.0)


def test_iterator_from_clips_matches_cut_windows():
    clips = [clip(40, name="a"), clip(24, name="short"), clip(33, name="b", speed=0.5)]
    past, fut = windows(clips, stride=2, skip_short=True)
    a = WindowIterator(past, fut, batch_size=4, key=jax.random.key(5))
    b = WindowIterator.from_clips(clips, 5, 20, 2, batch_size=4, key=jax.random.key(5))
    assert a.num_windows == b.num_windows == past.shape[0]
    for step in (0, 3, 7):
        for x, y in zip(a.batch(step), b.batch(step)):
            np.testing.assert_array_equal(x, y)


def test_count_windows_matches_cut_windows():
    from jaxfollow.data.windows import count_windows

    clips = [clip(40, name="a"), clip(24, name="short"), clip(33, name="b")]
    for stride in (1, 2, 5):
        assert count_windows(clips, stride=stride) == windows(clips, stride=stride, skip_short=True)[0].shape[0]
    assert count_windows([clip(24)]) == 0


def test_body_scale_is_the_mean_leg_length_over_the_reference_and_the_model_frame_divides_by_it():
    """body_scale("legs"): mean over frames and both legs of |hip-knee| + |knee-foot|, over 0.85 m; x s -> s times.
    to_model_frame(body="legs") divides every model coordinate by it, from_model_frame multiplies back."""
    from jaxfollow.data.windows import LEG_REFERENCE_M, body_scale

    past, fut = windows([clip(60)], stride=4)
    j = past[0, 0]
    legs = (np.linalg.norm(j[sk.LEFT_KNEE] - j[sk.LEFT_HIP]) + np.linalg.norm(j[sk.LEFT_FOOT] - j[sk.LEFT_KNEE])
            + np.linalg.norm(j[sk.RIGHT_KNEE] - j[sk.RIGHT_HIP]) + np.linalg.norm(j[sk.RIGHT_FOOT] - j[sk.RIGHT_KNEE])) / 2
    b = np.asarray(body_scale(past))
    np.testing.assert_allclose(b, legs / LEG_REFERENCE_M, rtol=1e-5)  # a rigid body: the same in every frame
    np.testing.assert_allclose(np.asarray(body_scale(1.3 * past + 2.0)), 1.3 * b, rtol=1e-5)
    np.testing.assert_array_equal(np.asarray(body_scale(past, "none")), 1.0)
    with pytest.raises(ValueError, match="data.body_scale"):
        body_scale(past, "height")
    m, legs_b = to_model_frame(past, fut, canonical="facing"), to_model_frame(past, fut, canonical="facing", body="legs")
    assert m.scale is None
    np.testing.assert_allclose(np.asarray(legs_b.scale), b, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(legs_b.pose_future) * b[:, None, None, None], m.pose_future, atol=1e-5)
    np.testing.assert_allclose(np.asarray(legs_b.traj_past) * b[:, None, None], m.traj_past, atol=1e-5)
    back = from_model_frame(legs_b.traj_future, legs_b.pose_future, legs_b.origin, legs_b.yaw, legs_b.scale)
    np.testing.assert_allclose(np.asarray(back), fut, atol=1e-4)


def test_preprocessor_keeps_its_body_scale_and_older_files_are_in_metres(tmp_path):
    import json

    from jaxfollow.training import load_config
    from jaxfollow.training.preprocess import Preprocessor

    past, fut = windows([clip(60)], stride=4)
    cfg = load_config("stpotr_small")
    pre = Preprocessor.fit(cfg, past, fut)
    assert pre.body_scale == "legs"
    loaded = Preprocessor.load(pre.save(tmp_path).parent, cfg)
    assert loaded.body_scale == "legs"
    np.testing.assert_allclose(np.asarray(loaded.to_model(past).pose_past), np.asarray(pre.to_model(past).pose_past))
    d = json.loads((tmp_path / "preprocess.json").read_text())
    d.pop("body_scale")  # a run saved before the key existed was in metres
    (tmp_path / "preprocess.json").write_text(json.dumps(d))
    with pytest.raises(ValueError, match="data.body_scale: 'none' vs 'legs'"):
        Preprocessor.load(tmp_path, cfg)
    assert Preprocessor.load(tmp_path).body_scale == "none"
    with pytest.raises(ValueError, match="data.body_scale must be one of"):
        Preprocessor.from_config({"data": {"body_scale": "height"}}, pre.norm)
