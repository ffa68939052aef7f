"""Body-tracker input: missing joints filled by one rule (data.tracker.fill_missing), predict(valid=), body size."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfollow import skeleton as sk
from jaxfollow.data.tracker import STANDING_OFFSETS, fill_missing, standing_offsets
from jaxfollow.predictor import fill_history, load_predictor, predict

from conftest import standing_pose, walking_joints


def _window(seed: int = 0) -> np.ndarray:
    """A 5-frame walk along +x whose joints wobble per frame (each frame's hip-relative pose differs): (5, 17, 3)."""
    j = walking_joints(5).astype(np.float64)
    j[:, 1:] += np.random.default_rng(seed).normal(0, 0.02, (5, 16, 3))
    return j.astype(np.float32)


def _yawed(joints: np.ndarray, angle: float) -> np.ndarray:
    return np.asarray(sk.rotate_yaw(joints, np.float32(angle)), np.float32)


# ----------------------------------------------------------------------------- the rule, by hand


def test_valid_joints_come_back_exactly_and_numpy_jax_jit_agree():
    j = _window()
    valid = np.ones((5, 17), bool)
    valid[1, sk.LEFT_WRIST] = valid[3, sk.HEAD] = valid[2, sk.HIP] = False
    given = np.where(valid[..., None], j, np.nan).astype(np.float32)
    out = fill_missing(given, valid)
    assert isinstance(out, np.ndarray) and np.isfinite(out).all()
    np.testing.assert_array_equal(out[valid], j[valid])  # bit for bit
    np.testing.assert_array_equal(fill_missing(j, np.ones((5, 17), bool)), j)
    batch = np.stack([given, given[:, :, ::1]])  # (2, 5, 17, 3): the batch axes broadcast
    got = jax.jit(fill_missing)(jnp.asarray(batch), jnp.asarray(np.stack([valid, valid])))
    np.testing.assert_allclose(np.asarray(got), np.stack([out, out]), atol=1e-6)


def test_a_joint_comes_from_its_nearest_valid_frame_moved_with_the_hip():
    j = _window()
    valid = np.ones((5, 17), bool)
    w = sk.LEFT_WRIST
    valid[1:4, w] = False  # valid at frames 0 and 4 only
    out = fill_missing(np.where(valid[..., None], j, np.nan), valid)
    hip, off = j[:, sk.HIP], j[:, w] - j[:, sk.HIP]
    np.testing.assert_allclose(out[1, w], hip[1] + off[0], atol=1e-6)  # frame 0 is nearest
    np.testing.assert_allclose(out[3, w], hip[3] + off[4], atol=1e-6)  # frame 4 is nearest
    np.testing.assert_allclose(out[2, w], hip[2] + off[4], atol=1e-6)  # a tie goes to the later frame
    assert abs(out[2, w, 0] - j[0, w, 0]) > 0.15  # moved with the hip (1 m/s), not copied in place


def test_a_missing_hip_from_the_hip_joints_else_the_nearest_frame():
    j = _window()
    valid = np.ones((5, 17), bool)
    valid[1, sk.HIP] = False  # both hip joints valid: their mean
    valid[3, sk.HIP] = valid[3, sk.RIGHT_HIP] = False  # one hip joint missing too: the nearest frame's hip
    valid[4, sk.HIP] = False  # frame 4's hip is rebuilt from its hip joints, and then counts as known
    out = fill_missing(np.where(valid[..., None], j, np.nan), valid)
    np.testing.assert_allclose(out[1, sk.HIP], 0.5 * (j[1, sk.LEFT_HIP] + j[1, sk.RIGHT_HIP]), atol=1e-6)
    mid4 = 0.5 * (j[4, sk.LEFT_HIP] + j[4, sk.RIGHT_HIP])
    np.testing.assert_allclose(out[4, sk.HIP], mid4, atol=1e-6)
    np.testing.assert_allclose(out[3, sk.HIP], mid4, atol=1e-6)  # copied from frame 4 (tie with 2: later)
    # the missing right hip joint of frame 3 then moves with that hip: its offset of frame 4 (nearest valid, tie)
    np.testing.assert_allclose(out[3, sk.RIGHT_HIP], mid4 + (j[4, sk.RIGHT_HIP] - mid4), atol=1e-6)
    # no hip joint pair either: only the frames that have one count
    v2 = np.ones((5, 17), bool)
    v2[:4, sk.HIP] = False
    v2[:, sk.LEFT_HIP] = False
    out2 = fill_missing(np.where(v2[..., None], j, np.nan), v2)
    np.testing.assert_allclose(out2[:, sk.HIP], np.repeat(j[4:, sk.HIP], 5, 0), atol=1e-6)


def test_a_joint_never_seen_comes_from_the_standing_pose_turned_to_the_facing():
    a, n = 1.2, sk.NECK  # the neck sits 5 cm forward of the spine line: its offset shows the turn
    j = _yawed(walking_joints(5), a)  # hips and shoulders face 1.2 rad
    valid = np.ones((5, 17), bool)
    valid[:, n] = False
    out = fill_missing(np.where(valid[..., None], j, np.nan), valid)
    np.testing.assert_allclose(sk.facing_yaw(j), a, atol=1e-5)
    np.testing.assert_allclose(out[:, n], j[:, sk.HIP] + _yawed(STANDING_OFFSETS[n], a), atol=1e-5)
    # the shoulders turned 0.3 rad further: with a hip joint never seen, their line alone sets the facing
    sh = [sk.LEFT_SHOULDER, sk.RIGHT_SHOULDER]
    j[:, sh] = np.asarray(sk.rotate_yaw(j[:, sh], np.float32(0.3), center=j[:, None, sk.HIP]), np.float32)
    v = valid.copy()
    v[:, sk.LEFT_HIP] = False
    out = fill_missing(np.where(v[..., None], j, np.nan), v)
    np.testing.assert_allclose(out[:, n], j[:, sk.HIP] + _yawed(STANDING_OFFSETS[n], a + 0.3), atol=1e-5)
    # neither pair seen: +x; the never-seen left hip joint too
    v[:, sk.LEFT_SHOULDER] = False
    out = fill_missing(np.where(v[..., None], j, np.nan), v)
    np.testing.assert_allclose(out[:, n], j[:, sk.HIP] + STANDING_OFFSETS[n], atol=1e-6)
    np.testing.assert_allclose(out[:, sk.LEFT_HIP], j[:, sk.HIP] + STANDING_OFFSETS[sk.LEFT_HIP], atol=1e-6)


def test_the_standing_pose_stands_faces_x_and_has_the_stature():
    s = STANDING_OFFSETS
    assert s.shape == (17, 3) and s.dtype == np.float32 and not s[sk.HIP].any()
    assert float(sk.facing_yaw(s)) == 0.0
    ankle_h = 0.039 * 1.73  # the feet are ankles: head top - ankle = stature - ankle height
    # (the legs fully straight: 0.3 % of a leg taller than the generator's standing knee, 0.997 of full length)
    assert s[sk.HEAD, 2] - s[sk.LEFT_FOOT, 2] == pytest.approx(1.73 - ankle_h, abs=6e-3)
    np.testing.assert_allclose(sk.mirror(s), s, atol=1e-6)  # left/right symmetric
    np.testing.assert_allclose(standing_offsets(1.9), s * (1.9 / 1.73), rtol=1e-5, atol=1e-6)
    # close to the tests' hand-made standing pose (hip at 1 m there)
    ref = standing_pose() - standing_pose()[sk.HIP]
    assert float(np.abs(ref - s).max()) < 0.15


# ----------------------------------------------------------------------------- predict(valid=)


@pytest.fixture(scope="module")
def tiny():
    """A random-init tiny STPOTR predictor and a (2, 5, 17, 3) history: every predict here has that shape (one compile)."""
    from test_predict import _stpotr_tiny

    p = load_predictor(config=_stpotr_tiny(), random_init=True, seed=0)
    h = np.stack([_window(0), _yawed(_window(1), 0.7) + np.float32([1.0, -2.0, 0.0])])
    return p, h


def test_predict_without_valid_runs_exactly_what_it_did(tiny):
    p, h = tiny
    key = jax.random.PRNGKey(0)
    before = np.asarray(p.compiled(h.shape)(p.inference_variables, h, key))[:, 0]  # what predict ran so far
    np.testing.assert_array_equal(predict(h, model=p).joints, before)
    np.testing.assert_array_equal(predict(h, model=p, valid=np.ones((5, 17), bool)).joints, before)


def test_predict_fills_missing_joints_before_the_model(tiny):
    p, h = tiny
    valid = np.ones((2, 5, 17), bool)
    valid[0, :, sk.HEAD] = False
    valid[1, 2, [sk.HIP, sk.LEFT_WRIST]] = False
    lost = np.where(valid[..., None], h, np.nan).astype(np.float32)
    out = predict(lost, model=p, valid=valid)
    np.testing.assert_array_equal(out.joints, predict(fill_missing(lost, valid), model=p).joints)
    assert np.isfinite(out.joints).all() and not np.allclose(out.joints, predict(h, model=p).joints)
    # one (5, 17) mask serves every window; so does a baseline-like model with predict(history)
    one = np.ones((5, 17), bool)
    one[:, sk.HEAD] = False
    np.testing.assert_array_equal(predict(lost[:1].repeat(2, 0), model=p, valid=one).joints[0], out.joints[0])

    class Echo:
        def predict(self, history):
            return history

    np.testing.assert_array_equal(predict(lost, model=Echo(), valid=valid), fill_missing(lost, valid))


def _nan_at_valid(h, v):
    h[0, 3, sk.LEFT_ELBOW, 1] = np.nan
    return h, v


def _empty_frame(h, v):
    v[1, 2] = False
    return h, v


def _hip_lost(h, v):
    v[0, :, [sk.HIP, sk.RIGHT_HIP]] = False
    return h, v


@pytest.mark.parametrize("change, match", [
    (_nan_at_valid, r"NaN/inf at a valid joint: window 0, frame 3, joint 12 \(left_elbow\)"),
    (_empty_frame, r"frame 2 of window 1 has no valid joint"),
    (lambda h, v: (h, v[:, :4]), r"valid must have shape \(5, 17\) or \(2, 5, 17\).*got \(2, 4, 17\)"),
    (lambda h, v: (h, v.astype(np.float32)), r"valid must be booleans"),
    (_hip_lost, r"window 0: the hip cannot be placed"),
])
def test_predict_valid_errors_name_the_problem(tiny, change, match):
    p, h = tiny
    h, v = change(h.copy(), np.ones((2, 5, 17), bool))
    with pytest.raises(ValueError, match=match):
        predict(h, model=p, valid=v)
    with pytest.raises(ValueError, match=match):  # the same checks for any model
        fill_history(h, v)


# ----------------------------------------------------------------------------- body size


def _scale_gap(p, h, s: float) -> tuple[float, float]:
    """``predict(s * history)`` against ``s * predict(history)``, both scaled about the floor point under the
    last frame's hip (the Preprocessor's origin is that hip, translation drops out): (max |diff| m, the same
    relative to the largest predicted displacement from that hip)."""
    c = h[:, -1:, sk.HIP:sk.HIP + 1].copy()
    c[..., 2] = 0.0
    scaled = predict((c + s * (h - c)).astype(np.float32), model=p).joints
    want = c + s * (predict(h, model=p).joints - c)
    motion = np.abs(predict(h, model=p).joints - h[:, -1:, sk.HIP:sk.HIP + 1]).max()
    gap = float(np.abs(scaled - want).max())
    return gap, gap / float(motion)


def test_the_frame_and_the_models_fixed_part_are_scale_equivariant(tiny):
    """At the default random init (kernels N(0, 0.02^2)) the network's own part of the output is about 1e-5 m
    (STPOTR's fixed part, the last pose and the observed hip velocity carried on, dominates): what is left is
    the model frame and its way back, which scale exactly (measured: 2.5e-6 m at s = 0.85 and 1.15)."""
    p, h = tiny
    for s in (0.85, 1.15):
        gap, _ = _scale_gap(p, h, s)
        assert gap < 1e-4, (s, gap)


def _strong(p):
    """``p`` with random weights of a trained model's size (kernels N(0, 0.2^2): the network's part of the pose about
    0.2 m), the same shapes (no new compile)."""
    import dataclasses

    from jaxfollow.predictor import random_variables

    abstract = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), p.variables)
    return dataclasses.replace(p, variables=random_variables(abstract, 0, kernel_std=0.2),
                               _inference_variables=None, _compiled=p._compiled)


def test_a_model_in_metres_is_not_scale_equivariant_one_in_leg_lengths_is(tiny):
    """data.body_scale: none (metres) sees a body 15 % smaller or larger as another input: with trained-size
    weights its prediction is centimetres off the scaled one (measured 4.2 / 4.1 cm at s = 0.85 / 1.15).
    data.body_scale: legs divides the model frame by the observed leg length and multiplies the output back:
    the same motion by a scaled body is the same input, and the prediction scales exactly."""
    from test_predict import _stpotr_tiny

    p, h = tiny
    assert p.preprocess.body_scale == "legs"  # the small config's
    metres = _strong(load_predictor(config=_stpotr_tiny(**{"data.body_scale": "none"}), random_init=True, seed=0))
    gaps = {s: _scale_gap(metres, h, s) for s in (0.85, 1.15)}
    assert all(gap > 0.01 for gap, _ in gaps.values()), gaps
    legs = _strong(p)
    gaps = {s: _scale_gap(legs, h, s) for s in (0.85, 1.15)}
    assert all(rel < 1e-4 for _, rel in gaps.values()), f"scale gap (max m, relative to the motion): {gaps}"