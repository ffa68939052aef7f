"""Scenario tests: suite shapes, from_path upsampling and heading, clip playback, ETH/UCY loader, person models."""

import math
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import shared_data_dir
from jaxfollow.data.clip import MotionClip
from jaxfollow.follow import scenarios, world
from jaxfollow.follow.world import humans

_SHARED = shared_data_dir()
PATHS_DIR = str(_SHARED / "paths") if _SHARED is not None else ""


def test_suites_shapes_and_starts():
    t31 = scenarios.table3_1()
    assert list(t31) == [
        "straight_ahead", "straight_behind", "turning_ahead", "turning_behind", "turning_inside",
        "turning_outside", "trajectory_one", "trajectory_two", "trajectory_three",
    ]
    for sc in t31.values():
        assert sc.person.shape == (81, 5) and np.isfinite(np.asarray(sc.person)).all()
        assert abs(float(jnp.linalg.norm(sc.robot_start[:2])) - 1.5) < 1e-5
    st = np.asarray(t31["straight_ahead"].person)
    np.testing.assert_allclose(st[:, 3], 0.6)
    np.testing.assert_allclose(st[-1, 0], 0.6 * 16, atol=1e-4)
    tu = np.asarray(t31["turning_inside"].person)
    r = np.linalg.norm(tu[:, :2] - np.array([0.0, 1.0]), axis=1)  # circle of radius v / w = 1 m around (0, 1)
    np.testing.assert_allclose(r, 1.0, atol=1e-4)
    assert float(t31["turning_inside"].robot_start[1]) > 0  # inside the left turn
    t324 = scenarios.table3_2_4()
    assert len(t324) == 12
    np.testing.assert_allclose(np.linalg.norm(np.asarray(t324["u_turn_ahead_far_left"].robot_start[:2])), 3.6, atol=1e-5)
    end = np.asarray(t324["straight_ahead"].person)[-1]
    np.testing.assert_allclose(end[:2], [7.0, 0.0], atol=1e-3)
    assert end[3] == 0.0  # stands at the goal


def test_from_path_upsampling_circle():
    fps = 2.5
    t = np.arange(0, 20, 1 / fps)
    xy = np.stack([3 * np.cos(0.4 * t), 3 * np.sin(0.4 * t)], -1)  # 1.2 m/s on a 3 m circle
    sc = scenarios.from_path(xy, fps=fps, name="circle")
    n = int(np.floor(t[-1] / 0.2 + 1e-9))
    assert sc.person.shape == (n + 1, 5) and int(sc.length) == n and sc.name == "circle"
    p = np.asarray(sc.person)
    np.testing.assert_allclose(np.linalg.norm(p[:, :2], axis=1), 3.0, atol=0.01)  # on the circle between samples
    np.testing.assert_allclose(p[2:-2, 3], 1.2, atol=0.03)
    tt = np.arange(n + 1) * 0.2
    expected_heading = np.mod(0.4 * tt + np.pi / 2 + np.pi, 2 * np.pi) - np.pi
    err = np.abs(np.mod(p[3:-3, 2] - expected_heading[3:-3] + np.pi, 2 * np.pi) - np.pi)
    assert err.max() < 0.05
    np.testing.assert_allclose(p[3:-3, 4], 0.4, atol=0.02)


def test_from_path_heading_holds_when_stopped():
    fps = 10.0
    walk = np.stack([np.arange(0, 3, 0.1), np.zeros(30)], -1)  # 1 m/s east for 3 s
    rng = np.random.default_rng(0)
    stand = walk[-1] + rng.normal(0, 0.01, (40, 2))  # then stands, jittering 1 cm
    sc = scenarios.from_path(np.concatenate([walk, stand]), fps=fps)
    h = np.asarray(sc.person[:, 2])
    assert np.abs(h).max() < 0.3  # never flips towards the jitter
    assert np.asarray(sc.person[-5:, 3]).max() < 0.2


def test_from_path_heading_ignores_tracker_jitter_while_standing():
    # a standing person whose tracked position jitters 4 cm (speeds up to ~0.3 m/s, above stop_speed) after a walk east
    fps = 2.5
    walk = np.stack([np.arange(0, 4, 0.4), np.zeros(10)], -1)  # 1 m/s for 4 s
    rng = np.random.default_rng(1)
    stand = walk[-1] + rng.normal(0, 0.04, (50, 2))  # 20 s standing
    xy = np.concatenate([walk, stand])
    held = np.asarray(scenarios.from_path(xy, fps=fps).person[:, 2])
    speed_only = np.asarray(scenarios.from_path(xy, fps=fps, hold_radius=0.0).person[:, 2])
    turn = lambda h: np.abs(np.diff(np.unwrap(h))).sum()
    assert turn(speed_only) > 3.0  # the speed rule alone turns with the jitter
    assert turn(held) < 0.5 and np.abs(held).max() < 0.3  # keeps facing the way it walked


def test_from_path_rejects_bad_input():
    with pytest.raises(ValueError, match="shape"):
        scenarios.from_path(np.zeros((10, 3)), fps=2.5)
    with pytest.raises(ValueError, match="NaN"):
        scenarios.from_path(np.full((10, 2), np.nan), fps=2.5)
    with pytest.raises(ValueError, match="fps"):
        scenarios.from_path(np.zeros((10, 2)), fps=0)
    with pytest.raises(ValueError, match="metres"):
        scenarios.from_path(np.stack([np.arange(10) * 5000.0, np.zeros(10)], -1), fps=2.5)


def test_clip_playback_drives_person_and_body():
    T, fps = 41, 10.0
    rest = np.zeros((17, 3), np.float32)
    rest[:, 2] = np.linspace(0.9, 1.7, 17)
    rest[1:, 1] = np.linspace(-0.2, 0.2, 16)
    joints = np.repeat(rest[None], T, 0)
    joints[:, :, 0] += (np.arange(T) * 0.1)[:, None]  # walks +x at 1 m/s
    clip = MotionClip(joints=joints, fps=fps, name="walk_x")
    sc = scenarios.from_clip(clip, robot_start=(1.5, 0.0))
    n = sc.num_steps + 1
    assert sc.joints.shape == (n, 17, 3) and sc.has_body and n == 21
    np.testing.assert_allclose(np.asarray(sc.joints[:, 0, :2]), np.asarray(sc.person[:, :2]), atol=1e-4)
    np.testing.assert_allclose(np.asarray(sc.person[2:-2, 3]), 1.0, atol=1e-3)
    cfg = world.EnvConfig(action="velocity", noise_pos=0.0, noise_heading=0.0, noise_vel=0.0)
    s = world.reset(jax.random.PRNGKey(0), sc, cfg)
    s = world.step(world.step(s, jnp.zeros(2), cfg), jnp.zeros(2), cfg)
    np.testing.assert_allclose(np.asarray(s.obs.person_joints), np.asarray(sc.joints[2]), atol=1e-6)
    both = scenarios.stack([sc, scenarios.table3_1()["straight_ahead"]])
    assert both.joints.shape == (2, 81, 17, 3) and both.person.shape == (2, 81, 5)
    assert float(jnp.abs(both.joints[1]).max()) == 0.0


def test_load_eth_ucy_small_file(tmp_path):
    rows = []
    for k in range(30):  # person 1: 30 frames, a gap after frame 14
        f = k * 10 if k < 15 else k * 10 + 100
        rows.append((f, 1, 0.5 * k, 0.0))
    for k in range(5):  # person 2: too short
        rows.append((k * 10, 2, 0.0, 0.1 * k))
    p = tmp_path / "tracks.txt"
    np.savetxt(p, np.array(rows), fmt="%.2f", delimiter="\t")
    paths = scenarios.load_eth_ucy(p, min_seconds=4.0)
    assert [len(x) for x in paths] == [15, 15] and paths[0].shape[1] == 2
    assert scenarios.load_eth_ucy(p, min_seconds=10.0) == []
    with pytest.raises(ValueError, match="no such"):
        scenarios.load_eth_ucy(tmp_path / "missing.txt")


def _write_tracks(path, tracks, start_frame=0):
    """ETH/UCY rows ``frame pid x y`` (2.5 Hz, frames 10 apart) for ``{pid: n_frames}``, walking +x at 1 m/s."""
    rows = [(start_frame + k * 10, pid, 0.4 * k, 0.5 * pid) for pid, n in tracks.items() for k in range(n)]
    np.savetxt(path, np.array(rows, float), fmt="%.2f", delimiter="\t")


def test_real_path_scenarios_longest_per_file(tmp_path):
    d = tmp_path / "paths"
    d.mkdir()
    _write_tracks(d / "b.txt", {1: 40, 2: 60, 3: 50, 4: 10})  # 16 s, 24 s, 20 s, 3.6 s
    _write_tracks(d / "a.txt", {7: 35})
    (d / "notes.md").write_text("not a track file")
    out = scenarios.real_path_scenarios([d], n_per_file=2, min_seconds=12.0, max_steps=30)
    assert list(out) == ["a_0", "b_0", "b_1"]  # directory sorted, longest first, short tracks dropped
    assert all(sc.name == n for n, sc in out.items())
    assert all(sc.num_steps == 30 for sc in out.values())  # cut at max_steps
    b0 = np.asarray(out["b_0"].person)
    np.testing.assert_allclose(b0[0, :2], [0.0, 1.0], atol=1e-4)  # pid 2 (the longest) walks at y = 1.0
    np.testing.assert_allclose(np.asarray(out["b_1"].person)[0, 1], 1.5, atol=1e-4)  # then pid 3
    np.testing.assert_allclose(np.asarray(out["a_0"].robot_start), [1.5, 0.0, 0.0], atol=1e-6)
    one = scenarios.real_path_scenarios(str(d / "b.txt"), n_per_file=1, max_steps=100, robot_start=(2.0, 90.0))
    assert list(one) == ["b_0"] and one["b_0"].num_steps == 100
    np.testing.assert_allclose(np.asarray(one["b_0"].robot_start[:2]), [0.0, 2.0], atol=1e-5)
    with pytest.raises(ValueError, match="missing.txt"):
        scenarios.real_path_scenarios([d / "a.txt", d / "missing.txt"])


@pytest.mark.skipif(not os.path.isdir(PATHS_DIR), reason="../shared/data only on dev machines")
def test_load_eth_ucy_real():
    paths = scenarios.load_eth_ucy(os.path.join(PATHS_DIR, "biwi_hotel.txt"), min_seconds=8.0)
    assert len(paths) > 10
    speeds = np.concatenate([np.linalg.norm(np.diff(p, axis=0), axis=1) * 2.5 for p in paths])
    assert 0.3 < np.median(speeds) < 2.0
    sc = scenarios.from_path(paths[0], fps=2.5, name="hotel0")
    assert np.isfinite(np.asarray(sc.person)).all()


def test_drawn_library():
    lib = humans.drawn_path_library()
    assert lib["xy"].shape[0] == 20
    total = float(lib["length"][:10].sum())
    assert 40.0 < total < 65.0
    np.testing.assert_allclose(lib["length"][:10], lib["length"][10:], rtol=1e-5)
    n0 = int(np.searchsorted(lib["s"][0], lib["length"][0])) + 1
    np.testing.assert_allclose(lib["xy"][10][0], lib["xy"][0][n0 - 1], atol=1e-5)  # reverse starts at the end


def test_person_models():
    T, dt = 30, 0.2
    c = np.asarray(humans.circle(jax.random.PRNGKey(1), T, dt))
    v, w = c[0, 3], c[0, 4]
    assert 0.2 <= v <= 0.6 and 0.3 <= abs(w) <= 0.8
    center = c[0, :2] + (v / w) * np.array([-np.sin(c[0, 2]), np.cos(c[0, 2])])
    np.testing.assert_allclose(np.linalg.norm(c[:, :2] - center, axis=1), abs(v / w), atol=1e-3)
    s = np.asarray(humans.smoothed_curve(jax.random.PRNGKey(2), T, dt))
    vw = s[:-1, 3:5]
    r = vw[:-1] - 3.0 * (vw[:-1] - vw[1:])  # invert V^t = V^{t-1} - (V^{t-1} - R)/3
    assert (r[:, 0] >= -1e-4).all() and (r[:, 0] <= 1 + 1e-4).all()
    assert (r[:, 1] >= -1 - 1e-4).all() and (r[:, 1] <= 1 + 1e-4).all()
    lib = humans.drawn_path_library()
    tr = np.asarray(humans.pid_track(jnp.asarray(lib["xy"][0]), jnp.asarray(lib["s"][0]), jnp.asarray(lib["length"][0]), 0.0, 40, dt, speed=0.6))
    dmin = np.linalg.norm(tr[:, None, :2] - lib["xy"][0][None], axis=-1).min(1)
    assert dmin.max() < 0.4 and tr[:, 3].max() <= 1.0 + 1e-6
    assert np.linalg.norm(tr[-1, :2] - tr[0, :2]) > 3.0  # it got somewhere


def test_source_walks_play_every_long_enough_walk_of_a_source_with_three_robot_starts():
    from jaxfollow.data.corpus import real_corpus
    from jaxfollow.follow.scenarios import mocap

    long = [c for c in real_corpus(source="bandai1") if c.action == "walk" and len(c.joints) / c.fps >= 12.0]
    suite = mocap.source_walks("bandai1", min_seconds=12.0, steps=60)
    assert len(long) >= 2 and len(suite) == 3 * len(long)
    name = f"{long[0].name}_left"
    sc = suite[name]
    assert sc.has_body and sc.person.shape == (61, 5) and int(sc.length) == 60
    np.testing.assert_allclose(np.asarray(sc.robot_start), [0.0, 1.5, 0.0], atol=1e-6)  # 1.5 m to the person's left
    np.testing.assert_allclose(np.asarray(sc.person[0, :2]), 0.0, atol=1e-5)  # the clip starts at the origin
    with pytest.raises(ValueError, match="unknown starts"):
        mocap.source_walks("bandai1", starts=("above",))
    with pytest.raises(ValueError, match="no bandai1 clip"):
        mocap.source_walks("bandai1", min_seconds=1000.0)
