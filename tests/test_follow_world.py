"""World tests: robot kinematics, reward vs hand values, termination, observation frames, batching, brax."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfollow.follow import scenarios, world
from jaxfollow.follow.world import actions, obs as obs_lib, reward, robot
from jaxfollow.follow.world.env import FollowAheadEnv

NOISELESS = dict(noise_pos=0.0, noise_heading=0.0, noise_vel=0.0)


# ----------------------------------------------------------------------------- robot

def test_accel_limited_start_hand_computed():
    p = robot.RobotParams(max_acc=2.0, substeps=4)
    s = robot.robot_step(robot.robot_init(jnp.zeros(3), p), jnp.array([1.0, 0.0]), 0.2, p)
    # v ramps 0.1, 0.2, 0.3, 0.4 over 4 substeps of 0.05 s; trapezoid distance:
    expected = 0.05 * (0.05 + 0.15 + 0.25 + 0.35)
    np.testing.assert_allclose(np.asarray(s.pose), [expected, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(np.asarray(s.vel), [0.4, 0.0], atol=1e-6)


def test_exact_arc():
    p = robot.RobotParams()
    s = robot.robot_init(jnp.array([1.0, 2.0, 0.0]), p, vel=jnp.array([1.0, 1.0]))
    for _ in range(5):
        s = robot.robot_step(s, jnp.array([1.0, 1.0]), 0.2, p)
    t = 1.0  # unit circle around (1, 3)
    np.testing.assert_allclose(np.asarray(s.pose), [1.0 + math.sin(t), 2.0 + 1 - math.cos(t), t], atol=1e-5)


def test_limits_and_reverse():
    p = robot.RobotParams.thesis()
    s = robot.robot_init(jnp.zeros(3), p)
    for _ in range(20):
        s = robot.robot_step(s, jnp.array([5.0, -5.0]), 0.2, p)
    np.testing.assert_allclose(np.asarray(s.vel), [1.0, -2.1], atol=1e-6)
    for _ in range(20):
        s = robot.robot_step(s, jnp.array([-5.0, 0.0]), 0.2, p)
    np.testing.assert_allclose(np.asarray(s.vel), [-0.5, 0.0], atol=1e-6)


def test_delay_and_noise():
    p = robot.RobotParams(delay_steps=2)
    s = robot.robot_init(jnp.zeros(3), p)
    cmd = jnp.array([1.0, 0.0])
    s1 = robot.robot_step(s, cmd, 0.2, p)
    s2 = robot.robot_step(s1, cmd, 0.2, p)
    s3 = robot.robot_step(s2, cmd, 0.2, p)
    assert float(s2.pose[0]) == 0.0 and float(s3.pose[0]) > 0.0
    pn = robot.RobotParams(vel_noise=0.2)
    with pytest.raises(ValueError):
        robot.robot_step(robot.robot_init(jnp.zeros(3), pn), cmd, 0.2, pn)
    a = robot.robot_step(robot.robot_init(jnp.zeros(3), pn), cmd, 0.2, pn, jax.random.PRNGKey(0))
    b = robot.robot_step(robot.robot_init(jnp.zeros(3), pn), cmd, 0.2, pn, jax.random.PRNGKey(1))
    assert not np.allclose(np.asarray(a.pose), np.asarray(b.pose))


def test_robot_params_from_dict():
    p = robot.RobotParams.from_dict({"preset": "thesis", "delay_steps": 1})
    assert p.max_v == 1.0 and p.delay_steps == 1
    with pytest.raises(ValueError, match="unknown keys"):
        robot.RobotParams.from_dict({"maxv": 1.0})


# ----------------------------------------------------------------------------- frames and reward

def test_relative_frame():
    person = jnp.array([1.0, 2.0, math.pi / 2])
    ahead = obs_lib.relative_pose(jnp.array([1.0, 3.5, math.pi / 2]), person)
    np.testing.assert_allclose(np.asarray(ahead), [1.5, 0.0, 0.0], atol=1e-6)
    left = obs_lib.relative_pose(jnp.array([-0.5, 2.0, 0.0]), person)
    np.testing.assert_allclose(np.asarray(left), [0.0, 1.5, -math.pi / 2], atol=1e-6)
    assert abs(float(obs_lib.person_robot_angle(jnp.array([-0.5, 2.0]), person)) - math.pi / 2) < 1e-6
    back = obs_lib.from_relative(left, person)
    np.testing.assert_allclose(np.asarray(back), [-0.5, 2.0, 0.0], atol=1e-6)


@pytest.mark.parametrize(
    "d, alpha, expected, done",
    [
        (1.5, 0.0, 0.25 + 0.5, False),
        (0.8, 30.0, -0.2 - 0.25 * 30 / 180, False),
        (3.0, 90.0, -0.25 * 2.0 - 0.25 * 90 / 180, False),
        (1.2, -10.0, 0.5 * (0.5 - 0.3) + 0.5 * 15 / 25, False),
        (0.4, 0.0, -1.0 + 0.5, True),
        (6.0, 180.0, -1.0, True),
    ],
)
def test_reward_hand_values(d, alpha, expected, done):
    r, dn = reward.reward_and_done(jnp.float32(d), jnp.float32(alpha))
    assert abs(float(r) - expected) < 1e-5
    assert bool(dn) == done


def test_reward_code_variant():
    r, dn = reward.reward_and_done(jnp.float32(1.5), jnp.float32(0.0), "code")
    assert abs(float(r) - 1.0) < 1e-6  # 0.75 + 0.25 band bonus
    r, dn = reward.reward_and_done(jnp.float32(0.3), jnp.float32(0.0), "code")
    assert abs(float(r) - (-0.5 - 0.5)) < 1e-6 and not bool(dn)
    with pytest.raises(ValueError):
        reward.reward_and_done(jnp.float32(1.0), jnp.float32(0.0), "nope")


def test_goal_action_roundtrip():
    o = obs_lib.Observation(
        vector=jnp.zeros(100), robot_pose=jnp.zeros(3), robot_vel=jnp.zeros(2), person_xy=jnp.array([1.0, 1.0]),
        person_heading=jnp.float32(math.pi / 2), person_joints=jnp.zeros((17, 3)), t=jnp.float32(0),
    )
    g = actions.action_to_world_goal(jnp.array([0.3, 0.0]), o)
    np.testing.assert_allclose(np.asarray(g), [1.0, 2.5, math.pi / 2], atol=1e-6)  # 1.5 m ahead
    a = actions.world_goal_to_action(jnp.array([0.0, 1.0]), o)
    np.testing.assert_allclose(np.asarray(a), [0.0, 0.2], atol=1e-6)  # 1 m to the person's left


# ----------------------------------------------------------------------------- world

def _straight(robot_start, steps=20, speed=0.6):
    tab = np.zeros((steps + 1, 5), np.float32)
    tab[:, 0] = np.arange(steps + 1) * 0.2 * speed
    tab[:, 3] = speed
    return scenarios.make(tab, robot_start)


def test_observation_vector_and_history():
    cfg = world.EnvConfig(action="velocity", **NOISELESS)
    sc = _straight((1.5, 0.0))
    s = world.reset(jax.random.PRNGKey(0), sc, cfg)
    v = np.asarray(s.obs.vector).reshape(10, 10)
    np.testing.assert_allclose(v[:, 0], 1.5 / 6, atol=1e-6)  # robot 1.5 m ahead in all frames
    np.testing.assert_allclose(v[:, 8], 0.6 / 1.8, atol=1e-6)  # person speed
    s = world.step(s, jnp.zeros(2), cfg)  # robot stands, person walks 0.12 m
    v = np.asarray(s.obs.vector).reshape(10, 10)
    np.testing.assert_allclose(v[0, 0], (1.5 - 0.12) / 6, atol=1e-6)
    np.testing.assert_allclose(v[1, 5], -0.12 / 6, atol=1e-6)  # previous person position, behind now
    np.testing.assert_allclose(v[1, 0], (1.5 - 0.12) / 6, atol=1e-6)  # previous robot (x = 1.5) relative to the current person
    assert np.abs(v).max() <= 1.0
    np.testing.assert_allclose(np.asarray(s.obs.person_xy), [0.12, 0.0], atol=1e-6)
    assert abs(float(s.metrics.distance) - 1.38) < 1e-5


def test_observation_noise():
    cfg = world.EnvConfig(action="velocity")
    a = world.reset(jax.random.PRNGKey(0), _straight((1.5, 0.0)), cfg)
    b = world.reset(jax.random.PRNGKey(1), _straight((1.5, 0.0)), cfg)
    assert not np.allclose(np.asarray(a.obs.vector), np.asarray(b.obs.vector))
    # the metrics use the true state
    assert float(a.metrics.distance) == pytest.approx(1.5, abs=1e-6)


def test_noise_draws_equal_jax_random():
    """obs.split_key / normal_entries (unrolled threefry) give jax.random's exact numbers, any key kind."""
    keys = jax.random.split(jax.random.PRNGKey(7), 64)
    ref_n = jax.vmap(lambda k: jax.random.normal(k, (10,), jnp.float32))(keys)
    got_n = jax.jit(jax.vmap(lambda k: obs_lib.normal_entries(k, 10, range(5, 10))))(keys)
    np.testing.assert_array_equal(np.asarray(got_n), np.asarray(ref_n[:, 5:]))
    ref_k = jax.vmap(lambda k: jax.random.split(k, 3))(keys)
    got_k = jax.jit(jax.vmap(lambda k: jnp.stack(obs_lib.split_key(k, 3, (0, 2)))))(keys)
    np.testing.assert_array_equal(np.asarray(got_k), np.asarray(ref_k[:, jnp.array([0, 2])]))
    assert np.abs(np.asarray(ref_n)).max() > 1.0  # really normal draws, not zeros
    for impl in ("threefry2x32", "rbg"):  # typed keys: the fast path and the jax.random fallback
        k = jax.random.key(3, impl=impl)
        np.testing.assert_array_equal(np.asarray(obs_lib.normal_entries(k, 10, [1, 7])),
                                      np.asarray(jax.random.normal(k, (10,))[jnp.array([1, 7])]))
        np.testing.assert_array_equal(np.asarray(jax.random.key_data(obs_lib.split_key(k, 3)[2])),
                                      np.asarray(jax.random.key_data(jax.random.split(k, 3)[2])))
    with pytest.raises(ValueError):
        obs_lib.split_key(jax.random.PRNGKey(0), 3, (3,))


def test_measure_matches_jax_random_noise():
    """measure(): std * jax.random.normal(key, (10,)) on the person (and robot) entries, headings wrapped."""
    key = jax.random.PRNGKey(11)
    robot_s = jnp.array([1.0, 2.0, 3.1, 0.5, -0.2])
    person = jnp.array([-1.0, 0.5, -3.1, 0.8, 0.3])
    n = np.asarray(jax.random.normal(key, (10,), jnp.float32))
    std = np.array([0.1, 0.1, 0.2, 0.1, 0.1], np.float32)
    for on_robot in (False, True):
        row = np.asarray(obs_lib.measure(key, robot_s, person, 0.1, 0.2, 0.1, on_robot))
        want = np.concatenate([robot_s, person]) + np.concatenate([std if on_robot else 0 * std, std]) * n
        want[[2, 7]] = (want[[2, 7]] + np.pi) % (2 * np.pi) - np.pi
        np.testing.assert_allclose(row, want, atol=2e-6)
        assert -np.pi <= row[2] < np.pi and -np.pi <= row[7] < np.pi


def test_noisy_world_keys_follow_jax_random_split():
    """The world's key chain is jax.random.split(key, 3)[0] per step; the noise comes from split(...)[2]."""
    cfg = world.EnvConfig(action="velocity")
    s0 = world.reset(jax.random.PRNGKey(0), _straight((1.5, 0.0)), cfg)
    s1 = jax.jit(lambda s: world.step(s, jnp.zeros(2), cfg))(s0)
    k_next, _, k_obs = jax.random.split(s0.key, 3)
    np.testing.assert_array_equal(np.asarray(s1.key), np.asarray(k_next))
    true_person = np.asarray(s0.scenario.person[1])
    noise = np.asarray(jax.random.normal(k_obs, (10,)))[5:7] * cfg.noise_pos
    np.testing.assert_allclose(np.asarray(s1.obs.person_xy), true_person[:2] + noise, atol=1e-6)


def test_termination_lost_and_collision():
    cfg = world.EnvConfig(action="velocity", **NOISELESS)
    step = jax.jit(lambda s, a: world.step(s, a, cfg))
    # robot 4.5 m ahead, person walks towards it... no: robot 4.5 m behind, person walks away at 0.6 m/s
    s = world.reset(jax.random.PRNGKey(0), _straight((4.5, 180.0)), cfg)
    done_at = None
    for k in range(1, 10):
        s = step(s, jnp.zeros(2))
        if float(s.done) and done_at is None:
            done_at = k
            assert float(s.metrics.lost) == 1.0 and float(s.reward) == pytest.approx(max(-1.0 + angle_r(180.0), -1.0), abs=1e-6)
    assert done_at == 5  # 4.5 + 0.12 k > 5  ->  k = 5 (5.1 m)
    # robot standing 1.0 m ahead: the person walks into it; d = 1 - 0.12 k < 0.5 at k = 5
    s = world.reset(jax.random.PRNGKey(0), _straight((1.0, 0.0)), cfg)
    for k in range(1, 6):
        s = step(s, jnp.zeros(2))
        assert bool(s.done) == (k == 5)
    assert float(s.metrics.collision) == 1.0
    # scenario end truncates
    s = world.reset(jax.random.PRNGKey(0), _straight((1.5, 0.0), steps=3, speed=0.0), cfg)
    for _ in range(3):
        s = step(s, jnp.zeros(2))
    assert float(s.done) == 1.0 and float(s.metrics.truncated) == 1.0


def angle_r(a):
    return float(reward.angle_reward(jnp.float32(a)))


def test_batch_vmap_shard_and_generated_episodes():
    cfg = world.EnvConfig(action="goal", goal_controller="pursuit", episode_steps=8)
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    lib = {k: jnp.asarray(v) for k, v in world.humans.drawn_path_library().items()}
    sc = jax.vmap(lambda k: world.sample_scenario(k, cfg, lib))(keys)
    assert sc.person.shape == (4, 9, 5)
    d = np.linalg.norm(np.asarray(sc.robot_start[:, :2]), axis=1)
    assert ((d >= 1.0) & (d <= 2.5)).all()
    s = world.shard(world.reset_batch(keys, sc, cfg))
    st = jax.jit(lambda s, a: world.step_batch(s, a, cfg))
    for _ in range(3):
        s = st(s, jnp.full((4, 2), 0.3))
    assert s.obs.vector.shape == (4, 100) and s.reward.shape == (4,)
    assert np.isfinite(np.asarray(s.obs.vector)).all()
    assert (np.asarray(s.t) == 3).all()


@pytest.mark.slow
def test_goal_mode_with_planner_runs():
    cfg = world.EnvConfig(action="goal", **NOISELESS)
    s = world.reset(jax.random.PRNGKey(0), _straight((1.5, 0.0)), cfg)
    s = jax.jit(lambda s, a: world.step(s, a, cfg))(s, jnp.array([0.6, 0.0]))  # goal 3 m ahead of the person
    assert np.isfinite(np.asarray(s.metrics.cmd)).all() and float(s.metrics.cmd[0]) > 0.0


def test_env_config_from_dict():
    cfg = world.EnvConfig.from_dict({"robot": {"preset": "thesis"}, "episode_steps": 40, "motion": "circle"})
    assert cfg.robot.max_v == 1.0 and cfg.episode_steps == 40
    with pytest.raises(ValueError, match="unknown keys"):
        world.EnvConfig.from_dict({"episode_len": 3})
    with pytest.raises(ValueError):
        world.EnvConfig(action="fly")


def test_brax_wrappers():
    from brax.envs.wrappers import training

    env = FollowAheadEnv(action="velocity", scenarios=scenarios.stack([_straight((1.5, 0.0)), _straight((2.0, 45.0))]))
    assert env.observation_size == 100 and env.action_size == 2
    wrapped = training.wrap(env, episode_length=3)
    s = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), 2))
    first = np.asarray(s.obs)
    stp = jax.jit(wrapped.step)
    for _ in range(3):
        s = stp(s, jnp.full((2, 2), 0.5))
    assert (np.asarray(s.done) == 1.0).all()  # episode length 3
    np.testing.assert_allclose(np.asarray(s.obs), first)  # auto-reset restored the first observation
    assert np.asarray(s.pipeline_state.t).tolist() == [0, 0]
    assert "distance" in s.metrics and s.info["episode_metrics"]["sum_reward"].shape == (2,)


def test_person_pred_reaches_the_planner():
    """world.step(..., person_pred) and a GoalAction hand the prediction to plan_step (a prediction into the band changes it)."""
    cfg = world.EnvConfig(action="goal", planner={"n_poses": 4, "iterations": 1}, **NOISELESS)
    s = world.reset(jax.random.PRNGKey(0), _straight((1.5, 0.0)), cfg)
    a = jnp.array([0.6, 0.0])
    step = jax.jit(lambda s, pp: world.step(s, a, cfg, pp))
    p = s.obs.person_xy
    cv = p[None] + jnp.arange(1, 11)[:, None] * 0.3 * jnp.array([0.6, 0.0])  # the constant-velocity prediction
    into_band = p[None] + jnp.arange(1, 11)[:, None] * 0.3 * jnp.array([4.0, 0.0])  # walks through the robot's path
    # the policy protocol: a GoalAction carries the prediction (FollowAheadEnv.step hands actions to world.step)
    step_ga = jax.jit(lambda s, g: world.step(s, g, cfg))
    s_cv, s_pp = step_ga(s, actions.GoalAction(a, cv)), step_ga(s, actions.GoalAction(a, into_band))
    assert np.isfinite(np.asarray(s_pp.plan.poses)).all()
    assert float(jnp.abs(s_cv.plan.poses - s_pp.plan.poses).max()) > 1e-3
    np.testing.assert_allclose(np.asarray(step(s, into_band).plan.poses), np.asarray(s_pp.plan.poses), atol=1e-6)
    with pytest.raises(ValueError, match="person_pred"):
        world.step(s, actions.GoalAction(a, into_band), cfg, into_band)
    # plan=False: the path is only carried (recorded); the optimiser plans as with no prediction at all
    s_none, s_kept = jax.jit(lambda s: world.step(s, a, cfg))(s), step_ga(s, actions.GoalAction(a, into_band, plan=False))
    np.testing.assert_allclose(np.asarray(s_kept.plan.poses), np.asarray(s_none.plan.poses), atol=1e-6)
    assert float(jnp.abs(s_kept.plan.poses - s_pp.plan.poses).max()) > 1e-3
    assert actions.split_action(actions.GoalAction(a, into_band, plan=False))[1] is None
