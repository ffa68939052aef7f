"""The goal-mode layer of the follow-ahead world: action -> velocity command (thesis §3.2.2, §3.2.3).

Every follow-ahead step runs through :func:`jaxfollow.follow.world.step` (and
so through :class:`~jaxfollow.follow.world.env.FollowAheadEnv`, ``follow.evaluate``
and RL training alike); its first stage is :func:`command` here:

* velocity mode (``EnvConfig.action == "velocity"``, E2E): the action scaled
  to the robot's limits (:func:`~jaxfollow.follow.world.actions.velocity_action_to_cmd`);
* goal mode with ``goal_controller="planner"`` (LBGP, HC, the heuristic,
  §3.2.3): the goal (``goal_scale`` times the action in the observed person
  frame, :func:`~jaxfollow.follow.world.actions.action_to_world_goal`) goes
  through the trajectory optimiser
  (:func:`jaxfollow.follow.planner.plan_step`), warm-started from the plan in
  the world state; the person is predicted at constant velocity unless the
  policy hands a prediction over (a
  :class:`~jaxfollow.follow.world.actions.GoalAction` with ``person_pred``);
* goal mode with ``goal_controller="pursuit"``: :func:`pursuit_command`, a
  proportional controller towards the goal (no obstacle avoidance).

Pure and jit/vmap-able; single episode.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxfollow.follow import planner as planner_lib
from jaxfollow.follow.fastmath import arctan2, sincos
from jaxfollow.follow.geometry import wrap_angle
from jaxfollow.follow.world.actions import action_to_world_goal, velocity_action_to_cmd

__all__ = ["bearing_goal", "pursuit_command", "uses_planner", "init_plan", "command"]


def pursuit_command(robot_pose, goal, robot, k_v: float = 1.0, k_w: float = 2.0):
    """Proportional controller to a goal ``(3,)``: ``(v, w)`` ``(2,)`` (no obstacle avoidance).

    ``robot``: the :class:`~jaxfollow.follow.world.robot.RobotParams` whose limits clip the command.
    """
    dx, dy = goal[0] - robot_pose[0], goal[1] - robot_pose[1]
    dist = jnp.sqrt(dx * dx + dy * dy)
    err = wrap_angle(arctan2(dy, dx) - robot_pose[2])
    # near the goal, turn to its heading instead
    err = jnp.where(dist < 0.2, wrap_angle(goal[2] - robot_pose[2]), err)
    v = jnp.clip(k_v * dist * sincos(err)[1], robot.min_v, robot.max_v)
    w = jnp.clip(k_w * err, -robot.max_w, robot.max_w)
    return jnp.stack([v, w])


def bearing_goal(goal, person_xy, person_heading, min_dist: float = 0.3):
    """``goal`` ``(3,)`` with its heading replaced by the bearing from ``person_xy`` ``(2,)`` to it, rad.

    A follow-ahead goal ahead of the person then faces the way the person is
    (smoothly) estimated to walk, not the observed heading that flips while
    a person stands (``PlannerParams.goal_heading="bearing"``); a
    goal within ``min_dist`` m of the person keeps ``person_heading``.
    """
    dx, dy = goal[0] - person_xy[0], goal[1] - person_xy[1]
    far = dx * dx + dy * dy > min_dist * min_dist
    h = jnp.where(far, arctan2(dy, dx), person_heading)
    return jnp.stack([goal[0], goal[1], h])


def uses_planner(config) -> bool:
    """Whether an :class:`~jaxfollow.follow.world.EnvConfig` drives the trajectory optimiser (goal mode, planner)."""
    return config.action == "goal" and config.goal_controller == "planner"


def init_plan(obs, config):
    """The optimiser's first band (a ``Plan``): towards ``target_distance`` ahead of the observed person; ``()`` without the planner."""
    if not uses_planner(config):
        return ()

    goal = action_to_world_goal(jnp.array([config.target_distance / config.goal_scale, 0.0]), obs, config.goal_scale)
    return planner_lib.plan_init(obs.robot_pose, goal, config.planner_params(), person_xy=obs.person_xy)


def command(plan, obs, person_speed, action: jax.Array, config, person_pred=None, goal_heading=None):
    """The velocity command ``(2,)`` (v m/s, w rad/s) for ``action`` ``(2,)`` and the new plan.

    Args:
      plan: the optimiser's warm start (goal/planner mode) or ``()``.
      obs: the current :class:`~jaxfollow.follow.world.obs.Observation`.
      person_speed: ``()`` measured person speed, m/s (with ``obs.person_heading``
        the optimiser's constant-velocity person model).
      action: ``(2,)`` in [-1, 1], goal or velocity (``config.action``).
      config: the :class:`~jaxfollow.follow.world.EnvConfig`.
      person_pred: optional ``(H, 2)`` predicted person positions (world, m)
        at ``k * ref_dt`` s ahead, ``k = 1..H``, used by the optimiser instead
        of constant velocity; ignored outside goal/planner mode.
      goal_heading: optional ``()`` goal heading, world, rad (a ``GoalAction``'s
        ``heading``), in place of the observed person heading.
    """
    if config.action == "velocity":
        return velocity_action_to_cmd(action, config.robot.max_v, config.robot.max_w), plan
    goal = action_to_world_goal(action, obs, config.goal_scale)
    if goal_heading is not None:
        goal = jnp.stack([goal[0], goal[1], jnp.asarray(goal_heading, goal.dtype)])
    if config.goal_controller == "pursuit":
        return pursuit_command(obs.robot_pose, goal, config.robot), plan

    params = config.planner_params()
    if params.goal_heading == "bearing" and goal_heading is None:
        goal = bearing_goal(goal, obs.person_xy, obs.person_heading)
    ps, pc = sincos(obs.person_heading)
    person_vel = person_speed * jnp.stack([pc, ps])
    return planner_lib.plan_step(
        plan, obs.robot_pose, obs.robot_vel, goal, obs.person_xy, person_vel, params,
        person_pred=person_pred,
    )
