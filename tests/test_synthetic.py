"""The procedural motion generator: format, determinism, and that the motion is human-like."""

from __future__ import annotations

import numpy as np
import pytest

from jaxfollow import skeleton as sk
from jaxfollow.data import MotionClip, synthetic as synthetic_fn
from jaxfollow.data.synthetic import KINDS, WALKING_KINDS, synthetic, synthetic_with_info

SECONDS = 12.0


@pytest.fixture(scope="module")
def mix():
    """Two clips of every kind, 12 s each."""
    return synthetic_with_info(n_clips=2 * len(KINDS), seconds=SECONDS, seed=7)


def _by_kind(mix, kinds):
    clips, info = mix
    return [(c, i) for c, i in zip(clips, info) if i["kind"] in kinds]


def _angle_diff(a, b):
    return np.abs((a - b + np.pi) % (2 * np.pi) - np.pi)


def test_public_name_works_in_any_import_order():
    import jaxfollow.data
    import jaxfollow.data.synthetic  # binds the module as the package attribute

    assert callable(synthetic_fn)
    for _ in range(2):  # the name may hold the function or the (callable) module
        clips = jaxfollow.data.synthetic(n_clips=1, seconds=0.5, seed=0)
        assert len(clips) == 1 and clips[0].joints.shape == (5, 17, 3)


def test_shapes_dtype_fps_names(mix):
    clips, info = mix
    assert len(clips) == len(info) == 2 * len(KINDS)
    for i, (c, inf) in enumerate(zip(clips, info)):
        assert isinstance(c, MotionClip)
        assert c.joints.shape == (round(SECONDS * 10), sk.NUM_JOINTS, 3)
        assert c.joints.dtype == np.float32
        assert c.fps == 10.0
        kind = KINDS[i % len(KINDS)]
        assert c.action == kind == inf["kind"]
        assert c.name == f"synthetic_{i:04d}_{kind}"
        assert c.subject == f"synthetic_{i:04d}"
        assert np.isfinite(c.joints).all()


def test_sized_by_arguments():
    clips = synthetic(n_clips=3, seconds=2.04, seed=1, fps=25.0)
    assert len(clips) == 3
    assert all(c.joints.shape == (51, 17, 3) and c.fps == 25.0 for c in clips)
    one = synthetic(n_clips=1, seconds=0.1, seed=1, kinds=("circle",))
    assert one[0].joints.shape == (1, 17, 3)


def test_deterministic_by_seed():
    a = synthetic(n_clips=4, seconds=3.0, seed=11)
    b = synthetic(n_clips=4, seconds=3.0, seed=11)
    c = synthetic(n_clips=4, seconds=3.0, seed=12)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.joints, y.joints)
    assert all(not np.allclose(x.joints, z.joints) for x, z in zip(a, c))
    # clip i does not depend on how many clips are asked for
    more = synthetic(n_clips=6, seconds=3.0, seed=11)
    np.testing.assert_array_equal(more[3].joints, a[3].joints)


def test_10hz_is_the_50hz_simulation_decimated():
    """The output frames are samples of one internal simulation, whatever the rate."""
    fast = synthetic(n_clips=len(KINDS), seconds=3.0, seed=2, fps=50.0)
    slow = synthetic(n_clips=len(KINDS), seconds=3.0, seed=2, fps=10.0)
    for f, s in zip(fast, slow):
        np.testing.assert_allclose(f.joints[::5], s.joints, atol=1e-5)


def test_kinds_restrict_and_cycle():
    clips = synthetic(n_clips=5, seconds=2.0, seed=0, kinds=("stand", "circle"))
    assert [c.action for c in clips] == ["stand", "circle", "stand", "circle", "stand"]
    assert {c.action for c in synthetic(n_clips=2, seconds=1.0, kinds="u_turn")} == {"u_turn"}


def test_every_kind_generates(mix):
    clips, _ = mix
    assert {c.action for c in clips} == set(KINDS)


def test_bone_lengths_constant_and_human(mix):
    clips, info = mix
    for c, inf in zip(clips, info):
        bl = sk.bone_lengths(c.joints.astype(np.float64))  # (T, 16)
        assert bl.std(axis=0).max() < 1e-3, c.name
        assert 0.03 < bl.min() and bl.max() < 0.6, c.name
    for c, inf in _by_kind(mix, ("stand",)):
        j = c.joints
        feet_z = np.minimum(j[:, sk.LEFT_FOOT, 2], j[:, sk.RIGHT_FOOT, 2])
        height = np.percentile(j[:, sk.HEAD, 2] - feet_z, 90)
        assert 1.5 <= height <= 2.0, (c.name, height)
        assert 1.5 <= inf["height"] <= 1.95


def test_body_upright_and_ordered(mix):
    """Head above thorax above hip above knees above feet; arms below shoulders."""
    clips, _ = mix
    for c in clips:
        j = c.joints
        if c.action in ("sit_to_stand", "stand_to_sit"):
            continue  # knees come up to hip height when seated
        z = j[..., 2]
        assert (z[:, sk.HEAD] > z[:, sk.THORAX]).all()
        assert (z[:, sk.THORAX] > z[:, sk.HIP]).all()
        for knee, foot in ((sk.LEFT_KNEE, sk.LEFT_FOOT), (sk.RIGHT_KNEE, sk.RIGHT_FOOT)):
            assert (z[:, sk.HIP] > z[:, knee]).all() and (z[:, knee] > z[:, foot]).all()
        for sh, wr in ((sk.LEFT_SHOULDER, sk.LEFT_WRIST), (sk.RIGHT_SHOULDER, sk.RIGHT_WRIST)):
            assert (z[:, wr] < z[:, sh]).all()


def test_walking_speeds(mix):
    for c, inf in _by_kind(mix, ("straight", "circle", "s_curve", "random_curve", "u_turn", "start_stop")):
        hip = c.joints[:, sk.HIP, :2].astype(np.float64)
        speed = np.median(np.linalg.norm(np.diff(hip, axis=0), axis=1)) * c.fps
        assert 0.3 * 0.95 <= speed <= 1.8 * 1.05, (c.name, speed)
        if c.action not in ("u_turn", "start_stop"):  # these slow down / stop on purpose
            assert abs(speed - inf["speed"]) < 0.1 * inf["speed"] + 0.05, (c.name, speed, inf["speed"])
    for c, _ in _by_kind(mix, ("speed_change",)):
        hip = c.joints[:, sk.HIP, :2].astype(np.float64)
        sp = np.linalg.norm(hip[5:] - hip[:-5], axis=1) * c.fps / 5  # over 0.5 s, gait averaged out
        assert 0.25 < sp.min() and sp.max() < 1.9 and sp.max() - sp.min() > 0.2, c.name


def test_feet_near_ground(mix):
    for c, _ in _by_kind(mix, WALKING_KINDS):
        fz = c.joints[:, [sk.LEFT_FOOT, sk.RIGHT_FOOT], 2]
        assert 0.0 <= fz.min() < 0.1, c.name  # the foot joint is the ankle
        assert (fz > 0.3).mean() < 0.02, c.name
        # at every frame at least one foot is (nearly) on the ground
        assert (fz.min(axis=1) < fz.min() + 0.06).all(), c.name


def test_planted_feet_do_not_slide(mix):
    for c, _ in _by_kind(mix, ("straight", "circle", "random_curve", "start_stop")):
        j = c.joints.astype(np.float64)
        for foot in (sk.LEFT_FOOT, sk.RIGHT_FOOT):
            z = j[:, foot, 2]
            low = (z[1:] < z.min() + 0.005) & (z[:-1] < z.min() + 0.005)
            step = np.linalg.norm(np.diff(j[:, foot, :2], axis=0), axis=1)
            assert low.sum() > 10
            assert np.median(step[low]) < 0.01, c.name  # < 0.1 m/s


def test_faces_where_it_walks(mix):
    for c, _ in _by_kind(mix, WALKING_KINDS):
        j = c.joints.astype(np.float64)
        hip = j[:, sk.HIP, :2]
        vel = (hip[2:] - hip[:-2]) * c.fps / 2
        moving = np.linalg.norm(vel, axis=1) > 0.2
        assert moving.sum() > 20, c.name
        err = _angle_diff(sk.facing_yaw(j[1:-1]), np.arctan2(vel[:, 1], vel[:, 0]))
        assert np.degrees(np.median(err[moving])) < 20.0, c.name


def test_arms_swing_opposite_to_legs(mix):
    for c, _ in _by_kind(mix, ("straight", "s_curve")):
        j = c.joints.astype(np.float64)
        yaw = sk.facing_yaw(j)
        rel = sk.rotate_yaw(j - j[:, :1] * np.array([1.0, 1.0, 0.0]), -yaw[:, None])  # body frame, x forward
        arms = rel[:, sk.LEFT_WRIST, 0] - rel[:, sk.RIGHT_WRIST, 0]
        legs = rel[:, sk.RIGHT_FOOT, 0] - rel[:, sk.LEFT_FOOT, 0]
        assert np.corrcoef(arms, legs)[0, 1] > 0.5, c.name


def test_hip_bobs_while_walking_not_standing(mix):
    for c, _ in _by_kind(mix, ("straight",)):
        z = c.joints[:, sk.HIP, 2]
        assert 0.005 < np.ptp(z) < 0.15, c.name


def test_start_stop_stops(mix):
    for c, _ in _by_kind(mix, ("start_stop",)):
        hip = c.joints[:, sk.HIP, :2].astype(np.float64)
        sp = np.linalg.norm(np.diff(hip, axis=0), axis=1) * c.fps
        assert (sp < 0.05).sum() >= 5 and sp.max() > 0.5, c.name
        # the stop is smooth: no jump in speed between frames
        assert np.abs(np.diff(sp)).max() < 0.6, c.name


def test_sit_to_stand_and_back(mix):
    for c, _ in _by_kind(mix, ("sit_to_stand",)):
        z = c.joints[:, sk.HIP, 2]
        assert z[-5:].mean() - z[:5].mean() > 0.2, c.name
        assert 0.3 < z[:5].mean() < 0.75, c.name  # seated on a ~0.45 m chair
    for c, _ in _by_kind(mix, ("stand_to_sit",)):
        z = c.joints[:, sk.HIP, 2]
        assert z[:5].mean() - z[-5:].mean() > 0.2, c.name
    # the trunk leans forward during the transfer
    for c, _ in _by_kind(mix, ("sit_to_stand", "stand_to_sit")):
        trunk = c.joints[:, sk.THORAX] - c.joints[:, sk.HIP]
        yaw = sk.facing_yaw(c.joints)
        fwd = trunk[:, 0] * np.cos(yaw) + trunk[:, 1] * np.sin(yaw)
        lean = np.degrees(np.arctan2(fwd, trunk[:, 2]))
        assert lean.max() > 15.0, c.name


def test_stand_moves_little_but_moves(mix):
    for c, _ in _by_kind(mix, ("stand",)):
        j = c.joints.astype(np.float64)
        disp = np.linalg.norm(j[:, sk.HIP, :2] - j[0, sk.HIP, :2], axis=1)
        assert disp.max() < 0.3, c.name
        pose = j - j[:, :1]
        assert np.abs(pose - pose.mean(0)).max() > 0.02, c.name  # small movements, not a statue


def test_no_teleports(mix):
    clips, _ = mix
    for c in clips:
        step = np.linalg.norm(np.diff(c.joints, axis=0), axis=-1)  # (T-1, 17)
        assert step.max() * c.fps < 8.0, c.name  # no joint faster than 8 m/s (a swinging foot)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n_clips=0), "n_clips"),
        (dict(n_clips=2.5), "n_clips"),
        (dict(seconds=0.0), "frame"),
        (dict(seconds=float("nan")), "seconds"),
        (dict(fps=0.0), "fps"),
        (dict(seed=-1), "seed"),
        (dict(kinds=("walk",)), "valid kinds: straight, circle"),
        (dict(kinds=()), "valid kinds"),
    ],
)
def test_errors(kwargs, match):
    args = dict(n_clips=1, seconds=1.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        synthetic(**args)


# ----------------------------------------------------------------------------- walking along given paths


def _arc_path(seconds=14.0, fps=2.5, radius=4.0, speed=1.2, stop=None):
    """A quarter-circle-ish arc at ``speed`` m/s (optionally standing during ``stop=(t0, t1)``), (T, 2)."""
    t = np.arange(int(seconds * fps) + 1) / fps
    s = speed * t
    if stop is not None:
        t0, t1 = stop
        s = speed * (np.minimum(t, t0) + np.maximum(t - t1, 0.0))
    a = s / radius
    return np.stack([radius * np.sin(a), radius * (1.0 - np.cos(a))], -1) + np.array([2.0, -1.0])


def test_along_paths_follows_the_path_speed_and_heading():
    from jaxfollow.data.synthetic import synthetic_along_paths

    paths = [_arc_path(), _arc_path(radius=-3.0, speed=0.8), _arc_path(stop=(4.0, 7.0))]
    clips = synthetic_along_paths(paths, seconds=6.0, seed=3)
    # 14 s at 2.5 Hz = 35 intervals; 6 s pieces = 15 intervals: two pieces per path
    assert [c.name for c in clips] == [f"path_{i:04d}_{j:02d}" for i in range(3) for j in range(2)]
    assert {c.subject for c in clips} == {"path_0000", "path_0001", "path_0002"}
    for c in clips:
        assert c.joints.shape == (60, 17, 3) and c.fps == 10.0 and c.action == "path"
        assert np.isfinite(c.joints).all()
        bones = sk.bone_lengths(c.joints)
        np.testing.assert_allclose(bones, bones[:1].repeat(len(bones), 0), atol=1e-4)
    for c in clips:
        i, j = int(c.name[5:9]), int(c.name[10:])
        piece = paths[i][j * 15:j * 15 + 16]
        hip = c.joints[::4, sk.ROOT, :2]  # 10 Hz -> 2.5 Hz
        assert np.linalg.norm(hip - piece[: len(hip)], axis=1).max() < 0.25, c.name
    # it faces where it walks on the arc (not while standing)
    c = clips[0]
    vel = np.diff(c.joints[:, sk.ROOT, :2], axis=0)
    heading = np.arctan2(vel[:, 1], vel[:, 0])
    facing = sk.facing_yaw(c.joints[1:])
    assert np.median(_angle_diff(heading, facing)) < 0.25
    # speeds: 1.2 m/s on path 0, standing for part of path 2's first piece
    speed = lambda c: np.linalg.norm(np.diff(c.joints[:, sk.ROOT, :2], axis=0), axis=1) * 10  # noqa: E731
    assert abs(np.median(speed(clips[0])) - 1.2) < 0.1
    assert np.mean(speed(clips[4]) < 0.15) > 0.2
    again = synthetic_along_paths(paths, seconds=6.0, seed=3)
    np.testing.assert_array_equal(again[2].joints, clips[2].joints)
    assert len(synthetic_along_paths(paths, seconds=6.0, max_clips=4)) == 4


@pytest.mark.parametrize(
    "args, match",
    [
        (dict(paths=[np.zeros((40, 3))]), r"\(T, 2\)"),
        (dict(paths=[np.full((40, 2), np.nan)]), "NaN"),
        (dict(paths=[np.zeros((5, 2))]), "long enough"),
        (dict(paths=[np.zeros((40, 2))], path_fps=0.0), "path_fps"),
        (dict(paths=[np.zeros((40, 2))], max_clips=0), "max_clips"),
    ],
)
def test_along_paths_errors(args, match):
    from jaxfollow.data.synthetic import synthetic_along_paths

    with pytest.raises(ValueError, match=match):
        synthetic_along_paths(seconds=6.0, **args)


def test_axis_rotation_right_handed_any_shape_and_the_yaw_matrix():
    from jaxfollow.data.rotations import axis_rotation

    q = np.pi / 2  # a quarter turn about z, x, y takes x -> y, y -> z, z -> x
    np.testing.assert_allclose(axis_rotation(2, q) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(axis_rotation(0, q) @ [0, 1, 0], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(axis_rotation(1, q) @ [0, 0, 1], [1, 0, 0], atol=1e-12)
    a = np.linspace(-3.0, 3.0, 12).reshape(3, 4)
    assert axis_rotation(1, a).shape == (3, 4, 3, 3)
    np.testing.assert_array_equal(axis_rotation(2, a), sk.yaw_matrix(a))  # the procedural body's yaw
    with pytest.raises(ValueError, match="rotation axis"):
        axis_rotation(3, q)


def test_style_widens_the_gait_style_draws_about_their_centres_and_1_is_the_default():
    """draw_body(rng, style): each style range's draw moves from its centre by style times as much (the same
    uniform draws); style 1 is bit-for-bit the default; synthetic(style=) reaches the bodies."""
    from jaxfollow.data.procedural.body import draw_body

    narrow, wide = draw_body(np.random.default_rng(5)), draw_body(np.random.default_rng(5), 3.0)
    assert draw_body(np.random.default_rng(5), 1.0) == narrow
    for key, centre in (("step_scale", 1.0), ("arm_gain", 1.0), ("lean0", 0.03)):
        assert wide[key] - centre == pytest.approx(3.0 * (narrow[key] - centre)), key
    assert wide["H"] == narrow["H"] and wide["thigh"] == narrow["thigh"]  # the body's size is not a style
    a = synthetic(n_clips=2, seconds=3.0, seed=1)
    b = synthetic(n_clips=2, seconds=3.0, seed=1, style=1.0)
    c = synthetic(n_clips=2, seconds=3.0, seed=1, style=3.0)
    assert all(np.array_equal(x.joints, y.joints) for x, y in zip(a, b))
    assert not np.array_equal(a[0].joints, c[0].joints)


def test_off_axis_episode_turns_the_body_not_the_path_and_0_changes_nothing():
    """synthetic(off_axis=p): a walking clip drawn for an episode moves at its drawn direction in the body frame
    (the hip's ground velocity against the facing direction, mid-episode), its ground path the one of the clip
    without the turn but slower; p = 0 gives the default clips bit for bit, and clips without an episode stay
    as they are when p changes; stand and sit kinds never get one; p outside [0, 1] is an error."""
    from jaxfollow.data.procedural import synthetic_with_info

    kw = dict(n_clips=6, seconds=12.0, seed=2, kinds=["straight"])
    plain, _ = synthetic_with_info(**kw)
    assert all(np.array_equal(a.joints, b.joints) for a, b in zip(plain, synthetic_with_info(**kw, off_axis=0.0)[0]))
    side, info = synthetic_with_info(**kw, off_axis=1.0)
    half, half_info = synthetic_with_info(**kw, off_axis=0.5)
    assert all(i["off_axis"] is not None for i in info)
    kept = [k for k, i in enumerate(half_info) if i["off_axis"] is None]
    assert kept and all(np.array_equal(half[k].joints, plain[k].joints) for k in kept)
    for clip, i, ref in zip(side, info, plain):
        j = clip.joints
        face = sk.facing_yaw(j)
        vel = np.diff(j[:, sk.ROOT, :2], axis=0) * clip.fps  # (T-1, 2) m/s
        smooth = np.stack([np.convolve(vel[:, d], np.ones(10) / 10, "valid") for d in range(2)], -1)  # 1 s means
        rel = np.angle(np.exp(1j * (np.arctan2(smooth[:, 1], smooth[:, 0]) - face[5:5 + smooth.shape[0]])))
        # mid-episode the walking direction in the body frame is the drawn one (the steps' sway averaged out)
        err = np.abs(np.angle(np.exp(1j * (rel - i["off_axis"]))))
        assert err.min() < np.radians(8), (np.degrees(i["off_axis"]), np.degrees(rel).round())
        # the path: the same heading as the clip without the episode, slower over the episode
        d_side = j[-1, sk.ROOT, :2] - j[0, sk.ROOT, :2]
        d_ref = ref.joints[-1, sk.ROOT, :2] - ref.joints[0, sk.ROOT, :2]
        assert np.linalg.norm(d_side) < np.linalg.norm(d_ref)
        assert abs(np.angle(np.exp(1j * (np.arctan2(*d_side[::-1]) - np.arctan2(*d_ref[::-1]))))) < np.radians(15)
    standing = synthetic_with_info(n_clips=3, seconds=4.0, seed=2, kinds=["stand", "sit_to_stand"], off_axis=1.0)[1]
    assert all(i["off_axis"] is None for i in standing)
    with pytest.raises(ValueError, match="off_axis"):
        synthetic_with_info(n_clips=1, seconds=2.0, off_axis=1.5)


def test_the_data_config_reaches_the_off_axis_walkers():
    """``data.synthetic_off_axis`` of a training config reaches the generator through ``training.load_data``."""
    from jaxfollow.data.procedural import synthetic_with_info
    from jaxfollow.training import load_data

    cfg = {"data": {"synthetic_seconds": 6.0, "synthetic_off_axis": 1.0, "val_fraction": 0.0, "test_fraction": 0.0}}
    got = load_data(["synthetic:2"], cfg).train
    want, info = synthetic_with_info(n_clips=2, seconds=6.0, off_axis=1.0)
    assert [i["off_axis"] is not None for i in info] == [True, True]
    assert sorted(c.name for c in got) == sorted(c.name for c in want)
    by_name = {c.name: c for c in want}
    assert all(np.array_equal(c.joints, by_name[c.name].joints) for c in got)
