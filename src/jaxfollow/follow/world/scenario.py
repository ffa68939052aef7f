"""The episode a world runs: the person's state table, an optional body and the robot's start (thesis §3.2.1).

A :class:`Scenario` is a pytree holding the person's whole episode as a state
table (see :mod:`jaxfollow.follow.world.humans`), optional body joints for clip
playback, and the robot's start pose relative to the person (§3.2.1 frame).
Scenarios of one batch share shapes; :func:`stack` pads and stacks them.  The
suites and builders (paths, clips, bodies) are :mod:`jaxfollow.follow.scenarios`.
"""

from __future__ import annotations

from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxfollow import skeleton
from jaxfollow.follow.clock import CONTROL_DT

__all__ = ["DT", "Scenario", "robot_start_pose", "make", "pad", "stack"]

DT = CONTROL_DT  # s, the world's control step (5 Hz)


@struct.dataclass
class Scenario:
    """One episode's person motion and robot start.

    Attributes:
      person: ``(T + 1, 5)`` float32 rows ``[x, y, heading, v, w]`` per control
        step, world frame (m, rad, m/s, rad/s).  Rows past ``length`` repeat
        the final pose with zero speed.
      joints: ``(T + 1, 17, 3)`` world-frame body joints (m) for clip playback,
        or ``(1, 17, 3)`` zeros when the scenario has no body.
      robot_start: ``(3,)`` robot start pose relative to the person's start pose
        (x forward, y left, heading offset; m, rad), §3.2.1.
      length: ``()`` int32, number of control steps the person data covers;
        the episode is truncated there.
      name: label (static; :func:`stack` clears it).
      tracker: ``()`` (the default: the tracker ``EnvConfig.faults`` describes), or a ``()`` float32 scale of
        those fault levels for this episode (0: a perfect tracker, 1: the faults as configured).  With a
        scale, episodes with a perfect and a faulty tracker share one compiled rollout, and an episode at
        scale 0 sees what it sees without faults, draw for draw (``follow.episodes.evaluate_tracked``).
    """

    person: jax.Array
    joints: jax.Array
    robot_start: jax.Array
    length: jax.Array
    name: str = struct.field(pytree_node=False, default="")
    tracker: jax.Array | tuple = ()

    @property
    def num_steps(self) -> int:
        """Static table length minus one (T)."""
        return int(self.person.shape[-2]) - 1

    @property
    def has_body(self) -> bool:
        return int(self.joints.shape[-3]) > 1


def robot_start_pose(distance: float, alpha_deg: float, heading_deg: float = 0.0) -> np.ndarray:
    """Relative robot start ``(3,)`` at ``distance`` m and person-robot angle ``alpha_deg`` (§3.2.1).

    ``heading_deg`` is the robot's heading relative to the person's (0 = same direction).
    """
    a = np.deg2rad(alpha_deg)
    return np.array([distance * np.cos(a), distance * np.sin(a), np.deg2rad(heading_deg)], np.float32)


def _as_start(robot_start) -> np.ndarray:
    rs = np.asarray(robot_start, np.float32).reshape(-1)
    if rs.shape == (2,):
        return robot_start_pose(float(rs[0]), float(rs[1]))
    if rs.shape == (3,):
        return rs
    raise ValueError(
        f"robot_start must be (distance m, alpha deg) or a relative pose (x, y, theta), got shape {rs.shape}"
    )


def make(person, robot_start=(1.5, 0.0), joints=None, length=None, name: str = "") -> Scenario:
    """A :class:`Scenario` from a person table ``(T + 1, 5)`` (numpy or jax)."""
    person = np.asarray(person, np.float32)
    if person.ndim != 2 or person.shape[1] != 5 or person.shape[0] < 2:
        raise ValueError(f"scenario {name!r}: person table must be (T + 1 >= 2, 5), got {person.shape}")
    if not np.isfinite(person).all():
        raise ValueError(f"scenario {name!r}: person table has NaN/inf")
    if joints is None:
        joints = np.zeros((1, skeleton.NUM_JOINTS, 3), np.float32)
    joints = np.asarray(joints, np.float32)
    if joints.shape[1:] != (skeleton.NUM_JOINTS, 3) or joints.shape[0] not in (1, person.shape[0]):
        raise ValueError(f"scenario {name!r}: joints must be (1 or T + 1, 17, 3), got {joints.shape}")
    n = person.shape[0] - 1 if length is None else int(length)
    return Scenario(
        person=jnp.asarray(person),
        joints=jnp.asarray(joints),
        robot_start=jnp.asarray(_as_start(robot_start)),
        length=jnp.asarray(n, jnp.int32),
        name=name,
    )


def pad(sc: Scenario, steps: int, body: bool | None = None) -> Scenario:
    """Pad a scenario's tables to ``steps + 1`` rows (standing still at the end); never shortens.

    ``body=True`` expands a bodiless scenario's joints to ``(steps + 1, 17, 3)`` zeros.
    """
    person = np.asarray(sc.person)
    extra = steps + 1 - person.shape[0]
    if extra < 0:
        raise ValueError(f"scenario {sc.name!r}: has {person.shape[0] - 1} steps, cannot pad to {steps}")
    if extra:
        last = person[-1:].copy()
        last[:, 3:] = 0.0
        person = np.concatenate([person, np.repeat(last, extra, 0)], 0)
    joints = np.asarray(sc.joints)
    has_body = joints.shape[0] > 1
    if has_body and joints.shape[0] < steps + 1:
        joints = np.concatenate([joints, np.repeat(joints[-1:], steps + 1 - joints.shape[0], 0)], 0)
    elif not has_body and body:
        joints = np.zeros((steps + 1,) + joints.shape[1:], np.float32)
    return sc.replace(person=jnp.asarray(person), joints=jnp.asarray(joints))


def stack(scenarios: Sequence[Scenario], steps: int | None = None) -> Scenario:
    """Stack scenarios into one batched :class:`Scenario` (leading axis), padding to a common length."""
    scenarios = list(scenarios)
    if not scenarios:
        raise ValueError("stack: no scenarios")
    n = max(s.num_steps for s in scenarios) if steps is None else int(steps)
    body = any(s.has_body for s in scenarios)
    padded = [pad(s, n, body).replace(name="") for s in scenarios]
    return jax.tree_util.tree_map(lambda *x: jnp.stack(x), *padded)
