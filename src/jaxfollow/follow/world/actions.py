"""Action conventions of the follow-ahead world (thesis §3.2.2.1, §3.2.3; follow-notes.md).

* goal mode: ``action`` ``(2,)`` in [-1, 1]; the goal position is
  ``GOAL_SCALE * action`` (5 m) in the frame of the person pose *as observed*
  (``obs.person_xy``, ``obs.person_heading``), the goal heading is
  ``obs.person_heading``.
* velocity mode: ``action`` ``(2,)`` in [-1, 1] scaled to ``(max_v, max_w)``
  (E2E, §3.2.3).
* :class:`GoalAction`: a goal-mode action together with the person path a
  policy predicted (HC's EKF or a motion predictor) — which the trajectory
  optimiser plans against unless ``plan`` is False — and optionally the goal's
  heading; the world's step accepts it wherever it accepts an action, and
  :func:`split_action` takes it apart.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxfollow.follow.fastmath import sincos
from jaxfollow.follow.geometry import from_frame, to_frame

GOAL_SCALE = 5.0  # m, follow-notes.md "Goal action"


@struct.dataclass
class GoalAction:
    """A goal-mode action and the policy's predicted person path (single episode; batch dims lead).

    Attributes:
      action: ``(2,)`` goal action in [-1, 1] (:func:`action_to_world_goal`).
      person_pred: ``(H, 2)`` predicted person positions, world, m, at
        ``k * ref_dt`` s ahead (``k = 1..H``; ``ref_dt`` of the
        :class:`~jaxfollow.follow.planner.PlannerParams`, 0.3 s), the
        ``person_pred`` of :func:`jaxfollow.follow.planner.plan_step`.
      heading: optional ``()`` goal heading, world, rad, in place of the
        observed person heading (a prediction-driven policy's predicted
        heading, thesis §3.3.1); ``None`` keeps the convention above.
      plan: whether ``person_pred`` reaches the optimiser (static; False: the
        optimiser predicts the person at constant velocity from the
        observation, and ``person_pred`` is only recorded, e.g. for plots).
    """

    action: jax.Array
    person_pred: jax.Array
    heading: jax.Array | None = None
    plan: bool = struct.field(pytree_node=False, default=True)


def split_action(action, person_pred=None):
    """``(action (2,), person_pred (H, 2) or None)`` from an array or a :class:`GoalAction`
    (``None`` for one whose ``plan`` is False).

    ``person_pred`` given separately is returned for a plain array; giving it
    with a ``GoalAction`` raises ``ValueError`` (two predictions).
    """
    if isinstance(action, GoalAction):
        if person_pred is not None:
            raise ValueError("split_action: a GoalAction carries its person_pred; do not pass another one")
        return action.action, (action.person_pred if action.plan else None)
    return action, person_pred


def action_to_world_goal(action: jax.Array, obs, scale: float = GOAL_SCALE) -> jax.Array:
    """Goal pose ``(3,)`` (world x, y m; heading rad) for a goal-mode ``action`` ``(2,)``.

    ``obs`` is an :class:`~jaxfollow.follow.world.obs.Observation` (only
    ``person_xy`` and ``person_heading`` are read).  The action is clipped to [-1, 1].
    """
    a = jnp.clip(jnp.asarray(action, jnp.float32), -1.0, 1.0) * scale
    h = obs.person_heading
    s, c = sincos(h)
    gx, gy = from_frame(a[..., 0], a[..., 1], obs.person_xy[..., 0], obs.person_xy[..., 1], s, c)
    return jnp.stack([gx, gy, h], axis=-1)


def world_goal_to_action(goal_xy: jax.Array, obs, scale: float = GOAL_SCALE) -> jax.Array:
    """Inverse of :func:`action_to_world_goal`: a world goal ``(2,)`` (m) -> action ``(2,)`` in [-1, 1].

    Goals further than ``scale`` m along an axis of the person frame are clipped.
    """
    g = jnp.asarray(goal_xy, jnp.float32)
    h = obs.person_heading
    s, c = sincos(h)
    a = jnp.stack(to_frame(g[..., 0], g[..., 1], obs.person_xy[..., 0], obs.person_xy[..., 1], s, c), axis=-1) / scale
    return jnp.clip(a, -1.0, 1.0)


def velocity_action_to_cmd(action: jax.Array, max_v: float, max_w: float) -> jax.Array:
    """Velocity-mode ``action`` ``(2,)`` in [-1, 1] -> command ``(v m/s, w rad/s)``."""
    a = jnp.clip(jnp.asarray(action, jnp.float32), -1.0, 1.0)
    return a * jnp.array([max_v, max_w], jnp.float32)
