"""Tests of the TEB-style trajectory optimiser (thesis §3.2.2; follow-notes.md)."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfollow.follow.planner import Plan, PlannerParams, load_planner_params, plan_init, plan_step
from jaxfollow.follow.world.robot import RobotParams, robot_init, robot_step

DT = 0.2  # control step, s (5 Hz)
ROBOT = RobotParams()


T_SIM = 50  # closed-loop steps (10 s); one length so each planner setting compiles once


@functools.partial(jax.jit, static_argnames=("params",))
def _rollout(person_xy, person_vel, pose0, goal, use_ahead, ahead, params):
    def goal_of(k):
        h = jnp.arctan2(person_vel[k, 1], person_vel[k, 0])
        g_ahead = jnp.concatenate([person_xy[k] + ahead * jnp.stack([jnp.cos(h), jnp.sin(h)]), h[None]])
        return jnp.where(use_ahead, g_ahead, goal)

    rs0 = robot_init(pose0, ROBOT)
    plan0 = plan_init(rs0.pose, goal_of(0), params, person_xy[0], person_vel[0])

    def body(carry, k):
        rs, plan = carry
        cmd, plan = plan_step(plan, rs.pose, rs.vel, goal_of(k), person_xy[k], person_vel[k], params)
        rs = robot_step(rs, cmd, DT, ROBOT)
        d = jnp.linalg.norm(rs.pose[:2] - person_xy[k + 1])
        return (rs, plan), (rs.pose, cmd, d, rs.vel)

    _, out = jax.lax.scan(body, (rs0, plan0), jnp.arange(person_xy.shape[0] - 1))
    return out


def rollout(person_xy, person_vel, pose0, params, goal=None, ahead=None):
    """Closed loop planner + robot_step (W's robot model) under lax.scan.

    person_xy/person_vel: (T+1, 2) person track; goal (3,) fixed world goal, or
    ahead = distance for a goal that far ahead of the person's velocity heading.
    Returns robot poses (T, 3) after each step, commands (T, 2), distance to the
    person after each step (T,), robot velocities (T, 2).
    """
    out = _rollout(
        jnp.asarray(person_xy, jnp.float32),
        jnp.asarray(person_vel, jnp.float32),
        jnp.asarray(pose0, jnp.float32),
        jnp.asarray(goal if goal is not None else (0.0, 0.0, 0.0), jnp.float32),
        jnp.asarray(ahead is not None),
        jnp.asarray(ahead if ahead is not None else 0.0, jnp.float32),
        params,
    )
    return tuple(np.asarray(o) for o in out)


def track(T, start, vel):
    """Constant-velocity person: positions (T+1, 2) and velocities."""
    t = np.arange(T + 1)[:, None] * DT
    xy = np.asarray(start)[None] + t * np.asarray(vel)[None]
    return xy, np.broadcast_to(np.asarray(vel, np.float64), xy.shape).copy()


FIXED = PlannerParams(goal_follows_person=False)
#: plan_step jitted with its params static: one compile per setting, shared by the tests (not op by op)
_plan_step = jax.jit(plan_step, static_argnames=("params",))


def test_shapes_jit_vmap():
    p = PlannerParams()
    plan = plan_init(jnp.zeros(3), jnp.array([3.0, 1.0, 0.5]), p)
    assert plan.poses.shape == (p.n_poses, 3) and plan.dts.shape == (p.n_poses - 1,)
    np.testing.assert_allclose(plan.poses[0], 0.0)
    f = jax.jit(jax.vmap(lambda pl, g: plan_step(pl, jnp.zeros(3), jnp.zeros(2), g, jnp.array([-5.0, -5.0]), jnp.zeros(2), p)))
    B = 4
    plans = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (B,) + a.shape), plan)
    goals = jnp.stack([jnp.array([3.0, 1.0, 0.5])] * B) + jnp.arange(B)[:, None] * 0.1
    cmd, new = f(plans, goals)
    assert cmd.shape == (B, 2) and new.poses.shape == (B, p.n_poses, 3)
    assert np.all(np.isfinite(np.asarray(cmd)))
    assert np.all(np.asarray(cmd[:, 0]) > 0.1)  # drives forward towards a goal ahead


def test_bad_inputs_raise():
    p = PlannerParams()
    plan = plan_init(jnp.zeros(3), jnp.array([1.0, 0.0, 0.0]), p)
    with pytest.raises(ValueError, match="goal"):
        plan_step(plan, jnp.zeros(3), jnp.zeros(2), jnp.zeros(2), jnp.zeros(2), jnp.zeros(2), p)
    with pytest.raises(ValueError, match="n_poses"):
        plan_step(plan, jnp.zeros(3), jnp.zeros(2), jnp.ones(3), jnp.zeros(2), jnp.zeros(2), p.replace(n_poses=5))
    with pytest.raises(ValueError, match="person_pred"):
        plan_step(plan, jnp.zeros(3), jnp.zeros(2), jnp.ones(3), jnp.zeros(2), jnp.zeros(2), p, person_pred=jnp.zeros((4, 3)))
    with pytest.raises(ValueError, match="unknown keys"):
        PlannerParams.from_dict({"max_speed": 1.0})
    with pytest.raises(ValueError, match="yield_margin"):
        PlannerParams.from_dict({"yield_margin": -0.1})
    with pytest.raises(ValueError, match="yield_grid"):
        PlannerParams.from_dict({"yield_grid": [1, 5]})
    with pytest.raises(ValueError, match="min_dt"):
        PlannerParams.from_dict({"min_dt": 0.5})


def test_config_file_loads(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("planner:\n  max_v: 1.0\n  n_poses: 10\n")
    q = load_planner_params(str(f))
    assert q.max_v == 1.0 and q.n_poses == 10
    with pytest.raises(ValueError, match="does not exist"):
        load_planner_params(str(tmp_path / "missing.yaml"))


def test_reaches_free_goal_within_limits():
    T = T_SIM
    far = np.full((T + 1, 2), -20.0)
    poses, cmds, _, vels = rollout(far, np.zeros_like(far), (0.0, 0.0, 0.0), FIXED, goal=(4.0, 2.0, 0.5))
    assert np.linalg.norm(poses[-1, :2] - np.array([4.0, 2.0])) < 0.15
    assert abs(np.angle(np.exp(1j * (poses[-1, 2] - 0.5)))) < 0.3
    p = FIXED
    assert np.all(cmds[:, 0] <= p.max_v + 1e-5) and np.all(cmds[:, 0] >= p.min_v - 1e-5)
    assert np.all(np.abs(cmds[:, 1]) <= p.max_w + 1e-5)
    assert np.abs(vels[:, 0]).max() > 1.0  # it actually used the speed
    assert np.all(np.abs(cmds[-10:]) < 0.1)  # and stopped there


def test_safety_person_steps_into_path():
    # (a) the person walks across the robot's path (1 m/s) and stops in it
    T = T_SIM
    t = np.arange(T + 1) * DT
    y = np.minimum(-1.5 + 1.0 * t, 0.0)
    xy = np.stack([np.full_like(t, 3.0), y], 1)
    vel = np.stack([np.zeros_like(t), np.where(-1.5 + 1.0 * t < 0.0, 1.0, 0.0)], 1)
    poses, _, d, _ = rollout(xy, vel, (0.0, 0.0, 0.0), FIXED, goal=(6.0, 0.0, 0.0))
    print("step-in min distance", d.min())
    assert d.min() > 0.5
    assert np.linalg.norm(poses[-1, :2] - np.array([6.0, 0.0])) < 0.5  # and still gets there


def test_safety_goal_behind_person():
    # (b) the goal lies behind a standing person: go around, not through
    T = T_SIM
    xy, vel = track(T, (2.5, 0.0), (0.0, 0.0))
    poses, _, d, _ = rollout(xy, vel, (0.0, 0.0, 0.0), FIXED, goal=(5.0, 0.0, 0.0))
    print("goal-behind min distance", d.min())
    assert d.min() > 0.5
    assert np.linalg.norm(poses[-1, :2] - np.array([5.0, 0.0])) < 0.3
    assert np.abs(poses[:, 1]).max() > 0.5  # it went around


@pytest.mark.parametrize("mode", ["follow", "fixed"])
def test_safety_head_on(mode):
    # (c) the person walks straight at the robot at 1.2 m/s
    T = T_SIM
    xy, vel = track(T, (6.0, 0.0), (-1.2, 0.0))
    if mode == "follow":  # goal 1.5 m ahead of the person: the robot must turn and lead
        poses, _, d, _ = rollout(xy, vel, (0.0, 0.0, 0.0), PlannerParams(), ahead=1.5)
        lead = (poses[-1, :2] - xy[-1]) @ np.array([-1.0, 0.0])
        assert lead > 0.5  # ends in front of the person
    else:  # a fixed goal on the far side: pass beside
        poses, _, d, _ = rollout(xy, vel, (0.0, 0.0, 0.0), FIXED, goal=(8.0, 0.0, 0.0))
        assert np.linalg.norm(poses[-1, :2] - np.array([8.0, 0.0])) < 0.5
    print("head-on", mode, "min distance", d.min())
    assert d.min() > 0.5


def test_safety_yield_steps_aside():
    # a person walks straight through the spot where the robot holds a fixed goal: braking
    # alone leaves the robot standing in their way; the yield step moves it aside and back
    T = T_SIM
    xy, vel = track(T, (0.0, -3.0), (0.0, 1.2))
    assert FIXED.safety_yield  # on by default
    _, _, d_brake, _ = rollout(xy, vel, (0.0, 0.0, 0.0), FIXED.replace(safety_yield=False), goal=(0.0, 0.0, 0.0))
    poses, _, d, _ = rollout(xy, vel, (0.0, 0.0, 0.0), FIXED, goal=(0.0, 0.0, 0.0))
    print("walk-through min distance: brake only", d_brake.min(), "yield", d.min())
    assert d_brake.min() < 0.5  # the case needs more than braking
    assert d.min() > 0.5
    assert np.linalg.norm(poses[-1, :2]) < 0.2  # back at its goal once the person has passed


def test_clearance_hand_made():
    from jaxfollow.follow.planner.band import _Ctx
    from jaxfollow.follow.planner.safety import _clearance

    p = PlannerParams(yield_horizon=1.0, yield_steps=5)
    one = jnp.ones(1)
    # robot at rest at the origin; person 2 m ahead walking at it at 1 m/s: 1 m left after 1 s
    c = _Ctx(v0=0 * one, w0=0 * one, gx=0 * one, gy=0 * one, gth=0 * one, px=2 * one, py=0 * one,
             pvx=-one, pvy=0 * one, pred=None)
    cmds = jnp.array([[0.0], [-0.5]])  # hold still; reverse: v -0.4 in the first 0.2 s step, then -0.5
    clear = np.asarray(_clearance(cmds, jnp.zeros((2, 1)), 0 * one, 0 * one, 0 * one, c, p))
    np.testing.assert_allclose(clear[:, 0], [1.0, 1.0 + 0.08 + 4 * 0.1], atol=1e-5)
    # a prediction that turns away: the constant-velocity hypothesis still counts
    pred = jnp.stack([jnp.stack([2 * one, 0.3 * k * one]) for k in range(1, 5)])  # (4, 2, 1)
    clear_p = np.asarray(_clearance(cmds[:1], jnp.zeros((1, 1)), 0 * one, 0 * one, 0 * one, c._replace(pred=pred), p))
    np.testing.assert_allclose(clear_p[0, 0], 1.0, atol=1e-5)


def test_steady_follow_is_smooth():
    # straight walk at 1.2 m/s, robot starting ahead; after settling the
    # commands are steady (small jerk) and the robot stays ahead
    T = T_SIM
    xy, vel = track(T, (0.0, 0.0), (1.2, 0.0))
    poses, cmds, d, _ = rollout(xy, vel, (1.5, 0.0, 0.0), PlannerParams(), ahead=1.5)
    tail = cmds[-25:]
    jerk_v = np.abs(np.diff(tail[:, 0], 2)).max() / DT**2
    print("steady follow: v", tail[:, 0].mean(), "std", tail[:, 0].std(), "w std", tail[:, 1].std(), "jerk", jerk_v, "d", d[-25:].mean())
    assert abs(tail[:, 0].mean() - 1.2) < 0.1
    assert tail[:, 0].std() < 0.05 and tail[:, 1].std() < 0.05
    assert jerk_v < 5.0
    assert np.all(poses[-25:, 0] > xy[-26:-1, 0] + 0.8)  # ahead of the person
    assert np.abs(poses[-25:, 1]).max() < 0.2  # on the person's line


def _grad_setup():
    p = PlannerParams(goal_follows_person=False, n_poses=6, iterations=4)  # small: float64 compile time
    pose = jnp.array([0.0, 0.0, 0.1])
    vel = jnp.array([0.5, 0.1])
    goal = jnp.array([0.9, 0.3, 0.3])  # near: the command depends on where to stop
    person = jnp.array([0.8, -0.7])
    pvel = jnp.array([0.3, 0.2])
    return p, pose, vel, goal, person, pvel


def test_gradients_match_finite_differences():
    with jax.enable_x64(True):
        p, pose, vel, goal, person, pvel = _grad_setup()
        pose, vel, goal, person, pvel = (jnp.asarray(a, jnp.float64) for a in (pose, vel, goal, person, pvel))
        plan0 = plan_init(pose, goal, p)
        plan0 = Plan(poses=plan0.poses.astype(jnp.float64), dts=plan0.dts.astype(jnp.float64))

        def f(g_xy, c):
            g = jnp.concatenate([g_xy, goal[2:]])
            cmd, _ = plan_step(plan0, pose, vel, g, c, pvel, p)
            return cmd

        J_goal = jax.jit(jax.jacrev(f, argnums=0))(goal[:2], person)
        J_person = jax.jit(jax.jacrev(f, argnums=1))(goal[:2], person)
        f = jax.jit(f)
        eps = 1e-5

        def fd(argnum):
            cols = []
            for i in range(2):
                e = jnp.zeros(2).at[i].set(eps)
                if argnum == 0:
                    cols.append((f(goal[:2] + e, person) - f(goal[:2] - e, person)) / (2 * eps))
                else:
                    cols.append((f(goal[:2], person + e) - f(goal[:2], person - e)) / (2 * eps))
            return jnp.stack(cols, 1)

        for J, Jfd, name in ((J_goal, fd(0), "goal"), (J_person, fd(1), "person")):
            err = float(jnp.max(jnp.abs(J - Jfd)))
            scale = float(jnp.max(jnp.abs(Jfd)))
            print(f"d cmd / d {name}: max abs err {err:.2e}, max |J| {scale:.3f}")
            assert scale > 0.05  # the command does depend on it
            assert err < 1e-4 * max(1.0, scale)


def test_person_pred_is_used():
    # a prediction that puts the person on the robot's path changes the plan
    p = FIXED
    pose = jnp.zeros(3)
    goal = jnp.array([5.0, 0.0, 0.0])
    person = jnp.array([2.5, -3.0])
    plan = plan_init(pose, goal, p)
    step = _plan_step
    cmd_cv, _ = step(plan, pose, jnp.zeros(2), goal, person, jnp.zeros(2), params=p)
    pred = jnp.stack([jnp.full(10, 2.5), jnp.linspace(-2.0, 0.0, 10)], 1)
    cmd_pred, plan_pred = step(plan, pose, jnp.zeros(2), goal, person, jnp.zeros(2), params=p, person_pred=pred)
    assert float(jnp.linalg.norm(cmd_cv - cmd_pred)) > 0.05
    assert np.all(np.isfinite(np.asarray(plan_pred.poses)))


@pytest.mark.parametrize("with_pred", [False, True])
def test_batch_matches_single_episodes(with_pred):
    """plan_step_batch (episodes as lanes) gives each episode what plan_step gives it alone."""
    from jaxfollow.follow.planner import plan_init_batch, plan_step_batch

    p = PlannerParams(n_poses=6, iterations=3)
    B = 24
    ks = jax.random.split(jax.random.PRNGKey(3), 6)
    pose = jnp.concatenate([jnp.zeros((B, 2)), jax.random.uniform(ks[0], (B, 1), minval=-3, maxval=3)], 1)
    vel = jax.random.uniform(ks[1], (B, 2), minval=-0.5, maxval=1.0)
    goal = jnp.concatenate([jax.random.uniform(ks[2], (B, 2), minval=-4.0, maxval=4.0), jnp.zeros((B, 1))], 1)
    person = jax.random.uniform(ks[3], (B, 2), minval=-3.0, maxval=3.0)
    pvel = jax.random.uniform(ks[4], (B, 2), minval=-1.0, maxval=1.0)
    pred = person[:, None] + jnp.arange(1, 9)[None, :, None] * 0.3 * pvel[:, None] if with_pred else None
    plans = plan_init_batch(pose, goal, p, person_xy=person)
    cmd, new = jax.jit(lambda *a: plan_step_batch(*a, p, person_pred=pred))(plans, pose, vel, goal, person, pvel)
    assert cmd.shape == (B, 2) and new.poses.shape == (B, 6, 3) and new.dts.shape == (B, 5)
    single = jax.jit(lambda pl_, *a, pp=None: plan_step(pl_, *a, p, person_pred=pp))
    for b in range(0, B, 5):
        one = jax.tree_util.tree_map(lambda a: a[b], plans)
        c1, n1 = single(one, pose[b], vel[b], goal[b], person[b], pvel[b], pp=None if pred is None else pred[b])
        np.testing.assert_allclose(np.asarray(cmd[b]), np.asarray(c1), atol=1e-4)
        np.testing.assert_allclose(np.asarray(new.poses[b]), np.asarray(n1.poses), atol=1e-3)
    with pytest.raises(ValueError, match="robot_vel"):
        plan_step_batch(plans, pose, vel[:3], goal, person, pvel, p)


def test_goal_tolerance_holds_still_only_near_the_goal_of_a_standing_person():
    robot = (jnp.array([0.0, 0.0, 0.0]), jnp.array([0.0, 0.0]))
    person = jnp.array([1.5, 0.0])
    goal_near = jnp.array([0.1, 0.15, 1.0])  # 0.18 m away, turned 1 rad: the plain optimiser moves
    p_tol = PlannerParams(goal_tolerance=0.25)
    runs = {}
    for label, params, goal, pvel in (("plain", PlannerParams(), goal_near, jnp.zeros(2)),
                                      ("hold", p_tol, goal_near, jnp.zeros(2)),
                                      ("far", p_tol, jnp.array([1.0, 1.0, 1.0]), jnp.zeros(2)),
                                      ("walking", p_tol, goal_near, jnp.array([0.0, 0.6]))):
        plan = plan_init(robot[0], goal, params, person, pvel)
        cmd, _ = _plan_step(plan, *robot, goal, person, pvel, params=params)
        runs[label] = np.abs(np.asarray(cmd)).max()
    assert runs["plain"] > 0.05 and runs["far"] > 0.05 and runs["walking"] > 0.05
    assert runs["hold"] == 0.0
    with pytest.raises(ValueError, match="goal_tolerance"):
        PlannerParams.from_dict({"goal_tolerance": -0.1})
