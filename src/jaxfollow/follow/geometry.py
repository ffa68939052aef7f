"""Angles and frames of the follow-ahead world, one definition of each form (thesis §3.2.1).

Angle wrapping, three forms (same interval up to the end point; they differ
in the last float bits and in cost, and each call site keeps its form):

* :func:`wrap_angle` — ``[-pi, pi)`` by ``floor`` and two selects, no library
  calls (the world's step, the observation, the robot, the person models);
* :func:`wrap_angle_round` — ``[-pi, pi]`` by one ``round``; derivative 1
  almost everywhere (the trajectory optimiser, which differentiates through it);
* :func:`wrap_angle_trig` — ``atan2(sin a, cos a)`` with the library calls
  (the EKF person tracker).

Frames (§3.2.1): a point in the frame of a pose ``(ox, oy, theta)`` is
``R(-theta) (p - o)`` (:func:`to_frame`); :func:`from_frame` is the inverse.
Both take the pose's ``(sin theta, cos theta)`` so callers choose how they are
computed (``fastmath.sincos`` in the world).  :func:`relative_pose`,
:func:`from_relative` and :func:`person_robot_angle` are the pose forms the
world uses; :func:`ahead` is a point ahead of a heading (library ``cos``/``sin``).

All functions are pure and work on any leading shape under ``jit``/``vmap``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxfollow.follow.fastmath import arctan2, sincos

_TWO_PI = float(2.0 * np.pi)
_PI = float(np.pi)

__all__ = [
    "wrap_angle", "wrap_angle_round", "wrap_angle_trig", "to_frame", "from_frame",
    "relative_pose", "from_relative", "person_robot_angle", "ahead",
]


# ----------------------------------------------------------------------------- angles

def wrap_angle(a: jax.Array) -> jax.Array:
    """Angles (rad) wrapped to ``[-pi, pi)`` (``floor``, no ``fmod``, no library calls)."""
    a = jnp.asarray(a)
    w = a - _TWO_PI * jnp.floor((a + _PI) * (1.0 / _TWO_PI))
    # rounding of the product can leave w a hair outside the interval
    return jnp.where(w >= _PI, w - _TWO_PI, jnp.where(w < -_PI, w + _TWO_PI, w))


def wrap_angle_round(a):
    """Angles (rad) wrapped to ``[-pi, pi]`` by one ``round``; derivative 1 almost everywhere."""
    return a - _TWO_PI * jnp.round(a / _TWO_PI)


def wrap_angle_trig(a):
    """Angles (rad) wrapped to ``[-pi, pi]`` as ``atan2(sin a, cos a)`` (library trigonometry)."""
    return jnp.arctan2(jnp.sin(a), jnp.cos(a))


# ----------------------------------------------------------------------------- frames

def to_frame(x, y, ox, oy, s, c):
    """World point ``(x, y)`` in the frame of a pose at ``(ox, oy)`` with heading sine / cosine ``s, c``.

    Returns ``(c dx + s dy, -s dx + c dy)`` with ``(dx, dy) = (x - ox, y - oy)``
    (forward, left), same units as the inputs.
    """
    dx, dy = x - ox, y - oy
    return c * dx + s * dy, -s * dx + c * dy


def from_frame(x, y, ox, oy, s, c):
    """Inverse of :func:`to_frame`: a point ``(x, y)`` in the pose's frame -> world ``(ox + c x - s y, oy + s x + c y)``."""
    return ox + c * x - s * y, oy + s * x + c * y


def relative_pose(pose: jax.Array, ref: jax.Array) -> jax.Array:
    """Poses ``(..., 3)`` (world) in the frame of ``ref`` ``(..., 3)`` (world), §3.2.1.

    Returns ``(..., 3)``: ``R(-ref_theta) (xy - ref_xy)`` and the wrapped
    heading difference (m, m, rad).
    """
    s, c = sincos(ref[..., 2])
    x, y = to_frame(pose[..., 0], pose[..., 1], ref[..., 0], ref[..., 1], s, c)
    return jnp.stack([x, y, wrap_angle(pose[..., 2] - ref[..., 2])], axis=-1)


def from_relative(rel: jax.Array, ref: jax.Array) -> jax.Array:
    """Inverse of :func:`relative_pose`: relative ``(..., 3)`` in the frame of ``ref`` -> world."""
    s, c = sincos(ref[..., 2])
    x, y = from_frame(rel[..., 0], rel[..., 1], ref[..., 0], ref[..., 1], s, c)
    return jnp.stack([x, y, wrap_angle(rel[..., 2] + ref[..., 2])], axis=-1)


def person_robot_angle(robot_xy: jax.Array, person_pose: jax.Array) -> jax.Array:
    """``alpha = atan2(y_r, x_r)`` in radians (§3.2.1): 0 when the robot is straight ahead of the person."""
    s, c = sincos(person_pose[..., 2])
    x, y = to_frame(robot_xy[..., 0], robot_xy[..., 1], person_pose[..., 0], person_pose[..., 1], s, c)
    return arctan2(y, x)


def ahead(xy: jax.Array, heading: jax.Array, distance) -> jax.Array:
    """The point ``distance`` m ahead of ``xy`` ``(2,)`` along ``heading`` (rad): ``(2,)``."""
    return xy + distance * jnp.stack([jnp.cos(heading), jnp.sin(heading)])
