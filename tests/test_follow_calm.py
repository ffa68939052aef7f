"""Calm HC when the person is slow or still, and the optimiser's command filter (thesis §3.2.2, §3.2.3).

Settings under test: ``hc_policy(calm=True)`` (goal holds while the EKF
heading is not confident), ``PlannerParams.cmd_smoothing`` (first-order
command filter) and ``PlannerParams.goal_heading="bearing"``
(``follow.controller.bearing_goal``).  All default to the thesis behaviour.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfollow.follow.world.controller import bearing_goal
from jaxfollow.follow.world.obs import Observation
from jaxfollow.follow.planner import PlannerParams, plan_init, plan_step
from jaxfollow.follow.policies import hc_policy

DT = 0.2


def make_obs(xy, heading, t):
    return Observation(
        vector=jnp.zeros((100,), jnp.float32), robot_pose=jnp.zeros((3,), jnp.float32),
        robot_vel=jnp.zeros((2,), jnp.float32), person_xy=jnp.asarray(xy, jnp.float32),
        person_heading=jnp.asarray(heading, jnp.float32), person_joints=jnp.zeros((17, 3), jnp.float32),
        t=jnp.asarray(t, jnp.float32),
    )


def _goals(pol, xy, heading):
    act = jax.jit(pol.act)
    st = pol.init_state(None, make_obs(xy[0], heading[0], 0.0))
    goals, conf = [], []
    for k in range(1, len(xy)):
        _, st = act(pol.params, st, make_obs(xy[k], heading[k], k * DT), None)
        goals.append(np.asarray(st.goal))
        conf.append(bool(st.confident))
    return np.stack(goals), np.array(conf)


def _walk_then_shuffle(seed=0):
    """Walk 4 s at 1 m/s along +x, then stand 6 s with 0.1 m jitter and a heading flipping at random."""
    rng = np.random.default_rng(seed)
    walk = np.stack([np.arange(20) * DT, np.zeros(20)], 1)
    stand = walk[-1] + 0.1 * rng.standard_normal((30, 2))
    xy = np.concatenate([walk, stand])
    heading = np.concatenate([np.zeros(20), rng.choice([0.0, np.pi, 0.5 * np.pi], 30)])
    return xy, heading


def test_calm_goal_holds_while_person_shuffles():
    xy, heading = _walk_then_shuffle()
    g_hc, _ = _goals(hc_policy(), xy, heading)
    g_calm, conf = _goals(hc_policy(calm=True), xy, heading)
    assert conf[5:18].all()  # walking: confident
    assert not conf[-20:].any()  # standing: not confident
    # while standing the calm goal moves far less from step to step than HC's
    step_hc = np.linalg.norm(np.diff(g_hc[-20:], axis=0), axis=1).mean()
    step_calm = np.linalg.norm(np.diff(g_calm[-20:], axis=0), axis=1).mean()
    print("goal step while standing, HC / calm (m):", step_hc, step_calm)
    assert step_calm < 0.5 * step_hc
    # and stays ahead in the last walking direction, about ``distance`` from the person
    rel = g_calm[-1] - xy[-10:].mean(0)
    assert rel[0] > 1.0 and abs(rel[1]) < 0.5


def test_calm_equals_hc_while_walking_confidently():
    xy = np.stack([np.arange(30) * DT * 1.2, np.zeros(30)], 1)
    heading = np.zeros(30)
    g_hc, _ = _goals(hc_policy(), xy, heading)
    g_calm, conf = _goals(hc_policy(calm=True), xy, heading)
    on = np.flatnonzero(conf)
    assert on.size > 20
    np.testing.assert_allclose(g_calm[on[3]:], g_hc[on[3]:], atol=1e-5)


def test_calm_settings_are_checked():
    with pytest.raises(ValueError, match="calm_speed"):
        hc_policy(calm=True, calm_speed_lo=0.6, calm_speed_hi=0.5)
    with pytest.raises(ValueError, match="calm_goal_gain"):
        hc_policy(calm=True, calm_goal_gain=1.5)
    # value-equal functions (one compiled rollout per setting), different from the thesis HC's
    assert hc_policy(calm=True).act == hc_policy(calm=True).act != hc_policy().act


def _first_cmd(params, v0):
    pose = jnp.zeros(3)
    goal = jnp.array([4.0, 0.0, 0.0])
    person, pvel = jnp.array([-3.0, 2.0]), jnp.zeros(2)
    plan = plan_init(pose, goal, params, person, pvel)
    cmd, _ = plan_step(plan, pose, jnp.array([v0, 0.0]), goal, person, pvel, params)
    return np.asarray(cmd)


def test_cmd_smoothing_filters_towards_the_band():
    raw = _first_cmd(PlannerParams(), 0.2)
    half = _first_cmd(PlannerParams(cmd_smoothing=0.5, cmd_smoothing_w=0.5), 0.2)
    assert raw[0] > 0.4  # accelerating towards a free goal
    np.testing.assert_allclose(half, [0.2 + 0.5 * (raw[0] - 0.2), 0.5 * raw[1]], atol=1e-4)
    np.testing.assert_array_equal(_first_cmd(PlannerParams(cmd_smoothing=1.0), 0.2), raw)
    only_v = _first_cmd(PlannerParams(cmd_smoothing=0.5), 0.2)
    np.testing.assert_allclose(only_v, [half[0], raw[1]], atol=1e-4)


def test_planner_settings_validated():
    with pytest.raises(ValueError, match="cmd_smoothing"):
        PlannerParams.from_dict({"cmd_smoothing": 0.0})
    with pytest.raises(ValueError, match="cmd_smoothing"):
        PlannerParams.from_dict({"cmd_smoothing_w": 1.5})
    with pytest.raises(ValueError, match="goal_heading"):
        PlannerParams.from_dict({"goal_heading": "sideways"})
    p = PlannerParams.from_dict({"cmd_smoothing": 0.5, "goal_heading": "bearing"})
    assert p.cmd_smoothing == 0.5 and p.goal_heading == "bearing"


def test_bearing_goal():
    g = bearing_goal(jnp.array([1.0, 1.0, 3.0]), jnp.array([0.0, 0.0]), jnp.asarray(-1.0))
    np.testing.assert_allclose(np.asarray(g), [1.0, 1.0, np.pi / 4], atol=1e-5)
    near = bearing_goal(jnp.array([0.1, 0.0, 3.0]), jnp.array([0.0, 0.0]), jnp.asarray(-1.0))
    np.testing.assert_allclose(np.asarray(near), [0.1, 0.0, -1.0], atol=1e-6)


def test_summarize_spin_counts_turning_on_the_spot():
    """``spin``: heading change (wrapped) while the robot is slower than SPIN_SPEED; a driven turn is not counted."""
    from jaxfollow.follow import episodes

    n, dt = 10, 0.2
    robot = np.zeros((1, n + 1, 5))
    robot[0, :, 2] = np.angle(np.exp(1j * 0.4 * np.arange(n + 1)))  # 0.4 rad a step, wrapped
    robot[0, 6:, 3] = 1.0  # standing for the first 5 steps (v of both ends < 0.1 m/s), then driving
    res = dict(robot=robot, person=np.zeros((1, n + 1, 5)), valid=np.ones((1, n)), distance=np.full((1, n), 1.5),
               angle=np.zeros((1, n)), reward=np.zeros((1, n)), collision=np.zeros((1, n)), lost=np.zeros((1, n)))
    assert episodes.summarize(res, dt)["spin"] == pytest.approx(5 * 0.4, rel=1e-6)
