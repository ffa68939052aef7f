"""The follow-ahead control step a robot runs on live measurements (no simulated world).

:func:`live_init` and :func:`live_step` wrap a policy (HC, LBGP, a
prediction-driven policy: anything :func:`jaxfollow.follow.policies.resolve`
takes) and the world's goal-to-command layer (the trajectory optimiser,
:mod:`jaxfollow.follow.world.controller`) around what a robot measures each
control period: its odometry pose and velocity and the person's 17 body joints
(or ``lost`` when the tracker has no fresh detection).  The step builds the same
:class:`~jaxfollow.follow.world.obs.Observation` the world gives a policy (the
5-frame relative history vector, the person's position from the hip, heading
from the hip line, speed and turn rate from the last two detections), so a
policy trained or evaluated in the world runs unchanged.  Pure; :func:`live_stepper`
gives the step compiled once for one policy and config (the weights an argument,
not a constant).  One person, batch-free.

A ROS 2 node is this step on a timer (:mod:`jaxfollow.rosbag` runs it over a
recorded bag; the docstring there sketches the live node).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from jaxfollow import skeleton
from jaxfollow.follow.geometry import wrap_angle
from jaxfollow.follow.world import EnvConfig, controller
from jaxfollow.follow.world.actions import GoalAction, action_to_world_goal, split_action
from jaxfollow.follow.world.obs import HISTORY, Observation, history_vector, push_history

__all__ = ["LiveState", "live_init", "live_step", "live_stepper"]


@struct.dataclass
class LiveState:
    """What the control step keeps between calls.

    Attributes:
      hist: ``(HISTORY, 10)`` measured rows, newest first (:func:`~jaxfollow.follow.world.obs.history_vector`).
      plan: the optimiser's warm start (``()`` without the optimiser).
      policy: the policy's own state.
      t: ``()`` time of the last step, s.
      t0: ``()`` time of the first step, s (``Observation.t`` counts from it).
      last_seen: ``()`` time of the last fresh detection, s.
      joints: ``(17, 3)`` the last fresh detection's joints, world, m.
    """

    hist: jax.Array
    plan: Any
    policy: Any
    t: jax.Array
    t0: jax.Array
    last_seen: jax.Array
    joints: jax.Array


def _row(robot_pose, robot_vel, joints, prev_row, dt):
    """The measured row ``[rx, ry, rth, rv, rw, px, py, pth, pv, pw]`` from a detection and the last row."""
    hip = joints[skeleton.ROOT, :2]
    heading = skeleton.facing_yaw(joints, shoulders=False)
    step = hip - prev_row[5:7]
    speed = jnp.sqrt(jnp.sum(step**2) + 1e-12) / dt
    turn = wrap_angle(heading - prev_row[7]) / dt
    return jnp.concatenate([robot_pose, robot_vel, hip, heading[None], speed[None], turn[None]]).astype(jnp.float32)


def _observation(state: LiveState, robot_pose, robot_vel, lost) -> Observation:
    h = state.hist
    return Observation(vector=history_vector(h), robot_pose=robot_pose, robot_vel=robot_vel, person_xy=h[0, 5:7],
                       person_heading=h[0, 7], person_joints=state.joints, t=state.t - state.t0,
                       person_age=state.t - state.last_seen, person_lost=jnp.asarray(lost, jnp.float32))


def live_init(policy, config: EnvConfig, robot_pose, robot_vel, joints, t, key) -> LiveState:
    """The state before the first command: robot odometry ``(3,)``, ``(2,)``, first detection ``(17, 3)`` (world,
    m, z up), time ``t`` s, PRNG ``key``."""
    robot_pose, robot_vel = jnp.asarray(robot_pose, jnp.float32), jnp.asarray(robot_vel, jnp.float32)
    joints = jnp.asarray(joints, jnp.float32)
    t = jnp.asarray(t, jnp.float32)
    hip = joints[skeleton.ROOT, :2]
    first = jnp.concatenate([robot_pose, robot_vel, hip, skeleton.facing_yaw(joints, shoulders=False)[None],
                             jnp.zeros(2)]).astype(jnp.float32)
    st = LiveState(hist=jnp.broadcast_to(first, (HISTORY, first.shape[0])), plan=(), policy=(), t=t, t0=t,
                   last_seen=t, joints=joints)
    obs = _observation(st, robot_pose, robot_vel, False)
    return st.replace(plan=controller.init_plan(obs, config), policy=policy.init_state(key, obs))


def live_step(policy, config: EnvConfig, state: LiveState, robot_pose, robot_vel, joints, t, lost, key):
    """One control step on live measurements (module docstring).

    Args:
      policy: the policy object (static under ``jit``; ``policies.resolve`` output).
      config: the :class:`EnvConfig` of the goal layer (``action="goal"``; static).
      state: :class:`LiveState` from :func:`live_init` or the last step.
      robot_pose, robot_vel: ``(3,)`` odometry (x, y m, theta rad), ``(2,)`` (v m/s, w rad/s).
      joints: ``(17, 3)`` the person's joints, world (odometry) frame, m, z up.
      t: ``()`` time now, s.
      lost: ``()`` bool, no fresh detection now (``joints`` is then ignored: the last one stands).
      key: PRNG key of the policy.

    Returns:
      ``(cmd (2,) v m/s and w rad/s, goal (3,) world x, y m and heading rad, person_pred (H, 2) world m or
      None, new state)``.
    """
    robot_pose, robot_vel = jnp.asarray(robot_pose, jnp.float32), jnp.asarray(robot_vel, jnp.float32)
    t = jnp.asarray(t, jnp.float32)
    lost = jnp.asarray(lost, bool)
    dt = jnp.maximum(t - state.t, 1e-3)
    fresh = jnp.where(lost, state.joints, jnp.asarray(joints, jnp.float32))
    row = _row(robot_pose, robot_vel, fresh, state.hist[0], dt)
    row = jnp.where(lost, state.hist[0].at[:5].set(row[:5]), row)  # lost: the last detection repeats
    st = state.replace(hist=push_history(state.hist, row), t=t, joints=fresh,
                       last_seen=jnp.where(lost, state.last_seen, t))
    obs = _observation(st, robot_pose, robot_vel, lost)
    act, pstate = policy.act(policy.params, st.policy, obs, key)
    heading = act.heading if isinstance(act, GoalAction) else None
    action, person_pred = split_action(act)
    cmd, plan = controller.command(st.plan, obs, st.hist[0, 8], action, config, person_pred, heading)
    goal = action_to_world_goal(action, obs, config.goal_scale)
    if heading is not None:
        goal = goal.at[2].set(heading)
    pred = act.person_pred if isinstance(act, GoalAction) else None
    return cmd, goal, pred, st.replace(plan=plan, policy=pstate)


def live_stepper(policy, config: EnvConfig):
    """``step(state, robot_pose, robot_vel, joints, t, lost, key)`` -> :func:`live_step`'s outputs, jitted for
    ``policy`` and ``config`` (compiled on the first call; the policy's weights are passed in, not baked in)."""

    def run(params, state, robot_pose, robot_vel, joints, t, lost, key):
        return live_step(policy.replace(params=params), config, state, robot_pose, robot_vel, joints, t, lost, key)

    jitted = jax.jit(run)
    return lambda *args: jitted(policy.params, *args)
