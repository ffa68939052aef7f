"""What each world and scenario option changes: EnvConfig, BodyConfig, Table35Config, MocapTable35Config.

Every test sets one option to a non-default value and checks its effect
against a hand-computed or clearly reasoned expectation (tiny shapes, no
training).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfollow import skeleton as sk
from jaxfollow.data.clip import MotionClip
from jaxfollow.follow import scenarios, world
from jaxfollow.follow.scenarios import bodies, mocap
from jaxfollow.follow.world import humans

from conftest import walking_joints

QUIET = dict(noise_pos=0.0, noise_heading=0.0, noise_vel=0.0)


def _standing(steps=4, robot_start=(1.5, 0.0)):
    """A person standing at the origin facing +x for ``steps`` steps."""
    return scenarios.make(np.zeros((steps + 1, 5), np.float32), robot_start)


# ----------------------------------------------------------------------------- EnvConfig


@pytest.mark.parametrize("scale,v", [
    (5.0, [1.5, 1.2]),  # actions 0.1 / 0.04: goals 0.5 / 0.2 m ahead of the person, the robot 1 m behind
    (2.0, [1.2, 1.08]),  # the same actions: 0.2 / 0.08 m ahead
])
def test_goal_scale_sets_metres_per_goal_action(scale, v):
    """Pursuit command ``v = k_v * dist * cos(err)`` (k_v 1, err 0) towards ``goal_scale * action`` in the person frame."""
    cfg = world.EnvConfig(goal_controller="pursuit", goal_scale=scale, **QUIET)
    sc = _standing(robot_start=(-1.0, 0.0, 0.0))

    @jax.jit
    def cmds(actions):
        st = world.reset(jax.random.PRNGKey(0), sc, cfg)
        return jax.vmap(lambda a: world.command(st, a, cfg)[0])(actions)

    out = cmds(jnp.array([[0.1, 0.0], [0.04, 0.0]], jnp.float32))
    np.testing.assert_allclose(np.asarray(out), [[v[0], 0.0], [v[1], 0.0]], atol=1e-5)


@pytest.mark.parametrize("collision_dist,penalised", [(0.45, False), (0.6, True)])
def test_collision_dist_sets_the_code_variant_contact_penalty(collision_dist, penalised):
    """A robot held 0.5 m from a standing person: the code variant's -0.5 applies only when 0.5 < collision_dist."""
    kw = dict(action="velocity", reward_variant="code", **QUIET)
    base = world.EnvConfig(**kw)
    cfg = world.EnvConfig(collision_dist=collision_dist, **kw)
    sc = _standing(robot_start=(0.5, 0.0, math.pi))
    zero = jnp.zeros(2, jnp.float32)
    one_step = lambda c: jax.jit(lambda: world.step(world.reset(jax.random.PRNGKey(0), sc, c), zero, c))()  # noqa: E731
    r_base = float(one_step(base).reward)
    st = one_step(cfg)
    assert abs(float(st.metrics.distance) - 0.5) < 1e-6
    assert abs(float(st.reward) - (r_base - 0.5 * penalised)) < 1e-6
    assert float(st.done) == 0.0  # the code variant does not end an episode on contact


@pytest.mark.parametrize("on_robot", [False, True])
def test_noise_on_robot_adds_the_noise_to_the_robots_odometry(on_robot):
    """The measured row at reset is ``true + std * normal(k_obs, (10,))`` (robot's five entries only ``noise_on_robot``)."""
    cfg = world.EnvConfig(action="velocity", noise_on_robot=on_robot)
    key = jax.random.PRNGKey(3)
    hist = jax.jit(lambda k: world.reset(k, _standing(robot_start=(1.5, 0.0, 0.0)), cfg).hist)(key)
    _, k_obs = jax.random.split(key)
    eps = np.asarray(jax.random.normal(k_obs, (10,)))
    std = np.array([0.1, 0.1, 0.2, 0.1, 0.1])
    true_robot = np.array([1.5, 0.0, 0.0, 0.0, 0.0])
    want = true_robot + (std * eps[:5] if on_robot else 0.0)
    np.testing.assert_allclose(np.asarray(hist[0, :5]), want, atol=1e-5)
    np.testing.assert_allclose(np.asarray(hist[0, 5:]), std * eps[5:], atol=1e-5)  # the person: always noisy


@pytest.mark.parametrize("spawn", [(3.0, 3.0), (0.5, 0.5)])
def test_spawn_distance_sets_the_generated_start_distance(spawn):
    """The robot starts ``U(spawn_distance)`` m from the person (a point range: exactly that distance)."""
    cfg = world.EnvConfig(episode_steps=4, motion="straight", spawn_distance=spawn)
    lib = humans.drawn_path_library()
    starts = jax.jit(jax.vmap(lambda k: world.sample_scenario(k, cfg, lib).robot_start))(
        jax.random.split(jax.random.PRNGKey(0), 4))
    np.testing.assert_allclose(np.linalg.norm(np.asarray(starts)[:, :2], axis=1), spawn[0], atol=1e-5)


# ----------------------------------------------------------------------------- BodyConfig


def _path(n=31, fps=5.0):
    """A path along +x at 1 m/s with heading 0 (``(n, 2)`` m, ``(n,)`` rad)."""
    xy = np.stack([np.arange(n) / fps, np.zeros(n)], -1)
    return xy, np.zeros(n)


def _clip(frames=60):
    """A walk along +x whose hip sways sideways by +-5 cm (a stride's sway)."""
    j = walking_joints(frames)
    j[..., 1] += 0.05 * np.sin(np.arange(frames) * 2 * np.pi / 10)[:, None]
    return MotionClip(joints=j.astype(np.float32), fps=10.0, name="walk")


def test_smooth_s_zero_puts_the_hip_exactly_on_the_path():
    """``smooth_s = 0``: unsmoothed corrections, hip == path at every frame; 0.5 s (default) leaves the sway."""
    clip = _clip()
    xy, heading = _path()
    t = np.arange(clip.joints.shape[0]) / clip.fps
    target = np.stack([np.interp(t, np.arange(len(xy)) / 5.0, xy[:, k]) for k in range(2)], -1)
    exact = bodies.align_clip(clip, xy, heading, 5.0, bodies.BodyConfig(smooth_s=0.0))
    np.testing.assert_allclose(exact.joints[:, sk.HIP, :2], target, atol=1e-5)
    smooth = bodies.align_clip(clip, xy, heading, 5.0, bodies.BodyConfig())
    assert np.abs(smooth.joints[:, sk.HIP, :2] - target).max() > 1e-3


def test_facing_smooth_s_zero_turns_every_frame_to_the_path_heading():
    """With ``smooth_s = 0`` the body turns by (heading - facing smoothed over ``facing_smooth_s``): with 0 the
    output facing is the path heading exactly; with 0.5 s the per-frame sway of the facing stays."""
    clip = _clip()
    j = np.asarray(clip.joints, np.float64)
    j = np.asarray(sk.rotate_yaw(j, 0.2 * np.sin(np.arange(len(j)))[:, None], center=j[:, sk.HIP:sk.HIP + 1]))
    clip = clip.replace(joints=j.astype(np.float32))  # a body whose facing sways +-0.2 rad
    xy, heading = _path()
    face = lambda c: np.unwrap(np.asarray(sk.facing_yaw(np.asarray(c.joints, np.float64))))  # noqa: E731
    exact = bodies.align_clip(clip, xy, heading, 5.0, bodies.BodyConfig(smooth_s=0.0, facing_smooth_s=0.0))
    np.testing.assert_allclose(face(exact), 0.0, atol=1e-4)
    sway = bodies.align_clip(clip, xy, heading, 5.0, bodies.BodyConfig(smooth_s=0.0, facing_smooth_s=0.5))
    assert np.abs(face(sway)).max() > 0.05


def test_path_smooth_s_is_the_generators_velocity_smoothing(monkeypatch):
    """``with_body`` walks the path with ``synthetic_along_paths(..., smooth_s=path_smooth_s)``."""
    seen = []
    real = bodies.synthetic_along_paths

    def spy(*a, **kw):
        seen.append(kw["smooth_s"])
        return real(*a, **kw)

    monkeypatch.setattr(bodies, "synthetic_along_paths", spy)
    tab = np.zeros((11, 5), np.float32)  # along +x at 1 m/s, jittering +-5 cm sideways: smoothing changes the walk
    tab[:, 0], tab[:, 1], tab[:, 3] = np.arange(11) * 0.2, 0.05 * (-1.0) ** np.arange(11), 1.0
    a = bodies.with_body(scenarios.make(tab), cfg=bodies.BodyConfig(path_smooth_s=0.0))
    b = bodies.with_body(scenarios.make(tab), cfg=bodies.BodyConfig(path_smooth_s=1.5))
    assert seen == [0.0, 1.5]
    assert np.abs(np.asarray(a.joints) - np.asarray(b.joints)).max() > 1e-4


# ----------------------------------------------------------------------------- Table35Config


def _ramp(*segments_deg, n=20):
    """An unwrapped heading profile, rad: piecewise linear through the given turn amounts, degrees."""
    pts = np.concatenate([[0.0], np.cumsum(segments_deg)])
    return np.radians(np.interp(np.linspace(0, len(segments_deg), n * len(segments_deg) + 1), np.arange(len(pts)), pts))


@pytest.mark.parametrize("walk,heading,field,value,default_ok", [
    ("straight", _ramp(25.0), "straight_max_deg", 30.0, False),       # drifts 25 deg: straight only within 30
    ("s", _ramp(50.0, -50.0), "s_min_turn_deg", 40.0, False),         # two 50 deg turns: an S from 40, not 60
    ("u", _ramp(140.0), "u_net_deg", (130.0, 150.0), False),          # net 140 deg: a U only in [130, 150]
    ("s", _ramp(70.0, -300.0), "s_max_turn_deg", 240.0, True),        # a 300 deg turn: no S once bounded by 240
    ("u", _ramp(120.0, -60.0, 120.0), "u_max_back_deg", 45.0, True),  # net 180 with a 60 deg turn back
])
def test_table35_thresholds(walk, heading, field, value, default_ok):
    assert bodies.heading_shape_ok(heading, walk) == default_ok
    assert bodies.heading_shape_ok(heading, walk, bodies.Table35Config(**{field: value})) == (not default_ok)


def test_threshold_deg_is_the_smallest_reversal_that_counts():
    """+70, -10, +70: with the 15 deg threshold one turn of 130 deg; with 5 deg three turns and an S is found
    nowhere (the -10 is under s_min_turn_deg) -- but the turns themselves change."""
    h = _ramp(70.0, -10.0, 70.0)
    np.testing.assert_allclose(bodies.heading_turns(h, 15.0), [130.0], atol=1e-6)
    np.testing.assert_allclose(bodies.heading_turns(h, 5.0), [70.0, -10.0, 70.0], atol=1e-6)
    # and through Table35Config: a U of net 130 with a 10 deg turn back counts as one turn only at 15 deg
    cfg = dict(u_net_deg=(120.0, 140.0), u_max_back_deg=5.0)
    assert bodies.heading_shape_ok(h, "u", bodies.Table35Config(**cfg))
    assert not bodies.heading_shape_ok(h, "u", bodies.Table35Config(threshold_deg=5.0, **cfg))


# ----------------------------------------------------------------------------- MocapTable35Config
# One subject's clips and short episodes keep each scan well under a second.

U_ONLY = dict(subjects=("36",), allow_missing=True)


def test_start_stride_s_sets_the_window_starts():
    """Subject 36's 9 s U: starts every 0.4 s give 7.6 s; every 1.0 s the nearest start on that grid, 8.0 s."""
    fine = mocap.mocap_windows(steps=45, cfg=mocap.MocapTable35Config(min_seconds=9.0, **U_ONLY))["u"]
    coarse = mocap.mocap_windows(steps=45, cfg=mocap.MocapTable35Config(min_seconds=9.0, start_stride_s=1.0, **U_ONLY))["u"]
    assert fine.start_s == pytest.approx(7.6) and coarse.start_s == pytest.approx(8.0)
    assert coarse.start_s % 1.0 == pytest.approx(0.0)


def test_length_stride_s_sets_the_window_lengths():
    """From 10 s down to 6 s: every 1 s tries 10, 9, ... (9 s passes first); every 3 s only 10 and 7 s."""
    cfg = dict(min_seconds=6.0, **U_ONLY)
    one = mocap.mocap_windows(steps=50, cfg=mocap.MocapTable35Config(**cfg))["u"]
    three = mocap.mocap_windows(steps=50, cfg=mocap.MocapTable35Config(length_stride_s=3.0, **cfg))["u"]
    assert one.seconds == pytest.approx(9.0) and three.seconds == pytest.approx(7.0)


@pytest.mark.parametrize("prefer", [(), ("36",), ("132",)])
def test_prefer_subjects_marks_the_windows_of_preferred_subjects(prefer):
    """Straight from subject 132, U from 36 either way; ``preferred`` is whether the window's subject is preferred."""
    cfg = mocap.MocapTable35Config(subjects=("132", "36"), min_seconds=6.0, prefer_subjects=prefer, allow_missing=True)
    w = mocap.mocap_windows(steps=35, cfg=cfg)
    assert (w["straight"].subject, w["u"].subject) == ("132", "36")
    assert w["straight"].preferred == ("132" in prefer) and w["u"].preferred == ("36" in prefer)
