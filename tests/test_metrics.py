"""Metrics against values worked out by hand."""
import numpy as np
import jax.numpy as jnp
import pytest

from jaxfollow import metrics as M
from jaxfollow import skeleton as sk
from jaxfollow.models.baselines import BaselinePredictor, constant_velocity, smoothed_constant_velocity, zero_velocity
from conftest import walking_joints


def seq(T=4):
    rng = np.random.default_rng(0)
    return rng.normal(size=(T, 17, 3)).astype(np.float32)


def test_pose_error_is_norm_of_48d_vector_not_mpjpe():
    g = seq()
    p = g.copy()
    # move two non-hip joints by 3 cm and 4 cm in frame 1 only: the 48-D norm is 5 cm,
    # MPJPE over 16 joints is (0.03 + 0.04) / 16 in that frame
    p[1, 2, 0] += 0.03
    p[1, 5, 1] += 0.04
    assert M.ade_pose(p, g) == pytest.approx(0.05 / 4, abs=1e-6)
    assert M.fde_pose(p, g) == pytest.approx(0.0, abs=1e-6)
    assert M.mpjpe(p, g) == pytest.approx(0.07 / 16 / 4, abs=1e-6)
    assert M.ade_traj(p, g) == pytest.approx(0.0, abs=1e-6)


def test_hip_shift_is_trajectory_error_only():
    g = seq()
    p = g + np.array([0.3, 0.4, 0.0], np.float32)  # the whole body moved 0.5 m
    assert M.ade_traj(p, g) == pytest.approx(0.5, abs=1e-6)
    assert M.fde_traj(p, g) == pytest.approx(0.5, abs=1e-6)
    assert M.ade_pose(p, g) == pytest.approx(0.0, abs=1e-5)
    assert M.mpjpe(p, g, root_relative=False) == pytest.approx(0.5, abs=1e-6)
    # a linearly growing hip error 0.1, 0.2, 0.3, 0.4 -> ADE 0.25, FDE 0.4
    q = g.copy()
    q[:, 0, 2] += np.array([0.1, 0.2, 0.3, 0.4])
    q[:, 1:, 2] += np.array([0.1, 0.2, 0.3, 0.4])[:, None]
    assert M.ade_traj(q, g) == pytest.approx(0.25, abs=1e-6)
    assert M.fde_traj(q, g) == pytest.approx(0.4, abs=1e-6)
    per = M.per_horizon(q[None], g[None], kind="traj", horizons_s=(0.1, 0.4, 2.0))
    assert per == pytest.approx({0.1: 0.1, 0.4: 0.4})


def test_jax_inputs_and_reduce_false():
    g = np.stack([seq(), seq()])
    p = g.copy(); p[1, :, 0, 0] += 1.0; p[1, :, 1:, 0] += 1.0
    per = M.ade_traj(jnp.asarray(p), jnp.asarray(g), reduce=False)
    np.testing.assert_allclose(np.asarray(per), [0.0, 1.0], atol=1e-6)


def test_best_of_n_and_selection_by_pose():
    g = seq()
    s = np.stack([g + 0.0, g + 0.0, g + 0.0])
    s[0, :, 0, 0] += 1.0  # sample 0: perfect pose except hip moved -> pose err large (all joints rel. move), traj 1
    s[1, :, 3, 0] += 0.2  # sample 1: pose error 0.2, traj 0
    s[2, :, 3, 0] += 0.1
    s[2, :, :, 1] += 0.5  # sample 2: pose error 0.1, traj error 0.5
    assert M.best_of_n(s, g, M.ade_pose) == pytest.approx(0.1, abs=1e-6)
    assert M.best_of_n(s, g, M.ade_traj) == pytest.approx(0.0, abs=1e-6)
    # thesis §2.2.3: pick by pose (sample 2), report its trajectory error
    assert M.best_of_n(s, g, M.ade_traj, select=M.ade_pose) == pytest.approx(0.5, abs=1e-6)
    with pytest.raises(ValueError, match="sample"):
        M.best_of_n(g, g)


def test_apd_two_and_three_samples():
    g = seq(2)
    a, b = g.copy(), g.copy()
    b[:, 4, 0] += 0.3  # one joint moved 0.3 m in both frames: flattened distance sqrt(2)*0.3
    assert M.apd(np.stack([a, b])) == pytest.approx(np.sqrt(2) * 0.3, abs=1e-6)
    c = g.copy(); c[:, 4, 0] += 0.6
    # pairwise: ab = .3√2, ac = .6√2, bc = .3√2 -> mean = .4√2
    assert M.apd(np.stack([a, b, c])) == pytest.approx(0.4 * np.sqrt(2), abs=1e-6)
    with pytest.raises(ValueError, match="2 samples"):
        M.apd(a[None])


def test_multimodal_ground_truth_and_made():
    base = seq(5)
    past = np.stack([base, base, base + 0.0])
    past[2, -1, 1:, 0] += 1.0  # window 2's last pose is 4 m away in 48-D: not similar
    groups = M.multimodal_ground_truth(past, threshold=0.5)
    assert [g.tolist() for g in groups] == [[0, 1], [0, 1], [2]]
    fut = np.stack([seq(3), seq(3) + 0.0, seq(3)])
    fut[1, :, 2, 0] += 0.4  # window 1's future differs by 0.4 in one joint
    samples = fut[:, None]  # each window predicts exactly its own future (N=1)
    # window 0 vs futures {0, 1}: errors 0 and 0.4 -> 0.2; window 1: 0.4 and 0 -> 0.2; window 2: 0
    assert M.made(samples, fut, groups) == pytest.approx((0.2 + 0.2 + 0.0) / 3, abs=1e-6)
    assert M.mfde(samples, fut, groups) == pytest.approx((0.2 + 0.2 + 0.0) / 3, abs=1e-6)


def test_multimodal_grouping_radius_is_the_threshold_in_metres():
    """Last observed poses 0.45 m and 0.6 m (48-D) from window 0's: only the first is within 0.5 m (the
    squared distance 0.36 is under 0.5 itself, so a threshold left unsquared would take it too)."""
    past = np.zeros((3, 2, 17, 3), np.float32)
    past[1, -1, 1, 0] = 0.45  # one non-hip joint moved: the 48-D distance is the move
    past[2, -1, 2, 1] = 0.6
    past[:, 0] = 5.0  # earlier frames do not count
    groups = M.multimodal_ground_truth(past, threshold=0.5)
    assert [g.tolist() for g in groups] == [[0, 1], [0, 1], [2]]  # 1-2: sqrt(0.45² + 0.6²) = 0.75 m
    assert [g.tolist() for g in M.multimodal_ground_truth(past, threshold=0.61)] == [[0, 1, 2], [0, 1], [0, 2]]
    # the hip is removed first: a whole-body shift of window 2 by 3 m changes nothing
    shifted = past.copy()
    shifted[2] += 3.0
    assert [g.tolist() for g in M.multimodal_ground_truth(shifted, threshold=0.5)] == [[0, 1], [0, 1], [2]]


def test_shape_errors():
    with pytest.raises(ValueError, match="frames"):
        M.ade_pose(seq(4), seq(3))
    with pytest.raises(ValueError, match="17, 3"):
        M.ade_pose(np.zeros((4, 16, 3)), np.zeros((4, 16, 3)))


def test_baselines_on_constant_walk():
    j = walking_joints(25, speed=1.2)
    past, fut = j[None, :5], j[None, 5:]
    zv = zero_velocity(past)
    cv = constant_velocity(past, pose="zero")
    assert zv.shape == cv.shape == (1, 20, 17, 3)
    np.testing.assert_allclose(zv[0, -1], j[4])
    # the hip moves 0.12 m a frame: constant velocity gets it exactly, zero velocity is 2.4 m off at 2 s
    assert M.fde_traj(cv, fut) == pytest.approx(0.0, abs=1e-5)
    assert M.fde_traj(zv, fut) == pytest.approx(2.4, abs=1e-5)
    assert M.ade_traj(zv, fut) == pytest.approx(0.12 * np.arange(1, 21).mean(), abs=1e-5)
    out = BaselinePredictor("constant_velocity").predict(j[:5])
    assert out.joints.shape == (1, 20, 17, 3) and out.pose.shape == (1, 20, 16, 3)
    np.testing.assert_allclose(out.trajectory[0, 0], j[5, 0], atol=1e-5)
    with pytest.raises(ValueError, match="NaN"):
        zero_velocity(np.full((5, 17, 3), np.nan))
    with pytest.raises(ValueError, match="unknown baseline"):
        BaselinePredictor("nope").predict(j[:5])


def _hip_path(xy):
    """World joints ``(T, 17, 3)``: the walking pose with its hip at the horizontal points ``xy`` ``(T, 2)``."""
    j = walking_joints(len(xy), speed=0.0)
    j[..., :2] += np.asarray(xy, np.float32)[:, None, :] - j[:, :1, :2]
    return j


def _walk(angle_deg=0.0, speed=1.0, stop=False, P=5, F=20):
    """5 observed frames along +x at 1 m/s, then 20 future frames at ``speed`` heading ``angle_deg`` (10 Hz)."""
    past = np.stack([0.1 * np.arange(P), np.zeros(P)], -1)
    a = np.radians(angle_deg)
    step = 0.0 if stop else speed / 10.0
    fut = past[-1] + step * np.arange(1, F + 1)[:, None] * np.array([np.cos(a), np.sin(a)])
    return _hip_path(past), _hip_path(fut)


def test_steady_walker_windows_keep_a_straight_walk_only():
    cases = {"straight 1 m/s": _walk(), "stop": _walk(stop=True), "turn 30 deg": _walk(30.0),
             "turn 15 deg": _walk(15.0), "slow 0.45 m/s": _walk(speed=0.45)}
    past = np.stack([c[0] for c in cases.values()])
    fut = np.stack([c[1] for c in cases.values()])
    # straight: 2 m in 2 s at 1 m/s, heading 0; the stop moves 0 m; 30 deg > 20 deg; 15 deg passes;
    # 0.45 m/s goes 0.9 m (< 1 m, < 0.6 m/s)
    assert M.steady_walker_windows(past, fut).tolist() == [True, False, False, True, False]
    # a walker who starts from standing (observed hip still): no observed heading, not steady
    start = past[:1].copy()
    start[:, :] = past[:1, -1:]
    assert M.steady_walker_windows(start, fut[:1]).tolist() == [False]
    with pytest.raises(ValueError, match="2 past frames"):
        M.steady_walker_windows(past[:, -1:], fut)


def test_displacement_ratio_half_the_distance_is_half():
    past, fut = _walk()
    past, fut = past[None], fut[None]
    half = fut.copy()
    half[..., :2] = past[:, -1:, :1, :2] + 0.5 * (fut[..., :2] - past[:, -1:, :1, :2])
    r = M.displacement_ratio(half, past, fut)
    assert r == pytest.approx({"median": 0.5, "mean": 0.5, "windows": 1})
    assert M.displacement_ratio(fut, past, fut)["median"] == pytest.approx(1.0)
    # windows: a straight walk predicted at half, another at 1.5x, and a stop (not counted)
    spast, sfut = _walk(stop=True)
    longer = fut.copy()
    longer[..., :2] = past[:, -1:, :1, :2] + 1.5 * (fut[..., :2] - past[:, -1:, :1, :2])
    pred = np.concatenate([half, longer, sfut[None]])
    r = M.displacement_ratio(pred, np.concatenate([past, past, spast[None]]), np.concatenate([fut, fut, sfut[None]]))
    assert r == pytest.approx({"median": 1.0, "mean": 1.0, "windows": 2})
    assert M.displacement_ratio(sfut[None], spast[None], sfut[None]) == {"median": None, "mean": None, "windows": 0}


def test_smoothed_constant_velocity_fits_a_line_through_the_swaying_hips():
    # the hip goes 0.1 m a frame along x and sways 2 cm left and right: the least-squares slope of y over
    # t = -2..2 is (-1 * 0.02 + 1 * 0.02) / 10 = 0, of x 0.1 m a frame; the last difference would give y -0.02
    xy = np.stack([0.1 * np.arange(5), [0.0, 0.02, 0.0, 0.02, 0.0]], -1)
    past = _hip_path(xy)
    past[:, 0, 2] += np.array([0.0, 0.03, 0.0, 0.03, 0.0])  # the hip bobs: the height is kept, not extrapolated
    out = smoothed_constant_velocity(past, 3)
    assert out.shape == (1, 3, 17, 3)
    for k in (1, 2, 3):
        np.testing.assert_allclose(out[0, k - 1] - past[-1], np.broadcast_to([0.1 * k, 0.0, 0.0], (17, 3)), atol=1e-6)
    cv = constant_velocity(past, 3, pose="zero")
    assert cv[0, 0, 0, 1] == pytest.approx(-0.02, abs=1e-6)  # the plain baseline follows the last sway
    # two frames: the last difference (on the ground)
    two = smoothed_constant_velocity(past[3:], 1)
    np.testing.assert_allclose(two[0, 0, 0], past[-1, 0] + np.array([0.1, -0.02, 0.0]), atol=1e-6)
    assert BaselinePredictor("smoothed_constant_velocity", future_len=3).predict(past).joints.shape == (1, 3, 17, 3)
