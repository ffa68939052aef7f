"""geometry: one definition of each angle-wrapping form and of the frame transforms."""

import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxfollow.follow import fastmath, geometry, world
from jaxfollow.follow.world import actions, humans, obs, robot
from jaxfollow.follow.policies import ekf
from jaxfollow.follow.planner import band


def test_one_definition_per_form():
    assert robot.wrap_angle is geometry.wrap_angle
    assert humans.wrap_angle is geometry.wrap_angle and world.wrap_angle is geometry.wrap_angle
    assert band._wrap is geometry.wrap_angle_round and ekf._wrap is geometry.wrap_angle_trig
    assert obs.relative_pose is geometry.relative_pose and obs.from_relative is geometry.from_relative
    assert obs.person_robot_angle is geometry.person_robot_angle


def test_wrap_forms_agree():
    a = np.linspace(-20.0, 20.0, 20_001).astype(np.float32)
    ref = np.mod(a.astype(np.float64) + np.pi, 2 * np.pi) - np.pi
    for f, closed in ((geometry.wrap_angle, False), (geometry.wrap_angle_round, True), (geometry.wrap_angle_trig, True)):
        w = np.asarray(jax.jit(f)(a))
        assert w.min() >= -np.pi - 1e-6 and (w.max() <= np.pi + 1e-6 if closed else w.max() < np.pi)
        d = np.abs(w - ref)
        assert np.minimum(d, np.abs(d - 2 * np.pi)).max() < 1e-5, f.__name__
    assert float(geometry.wrap_angle(jnp.float32(math.pi))) == float(jnp.float32(-math.pi))  # half-open
    g = jax.vmap(jax.grad(geometry.wrap_angle_round))(jnp.linspace(-7.0, 7.0, 29))
    np.testing.assert_allclose(np.asarray(g), 1.0)


def test_frames_roundtrip_and_conventions():
    ref = jnp.array([1.0, 2.0, math.pi / 2])
    s, c = fastmath.sincos(ref[2])
    x, y = geometry.to_frame(jnp.float32(1.0), jnp.float32(3.5), ref[0], ref[1], s, c)
    np.testing.assert_allclose([float(x), float(y)], [1.5, 0.0], atol=1e-6)  # ahead of the pose
    bx, by = geometry.from_frame(x, y, ref[0], ref[1], s, c)
    np.testing.assert_allclose([float(bx), float(by)], [1.0, 3.5], atol=1e-6)
    poses = jax.random.uniform(jax.random.PRNGKey(0), (50, 3), minval=-4.0, maxval=4.0)
    back = geometry.from_relative(geometry.relative_pose(poses, ref), ref)
    np.testing.assert_allclose(np.asarray(back[:, :2]), np.asarray(poses[:, :2]), atol=1e-5)
    dth = np.asarray(geometry.wrap_angle(back[:, 2] - poses[:, 2]))
    assert np.abs(dth).max() < 1e-5
    left = geometry.person_robot_angle(jnp.array([0.0, 2.0]), ref)  # behind-left of a person facing +y
    assert abs(float(left) - math.pi / 2) < 1e-6
    np.testing.assert_allclose(np.asarray(geometry.ahead(jnp.zeros(2), jnp.float32(math.pi / 2), 1.5)), [0.0, 1.5],
                               atol=1e-6)
    # the goal action's person frame is the same frame
    o = obs.Observation(vector=jnp.zeros(100), robot_pose=jnp.zeros(3), robot_vel=jnp.zeros(2),
                        person_xy=ref[:2], person_heading=ref[2], person_joints=jnp.zeros((17, 3)), t=jnp.zeros(()))
    g = actions.action_to_world_goal(jnp.array([0.3, 0.0]), o)
    np.testing.assert_allclose(np.asarray(g[:2]), [1.0, 3.5], atol=1e-6)
